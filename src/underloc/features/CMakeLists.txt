underloc_add_library(features
  SOURCES features.cc
  PUBLIC_DEPS underloc_io underloc_core ${OpenCV_LIBS})
underloc_add_test(features/features_test SOURCES features_test.cc DEPS underloc_features)
