execute_process(COMMAND git rev-parse --short HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE UNDERLOC_GIT_REV OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT UNDERLOC_GIT_REV)
  set(UNDERLOC_GIT_REV unknown)
endif()
underloc_add_library(core
  SOURCES allocator.cc fault.cc file_lock.cc fs.cc progress.cc safe_path.cc version.cc thread_scope.cc
  PUBLIC_DEPS nlohmann_json::nlohmann_json BLAS::BLAS
  PRIVATE_DEPS opencv_core OpenMP::OpenMP_CXX)
target_compile_definitions(underloc_core PRIVATE
  UNDERLOC_VERSION="${PROJECT_VERSION}" UNDERLOC_GIT_REVISION="${UNDERLOC_GIT_REV}")
underloc_add_test(core/fs_test SOURCES fs_test.cc DEPS underloc_core)
