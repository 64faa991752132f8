# One library per pipeline stage, bottom to top. Each folder's CMakeLists.txt defines
# underloc_<stage> and its tests (<file>_test.cc next to <file>.cc).
#   core       errors, atomic files, progress, timing, CSV helpers
#   io         image listing/loading, preprocessing, calibration
#   features   local features (SIFT/RootSIFT/ORB/AKAZE), feature files
#   matching   descriptor matching (mutual nearest neighbour + ratio test)
#   geometry   homography, reprojection error, corner error
#   retrieval  k-means, VLAD, exact top-K search
#   datasets   dataset readers (VSLAM-LAB, SQUIDLE+, VPR-methods-evaluation, COLMAP), UTM
#   onnx       learned models through ONNX Runtime
#   simulate   synthetic underwater survey with exact ground truth
#   change     segmentation masks, warping, IoU/SSIM change measures
#   eval       benchmark metrics (Recall@K, PR/AP, random guesser)
#   report     plots and Markdown reports
#   pipeline   index / query / register orchestration, the index store
#   workflows  the benchmark protocol and the demo, end to end
#   cli        the `underloc` binary, a thin layer over the libraries
# UNDERLOC_SKIP_STAGES (a CMake list) leaves optional stages out of a build.
foreach(stage core io features matching geometry retrieval datasets onnx simulate change eval report
              pipeline workflows cli)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/CMakeLists.txt AND NOT stage IN_LIST UNDERLOC_SKIP_STAGES)
    add_subdirectory(${stage})
  endif()
endforeach()
