#pragma once
// Recorder: takes samples from the control loop through a bounded queue (never blocks the loop)
// and commits them to the RunStore in batches on its own thread. What it had to drop is counted.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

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
  //! As push(), but a full queue is not counted as a drop (the caller retries; a caller that
  //! gives up calls push() once more so that the sample is counted exactly once).
  bool try_push(const core::Sample& s);
  //! True from the moment a batch could not be committed (disk full, I/O error): the run's
  //! recording is incomplete. Cheap (one atomic load): the loop polls it every period.
  bool failed() const;
  //! Blocks until every pushed sample is committed; then stops the thread. Stop pushing first:
  //! a push after close() returns false and counts as dropped. Throws std::runtime_error if
  //! queued events could not be stored (the destructor swallows it; last_error() keeps it).
  void close();
  std::uint64_t dropped() const;
  std::uint64_t committed() const;

  //! Queues an event (state change, phase change, alarm) for the same run. Never dropped: the
  //! event queue is unbounded and takes a mutex, so call it from the loop only through a
  //! non-real-time path (events are rare). Committed with the next batch.
  void event(double t, std::string type, nlohmann::json data);
  //! The last commit error ("" when none). Samples of a failed batch are counted as dropped;
  //! events of a failed batch are kept and retried.
  std::string last_error() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace matbench::db
