#pragma once
// The CAN traffic log in `candump -L` format ("(seconds.micros) IFACE ID#DATA", readable by
// canplayer and log2asc), written by its own thread: the loop only appends (timestamp, frame)
// to a bounded buffer under a short lock, so a slow disk never delays the loop; frames beyond
// the buffer are dropped and counted.
#include <time.h>

#include <cerrno>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "server/can/frame.h"

namespace matbench::can {

//! The traffic log in `candump -L` format ("(seconds.micros) IFACE ID#DATA"), written by its own
//! thread: the loop only appends (timestamp, frame) to a bounded buffer, so a slow disk never
//! delays an answer to SYNC; frames beyond the buffer are dropped and counted.
class TrafficLog {
  // (throws std::runtime_error naming the file when it cannot be created)
 public:
  TrafficLog(const std::string& path, std::string iface) : iface_(std::move(iface)) {
    f_ = std::fopen(path.c_str(), "w");
    if (!f_) throw std::runtime_error("CAN traffic log " + path + ": " + std::strerror(errno));
    pending_.reserve(kCapacity);
    writer_ = std::thread([this] { run(); });
  }
  ~TrafficLog() {
    {
      std::lock_guard lk(m_);
      stop_ = true;
    }
    cv_.notify_one();
    writer_.join();
    std::fclose(f_);
    if (dropped_) std::cerr << "matbench: CAN traffic log dropped " << dropped_ << " frames\n";
  }
  void add(const Frame& fr) {
    timespec ts{};
    ::clock_gettime(CLOCK_REALTIME, &ts);
    std::lock_guard lk(m_);
    if (pending_.size() >= kCapacity) {
      ++dropped_;
      return;
    }
    pending_.push_back({ts, fr});
  }

 private:
  static constexpr std::size_t kCapacity = 1 << 16;
  void run() {
    std::vector<std::pair<timespec, Frame>> batch;
    batch.reserve(kCapacity);
    for (;;) {
      bool stop;
      {
        std::unique_lock lk(m_);
        cv_.wait_for(lk, std::chrono::milliseconds(50), [&] { return stop_; });
        batch.swap(pending_);
        stop = stop_;
      }
      for (const auto& [ts, fr] : batch)
        std::fprintf(f_, "(%lld.%06ld) %s %s\n", static_cast<long long>(ts.tv_sec), ts.tv_nsec / 1000, iface_.c_str(),
                     can::to_candump(fr).c_str());
      batch.clear();
      std::fflush(f_);
      if (stop) return;
    }
  }
  std::FILE* f_ = nullptr;
  std::string iface_;
  std::mutex m_;
  std::condition_variable cv_;
  std::vector<std::pair<timespec, Frame>> pending_;
  std::uint64_t dropped_ = 0;
  bool stop_ = false;
  std::thread writer_;
};


}  // namespace matbench::can
