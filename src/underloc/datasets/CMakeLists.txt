find_library(GeographicLib_LIB NAMES GeographicLib Geographic REQUIRED)
underloc_add_library(datasets
  SOURCES csv.cc sequence.cc utm.cc vslamlab.cc squidle.cc folders.cc colmap.cc open_dataset.cc
          download.cc
  PUBLIC_DEPS underloc_core underloc_eval underloc_io
  PRIVATE_DEPS ${GeographicLib_LIB} yaml-cpp opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d)
# Optional: `import squidle --download` needs libcurl (Debian libcurl4-openssl-dev).
find_package(CURL QUIET)
if(CURL_FOUND)
  target_link_libraries(underloc_datasets PRIVATE CURL::libcurl Threads::Threads)
  target_compile_definitions(underloc_datasets PRIVATE UNDERLOC_HAVE_CURL)
else()
  message(STATUS "libcurl not found: `underloc import squidle --download` is disabled")
endif()
underloc_add_test(datasets/csv_test SOURCES csv_test.cc DEPS underloc_datasets)
underloc_add_test(datasets/utm_test SOURCES utm_test.cc DEPS underloc_datasets)
underloc_add_test(datasets/readers_test SOURCES readers_test.cc DEPS underloc_datasets ${OpenCV_LIBS})
underloc_add_test(datasets/squidle_test SOURCES squidle_test.cc DEPS underloc_datasets)
underloc_add_test(datasets/download_test SOURCES download_test.cc
                  DEPS underloc_datasets Threads::Threads)
# The import CLI end to end (skips when the binary is absent).
foreach(t datasets_squidle_test datasets_download_test)
  if(TARGET ${t})
    add_dependencies(${t} underloc_cli)
  endif()
endforeach()
