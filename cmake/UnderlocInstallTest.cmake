# Test driver of the installed package (cmake -D... -P; registered in UnderlocPackage.cmake).
#   UNDERLOC_STEP=install   builds the build tree (a no-op when it is up to date: the install
#                           rules need every installed target built) and installs it into a
#                           fresh UNDERLOC_PREFIX
#   UNDERLOC_STEP=consumer  configures tests/consumer/ from scratch with CMAKE_PREFIX_PATH set to
#                           UNDERLOC_PREFIX alone, builds it and runs it
# Any failing step fails the test with that step's output.
cmake_minimum_required(VERSION 3.25)

# run_step(<what> QUIET|SHOW <command...>): SHOW prints the command's output also on success.
function(run_step what show)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${what} failed (exit ${rc}):\n${out}")
  endif()
  if(show STREQUAL "SHOW")
    message(STATUS "${what}: ok\n${out}")
  else()
    message(STATUS "${what}: ok")
  endif()
endfunction()

if(UNDERLOC_STEP STREQUAL "install")
  run_step("build ${UNDERLOC_BUILD_DIR}" QUIET ${CMAKE_COMMAND} --build ${UNDERLOC_BUILD_DIR})
  file(REMOVE_RECURSE ${UNDERLOC_PREFIX})
  run_step("install into ${UNDERLOC_PREFIX}" QUIET
           ${CMAKE_COMMAND} --install ${UNDERLOC_BUILD_DIR} --prefix ${UNDERLOC_PREFIX})
elseif(UNDERLOC_STEP STREQUAL "consumer")
  set(build ${UNDERLOC_WORK_DIR}/consumer-build)
  set(run ${UNDERLOC_WORK_DIR}/consumer-run)
  file(REMOVE_RECURSE ${build} ${run})
  # The package registry is off so that nothing but the prefix can provide UnderLoc.
  run_step("configure ${UNDERLOC_CONSUMER_SOURCE}" QUIET
           ${CMAKE_COMMAND} -S ${UNDERLOC_CONSUMER_SOURCE} -B ${build} -G ${UNDERLOC_GENERATOR}
           -DCMAKE_MAKE_PROGRAM=${UNDERLOC_MAKE_PROGRAM}
           -DCMAKE_CXX_COMPILER=${UNDERLOC_CXX_COMPILER} -DCMAKE_BUILD_TYPE=${UNDERLOC_BUILD_TYPE}
           -DCMAKE_PREFIX_PATH=${UNDERLOC_PREFIX} -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF
           -DUNDERLOC_EXPECTED_PREFIX=${UNDERLOC_PREFIX})
  run_step("build the consumer" QUIET ${CMAKE_COMMAND} --build ${build} -j 2)
  run_step("run the consumer" SHOW ${build}/underloc_consumer ${run})
  file(REMOVE_RECURSE ${run})
else()
  message(FATAL_ERROR "UNDERLOC_STEP must be install or consumer, got '${UNDERLOC_STEP}'")
endif()
