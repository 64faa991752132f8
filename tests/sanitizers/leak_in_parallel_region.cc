// Leaks four blocks allocated inside an OpenMP parallel region, on purpose: under ASan its test
// (tests/sanitizers/CMakeLists.txt) passes only when LeakSanitizer reports them.
#include <omp.h>

#include <cstdio>
#include <cstdlib>

int main() {
  void* blocks[4] = {};
#pragma omp parallel for num_threads(2)
  for (int i = 0; i < 4; ++i) blocks[i] = std::malloc(100 + static_cast<std::size_t>(i));
  std::printf("allocated %p and 3 more\n", blocks[0]);
  for (auto& b : blocks) b = nullptr;  // the last pointers to them are gone
  return 0;
}
