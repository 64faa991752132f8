# underloc_add_library(<name> SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
# Creates target underloc_<name>; headers are included as "underloc/<stage>/<file>.h".
function(underloc_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(underloc_${name} STATIC ${ARG_SOURCES})
  target_include_directories(underloc_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(underloc_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()

# underloc_add_test(<stage>/<name> SOURCES ... DEPS ...)
# One GoogleTest executable per test file; run one with `ctest -R <stage>/<name>`.
function(underloc_add_test test_name)
  if(NOT UNDERLOC_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  string(REPLACE "/" "_" target ${test_name})
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${target} PRIVATE
    UNDERLOC_SHARED_DATA="${UNDERLOC_SHARED_DATA}"
    UNDERLOC_CLI_PATH="$<TARGET_FILE_DIR:underloc_cli>/underloc"
    UNDERLOC_TEST_TMP="${CMAKE_BINARY_DIR}/test_tmp")
  add_test(NAME ${test_name} COMMAND ${target})
  set_tests_properties(${test_name} PROPERTIES TIMEOUT 900)
endfunction()
