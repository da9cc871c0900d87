#pragma once
// Bounded single-producer / single-consumer ring: the control loop pushes, one consumer thread
// pops. push() never blocks and never allocates (storage is fixed at construction); a full
// ring makes push() return false and the caller counts the drop.
#include <atomic>
#include <cstddef>
#include <memory>
#include <new>

namespace matbench::runtime {

template <class T>
class SpscRing {
 public:
  //! capacity is rounded up to a power of two (>= 2).
  explicit SpscRing(std::size_t capacity) {
    std::size_t c = 2;
    while (c < capacity) c <<= 1;
    mask_ = c - 1;
    buf_ = std::make_unique<T[]>(c);
  }
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  std::size_t capacity() const { return mask_ + 1; }

  //! Producer side. False when full (nothing written).
  bool push(const T& v) {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_cache_ > mask_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (h - tail_cache_ > mask_) return false;
    }
    buf_[h & mask_] = v;
    head_.store(h + 1, std::memory_order_release);
    return true;
  }

  //! Consumer side: pops up to n items into out; returns how many.
  std::size_t pop(T* out, std::size_t n) {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    const std::size_t h = head_.load(std::memory_order_acquire);
    std::size_t k = h - t;
    if (k > n) k = n;
    for (std::size_t i = 0; i < k; ++i) out[i] = buf_[(t + i) & mask_];
    tail_.store(t + k, std::memory_order_release);
    return k;
  }

  //! Consumer side: approximate fill level.
  std::size_t size() const {
    return head_.load(std::memory_order_acquire) - tail_.load(std::memory_order_acquire);
  }

 private:
  static constexpr std::size_t kLine = 64;
  std::unique_ptr<T[]> buf_;
  std::size_t mask_ = 1;
  alignas(kLine) std::atomic<std::size_t> head_{0};
  std::size_t tail_cache_ = 0;  // producer's last view of tail_
  alignas(kLine) std::atomic<std::size_t> tail_{0};
};

}  // namespace matbench::runtime
