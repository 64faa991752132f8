# libunderloc.so: the objects of every stage library of this build in one shared library, plus the
# functions of the umbrella header (api.cc). It is the installed package's UnderLoc::underloc
# (cmake/UnderlocPackage.cmake); the project's own programs and tests keep linking the static
# stage libraries. Its dependencies (OpenCV, OpenBLAS, OpenMP, yaml-cpp, GeographicLib, libcurl,
# cairo, ONNX Runtime) are private: a consumer links only this library and what the public headers
# use (OpenCV, Eigen, nlohmann_json).
set(UNDERLOC_PACKAGE_STAGES)
foreach(stage core io features matching geometry retrieval datasets onnx simulate change eval report
              pipeline workflows)
  if(TARGET underloc_${stage})
    list(APPEND UNDERLOC_PACKAGE_STAGES ${stage})
  endif()
endforeach()
set(UNDERLOC_PACKAGE_STAGES ${UNDERLOC_PACKAGE_STAGES} PARENT_SCOPE)

add_library(underloc SHARED api.cc)
add_library(UnderLoc::underloc ALIAS underloc)
foreach(stage ${UNDERLOC_PACKAGE_STAGES})
  # The objects themselves (an archive would contribute only the members something references);
  # linking the archive as well brings the stage's own dependencies, its members are never pulled
  # again since the objects already define every symbol.
  target_sources(underloc PRIVATE $<TARGET_OBJECTS:underloc_${stage}>)
  target_link_libraries(underloc PRIVATE underloc_${stage})
endforeach()
target_include_directories(underloc PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
                                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(underloc PUBLIC cxx_std_20)
# What the public headers include: cv::Mat / cv::Matx, Eigen matrices, nlohmann::json.
target_link_libraries(underloc PUBLIC ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_definitions(underloc PRIVATE ${UNDERLOC_PRIVATE_DEFINITIONS})
if(TARGET underloc_onnx)
  target_compile_definitions(underloc PRIVATE UNDERLOC_HAVE_ONNX=1)
endif()
# The library's calls to its own functions bind inside it: inline (template) code a consumer
# compiles with other definitions (e.g. Eigen without EIGEN_USE_BLAS) cannot replace the library's.
target_link_options(underloc PRIVATE "LINKER:-Bsymbolic-functions")
# Every symbol resolved when the library is linked, not when a program first loads it. Not in a
# sanitized build: clang links its sanitizer runtimes into programs only, so a shared library's
# references to them are resolved when a program loads it.
if(NOT UNDERLOC_SANITIZE)
  target_link_options(underloc PRIVATE "LINKER:--no-undefined")
endif()
set_target_properties(underloc PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}
  # Installed next to its bundled ONNX Runtime (cmake/UnderlocPackage.cmake).
  INSTALL_RPATH "$ORIGIN")
