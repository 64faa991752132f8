underloc_add_library(eval
  SOURCES footprint.cc ground_truth.cc metrics.cc
  PUBLIC_DEPS underloc_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
underloc_add_test(eval/ground_truth_test SOURCES ground_truth_test.cc DEPS underloc_eval)
underloc_add_test(eval/metrics_test SOURCES metrics_test.cc DEPS underloc_eval)
underloc_add_test(eval/footprint_test SOURCES footprint_test.cc DEPS underloc_eval)
