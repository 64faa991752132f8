#pragma once
#include <chrono>
#include <cstddef>
#include <string>

namespace underloc {

// Progress of a long stage: "label  done/total  rate/s  ETA". Drawn on stderr only when stderr is a
// terminal (so CI logs stay quiet); Finish() prints one final line in both cases unless quiet.
class Progress {
 public:
  Progress(std::string label, std::size_t total, bool quiet = false);
  void Tick(std::size_t n = 1);
  void Finish();
  ~Progress();

 private:
  void Draw(bool final_line);
  std::string label_;
  std::size_t total_;
  std::size_t done_ = 0;
  bool tty_;
  bool quiet_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

// Wall-clock stopwatch in milliseconds.
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double ElapsedMs() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
        .count();
  }
  void Reset() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace underloc
