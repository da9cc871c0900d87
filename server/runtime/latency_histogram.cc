#include "server/runtime/latency_histogram.h"

namespace matbench::runtime {

void LatencyHistogram::reset() {
  for (auto& x : b_) x.store(0, std::memory_order_relaxed);
  count_.store(0, std::memory_order_relaxed);
  max_ns_.store(0, std::memory_order_relaxed);
}

LatencyStats LatencyHistogram::snapshot() const {
  LatencyStats s;
  std::uint64_t total = 0;
  for (const auto& x : b_) total += x.load(std::memory_order_relaxed);
  s.count = total;
  s.max_us = static_cast<double>(max_ns_.load(std::memory_order_relaxed)) / 1000.0;
  if (total == 0) return s;
  // Rank of the percentile (1-based, nearest-rank); the bucket's upper edge is reported,
  // capped by the exact maximum so p99 never exceeds max.
  const std::uint64_t r50 = (total * 50 + 99) / 100, r99 = (total * 99 + 99) / 100;
  std::uint64_t acc = 0;
  bool have50 = false;
  for (std::size_t i = 0; i <= kBuckets; ++i) {
    acc += b_[i].load(std::memory_order_relaxed);
    const double edge = (i == kBuckets) ? s.max_us : static_cast<double>(i + 1);
    if (!have50 && acc >= r50) { s.p50_us = edge < s.max_us ? edge : s.max_us; have50 = true; }
    if (acc >= r99) { s.p99_us = edge < s.max_us ? edge : s.max_us; break; }
  }
  return s;
}

}  // namespace matbench::runtime
