# The Python module `underloc` (pybind11, underloc_module.cc) over libunderloc.so, for Debian's
# /usr/bin/python3 (UNDERLOC_PYTHON; a python3 first on PATH, e.g. pyenv's, is another
# interpreter with another ABI and without Debian's numpy / cv2 / pytest). Built into
# <build>/python (PYTHONPATH=<build>/python python3 -c "import underloc"), installed into
# <prefix>/UNDERLOC_PYTHON_INSTALL_DIR, on the default prefix /usr/local a folder on Debian
# python3's sys.path. Left out with a message when pybind11 (pybind11-dev) is not found.
set(UNDERLOC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python interpreter of the Python module")
set(UNDERLOC_PYTHON_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/python3/dist-packages
    CACHE STRING "Install folder of the Python module, relative to the prefix")
if(NOT EXISTS ${UNDERLOC_PYTHON})
  message(STATUS "${UNDERLOC_PYTHON} not found: the Python module is left out")
  return()
endif()
# pybind11's FindPythonLibsNew (classic mode) and FindPython (PYBIND11_FINDPYTHON) both take the
# interpreter from these variables instead of searching PATH.
set(PYTHON_EXECUTABLE ${UNDERLOC_PYTHON} CACHE FILEPATH "Python of pybind11 (UNDERLOC_PYTHON)" FORCE)
set(Python_EXECUTABLE ${UNDERLOC_PYTHON} CACHE FILEPATH "Python of pybind11 (UNDERLOC_PYTHON)" FORCE)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "pybind11 not found (apt install pybind11-dev python3-dev): the Python module "
                 "is left out")
  return()
endif()
message(STATUS "Python module for ${UNDERLOC_PYTHON} (pybind11 ${pybind11_VERSION})")

# NO_EXTRAS: no LTO or stripping; the module is a thin layer, the work is in libunderloc.so.
pybind11_add_module(underloc_python MODULE NO_EXTRAS underloc_module.cc)
target_link_libraries(underloc_python PRIVATE underloc)
file(RELATIVE_PATH _module_to_lib /${UNDERLOC_PYTHON_INSTALL_DIR} /${CMAKE_INSTALL_LIBDIR})
set_target_properties(underloc_python PROPERTIES
  OUTPUT_NAME underloc
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python
  INSTALL_RPATH "$ORIGIN/${_module_to_lib}")
install(TARGETS underloc_python LIBRARY DESTINATION ${UNDERLOC_PYTHON_INSTALL_DIR})

if(NOT UNDERLOC_BUILD_TESTS)
  return()
endif()
# pytest suite of the module (tests/test_underloc.py): needs python3-pytest, python3-numpy and
# python3-opencv (the tests draw and write their images with cv2).
execute_process(COMMAND ${UNDERLOC_PYTHON} -c "import pytest, numpy, cv2"
                RESULT_VARIABLE _py_test_deps OUTPUT_QUIET ERROR_QUIET)
if(NOT _py_test_deps EQUAL 0)
  message(STATUS "python3-pytest, python3-numpy or python3-opencv missing: the Python tests are "
                 "not registered")
  return()
endif()
add_test(NAME python/underloc
         COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_BINARY_DIR}/python
                 PYTHONDONTWRITEBYTECODE=1
                 ${UNDERLOC_PYTHON} -m pytest -q -p no:cacheprovider
                 --basetemp=${PROJECT_BINARY_DIR}/test_tmp/python ${CMAKE_CURRENT_SOURCE_DIR}/tests
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python/underloc PROPERTIES LABELS python TIMEOUT 300)
