underloc_add_library(pipeline
  SOURCES registration.cc index.cc query.cc
  PUBLIC_DEPS underloc_features underloc_matching underloc_geometry underloc_retrieval underloc_io
              underloc_core
  PRIVATE_DEPS OpenMP::OpenMP_CXX spdlog::spdlog)

# Synthetic images with exact geometry, for tests of this and later stages.
underloc_add_library(testsupport SOURCES synthetic_views.cc PUBLIC_DEPS ${OpenCV_LIBS})

underloc_add_test(pipeline/pipeline_test COST 150 SOURCES pipeline_test.cc
  DEPS underloc_pipeline underloc_testsupport underloc_datasets OpenMP::OpenMP_CXX)
underloc_add_test(pipeline/shard_test COST 75 SOURCES shard_test.cc
  DEPS underloc_pipeline underloc_testsupport)
underloc_add_test(pipeline/refine_test COST 95 SOURCES refine_test.cc
  DEPS underloc_pipeline underloc_simulate)
underloc_add_test(pipeline/normalize_test COST 310 SOURCES normalize_test.cc
  DEPS underloc_pipeline underloc_simulate underloc_datasets)
