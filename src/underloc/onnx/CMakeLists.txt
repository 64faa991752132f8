# Learned models through ONNX Runtime. Optional: without ONNX Runtime (see
# scripts/setup-onnxruntime.sh or -DONNXRUNTIME_ROOT=...) the target is simply not defined and
# the rest of the project builds without it.
find_package(ONNXRuntime)
if(NOT ONNXRuntime_FOUND)
  message(STATUS "ONNX Runtime not found: underloc_onnx (xfeat, lighterglue, superpoint, lightglue, "
                 "global models) is left out. Run scripts/setup-onnxruntime.sh or pass "
                 "-DONNXRUNTIME_ROOT=<dir>.")
  return()
endif()
message(STATUS "ONNX Runtime: ${ONNXRuntime_LIBRARY} (headers API ${ONNXRuntime_API_VERSION})")

option(UNDERLOC_ONNX_CUDA "Offer ONNX Runtime's CUDA execution provider (needs a CUDA build of it)"
       OFF)

# Model wrappers only: the change stage's SAM2 glue (change/sam2_masks.*) depends on this target,
# never the reverse.
underloc_add_library(onnx
  SOURCES onnx_model.cc glue_matcher.cc xfeat.cc superpoint.cc global_model.cc model_registry.cc
          register.cc sam2.cc
  PUBLIC_DEPS underloc_features underloc_matching underloc_retrieval underloc_io underloc_core
              ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS ONNXRuntime::ONNXRuntime)
if(UNDERLOC_ONNX_CUDA)
  target_compile_definitions(underloc_onnx PRIVATE UNDERLOC_ONNX_WITH_CUDA=1)
endif()
# Static library with a shared dependency: every executable that links it needs
# libonnxruntime.so.1 at run time; put its folder on the RPATH (build tree and installed binary).
target_link_options(underloc_onnx INTERFACE "LINKER:-rpath,${ONNXRuntime_LIBRARY_DIR}")

if(NOT UNDERLOC_BUILD_TESTS)
  return()
endif()

# Small ONNX models with the real contracts and known outputs, written at build time with Debian's
# python3-onnx (helper API; no weights, no download). Tests that need them skip when the generator
# could not run (no /usr/bin/python3 with the onnx module).
set(UNDERLOC_ONNX_TESTDATA ${CMAKE_CURRENT_BINARY_DIR}/testdata)
find_program(UNDERLOC_DEBIAN_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
set(_gen ${CMAKE_CURRENT_SOURCE_DIR}/testdata_gen/make_test_models.py)
set(_stamp ${UNDERLOC_ONNX_TESTDATA}/.stamp)
if(UNDERLOC_DEBIAN_PYTHON)
  execute_process(COMMAND ${UNDERLOC_DEBIAN_PYTHON} -c "import onnx"
                  RESULT_VARIABLE _onnx_py_rc OUTPUT_QUIET ERROR_QUIET)
endif()
if(UNDERLOC_DEBIAN_PYTHON AND _onnx_py_rc EQUAL 0)
  add_custom_command(OUTPUT ${_stamp}
    COMMAND ${UNDERLOC_DEBIAN_PYTHON} -B ${_gen} ${UNDERLOC_ONNX_TESTDATA}
    COMMAND ${CMAKE_COMMAND} -E touch ${_stamp}
    DEPENDS ${_gen} ${CMAKE_CURRENT_SOURCE_DIR}/testdata_gen/onnx_gen_common.py
    COMMENT "Writing small ONNX test models (python3-onnx)")
  add_custom_target(underloc_onnx_testdata DEPENDS ${_stamp})
else()
  message(STATUS "python3-onnx not found (apt install python3-onnx): onnx contract tests skip")
  add_custom_target(underloc_onnx_testdata)
endif()

foreach(t onnx_model xfeatlg superpoint global_model model_registry)
  underloc_add_test(onnx/${t}_test SOURCES ${t}_test.cc DEPS underloc_onnx)
  target_compile_definitions(onnx_${t}_test PRIVATE
    UNDERLOC_ONNX_TESTDATA="${UNDERLOC_ONNX_TESTDATA}")
  add_dependencies(onnx_${t}_test underloc_onnx_testdata)
endforeach()
target_link_libraries(onnx_xfeatlg_test PRIVATE underloc_pipeline underloc_geometry)
# The learned global descriptor end to end through an index (synthetic survey).
target_link_libraries(onnx_global_model_test PRIVATE underloc_pipeline underloc_testsupport)

# SAM2 encoder/decoder: small models of the samexporter contract, own generator script.
set(_sam2_gen ${CMAKE_CURRENT_SOURCE_DIR}/testdata_gen/make_sam2_models.py)
set(_sam2_stamp ${UNDERLOC_ONNX_TESTDATA}/.stamp_sam2)
if(UNDERLOC_DEBIAN_PYTHON AND _onnx_py_rc EQUAL 0)
  add_custom_command(OUTPUT ${_sam2_stamp}
    COMMAND ${UNDERLOC_DEBIAN_PYTHON} -B ${_sam2_gen} ${UNDERLOC_ONNX_TESTDATA}
    COMMAND ${CMAKE_COMMAND} -E touch ${_sam2_stamp}
    DEPENDS ${_sam2_gen} ${CMAKE_CURRENT_SOURCE_DIR}/testdata_gen/onnx_gen_common.py
    COMMENT "Writing small SAM2 ONNX test models (python3-onnx)")
  add_custom_target(underloc_onnx_sam2_testdata DEPENDS ${_sam2_stamp})
else()
  add_custom_target(underloc_onnx_sam2_testdata)
endif()
# The change stage's SAM2 tests read the same models: they find the folder on this target.
set_property(TARGET underloc_onnx_sam2_testdata PROPERTY UNDERLOC_TESTDATA_DIR
             ${UNDERLOC_ONNX_TESTDATA})
underloc_add_test(onnx/sam2_test SOURCES sam2_test.cc DEPS underloc_onnx)
target_compile_definitions(onnx_sam2_test PRIVATE
  UNDERLOC_ONNX_TESTDATA="${UNDERLOC_ONNX_TESTDATA}")
add_dependencies(onnx_sam2_test underloc_onnx_sam2_testdata)
