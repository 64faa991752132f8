underloc_add_library(geometry
  SOURCES homography.cc photometric.cc
  PUBLIC_DEPS underloc_core ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
underloc_add_test(geometry/homography_test SOURCES homography_test.cc DEPS underloc_geometry)
# opencv_video (cv::findTransformECC) only for the test that compares the two ECCs.
underloc_add_test(geometry/photometric_test SOURCES photometric_test.cc
  DEPS underloc_geometry underloc_testsupport opencv_video)
