cmake_minimum_required(VERSION 3.25)
project(UnderLoc VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(UNDERLOC_BUILD_TESTS "Build the GoogleTest suites" ON)
option(UNDERLOC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(UNDERLOC_WERROR "Treat warnings as errors" OFF)
option(UNDERLOC_BUILD_PYTHON "Build the Python module (python/) when pybind11 is found" ON)
option(UNDERLOC_BUILD_FUZZERS "Build the libFuzzer targets under fuzz/ (clang only)" OFF)
# Per-test time limit of ctest, in seconds (a TSan build runs the CLI tests 10-30x slower).
set(UNDERLOC_TEST_TIMEOUT 900 CACHE STRING "ctest time limit per test (s)")
# Optimisation of the GoogleTest files. Their GoogleTest and JSON templates are about half of a
# cold build's compile time, so optimised builds compile them at -O1, and the sanitizer build
# passes -O0 (scripts/sanitizers/asan-build.sh; measured in docs/reliability.md). The libraries
# they test are built as the build type says. Empty: -O1 in optimised builds, else the build
# type's flags.
set(UNDERLOC_TEST_OPTIMIZATION "" CACHE STRING "Compiler flags of the GoogleTest files")

add_compile_options(-Wall -Wextra -Wpedantic)
# LLVM's linker, where the compiler can drive it: a cold build links about 60 executables against
# the stage libraries, which lld does several times faster than GNU ld (docs/reliability.md).
option(UNDERLOC_USE_LLD "Link with lld (-fuse-ld=lld) when the compiler accepts it" ON)
if(UNDERLOC_USE_LLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=lld" UNDERLOC_HAVE_LLD)
  if(UNDERLOC_HAVE_LLD)
    add_link_options(-fuse-ld=lld)
  endif()
endif()
if(UNDERLOC_WERROR)
  add_compile_options(-Werror)
endif()
# -DUNDERLOC_SANITIZE=address,undefined | thread (cmake/Sanitize.cmake), -DUNDERLOC_BUILD_FUZZERS=ON
# (libFuzzer targets under fuzz/, clang only).
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/Sanitize.cmake)

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d flann)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)
# Eigen hands large matrix products (retrieval, descriptor matching, k-means) to OpenBLAS, which
# picks the CPU's vector instructions at run time (Debian's Eigen build is SSE2-only otherwise).
set(BLA_VENDOR OpenBLAS)
find_package(BLAS REQUIRED)
# Compile definitions of every target this project builds, always PRIVATE (see
# underloc_add_private_definitions), so the installed package does not impose them on consumers.
set(UNDERLOC_PRIVATE_DEFINITIONS EIGEN_USE_BLAS)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(UnderlocHelpers)

if(UNDERLOC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

# Where tests look for ../shared/data (absent on a fresh clone: those tests skip).
set(UNDERLOC_SHARED_DATA "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH "Shared real test data")

add_subdirectory(src/underloc)
# libunderloc.so, the library of the installed package (the stages above in one shared library).
add_subdirectory(src/underloc/api)
if(UNDERLOC_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
    add_subdirectory(bench)
  endif()
endif()
if(UNDERLOC_BUILD_PYTHON)
  add_subdirectory(python)
endif()
# The fuzzers' seed writer (every build), and with UNDERLOC_BUILD_FUZZERS the fuzz targets.
add_subdirectory(fuzz)
# Checks of the sanitized builds themselves (that their suppressions hide nothing of ours).
if(UNDERLOC_SANITIZE AND UNDERLOC_BUILD_TESTS)
  add_subdirectory(tests/sanitizers)
endif()

# Targets made without the underloc_add_* helpers (the CLI, benchmarks, the Python module) get the
# same private definitions as the libraries they link.
underloc_add_private_definitions(${CMAKE_CURRENT_SOURCE_DIR})

# Install rules, the CMake config package and the tests of the installed package.
include(UnderlocPackage)
