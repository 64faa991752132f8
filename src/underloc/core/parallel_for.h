#pragma once
// cv::parallel_for_ that ThreadSanitizer can follow. OpenCV's parallel loops run on the threads of
// its backend (TBB in Debian's build), which TSan does not instrument: it sees neither that each
// body starts after what the caller wrote before the call nor that the caller goes on after every
// body, and reports those accesses as races. ParallelFor announces both handoffs to TSan
// (__tsan_release / __tsan_acquire on two tokens: the bodies are not ordered among themselves, so
// a race between two of them is still reported). In other builds it is cv::parallel_for_.
#include <opencv2/core/utility.hpp>

#if defined(__SANITIZE_THREAD__)
#define UNDERLOC_TSAN_ANNOTATE 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define UNDERLOC_TSAN_ANNOTATE 1
#endif
#endif

#ifdef UNDERLOC_TSAN_ANNOTATE
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
#endif

namespace underloc {

template <class Body>
void ParallelFor(const cv::Range& range, const Body& body) {
#ifdef UNDERLOC_TSAN_ANNOTATE
  char start = 0, done = 0;
  __tsan_release(&start);
  cv::parallel_for_(range, [&](const cv::Range& r) {
    __tsan_acquire(&start);
    body(r);
    __tsan_release(&done);
  });
  __tsan_acquire(&done);
#else
  cv::parallel_for_(range, body);
#endif
}

}  // namespace underloc
