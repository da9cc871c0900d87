// The live `link` event (link_watch.h): published on the first poll and on every change of a
// discrete part of the link's state, not on ages, rates and frame counts; and the master's
// error-frame counters that the link state carries.
#include <gtest/gtest.h>

#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "server/can/link_watch.h"
#include "server/can/master.h"

using namespace matbench::can;
using nlohmann::json;

namespace {

json link_state() {
  return {{"state", "running"},
          {"bus_state", "active"},
          {"link_up", true},
          {"frames_per_s", 6000.0},
          {"cycles", 100},
          {"tx", 400},
          {"rx", 300},
          {"tx_dropped", 0},
          {"error_frames", 0},
          {"error_counters", {{"tx", 0}, {"rx", 0}}},
          {"nodes",
           json::array({{{"name", "wheel"}, {"node", 1}, {"nmt", "operational"}, {"cia402", "operation enabled"},
                         {"heartbeat_timed_out", false}, {"heartbeat_age_ms", 12.0}, {"tpdo_age_ms", 0.4}},
                        {{"name", "spray"}, {"node", 3}, {"nmt", "operational"}, {"heartbeat_timed_out", false},
                         {"heartbeat_age_ms", 40.0}}})},
          {"last_emcy", nullptr},
          {"fault", nullptr}};
}

struct Recorder {
  std::mutex m;
  std::vector<json> events;
  void operator()(const json& e) {
    std::lock_guard lk(m);
    events.push_back(e);
  }
  std::size_t size() {
    std::lock_guard lk(m);
    return events.size();
  }
};

}  // namespace

TEST(LinkWatch, PublishesTheFirstStateThenOnlyDiscreteChanges) {
  json st = link_state();
  std::vector<json> got;
  LinkWatch w([&] { return st; }, [&](const json& e) { got.push_back(e); }, std::chrono::milliseconds(0));
  EXPECT_TRUE(w.poll());
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0], json({{"type", "event"}, {"event", "link"}, {"link", st}}));
  EXPECT_FALSE(w.poll()) << "nothing changed";
  // Ages, rates and counts move every period: no event for them alone.
  st["frames_per_s"] = 5990.0;
  st["cycles"] = 200;
  st["tx"] = 800;
  st["nodes"][0]["heartbeat_age_ms"] = 55.0;
  st["nodes"][0]["tpdo_age_ms"] = 0.9;
  EXPECT_FALSE(w.poll());
  // Each discrete change is an event carrying the whole state as it is now.
  const std::vector<std::pair<json::json_pointer, json>> changes = {
      {json::json_pointer("/nodes/0/nmt"), "pre-operational"},
      {json::json_pointer("/nodes/0/cia402"), "fault"},
      {json::json_pointer("/nodes/1/heartbeat_timed_out"), true},
      {json::json_pointer("/bus_state"), "passive"},
      {json::json_pointer("/error_counters/tx"), 128},
      {json::json_pointer("/error_frames"), 1},
      {json::json_pointer("/tx_dropped"), 3},
      {json::json_pointer("/last_emcy"), "0x2310 continuous over-current (register 0x03) from node 1"},
      {json::json_pointer("/fault"), {{"reason", "emcy"}, {"node", 1}, {"text", "wheel (node 1): EMCY 0x2310"}}},
      {json::json_pointer("/link_up"), false},
      {json::json_pointer("/state"), "failed"},
  };
  for (const auto& [ptr, value] : changes) {
    st[ptr] = value;
    EXPECT_TRUE(w.poll()) << ptr.to_string();
    EXPECT_EQ(got.back()["link"][ptr], value) << ptr.to_string();
    EXPECT_FALSE(w.poll()) << ptr.to_string() << " once";
  }
  EXPECT_EQ(got.size(), 1 + changes.size());
}

TEST(LinkWatch, KeyOfKeepsOnlyTheDiscreteFieldsAndTheSimStateIsPlain) {
  const json k = LinkWatch::key_of(link_state());
  EXPECT_FALSE(k.contains("frames_per_s"));
  EXPECT_FALSE(k.contains("tx"));
  EXPECT_FALSE(k["nodes"][0].contains("heartbeat_age_ms"));
  EXPECT_EQ(k["nodes"][0]["nmt"], "operational");
  const json sim = sim_link_status();
  EXPECT_EQ(sim["kind"], "sim");
  EXPECT_EQ(sim["state"], "sim");
  EXPECT_EQ(LinkWatch::key_of(sim)["state"], "sim");
}

TEST(LinkWatch, ItsThreadPublishesAChangeAndStopsWhenDestroyed) {
  std::mutex m;
  json st = link_state();
  Recorder rec;
  {
    LinkWatch w(
        [&] {
          std::lock_guard lk(m);
          return st;
        },
        std::ref(rec), std::chrono::milliseconds(2));
    const auto wait_for = [&](std::size_t n) {
      for (int i = 0; i < 5000 && rec.size() < n; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      return rec.size();
    };
    EXPECT_EQ(wait_for(1), 1u);
    {
      std::lock_guard lk(m);
      st["bus_state"] = "bus-off";
    }
    EXPECT_EQ(wait_for(2), 2u);
    EXPECT_EQ(rec.events[1]["link"]["bus_state"], "bus-off");
  }
  const std::size_t n = rec.size();
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(rec.size(), n) << "no poll after the destructor";
}

TEST(Master, CountsErrorFramesAndKeepsTheControllersErrorCounters) {
  Master m{RigLinkConfig{}};
  EXPECT_EQ(m.error_frames(), 0u);
  // A controller problem (rx error-passive) with counters: tx 0x60 = 96, rx 0x81 = 129.
  m.on_frame(make_frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT, {0, CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 0x60, 0x81}),
             1'000'000);
  EXPECT_EQ(m.error_frames(), 1u);
  EXPECT_EQ(m.tx_error_counter(), 96);
  EXPECT_EQ(m.rx_error_counter(), 129);
  EXPECT_EQ(m.bus_state(), BusState::passive);
  // A bus error without counters keeps the last counters.
  m.on_frame(make_frame(CAN_ERR_FLAG | CAN_ERR_BUSERROR, {0, 0, 0, 0, 0, 0, 0, 0}), 2'000'000);
  EXPECT_EQ(m.error_frames(), 2u);
  EXPECT_EQ(m.tx_error_counter(), 96);
}
