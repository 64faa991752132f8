# Install rules and the CMake config package of UnderLoc (included by the top-level CMakeLists.txt
# after every target exists). `cmake --install <build> --prefix P` writes:
#   P/bin/underloc                                 the command line
#   P/lib/libunderloc.so*                          UnderLoc::underloc (src/underloc/api)
#   P/lib/libonnxruntime.so*                       only when the build uses the ONNX Runtime that
#                                                  scripts/setup-onnxruntime.sh puts in third_party/
#   P/include/underloc/underloc.h                  the umbrella header
#   P/include/underloc/<stage>/*.h                 the stages' headers, included as
#                                                  "underloc/<stage>/<file>.h" as in the tree
#   P/lib/cmake/UnderLoc/UnderLoc{Config,ConfigVersion,Targets}.cmake
#   P/lib/python3/dist-packages/underloc*.so       the Python module (python/CMakeLists.txt)
# A consumer: find_package(UnderLoc 0.1 REQUIRED) + target_link_libraries(app UnderLoc::underloc)
# (tests/consumer/ is one, built against an installed prefix by the test install/consumer).
include(CMakePackageConfigHelpers)

set(UNDERLOC_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/UnderLoc)

install(TARGETS underloc EXPORT UnderLocTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(TARGET underloc_cli)
  # The installed binary finds a bundled ONNX Runtime next to libunderloc.so.
  file(RELATIVE_PATH _bin_to_lib /${CMAKE_INSTALL_BINDIR} /${CMAKE_INSTALL_LIBDIR})
  set_target_properties(underloc_cli PROPERTIES INSTALL_RPATH "$ORIGIN/${_bin_to_lib}")
endif()

# Headers of the stages in libunderloc.so, except those of test-support code that is not in it
# (the headers next to the sources of underloc_testsupport).
set(_test_support_headers)
if(TARGET underloc_testsupport)
  get_target_property(_ts_dir underloc_testsupport SOURCE_DIR)
  get_target_property(_ts_sources underloc_testsupport SOURCES)
  foreach(src ${_ts_sources})
    get_filename_component(_stem ${src} NAME_WE)
    list(APPEND _test_support_headers ${_ts_dir}/${_stem}.h)
  endforeach()
endif()
install(FILES ${PROJECT_SOURCE_DIR}/src/underloc/underloc.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/underloc)
foreach(stage ${UNDERLOC_PACKAGE_STAGES})
  file(GLOB _headers CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/underloc/${stage}/*.h)
  if(_test_support_headers)
    list(REMOVE_ITEM _headers ${_test_support_headers})
  endif()
  install(FILES ${_headers} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/underloc/${stage})
endforeach()

# ONNX Runtime from third_party/ is on no library path of the target machine: the package carries
# it (libunderloc.so and the binary have $ORIGIN-relative RPATHs to it). A system ONNX Runtime is
# left where it is.
set(UNDERLOC_PACKAGE_HAS_LEARNED_MODELS FALSE)
if(TARGET underloc_onnx)
  set(UNDERLOC_PACKAGE_HAS_LEARNED_MODELS TRUE)
  get_filename_component(_ort_dir ${ONNXRuntime_LIBRARY} DIRECTORY)
  cmake_path(IS_PREFIX PROJECT_SOURCE_DIR "${_ort_dir}" NORMALIZE _ort_in_tree)
  if(_ort_in_tree)
    file(GLOB _ort_libs ${_ort_dir}/libonnxruntime*.so*)
    install(FILES ${_ort_libs} DESTINATION ${CMAKE_INSTALL_LIBDIR})
    if(EXISTS ${_ort_dir}/../LICENSE)
      install(FILES ${_ort_dir}/../LICENSE DESTINATION ${CMAKE_INSTALL_DOCDIR}/onnxruntime)
    endif()
  endif()
endif()

# The OpenCV components the public link interface names (opencv_core ... -> core ...).
set(UNDERLOC_OPENCV_COMPONENTS)
foreach(lib ${OpenCV_LIBS})
  string(REGEX REPLACE "^opencv_" "" _component ${lib})
  list(APPEND UNDERLOC_OPENCV_COMPONENTS ${_component})
endforeach()

install(EXPORT UnderLocTargets NAMESPACE UnderLoc:: FILE UnderLocTargets.cmake
        DESTINATION ${UNDERLOC_CMAKE_INSTALL_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/UnderLocConfig.cmake.in
  ${PROJECT_BINARY_DIR}/package/UnderLocConfig.cmake
  INSTALL_DESTINATION ${UNDERLOC_CMAKE_INSTALL_DIR})
# 0.x: a new minor version may change the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/package/UnderLocConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/package/UnderLocConfig.cmake
              ${PROJECT_BINARY_DIR}/package/UnderLocConfigVersion.cmake
        DESTINATION ${UNDERLOC_CMAKE_INSTALL_DIR})

# Tests of the installed package: install/prefix builds the project and installs it into a
# folder of the build tree; install/consumer configures, builds and runs tests/consumer/ against
# that prefix alone; install/python imports the installed Python module from it.
if(UNDERLOC_BUILD_TESTS)
  set(_install_test_dir ${PROJECT_BINARY_DIR}/test_tmp/install)
  set(_install_test_args
    -DUNDERLOC_BUILD_DIR=${PROJECT_BINARY_DIR}
    -DUNDERLOC_PREFIX=${_install_test_dir}/prefix
    -DUNDERLOC_WORK_DIR=${_install_test_dir}
    -DUNDERLOC_CONSUMER_SOURCE=${PROJECT_SOURCE_DIR}/tests/consumer
    -DUNDERLOC_GENERATOR=${CMAKE_GENERATOR}
    -DUNDERLOC_MAKE_PROGRAM=${CMAKE_MAKE_PROGRAM}
    -DUNDERLOC_CXX_COMPILER=${CMAKE_CXX_COMPILER}
    -DUNDERLOC_BUILD_TYPE=${CMAKE_BUILD_TYPE})
  set(_install_test_script ${PROJECT_SOURCE_DIR}/cmake/UnderlocInstallTest.cmake)
  add_test(NAME install/prefix
           COMMAND ${CMAKE_COMMAND} ${_install_test_args} -DUNDERLOC_STEP=install
                   -P ${_install_test_script})
  set_tests_properties(install/prefix PROPERTIES
    FIXTURES_SETUP underloc_installed LABELS install TIMEOUT 900)
  add_test(NAME install/consumer
           COMMAND ${CMAKE_COMMAND} ${_install_test_args} -DUNDERLOC_STEP=consumer
                   -P ${_install_test_script})
  set_tests_properties(install/consumer PROPERTIES
    FIXTURES_REQUIRED underloc_installed LABELS install TIMEOUT 300)
  if(TARGET underloc_python)
    add_test(NAME install/python
             COMMAND ${CMAKE_COMMAND} -E env
                     PYTHONPATH=${_install_test_dir}/prefix/${UNDERLOC_PYTHON_INSTALL_DIR}
                     PYTHONDONTWRITEBYTECODE=1
                     ${UNDERLOC_PYTHON} ${PROJECT_SOURCE_DIR}/python/tests/check_installed.py
                     ${_install_test_dir}/prefix)
    set_tests_properties(install/python PROPERTIES
      FIXTURES_REQUIRED underloc_installed LABELS "install;python" TIMEOUT 120)
  endif()
endif()
