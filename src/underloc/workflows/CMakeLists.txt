# End-to-end workflows built from the stages: the benchmark protocol (bench) and the demo.
if(NOT TARGET underloc_eval OR NOT TARGET underloc_report OR NOT TARGET underloc_datasets OR
   NOT TARGET underloc_change)
  return()
endif()
set(_sources bench.cc plan.cc query_change.cc)
set(_deps underloc_pipeline underloc_eval underloc_report underloc_datasets underloc_change)
if(TARGET underloc_simulate)
  list(APPEND _sources demo.cc track_eval.cc)
  list(APPEND _deps underloc_simulate)
endif()
underloc_add_library(workflows
  SOURCES ${_sources}
  PUBLIC_DEPS ${_deps}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
underloc_add_test(workflows/plan_test SOURCES plan_test.cc DEPS underloc_workflows)
underloc_add_test(workflows/bench_protocol_test SOURCES bench_protocol_test.cc DEPS underloc_workflows)
if(TARGET underloc_simulate)
  underloc_add_test(workflows/demo_test COST 115 SOURCES demo_test.cc DEPS underloc_workflows)
  underloc_add_test(workflows/distortion_test COST 230 SOURCES distortion_test.cc
    DEPS underloc_workflows underloc_simulate underloc_datasets underloc_geometry)
  if(UNDERLOC_BUILD_TESTS)
    # Label long: among the slowest tests under the sanitizers (it renders and registers full
    # surveys); CI's sanitized run leaves it out (scripts/run-sanitizers.sh --quick).
    set_tests_properties(workflows/distortion_test PROPERTIES LABELS long)
  endif()
  if(UNDERLOC_BUILD_TESTS)
    add_dependencies(workflows_demo_test underloc_cli)
  endif()
endif()
