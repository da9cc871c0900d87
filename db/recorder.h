#pragma once
// Recorder: takes samples from the control loop through a bounded queue (never blocks the loop)
// and commits them to the RunStore in batches on its own thread. What it had to drop is counted.
#include <atomic>
#include <cstdint>
#include <memory>

#include "db/run_store.h"
#include "server/core/sample.h"

namespace matbench::db {

class Recorder {
 public:
  //! capacity: queue length in samples; batch_ms: commit interval.
  Recorder(RunStore& store, std::int64_t run_id, std::size_t capacity = 1 << 16, int batch_ms = 100);
  ~Recorder();  //!< flushes and joins
  //! Non-blocking; false (and counted) when the queue is full. Safe from one producer thread.
  bool push(const core::Sample& s);
  //! Blocks until every pushed sample is committed; then stops the thread.
  void close();
  std::uint64_t dropped() const;
  std::uint64_t committed() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace matbench::db
