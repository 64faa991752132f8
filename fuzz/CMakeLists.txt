# The seed writer of the fuzz targets (make_seeds OUT_DIR), built in every build so that it is
# compiled with the project's warnings; scripts/run-fuzzers.sh runs the one of build-asan/.
add_executable(make_seeds make_seeds.cc)
target_include_directories(make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(make_seeds PRIVATE underloc_pipeline underloc_testsupport underloc_simulate)

if(NOT UNDERLOC_BUILD_FUZZERS)
  return()
endif()

# libFuzzer targets, one per parser (UNDERLOC_BUILD_FUZZERS=ON, clang only; every library of the
# build is then compiled with -fsanitize=fuzzer-no-link, see cmake/Sanitize.cmake).
# scripts/run-fuzzers.sh builds them in the ASan + UBSan build (build-asan/, with the sanitized
# tests), writes the seeds (make_seeds) and runs each for a bounded time. `cmake --build <dir> --target underloc_fuzzers` builds them all.
add_custom_target(underloc_fuzzers)

# underloc_add_fuzzer(<name> DEPS ...): fuzz_<name> from <name>_fuzzer.cc.
function(underloc_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  add_executable(fuzz_${name} ${name}_fuzzer.cc)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fuzz_${name} PRIVATE ${ARG_DEPS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(underloc_fuzzers fuzz_${name})
endfunction()

underloc_add_fuzzer(csv DEPS underloc_datasets)
underloc_add_fuzzer(squidle DEPS underloc_datasets)
underloc_add_fuzzer(vslamlab DEPS underloc_datasets)
underloc_add_fuzzer(calibration DEPS underloc_datasets)
underloc_add_fuzzer(colmap DEPS underloc_datasets)
underloc_add_fuzzer(ulf DEPS underloc_features)
underloc_add_fuzzer(matrix DEPS underloc_retrieval)
underloc_add_fuzzer(index_json DEPS underloc_pipeline)
underloc_add_fuzzer(homography DEPS underloc_geometry)
underloc_add_fuzzer(mask DEPS underloc_change underloc_io)
underloc_add_fuzzer(simulator_options DEPS underloc_simulate)
if(TARGET underloc_onnx)
  underloc_add_fuzzer(onnx_model DEPS underloc_onnx)
endif()

add_dependencies(underloc_fuzzers make_seeds)
