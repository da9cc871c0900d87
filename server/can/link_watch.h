#pragma once
// The live stream's `link` event: watches the drive link's state (what GET /status shows as
// rig.link, e.g. LinkBoard::json()) and publishes {"type": "event", "event": "link", "link":
// {...the whole state...}} whenever a discrete part of it changes: the master's state, bus
// state, link up/down, frames dropped on send, error frames and counters, each node's NMT and
// CiA 402 state and heartbeat timeout, the last EMCY, the fault. Ages, rates and frame counts
// change every period and do not trigger an event on their own (GET /status has them fresh).
// A poller thread at normal priority: the control loop only writes its LinkBoard snapshot.
#include <nlohmann/json.hpp>

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace matbench::can {

class LinkWatch {
 public:
  using Status = std::function<nlohmann::json()>;
  using Publish = std::function<void(const nlohmann::json&)>;
  //! Polls `status` every `every` on its own thread and publishes a `link` event on a change
  //! (the first poll counts as one). `every` = 0 starts no thread (tests call poll()).
  LinkWatch(Status status, Publish publish, std::chrono::milliseconds every = std::chrono::milliseconds(100));
  ~LinkWatch();
  LinkWatch(const LinkWatch&) = delete;
  LinkWatch& operator=(const LinkWatch&) = delete;

  //! One poll: true when it published an event.
  bool poll();
  //! The discrete part of a link state, the part whose change is an event.
  static nlohmann::json key_of(const nlohmann::json& link);
  //! The event carrying `link`.
  static nlohmann::json event_of(const nlohmann::json& link);

 private:
  Status status_;
  Publish publish_;
  std::chrono::milliseconds every_;
  nlohmann::json last_key_;  // null before the first poll
  std::mutex m_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

//! What GET /status shows as rig.link for the simulated rig: no drive link, stated plainly.
nlohmann::json sim_link_status();

}  // namespace matbench::can
