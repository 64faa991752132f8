# Google Benchmark programs. Run e.g.:
#   build/bench/bench_pipeline --benchmark_format=json > pipeline.json
add_executable(bench_pipeline bench_pipeline.cc)
target_link_libraries(bench_pipeline PRIVATE underloc_pipeline underloc_testsupport benchmark::benchmark
                      OpenMP::OpenMP_CXX)
foreach(extra change)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${extra}_bench.cc AND TARGET underloc_${extra})
    add_executable(bench_${extra} ${extra}_bench.cc)
    target_link_libraries(bench_${extra} PRIVATE underloc_${extra} benchmark::benchmark_main)
  endif()
endforeach()
add_executable(bench_eval eval_bench.cc)
target_link_libraries(bench_eval PRIVATE underloc_eval benchmark::benchmark)
add_executable(bench_search search_bench.cc)
target_link_libraries(bench_search PRIVATE underloc_retrieval OpenMP::OpenMP_CXX)
# Final registration (refinement steps) on a simulated survey against the exact truth.
add_executable(bench_refine refine_bench.cc)
target_link_libraries(bench_refine PRIVATE underloc_pipeline underloc_simulate)
# Default change detector against the simulator's change masks, pair by pair, on demo outputs.
add_executable(bench_change_accuracy change_accuracy.cc)
target_link_libraries(bench_change_accuracy PRIVATE underloc_change underloc_simulate)
