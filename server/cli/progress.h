#pragma once
// Progress with an ETA for long CLI work (compare over many seeds, sweep run), always on stderr
// (stdout may carry data: JSON, CSV). On a terminal: one line rewritten in place ("\r"), at most
// 5 times a second. Otherwise off (issue 13), unless MATBENCH_PROGRESS_S=N asks for one line
// every N seconds (a batch job's log; a short job prints nothing). Off with `quiet`.
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace matbench::cli {

class Progress {
 public:
  //! `what`: the line's prefix ("compare"); `unit`: what is counted ("runs").
  Progress(std::string what, std::string unit, std::size_t total, bool quiet);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  //! `done` of the total are finished (thread-safe; prints when a line is due).
  void update(std::size_t done);
  //! Prints the final line (if any line was printed) and ends it; idempotent.
  void finish();

  //! The line for `done` of `total` after `elapsed_s` (no "\r"): "compare: 3/10 runs (30 %),
  //! 1.2 s elapsed, ETA 2.8 s".
  static std::string line(const std::string& what, const std::string& unit, std::size_t done, std::size_t total,
                          double elapsed_s);

 private:
  void print_locked(bool final);

  std::string what_, unit_;
  std::size_t total_, done_ = 0;
  bool enabled_, tty_, printed_ = false, finished_ = false;
  double interval_s_;
  std::chrono::steady_clock::time_point t0_, last_;
  std::mutex mu_;
};

}  // namespace matbench::cli
