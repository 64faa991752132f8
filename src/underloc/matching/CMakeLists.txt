underloc_add_library(matching
  SOURCES matcher.cc
  PUBLIC_DEPS underloc_features
  PRIVATE_DEPS Eigen3::Eigen)
underloc_add_test(matching/matcher_test SOURCES matcher_test.cc DEPS underloc_matching)
# `omp simd` loops in the distance scans (vectorisation only: no OpenMP runtime).
target_compile_options(underloc_matching PRIVATE -fopenmp-simd)
