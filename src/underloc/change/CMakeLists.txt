# Segmentation masks (files, classical SLIC, SAM2 automatic mask generator loop), warping of masks
# with the pipeline's homography, IoU / per-class / transition / SSIM change measures, change maps.
underloc_add_library(change
  SOURCES masks.cc amg.cc classical.cc mask_source.cc compare.cc change_map.cc accuracy.cc
  PUBLIC_DEPS underloc_core ${OpenCV_LIBS}
  PRIVATE_DEPS opencv_ximgproc yaml-cpp)

underloc_add_test(change/masks_test SOURCES masks_test.cc DEPS underloc_change)
underloc_add_test(change/amg_test SOURCES amg_test.cc DEPS underloc_change)
underloc_add_test(change/classical_test SOURCES classical_test.cc DEPS underloc_change)
underloc_add_test(change/compare_test SOURCES compare_test.cc DEPS underloc_change)
underloc_add_test(change/change_map_test SOURCES change_map_test.cc DEPS underloc_change)
underloc_add_test(change/accuracy_test SOURCES accuracy_test.cc DEPS underloc_change)
underloc_add_test(change/cli_change_test SOURCES cli_change_test.cc DEPS underloc_core ${OpenCV_LIBS})
