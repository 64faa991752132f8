#pragma once
// Thread settings of a pipeline run, set once and restored however the run ends.

namespace underloc {

// For its lifetime: OpenCV's parallel loops (SIFT's) use `opencv_threads` (process-wide: a
// caller running its own OpenCV work concurrently sees it), and the calling thread's OpenMP team
// size is `openmp_threads` — which is also the team OpenBLAS uses for every matrix product made
// outside an active parallel region (k-means, matching on the calling thread). Restores both on
// destruction, also when unwinding.
class ThreadScope {
 public:
  ThreadScope(int opencv_threads, int openmp_threads);
  ~ThreadScope();
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;

 private:
  int saved_opencv_, saved_openmp_;
};

}  // namespace underloc
