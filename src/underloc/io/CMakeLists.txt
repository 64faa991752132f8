underloc_add_library(io
  SOURCES image.cc
  PUBLIC_DEPS underloc_core ${OpenCV_LIBS})
underloc_add_test(io/image_test SOURCES image_test.cc DEPS underloc_io)
