# UNDERLOC_SANITIZE: a comma-separated list of sanitizers compiled into every target of the build
# ("address,undefined", "thread", "address", "undefined"; empty: none). ASan and TSan exclude each
# other. Findings are fatal (-fno-sanitize-recover=all), so a UBSan report fails its test.
# Used by scripts/run-sanitizers.sh and scripts/run-fuzzers.sh (clang, Debug at -O1; their one
# ASan + UBSan build also has UNDERLOC_BUILD_FUZZERS, scripts/sanitizers/asan-build.sh).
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

# UNDERLOC_BUILD_FUZZERS: every target is compiled with libFuzzer's coverage instrumentation,
# which cmake/fuzz-coverage-allowlist.txt limits to the parsers' sources; the fuzz targets (fuzz/)
# link libFuzzer's main.
if(UNDERLOC_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "UNDERLOC_BUILD_FUZZERS needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  # Only into the parsers' sources (the list says why); the fuzz targets link libFuzzer itself.
  add_compile_options(-fsanitize=fuzzer-no-link
                      -fsanitize-coverage-allowlist=${CMAKE_CURRENT_LIST_DIR}/fuzz-coverage-allowlist.txt)
endif()
if(UNDERLOC_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  # At -O1 clang does not vectorise the loops marked `omp simd` and says so once per loop.
  add_compile_options(-Wno-pass-failed)
endif()
