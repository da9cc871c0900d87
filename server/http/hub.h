#pragma once
// The live-stream hub: receives every published sample and event from the runner's publisher
// thread, decimates samples into min/max buckets (peaks survive), and every 20 ms (so <= 50
// messages/s per client) broadcasts one shared const payload to every client's OWN bounded
// queue. Broadcast copies the weak pointers under the lock, unlocks, then sends.
//
// Samples message (JSON text), bucket k of channel c (channel order of the hello):
//   {"dropped": N, "type":"samples", "run": id, "n": K, "bucket_samples": D, "samples_in_batch": N,
//    "t": [t_0 .. t_K-1], "t0": t_0, "pub_ns": [oldest, newest],
//    "columns": {"min": [[c0 b0 .. bK-1], ...], "max": [[...], ...]}}
//   t_k: time of the first sample of bucket k [s]; pub_ns: CLOCK_MONOTONIC [ns] at which the
//   oldest/newest sample of the message left the control loop; "dropped": samples this client
//   has lost so far (cumulative) because its queue was full. NaN is null.
// Binary samples (a client that connected with ?format=binary; the hello's "binary" says the
// same): one binary WebSocket frame per samples message, little-endian,
//   offset  0 u32 magic 0x314C424D ("MBL1")   4 u32 dropped (this client, cumulative)
//           8 u32 run    12 u32 n (buckets K)  16 u32 bucket_samples   20 u32 channels C
//          24 f64 t0 [s] 32 i64 pub_ns oldest  40 i64 pub_ns newest
//          48 u32 samples_in_batch (raw samples; the last bucket may be partial)  52 u32 0
//   then f32 dt[K] (t_k - t0 [s]), f32 min[C][K], f32 max[C][K] (channel c in hello order,
//   bucket k fastest); NaN stays NaN. 56 + 4 K (1 + 2 C) bytes.
// Events: {"type":"event","event":"state"|"phase"|"alarm"|"run_end","run":id,"t":..,...}
//   never dropped; a client whose event queue exceeds its bound is disconnected. Hello and
//   events are JSON text frames in both formats.
#include <nlohmann/json.hpp>

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "server/core/sample.h"
#include "server/runtime/runner.h"

namespace matbench::http {

//! How a client gets its samples messages: JSON text (the default, for scripts) or binary
//! Float32 frames (the browser; layout above).
enum class LiveFormat { json, binary };
const char* live_format_name(LiveFormat f);

//! Binary samples frame layout (hub.h header comment): sizes and fixed values.
inline constexpr std::uint32_t kBinaryMagic = 0x314C424D;  //!< "MBL1" read as little-endian u32
inline constexpr std::size_t kBinaryHeaderBytes = 56;      //!< [bytes] before the f32 arrays
inline constexpr std::size_t kBinaryPrefixBytes = 8;       //!< [bytes] magic + dropped, per session

//! One live client as the hub sees it (implemented by the WebSocket session).
class LiveClient {
 public:
  virtual ~LiveClient() = default;
  //! The format its samples messages are sent in (fixed for the session).
  virtual LiveFormat format() const { return LiveFormat::json; }
  //! Thread-safe, non-blocking: queues the payload on the client's own bounded queue.
  //! `samples` > 0 marks a droppable samples message carrying that many raw samples.
  virtual void send(std::shared_ptr<const std::string> payload, std::uint32_t samples) = 0;
  //! Thread-safe: starts a close.
  virtual void close() = 0;
};

struct HubOptions {
  int bucket_samples = 10;               //!< raw samples per min/max bucket
  int flush_ms = 20;                     //!< one samples message per client at most this often
  std::size_t max_queued_samples = 4;    //!< samples messages a client may have queued
  std::size_t max_queued_events = 256;   //!< events a client may have queued, else disconnected
  int stall_timeout_s = 10;              //!< [s] a client whose write makes no progress this long
                                         //!< (it never reads) is disconnected
};

class LiveHub : public runtime::LiveListener {
 public:
  explicit LiveHub(HubOptions opts = {}, std::string version = "0.1.0");
  const HubOptions& options() const { return opts_; }

  void join(std::uint64_t id, const std::shared_ptr<LiveClient>& c);
  void leave(std::uint64_t id);
  std::uint64_t next_session_id() { return ++next_id_; }
  //! The hello message of a new session (its "format" and the binary layout).
  std::string hello(std::uint64_t session, const nlohmann::json& run, LiveFormat format = LiveFormat::json) const;
  //! {"clients", "samples_dropped", "disconnected_slow", "messages_sent"}
  nlohmann::json status() const;
  void close_all();
  //! Sends an event to every client now, from any thread (control changes, not run events:
  //! those go through on_event, after the run's samples).
  void publish_event(const nlohmann::json& event) { broadcast(std::make_shared<const std::string>(event.dump()), 0); }

  // Counters the sessions update.
  void count_dropped(std::uint64_t n) { samples_dropped_ += n; }
  void count_slow_disconnect() { ++slow_disconnects_; }

  // runtime::LiveListener (publisher thread)
  void on_samples(std::span<const runtime::LiveSample> batch) override;
  void on_event(const nlohmann::json& event) override;
  void on_tick(std::int64_t now_ns) override;

 private:
  void close_bucket();
  void flush(bool include_partial);
  void broadcast(std::shared_ptr<const std::string> payload, std::uint32_t samples);
  std::vector<std::shared_ptr<LiveClient>> clients() const;
  //! `samples`: raw samples this message stands for (its last bucket may be partial).
  void build_json(std::string& s, std::uint32_t samples) const;
  void build_binary(std::string& s, std::uint32_t samples) const;

  HubOptions opts_;
  std::string version_;
  mutable std::mutex m_;
  std::unordered_map<std::uint64_t, std::weak_ptr<LiveClient>> clients_;  // guarded by m_
  std::atomic<std::uint64_t> next_id_{0};
  std::atomic<std::uint64_t> samples_dropped_{0}, slow_disconnects_{0}, messages_{0};

  // Decimation state (publisher thread only).
  static constexpr std::size_t kC = core::kChannelCount;
  std::array<double, kC> cur_min_{}, cur_max_{};
  int cur_n_ = 0;
  double cur_t_ = 0;
  std::int64_t run_id_ = 0;
  std::vector<double> b_t_, b_min_, b_max_;  // closed buckets: t, then kC values each
  std::vector<std::int64_t> b_pub_;          // closed buckets: pub_ns of their first sample
  std::int64_t cur_pub_ = 0;                 // pub_ns of the open bucket's first sample
  std::uint32_t batch_samples_ = 0;
  std::int64_t pub_last_ = 0, last_flush_ns_ = 0;
  std::string scratch_, scratch_bin_;
};

}  // namespace matbench::http
