#include "underloc/core/progress.h"

#include <unistd.h>

#include <cstdio>

namespace underloc {

Progress::Progress(std::string label, std::size_t total, bool quiet)
    : label_(std::move(label)),
      total_(total),
      tty_(::isatty(STDERR_FILENO) != 0),
      quiet_(quiet),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

void Progress::Tick(std::size_t n) {
  done_ += n;
  if (!tty_ || quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  if (done_ < total_ && now - last_draw_ < std::chrono::milliseconds(200)) return;
  last_draw_ = now;
  Draw(false);
}

void Progress::Draw(bool final_line) {
  const double s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = s > 0 ? done_ / s : 0.0;
  const double eta = rate > 0 && total_ > done_ ? (total_ - done_) / rate : 0.0;
  std::fprintf(stderr, "%s%s  %zu/%zu  %.1f/s  %s %.0fs%s", tty_ ? "\r\033[K" : "", label_.c_str(),
               done_, total_, rate, final_line ? "took" : "ETA", final_line ? s : eta,
               final_line ? "\n" : "");
  std::fflush(stderr);
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (!quiet_) Draw(true);
}

Progress::~Progress() {
  if (!finished_ && tty_ && !quiet_) std::fprintf(stderr, "\n");
}

}  // namespace underloc
