#include "underloc/core/thread_scope.h"

#include <omp.h>

#include <opencv2/core/utility.hpp>

namespace underloc {

ThreadScope::ThreadScope(int opencv_threads, int openmp_threads)
    : saved_opencv_(cv::getNumThreads()), saved_openmp_(omp_get_max_threads()) {
  cv::setNumThreads(opencv_threads);
  omp_set_num_threads(openmp_threads);
}

ThreadScope::~ThreadScope() {
  cv::setNumThreads(saved_opencv_);
  omp_set_num_threads(saved_openmp_);
}

}  // namespace underloc
