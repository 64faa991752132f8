# FAISS (Debian libfaiss-dev: a static library with OpenBLAS behind libblas) gives the approximate
# search backends of ann.cc.
find_package(faiss CONFIG REQUIRED)
underloc_add_library(retrieval
  SOURCES vlad.cc search.cc pca.cc global_descriptor.cc ann.cc
  PUBLIC_DEPS underloc_features underloc_core Eigen3::Eigen ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX faiss)
underloc_add_test(retrieval/ann_test SOURCES ann_test.cc DEPS underloc_retrieval)
underloc_add_test(retrieval/vlad_test SOURCES vlad_test.cc DEPS underloc_retrieval)
underloc_add_test(retrieval/pca_test SOURCES pca_test.cc DEPS underloc_retrieval)
if(TARGET retrieval_vlad_test)
  target_link_libraries(retrieval_vlad_test PRIVATE OpenMP::OpenMP_CXX)  # thread-count test
endif()
