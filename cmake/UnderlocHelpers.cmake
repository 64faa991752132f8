# underloc_add_library(<name> SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
# Creates target underloc_<name>; headers are included as "underloc/<stage>/<file>.h".
# Position-independent, so that the shared libunderloc.so (src/underloc/api) can be made of the
# stage libraries' objects; UNDERLOC_PRIVATE_DEFINITIONS apply to its own sources only.
function(underloc_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(underloc_${name} STATIC ${ARG_SOURCES})
  set_target_properties(underloc_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_include_directories(underloc_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(underloc_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_definitions(underloc_${name} PRIVATE ${UNDERLOC_PRIVATE_DEFINITIONS})
endfunction()

# underloc_add_test(<stage>/<name> [COST <seconds>] SOURCES ... DEPS ...)
# One GoogleTest executable per test file; run one with `ctest -R <stage>/<name>`.
# COST: its rough time in the sanitized suite. `ctest -j` starts costlier tests first; without it
# a first run (CI, no timing history yet) starts them in declaration order, and the long
# end-to-end tests, declared last, would end the run on one core.
function(underloc_add_test test_name)
  if(NOT UNDERLOC_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "COST" "SOURCES;DEPS" ${ARGN})
  string(REPLACE "/" "_" target ${test_name})
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${target} PRIVATE ${UNDERLOC_PRIVATE_DEFINITIONS})
  # The test driver at UNDERLOC_TEST_OPTIMIZATION (empty: -O1 in optimised builds); the code it
  # tests (the stage libraries) keeps the build type's level.
  if(UNDERLOC_TEST_OPTIMIZATION)
    separate_arguments(test_optimization UNIX_COMMAND "${UNDERLOC_TEST_OPTIMIZATION}")
  else()
    set(test_optimization $<$<CONFIG:Release,RelWithDebInfo,MinSizeRel>:-O1>)
  endif()
  target_compile_options(${target} PRIVATE ${test_optimization})
  target_compile_definitions(${target} PRIVATE
    UNDERLOC_SHARED_DATA="${UNDERLOC_SHARED_DATA}"
    UNDERLOC_CLI_PATH="$<TARGET_FILE_DIR:underloc_cli>/underloc"
    UNDERLOC_TEST_TMP="${CMAKE_BINARY_DIR}/test_tmp")
  add_test(NAME ${test_name} COMMAND ${target})
  set_tests_properties(${test_name} PROPERTIES TIMEOUT ${UNDERLOC_TEST_TIMEOUT})
  if(ARG_COST)
    set_tests_properties(${test_name} PROPERTIES COST ${ARG_COST})
  endif()
endfunction()

# underloc_add_private_definitions(<dir>)
# Adds UNDERLOC_PRIVATE_DEFINITIONS as PRIVATE compile definitions to every compiled target
# defined in <dir> and its subdirectories that does not have them yet. The same definitions in
# every translation unit of the project keep inline Eigen code identical everywhere (with
# EIGEN_USE_BLAS, Eigen's products are other functions of the same name), without making them a
# usage requirement that the installed package would pass on to consumers.
function(underloc_add_private_definitions dir)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(t ${targets})
    get_target_property(type ${t} TYPE)
    if(NOT type MATCHES "^(EXECUTABLE|STATIC_LIBRARY|SHARED_LIBRARY|MODULE_LIBRARY|OBJECT_LIBRARY)$")
      continue()
    endif()
    get_target_property(defs ${t} COMPILE_DEFINITIONS)
    if(NOT defs)
      set(defs)
    endif()
    foreach(d ${UNDERLOC_PRIVATE_DEFINITIONS})
      if(NOT d IN_LIST defs)
        target_compile_definitions(${t} PRIVATE ${d})
      endif()
    endforeach()
  endforeach()
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(sub ${subdirs})
    underloc_add_private_definitions(${sub})
  endforeach()
endfunction()
