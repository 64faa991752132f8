# UNDERLOC_SANITIZE: a comma-separated list of sanitizers compiled into every target of the build
# ("address,undefined", "thread", "address", "undefined"; empty: none). ASan and TSan exclude each
# other. Findings are fatal (-fno-sanitize-recover=all), so a UBSan report fails its test.
# Used by scripts/run-sanitizers.sh (Debug, -O1) and scripts/run-fuzzers.sh (clang, libFuzzer).
set(UNDERLOC_SANITIZE "" CACHE STRING
    "Sanitizers compiled into every target: address,undefined | thread | address | undefined")

if(UNDERLOC_SANITIZE)
  string(REPLACE "," ";" _underloc_sanitizers "${UNDERLOC_SANITIZE}")
  foreach(s ${_underloc_sanitizers})
    if(NOT s MATCHES "^(address|undefined|thread)$")
      message(FATAL_ERROR "UNDERLOC_SANITIZE: unknown sanitizer '${s}' (address, undefined, thread)")
    endif()
  endforeach()
  if("address" IN_LIST _underloc_sanitizers AND "thread" IN_LIST _underloc_sanitizers)
    message(FATAL_ERROR "UNDERLOC_SANITIZE: address and thread cannot be combined")
  endif()
  set(_underloc_sanitize_flags -fsanitize=${UNDERLOC_SANITIZE} -fno-sanitize-recover=all
                               -fno-omit-frame-pointer)
  add_compile_options(${_underloc_sanitize_flags})
  add_link_options(-fsanitize=${UNDERLOC_SANITIZE})
  message(STATUS "UnderLoc: sanitizers ${UNDERLOC_SANITIZE}")
endif()

# UNDERLOC_BUILD_FUZZERS: every target gets libFuzzer's coverage instrumentation; the fuzz targets
# (fuzz/) link libFuzzer's main.
if(UNDERLOC_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "UNDERLOC_BUILD_FUZZERS needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
