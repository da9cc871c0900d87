#include "server/can/link_watch.h"

#include <cstdio>

namespace matbench::can {

using nlohmann::json;

LinkWatch::LinkWatch(Status status, Publish publish, std::chrono::milliseconds every)
    : status_(std::move(status)), publish_(std::move(publish)), every_(every) {
  if (every_.count() <= 0) return;
  thread_ = std::thread([this] {
    std::unique_lock lk(m_);
    while (!stop_) {
      lk.unlock();
      try {
        poll();
      } catch (const std::exception& e) {  // a status that cannot be read: try again next time
        std::fprintf(stderr, "matbench serve: link watch: %s\n", e.what());
      }
      lk.lock();
      cv_.wait_for(lk, every_, [this] { return stop_; });
    }
  });
}

LinkWatch::~LinkWatch() {
  {
    std::lock_guard lk(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

json LinkWatch::key_of(const json& link) {
  if (!link.is_object()) return link;
  json key = json::object();
  for (const char* k : {"kind", "state", "bus_state", "link_up", "tx_dropped", "error_frames", "error_counters",
                        "last_emcy", "fault"})
    if (link.contains(k)) key[k] = link[k];
  if (link.contains("nodes") && link["nodes"].is_array()) {
    json nodes = json::array();
    for (const auto& n : link["nodes"]) {
      json kn = json::object();
      for (const char* k : {"name", "node", "nmt", "cia402", "heartbeat_timed_out"})
        if (n.is_object() && n.contains(k)) kn[k] = n[k];
      nodes.push_back(std::move(kn));
    }
    key["nodes"] = std::move(nodes);
  }
  return key;
}

json LinkWatch::event_of(const json& link) { return {{"type", "event"}, {"event", "link"}, {"link", link}}; }

bool LinkWatch::poll() {
  const json link = status_();
  json key = key_of(link);
  if (!last_key_.is_null() && key == last_key_) return false;
  last_key_ = std::move(key);
  publish_(event_of(link));
  return true;
}

json sim_link_status() {
  return {{"kind", "sim"}, {"state", "sim"},
          {"text", "simulated rig: no drive link (the plant runs in this process)"}};
}

}  // namespace matbench::can
