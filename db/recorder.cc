// Recorder: a single-producer/single-consumer ring between the control loop and the writer
// thread. push() is wait-free and allocation-free: it reads the consumer's index (acquire),
// copies the sample into a preallocated slot, and publishes its own index (release). When the
// ring passes half full it sets a flag and notifies the writer so it commits before batch_ms;
// notify_one() does not take a lock and does not block.
#include "db/recorder.h"

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace matbench::db {

namespace {
struct PendingEvent {
  double t;
  std::string type;
  nlohmann::json data;
};
}  // namespace

struct Recorder::Impl {
  Impl(RunStore& s, std::int64_t id, std::size_t cap, int ms)
      : store(s), run_id(id), capacity(cap), batch(std::chrono::milliseconds(ms)), ring(cap) {
    if (cap == 0) throw std::invalid_argument("recorder: capacity must be >= 1 (capacity = 0)");
    if (ms < 1)
      throw std::invalid_argument("recorder: batch_ms must be >= 1 (batch_ms = " +
                                  std::to_string(ms) + ")");
    scratch.reserve(cap);
    writer = std::thread([this] { loop(); });
  }

  void loop() {
    std::unique_lock lk(mu);
    for (;;) {
      cv.wait_for(lk, batch, [this] { return stopping || wake.load(std::memory_order_relaxed); });
      wake.store(false, std::memory_order_relaxed);
      const bool last = stopping;
      lk.unlock();
      drain();
      lk.lock();
      // Exit only after a drain that started once stopping was set and the producer is done.
      if (last) return;
    }
  }

  //! Commits what is queued: samples first, then events queued so far.
  void drain() {
    const std::size_t h = head.load(std::memory_order_relaxed);
    const std::size_t t = tail.load(std::memory_order_acquire);
    scratch.clear();
    for (std::size_t i = h; i != t; ++i) scratch.push_back(ring[i % capacity]);
    head.store(t, std::memory_order_release);  // the slots are free once copied
    if (!scratch.empty()) {
      try {
        store.append_samples(run_id, scratch);
        committed_n.fetch_add(scratch.size(), std::memory_order_relaxed);
      } catch (const std::exception& e) {
        dropped_n.fetch_add(scratch.size(), std::memory_order_relaxed);
        set_error(e.what());
        failed_flag.store(true, std::memory_order_release);
      }
    }
    std::vector<PendingEvent> evs;
    {
      std::lock_guard lk(ev_mu);
      evs.swap(events);
    }
    std::size_t done = 0;
    try {
      for (; done < evs.size(); ++done)
        store.add_event(run_id, evs[done].t, evs[done].type, evs[done].data);
    } catch (const std::exception& e) {
      set_error(e.what());
      // Keep what failed (in order, ahead of newer events) for the next batch.
      std::lock_guard lk(ev_mu);
      events.insert(events.begin(), std::make_move_iterator(evs.begin() + done),
                    std::make_move_iterator(evs.end()));
    }
  }

  void set_error(const std::string& e) {
    std::lock_guard lk(err_mu);
    error = e;
  }

  RunStore& store;
  const std::int64_t run_id;
  const std::size_t capacity;
  const std::chrono::milliseconds batch;

  std::vector<core::Sample> ring;
  alignas(64) std::atomic<std::size_t> head{0};  //!< next slot to read (writer thread)
  alignas(64) std::atomic<std::size_t> tail{0};  //!< next slot to write (producer)
  alignas(64) std::atomic<std::uint64_t> dropped_n{0};
  std::atomic<std::uint64_t> committed_n{0};
  std::atomic<bool> wake{false};
  std::atomic<bool> closed{false};
  std::atomic<bool> failed_flag{false};
  std::vector<core::Sample> scratch;  //!< writer-thread copy of one batch

  std::mutex ev_mu;
  std::vector<PendingEvent> events;

  mutable std::mutex err_mu;
  std::string error;

  std::mutex mu;
  std::condition_variable cv;
  bool stopping = false;
  std::thread writer;
};

Recorder::Recorder(RunStore& store, std::int64_t run_id, std::size_t capacity, int batch_ms)
    : impl_(std::make_unique<Impl>(store, run_id, capacity, batch_ms)) {}

Recorder::~Recorder() {
  try {
    close();
  } catch (...) {
    // close() reports unwritten events; a destructor cannot, and last_error() keeps the text.
  }
}

bool Recorder::push(const core::Sample& s) {
  if (try_push(s)) return true;
  impl_->dropped_n.fetch_add(1, std::memory_order_relaxed);
  return false;
}

bool Recorder::failed() const { return impl_->failed_flag.load(std::memory_order_acquire); }

bool Recorder::try_push(const core::Sample& s) {
  Impl& m = *impl_;
  if (m.closed.load(std::memory_order_relaxed)) return false;
  const std::size_t t = m.tail.load(std::memory_order_relaxed);
  const std::size_t used = t - m.head.load(std::memory_order_acquire);
  if (used >= m.capacity) return false;
  m.ring[t % m.capacity] = s;
  m.tail.store(t + 1, std::memory_order_release);
  if (used + 1 == m.capacity / 2 + 1 && !m.wake.exchange(true, std::memory_order_relaxed))
    m.cv.notify_one();
  return true;
}

void Recorder::event(double t, std::string type, nlohmann::json data) {
  {
    std::lock_guard lk(impl_->ev_mu);
    impl_->events.push_back({t, std::move(type), std::move(data)});
  }
}

void Recorder::close() {
  Impl& m = *impl_;
  if (!m.writer.joinable()) return;
  m.closed.store(true, std::memory_order_relaxed);
  {
    std::lock_guard lk(m.mu);
    m.stopping = true;
  }
  m.cv.notify_one();
  m.writer.join();
  // Events that failed in the last batch get one more try here, then the caller hears of it.
  m.drain();
  std::lock_guard lk(m.ev_mu);
  if (!m.events.empty())
    throw std::runtime_error("recorder: " + std::to_string(m.events.size()) +
                             " event(s) of run " + std::to_string(m.run_id) +
                             " could not be stored: " + last_error());
}

std::uint64_t Recorder::dropped() const { return impl_->dropped_n.load(std::memory_order_relaxed); }
std::uint64_t Recorder::committed() const {
  return impl_->committed_n.load(std::memory_order_relaxed);
}

std::string Recorder::last_error() const {
  std::lock_guard lk(impl_->err_mu);
  return impl_->error;
}

}  // namespace matbench::db
