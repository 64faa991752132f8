# Segmentation masks (files, classical SLIC, SAM2 automatic mask generator loop), warping of masks
# with the pipeline's homography, IoU / per-class / transition / SSIM change measures, change maps.
# SAM2's ONNX models plug in through sam2_masks.cc when ONNX Runtime is built (target
# underloc_onnx); without it the stage builds the same minus that file.
set(_change_sources masks.cc amg.cc classical.cc mask_source.cc compare.cc change_map.cc
                    accuracy.cc detect.cc coralnet.cc cover.cc regions.cc)
set(_change_deps underloc_core underloc_geometry underloc_report ${OpenCV_LIBS})
if(TARGET underloc_onnx)
  list(APPEND _change_sources sam2_masks.cc)
  list(APPEND _change_deps underloc_onnx)
endif()
underloc_add_library(change
  SOURCES ${_change_sources}
  PUBLIC_DEPS ${_change_deps}
  PRIVATE_DEPS opencv_ximgproc yaml-cpp underloc_datasets)
if(TARGET underloc_onnx)
  # Tells users of the stage (cmd_change.cc) that change/sam2_masks.h exists.
  target_compile_definitions(underloc_change PUBLIC UNDERLOC_CHANGE_SAM2=1)
endif()

underloc_add_test(change/masks_test SOURCES masks_test.cc DEPS underloc_change)
underloc_add_test(change/amg_test SOURCES amg_test.cc DEPS underloc_change)
underloc_add_test(change/classical_test SOURCES classical_test.cc DEPS underloc_change)
underloc_add_test(change/compare_test SOURCES compare_test.cc DEPS underloc_change)
underloc_add_test(change/change_map_test SOURCES change_map_test.cc DEPS underloc_change)
underloc_add_test(change/detect_test SOURCES detect_test.cc DEPS underloc_change)
underloc_add_test(change/coralnet_test SOURCES coralnet_test.cc DEPS underloc_change)
underloc_add_test(change/cover_test SOURCES cover_test.cc DEPS underloc_change)
underloc_add_test(change/regions_test SOURCES regions_test.cc DEPS underloc_change)
underloc_add_test(change/accuracy_test SOURCES accuracy_test.cc DEPS underloc_change)
underloc_add_test(change/cli_change_test SOURCES cli_change_test.cc DEPS underloc_core ${OpenCV_LIBS})
underloc_add_test(change/demo_change_test COST 155 SOURCES demo_change_test.cc DEPS underloc_core)
if(TARGET underloc_onnx AND UNDERLOC_BUILD_TESTS)
  # The small SAM2 models written by onnx/CMakeLists.txt (the test skips when they are missing).
  get_target_property(_sam2_testdata underloc_onnx_sam2_testdata UNDERLOC_TESTDATA_DIR)
  underloc_add_test(change/sam2_masks_test SOURCES sam2_masks_test.cc DEPS underloc_change)
  target_compile_definitions(change_sam2_masks_test PRIVATE
    UNDERLOC_ONNX_TESTDATA="${_sam2_testdata}")
  add_dependencies(change_sam2_masks_test underloc_onnx_sam2_testdata)
endif()
