#pragma once
// Fixed-bucket histogram of durations for the control loop's wake-up latency: 1-us buckets up to
// 10 ms plus one overflow bucket, the exact maximum kept apart. add() is one relaxed atomic
// increment (single writer: the loop thread), never allocates; any thread may take a snapshot.
#include <array>
#include <atomic>
#include <cstdint>

namespace matbench::runtime {

struct LatencyStats {
  std::uint64_t count = 0;
  double p50_us = 0;  //!< [us] upper edge of the bucket holding the median
  double p99_us = 0;  //!< [us] upper edge of the bucket holding the 99th percentile
  double max_us = 0;  //!< [us] exact maximum
};

class LatencyHistogram {
 public:
  static constexpr std::size_t kBuckets = 10000;  //!< 1 us each: 0 .. 10 ms

  //! Loop thread only.
  void add(std::int64_t ns) {
    if (ns < 0) ns = 0;
    std::size_t i = static_cast<std::size_t>(ns / 1000);
    if (i > kBuckets) i = kBuckets;
    b_[i].fetch_add(1, std::memory_order_relaxed);
    count_.fetch_add(1, std::memory_order_relaxed);
    if (ns > max_ns_.load(std::memory_order_relaxed)) max_ns_.store(ns, std::memory_order_relaxed);
  }
  //! Loop thread only, outside the period (between runs).
  void reset();
  LatencyStats snapshot() const;

 private:
  std::array<std::atomic<std::uint32_t>, kBuckets + 1> b_{};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::int64_t> max_ns_{0};
};

}  // namespace matbench::runtime
