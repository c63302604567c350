// A one-line progress bar for long command-line work (stderr, redrawn in place;
// plain lines when stderr is not a terminal, so logs stay readable).
//
//   ProgressBar bar("rendering", total);
//   bar.Update(done);  // thread-safe when the caller serialises calls
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

#include <unistd.h>

namespace voxcap {

class ProgressBar {
 public:
  ProgressBar(std::string label, int total, std::string unit = "frames")
      : label_(std::move(label)), unit_(std::move(unit)), total_(total),
        tty_(isatty(fileno(stderr))), start_(std::chrono::steady_clock::now()) {}

  void Update(int done) {
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const int pct = total_ > 0 ? 100 * done / total_ : 100;
    if (!tty_ && pct < last_pct_ + 10 && done != total_) return;
    last_pct_ = pct;
    const int width = 30;
    const int fill = total_ > 0 ? width * done / total_ : width;
    std::string bar(fill, '#');
    bar.resize(width, '.');
    const double rate = s > 0 ? done / s : 0;
    const double eta = rate > 0 ? (total_ - done) / rate : 0;
    std::fprintf(stderr, "%s%s [%s] %d/%d %s  %.1f %s/s  ETA %.0fs%s", tty_ ? "\r" : "",
                 label_.c_str(), bar.c_str(), done, total_, unit_.c_str(), rate, unit_.c_str(),
                 eta, tty_ ? "" : "\n");
    if (tty_ && done == total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  std::string label_, unit_;
  int total_;
  bool tty_;
  int last_pct_ = -100;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace voxcap
