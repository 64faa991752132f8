# FindONNXRuntime: the ONNX Runtime C/C++ API (headers + shared library).
#
# Looks in, in order: -DONNXRUNTIME_ROOT=<dir> (or the ONNXRUNTIME_ROOT environment variable), then
# ${PROJECT_SOURCE_DIR}/third_party/onnxruntime (what scripts/setup-onnxruntime.sh fills), then the
# system paths. <dir> must hold include/onnxruntime_cxx_api.h (or include/onnxruntime/...) and
# lib/libonnxruntime.so[.1].
#
# Defines:
#   ONNXRuntime_FOUND, ONNXRuntime_INCLUDE_DIR, ONNXRuntime_LIBRARY, ONNXRuntime_LIBRARY_DIR,
#   ONNXRuntime_API_VERSION (ORT_API_VERSION of the headers), ONNXRuntime_HAS_CUDA (the library
#   exports the CUDA provider entry point; a CUDA build of the runtime)
#   imported target ONNXRuntime::ONNXRuntime
set(_ort_hints)
if(ONNXRUNTIME_ROOT)
  list(APPEND _ort_hints ${ONNXRUNTIME_ROOT})
elseif(DEFINED ENV{ONNXRUNTIME_ROOT})
  list(APPEND _ort_hints $ENV{ONNXRUNTIME_ROOT})
endif()
list(APPEND _ort_hints ${PROJECT_SOURCE_DIR}/third_party/onnxruntime)

find_path(ONNXRuntime_INCLUDE_DIR onnxruntime_cxx_api.h
  HINTS ${_ort_hints}
  PATH_SUFFIXES include include/onnxruntime include/onnxruntime/core/session)
find_library(ONNXRuntime_LIBRARY
  NAMES onnxruntime libonnxruntime.so.1
  HINTS ${_ort_hints}
  PATH_SUFFIXES lib lib64)

if(ONNXRuntime_INCLUDE_DIR AND EXISTS ${ONNXRuntime_INCLUDE_DIR}/onnxruntime_c_api.h)
  file(STRINGS ${ONNXRuntime_INCLUDE_DIR}/onnxruntime_c_api.h _ort_ver REGEX "^#define ORT_API_VERSION ")
  string(REGEX REPLACE "^#define ORT_API_VERSION ([0-9]+).*" "\\1" ONNXRuntime_API_VERSION "${_ort_ver}")
endif()

include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(ONNXRuntime
  REQUIRED_VARS ONNXRuntime_LIBRARY ONNXRuntime_INCLUDE_DIR
  VERSION_VAR ONNXRuntime_API_VERSION)

if(ONNXRuntime_FOUND)
  get_filename_component(ONNXRuntime_LIBRARY_DIR ${ONNXRuntime_LIBRARY} DIRECTORY)
  set(ONNXRuntime_HAS_CUDA OFF)
  if(EXISTS ${ONNXRuntime_LIBRARY_DIR}/libonnxruntime_providers_cuda.so)
    set(ONNXRuntime_HAS_CUDA ON)
  endif()
  if(NOT TARGET ONNXRuntime::ONNXRuntime)
    add_library(ONNXRuntime::ONNXRuntime SHARED IMPORTED)
    set_target_properties(ONNXRuntime::ONNXRuntime PROPERTIES
      IMPORTED_LOCATION ${ONNXRuntime_LIBRARY}
      IMPORTED_NO_SONAME FALSE
      INTERFACE_INCLUDE_DIRECTORIES ${ONNXRuntime_INCLUDE_DIR})
  endif()
endif()
mark_as_advanced(ONNXRuntime_INCLUDE_DIR ONNXRuntime_LIBRARY)
