# Every cmd_<name>.cc registers one subcommand (see command.h); they are compiled straight into the
# executable so their static registrars are never dropped by the linker. A command file that needs
# an optional stage says so in a line `// requires: underloc_<stage> [underloc_<stage2> ...]`; it is
# left out when one of those targets is not part of this build.
file(GLOB UNDERLOC_CMD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cc)
set(UNDERLOC_CLI_LIBS)
set(UNDERLOC_ENABLED_CMDS)
foreach(src ${UNDERLOC_CMD_SOURCES})
  file(STRINGS ${src} req_lines REGEX "^// requires:")
  set(ok TRUE)
  foreach(line ${req_lines})
    string(REGEX REPLACE "^// requires:[ ]*" "" reqs "${line}")
    separate_arguments(reqs)
    foreach(t ${reqs})
      if(NOT TARGET ${t})
        set(ok FALSE)
      else()
        list(APPEND UNDERLOC_CLI_LIBS ${t})
      endif()
    endforeach()
  endforeach()
  if(ok)
    list(APPEND UNDERLOC_ENABLED_CMDS ${src})
  endif()
endforeach()
add_executable(underloc_cli main.cc flags.cc inputs.cc ${UNDERLOC_ENABLED_CMDS})
set_target_properties(underloc_cli PROPERTIES OUTPUT_NAME underloc)
target_include_directories(underloc_cli PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(underloc_cli PRIVATE CLI11::CLI11 spdlog::spdlog underloc_datasets underloc_pipeline
                      underloc_core OpenMP::OpenMP_CXX ${UNDERLOC_CLI_LIBS})
if(TARGET underloc_onnx)
  target_link_libraries(underloc_cli PRIVATE underloc_onnx)
  target_compile_definitions(underloc_cli PRIVATE UNDERLOC_HAVE_ONNX=1)
endif()
install(TARGETS underloc_cli RUNTIME DESTINATION bin)

underloc_add_test(cli/cli_test COST 420 SOURCES cli_test.cc
  DEPS underloc_core underloc_geometry underloc_testsupport nlohmann_json::nlohmann_json)
# Fault injection through the binary: kills at every artefact boundary, failing writes, the lock.
# Two ctest entries of one binary, so that `ctest -j2` runs the two halves side by side; they
# write separate folders.
underloc_add_test(cli/crash_test COST 120 SOURCES crash_test.cc
  DEPS underloc_core underloc_testsupport nlohmann_json::nlohmann_json)
if(UNDERLOC_BUILD_TESTS)
  # Label long: the slowest tests under the sanitizers (they run the binary hundreds of times);
  # CI's sanitized run leaves them out (scripts/run-sanitizers.sh --quick, docs/reliability.md).
  set_tests_properties(cli/crash_test PROPERTIES LABELS long
    ENVIRONMENT "GTEST_FILTER=-Crash.SimulateKilled*:Crash.BenchKilled*")
  add_test(NAME cli/crash_test_simulate_bench COMMAND cli_crash_test
           --gtest_filter=Crash.SimulateKilled*:Crash.BenchKilled*)
  set_tests_properties(cli/crash_test_simulate_bench PROPERTIES TIMEOUT ${UNDERLOC_TEST_TIMEOUT} LABELS long
    COST 450)
endif()
if(UNDERLOC_BUILD_TESTS)
  add_dependencies(cli_cli_test underloc_cli)
  add_dependencies(cli_crash_test underloc_cli)
endif()

# Learned global descriptors through the binary, with the onnx stage's small test models.
if(TARGET underloc_onnx AND UNDERLOC_BUILD_TESTS)
  underloc_add_test(cli/global_cli_test COST 105 SOURCES global_cli_test.cc
    DEPS underloc_core underloc_testsupport nlohmann_json::nlohmann_json)
  target_compile_definitions(cli_global_cli_test PRIVATE
    UNDERLOC_ONNX_TESTDATA="${CMAKE_BINARY_DIR}/src/underloc/onnx/testdata")
  add_dependencies(cli_global_cli_test underloc_cli underloc_onnx_testdata)
endif()
