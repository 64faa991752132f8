# A program that uses UnderLoc the way an outside project does: through the installed package.
# The test install/consumer (cmake/UnderlocInstallTest.cmake) configures it with
# CMAKE_PREFIX_PATH=<an installed prefix> and runs it.
cmake_minimum_required(VERSION 3.25)
project(UnderLocConsumer LANGUAGES CXX)

find_package(UnderLoc 0.1 REQUIRED)
# The test passes the prefix it installed: the package must come from there, not a build tree.
if(UNDERLOC_EXPECTED_PREFIX)
  cmake_path(IS_PREFIX UNDERLOC_EXPECTED_PREFIX "${UnderLoc_DIR}" NORMALIZE _from_prefix)
  if(NOT _from_prefix)
    message(FATAL_ERROR "UnderLoc found in ${UnderLoc_DIR}, not in ${UNDERLOC_EXPECTED_PREFIX}")
  endif()
endif()
message(STATUS "UnderLoc ${UnderLoc_VERSION} from ${UnderLoc_DIR}, learned models: "
               "${UnderLoc_HAS_LEARNED_MODELS}")
# main.cc also draws and warps images itself.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)

add_executable(underloc_consumer main.cc)
target_link_libraries(underloc_consumer PRIVATE UnderLoc::underloc ${OpenCV_LIBS})
target_compile_options(underloc_consumer PRIVATE -Wall -Wextra -Wpedantic -Werror)
target_compile_definitions(underloc_consumer PRIVATE
  UNDERLOC_EXPECT_LEARNED_MODELS=$<BOOL:${UnderLoc_HAS_LEARNED_MODELS}>)
