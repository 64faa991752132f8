# Checks of the sanitized builds themselves (added by the top-level CMakeLists.txt when
# UNDERLOC_SANITIZE is set): a program that leaks inside an OpenMP parallel region passes only
# when LeakSanitizer reports the leak, so a suppression that names the OpenMP runtime (and so
# would hide our own leaks there too) fails it. Run by scripts/run-sanitizers.sh.
if(NOT "address" IN_LIST _underloc_sanitizers)
  return()
endif()
add_executable(sanitizers_leak_in_parallel_region leak_in_parallel_region.cc)
target_link_libraries(sanitizers_leak_in_parallel_region PRIVATE OpenMP::OpenMP_CXX)
add_test(NAME sanitizers/leak_in_parallel_region COMMAND sanitizers_leak_in_parallel_region)
set_tests_properties(sanitizers/leak_in_parallel_region PROPERTIES
  PASS_REGULAR_EXPRESSION "LeakSanitizer: detected memory leaks")
