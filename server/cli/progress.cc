#include "server/cli/progress.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <optional>

namespace matbench::cli {

namespace {
//! Seconds between lines when stderr is no terminal: none (off, as issue 13 asks) unless
//! MATBENCH_PROGRESS_S asks for them (a log of a long batch job, e.g. under Slurm).
std::optional<double> env_interval_s() {
  const char* s = std::getenv("MATBENCH_PROGRESS_S");
  if (!s || !*s) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end && *end == '\0' && v >= 0 && v < 1e6) return v;
  return 10.0;
}
}  // namespace

Progress::Progress(std::string what, std::string unit, std::size_t total, bool quiet)
    : what_(std::move(what)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(!quiet && (::isatty(2) == 1 || env_interval_s().has_value())),
      tty_(::isatty(2) == 1),
      interval_s_(tty_ ? 0.2 : env_interval_s().value_or(10.0)),
      t0_(std::chrono::steady_clock::now()),
      last_(t0_) {}

Progress::~Progress() { finish(); }

std::string Progress::line(const std::string& what, const std::string& unit, std::size_t done, std::size_t total,
                           double elapsed_s) {
  char eta[32] = "?";
  if (done >= total) std::snprintf(eta, sizeof eta, "0 s");
  else if (done > 0) std::snprintf(eta, sizeof eta, "%.1f s", elapsed_s / static_cast<double>(done) *
                                                                  static_cast<double>(total - done));
  char b[256];
  std::snprintf(b, sizeof b, "%s: %zu/%zu %s (%.0f %%), %.1f s elapsed, ETA %s", what.c_str(), done, total,
                unit.c_str(), total ? 100.0 * static_cast<double>(done) / static_cast<double>(total) : 100.0,
                elapsed_s, eta);
  return b;
}

void Progress::update(std::size_t done) {
  if (!enabled_) return;
  std::lock_guard lk(mu_);
  if (finished_) return;
  done_ = done;
  const auto now = std::chrono::steady_clock::now();
  if (std::chrono::duration<double>(now - last_).count() < interval_s_) return;
  last_ = now;
  print_locked(false);
}

void Progress::finish() {
  std::lock_guard lk(mu_);
  if (finished_) return;
  finished_ = true;
  // On a terminal the final line always shows (also for a job too short for an update); to a
  // file or pipe only when updates were printed (a short job stays silent in logs).
  if (enabled_ && (printed_ || tty_)) print_locked(true);
}

void Progress::print_locked(bool final) {
  const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  const std::string l = line(what_, unit_, done_, total_, el);
  if (tty_) std::fprintf(stderr, "\r%s   %s", l.c_str(), final ? "\n" : "");
  else std::fprintf(stderr, "%s\n", l.c_str());
  std::fflush(stderr);
  printed_ = true;
}

}  // namespace matbench::cli
