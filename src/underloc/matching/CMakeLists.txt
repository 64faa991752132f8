underloc_add_library(matching
  SOURCES matcher.cc
  PUBLIC_DEPS underloc_features
  PRIVATE_DEPS Eigen3::Eigen OpenMP::OpenMP_CXX)
underloc_add_test(matching/matcher_test SOURCES matcher_test.cc DEPS underloc_matching)
if(TARGET matching_matcher_test)
  target_link_libraries(matching_matcher_test PRIVATE OpenMP::OpenMP_CXX)  # nested-region test
endif()
