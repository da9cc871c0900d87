#include "server/http/hub.h"

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace matbench::http {

namespace {
void append_num(std::string& out, double v) {
  if (!std::isfinite(v)) {
    out += "null";
    return;
  }
  char buf[32];
  const int n = std::snprintf(buf, sizeof buf, "%.7g", v);
  out.append(buf, static_cast<std::size_t>(n));
}
template <class T>
void append_le(std::string& out, T v) {
  static_assert(std::endian::native == std::endian::little, "binary frames are written as little-endian");
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

nlohmann::json binary_layout(std::size_t channels) {
  return {{"magic", "MBL1"},
          {"endian", "little"},
          {"header_bytes", kBinaryHeaderBytes},
          {"channels", channels},
          {"header",
           {{{"name", "magic"}, {"type", "u32"}, {"offset", 0}},
            {{"name", "dropped"}, {"type", "u32"}, {"offset", 4}},
            {{"name", "run"}, {"type", "u32"}, {"offset", 8}},
            {{"name", "n"}, {"type", "u32"}, {"offset", 12}},
            {{"name", "bucket_samples"}, {"type", "u32"}, {"offset", 16}},
            {{"name", "channels"}, {"type", "u32"}, {"offset", 20}},
            {{"name", "t0"}, {"type", "f64"}, {"offset", 24}, {"unit", "s"}},
            {{"name", "pub_ns_oldest"}, {"type", "i64"}, {"offset", 32}, {"unit", "ns"}},
            {{"name", "pub_ns_newest"}, {"type", "i64"}, {"offset", 40}, {"unit", "ns"}},
            {{"name", "samples_in_batch"}, {"type", "u32"}, {"offset", 48},
             {"what", "raw samples this frame stands for (the last bucket may be partial)"}},
            {{"name", "reserved"}, {"type", "u32"}, {"offset", 52}}}},
          {"arrays",
           {{{"name", "dt"}, {"type", "f32"}, {"shape", {"n"}}, {"unit", "s"}, {"what", "t_k - t0"}},
            {{"name", "min"}, {"type", "f32"}, {"shape", {"channels", "n"}}},
            {{"name", "max"}, {"type", "f32"}, {"shape", {"channels", "n"}}}}},
          {"layout",
           "56-byte header, then f32 dt[n], min[channels][n], max[channels][n] (channel c in hello order, "
           "bucket k fastest); NaN stays NaN; ask for it with ?format=binary"}};
}
}  // namespace

const char* live_format_name(LiveFormat f) { return f == LiveFormat::binary ? "binary" : "json"; }

LiveHub::LiveHub(HubOptions opts, std::string version) : opts_(opts), version_(std::move(version)) {
  if (opts_.bucket_samples < 1) opts_.bucket_samples = 1;
  b_t_.reserve(4096);
  b_pub_.reserve(4096);
  b_min_.reserve(4096 * kC);
  b_max_.reserve(4096 * kC);
}

void LiveHub::join(std::uint64_t id, const std::shared_ptr<LiveClient>& c) {
  std::lock_guard lk(m_);
  clients_[id] = c;
}

void LiveHub::leave(std::uint64_t id) {
  std::lock_guard lk(m_);
  clients_.erase(id);
}

std::string LiveHub::hello(std::uint64_t session, const nlohmann::json& run, LiveFormat format) const {
  nlohmann::json ch = nlohmann::json::array();
  for (const auto& c : core::kChannels) ch.push_back({{"name", c.name}, {"unit", c.unit}});
  nlohmann::json j = {
      {"type", "hello"},
      {"version", version_},
      {"session", std::to_string(session)},
      {"channels", std::move(ch)},
      {"states", core::kRunStateNames},  // names of the `state` channel's codes
      {"decimation",
       {{"mode", "minmax"},
        {"bucket_samples", opts_.bucket_samples},
        {"max_messages_per_s", 1000 / opts_.flush_ms},
        {"layout",
         "samples.columns.min[c][k] / max[c][k]: min/max of channel c (hello order) over bucket k; "
         "samples.t[k]: time of the bucket's first sample [s]; dropped: samples this client lost so far"}}},
      {"format", live_format_name(format)},
      {"binary", binary_layout(kC)},
      {"queues", {{"samples_messages", opts_.max_queued_samples}, {"events", opts_.max_queued_events}}},
      {"run", run}};
  return j.dump();
}

nlohmann::json LiveHub::status() const {
  std::size_t n;
  {
    std::lock_guard lk(m_);
    n = clients_.size();
  }
  return {{"clients", n}, {"samples_dropped", samples_dropped_.load()},
          {"disconnected_slow", slow_disconnects_.load()}, {"messages_sent", messages_.load()}};
}

void LiveHub::close_all() {
  std::vector<std::shared_ptr<LiveClient>> v;
  {
    std::lock_guard lk(m_);
    for (auto& [id, w] : clients_)
      if (auto s = w.lock()) v.push_back(std::move(s));
  }
  for (auto& s : v) s->close();
}

std::vector<std::shared_ptr<LiveClient>> LiveHub::clients() const {
  std::vector<std::shared_ptr<LiveClient>> v;
  std::lock_guard lk(m_);
  v.reserve(clients_.size());
  for (auto& [id, w] : clients_)
    if (auto s = w.lock()) v.push_back(std::move(s));
  return v;
}

void LiveHub::broadcast(std::shared_ptr<const std::string> payload, std::uint32_t samples) {
  const auto v = clients();
  for (auto& s : v) s->send(payload, samples);
  messages_ += v.size();
}

void LiveHub::close_bucket() {
  if (cur_n_ == 0) return;
  b_t_.push_back(cur_t_);
  b_pub_.push_back(cur_pub_);
  b_min_.insert(b_min_.end(), cur_min_.begin(), cur_min_.end());
  b_max_.insert(b_max_.end(), cur_max_.begin(), cur_max_.end());
  cur_n_ = 0;
}

void LiveHub::on_samples(std::span<const runtime::LiveSample> batch) {
  for (const auto& ls : batch) {
    if (ls.run_id != run_id_) {
      flush(true);
      run_id_ = ls.run_id;
    }
    pub_last_ = ls.pub_ns;
    ++batch_samples_;
    for (std::size_t c = 0; c < kC; ++c) {
      const double v = ls.s.*(core::kChannels[c].member);
      if (cur_n_ == 0) {
        cur_min_[c] = cur_max_[c] = v;
      } else if (std::isnan(cur_min_[c])) {
        cur_min_[c] = cur_max_[c] = v;  // a NaN bucket start gives way to the first number
      } else if (!std::isnan(v)) {
        if (v < cur_min_[c]) cur_min_[c] = v;
        if (v > cur_max_[c]) cur_max_[c] = v;
      }
    }
    if (cur_n_ == 0) {
      cur_t_ = ls.s.t;
      cur_pub_ = ls.pub_ns;
    }
    if (++cur_n_ >= opts_.bucket_samples) close_bucket();
  }
}

void LiveHub::build_json(std::string& s, std::uint32_t samples) const {
  const std::size_t k = b_t_.size();
  s.clear();
  // The payload starts after '{': each session prepends {"dropped":N, itself.
  s += "\"type\":\"samples\",\"run\":";
  s += std::to_string(run_id_);
  s += ",\"n\":";
  s += std::to_string(k);
  s += ",\"bucket_samples\":";
  s += std::to_string(opts_.bucket_samples);
  s += ",\"samples_in_batch\":";
  s += std::to_string(samples);
  s += ",\"t0\":";
  append_num(s, b_t_[0]);
  s += ",\"pub_ns\":[";
  s += std::to_string(b_pub_[0]);
  s += ',';
  s += std::to_string(pub_last_);
  s += "],\"t\":[";
  for (std::size_t i = 0; i < k; ++i) {
    if (i) s += ',';
    append_num(s, b_t_[i]);
  }
  s += "],\"columns\":{";
  for (int w = 0; w < 2; ++w) {
    const std::vector<double>& src = w == 0 ? b_min_ : b_max_;
    s += w == 0 ? "\"min\":[" : ",\"max\":[";
    for (std::size_t c = 0; c < kC; ++c) {
      if (c) s += ',';
      s += '[';
      for (std::size_t i = 0; i < k; ++i) {
        if (i) s += ',';
        append_num(s, src[i * kC + c]);
      }
      s += ']';
    }
    s += ']';
  }
  s += "}}";
}

void LiveHub::build_binary(std::string& s, std::uint32_t samples) const {
  // Everything after the session's 8-byte prefix (magic, dropped): hub.h has the layout.
  const std::size_t k = b_t_.size();
  s.clear();
  s.reserve(kBinaryHeaderBytes - kBinaryPrefixBytes + 4 * k * (1 + 2 * kC));
  append_le<std::uint32_t>(s, static_cast<std::uint32_t>(run_id_));
  append_le<std::uint32_t>(s, static_cast<std::uint32_t>(k));
  append_le<std::uint32_t>(s, static_cast<std::uint32_t>(opts_.bucket_samples));
  append_le<std::uint32_t>(s, static_cast<std::uint32_t>(kC));
  append_le<double>(s, b_t_[0]);
  append_le<std::int64_t>(s, b_pub_[0]);
  append_le<std::int64_t>(s, pub_last_);
  append_le<std::uint32_t>(s, samples);
  append_le<std::uint32_t>(s, 0);  // reserved: keeps the f32 arrays 8-byte aligned
  for (std::size_t i = 0; i < k; ++i) append_le<float>(s, static_cast<float>(b_t_[i] - b_t_[0]));
  for (int w = 0; w < 2; ++w) {
    const std::vector<double>& src = w == 0 ? b_min_ : b_max_;
    for (std::size_t c = 0; c < kC; ++c)
      for (std::size_t i = 0; i < k; ++i) append_le<float>(s, static_cast<float>(src[i * kC + c]));
  }
}

void LiveHub::flush(bool include_partial) {
  if (include_partial) close_bucket();
  if (b_t_.empty()) return;
  // Raw samples in this message's closed buckets (at least 1: b_t_ is not empty).
  const std::uint32_t n = batch_samples_ > static_cast<std::uint32_t>(cur_n_) ? batch_samples_ - static_cast<std::uint32_t>(cur_n_) : 1;
  // Each format is built once per message and only when some client takes it.
  const auto v = clients();
  std::shared_ptr<const std::string> json, bin;
  for (const auto& c : v) {
    const bool binary = c->format() == LiveFormat::binary;
    auto& p = binary ? bin : json;
    if (!p) {
      std::string& s = binary ? scratch_bin_ : scratch_;
      if (binary) build_binary(s, n);
      else build_json(s, n);
      p = std::make_shared<const std::string>(s);
    }
    c->send(p, n);
  }
  messages_ += v.size();
  b_t_.clear();
  b_pub_.clear();
  b_min_.clear();
  b_max_.clear();
  batch_samples_ = static_cast<std::uint32_t>(cur_n_);  // samples of the open bucket carry over
}

void LiveHub::on_event(const nlohmann::json& event) {
  // Samples before the event, so that a run_end follows the last samples of its run.
  flush(true);
  broadcast(std::make_shared<const std::string>(event.dump()), 0);
}

void LiveHub::on_tick(std::int64_t now_ns) {
  if (now_ns - last_flush_ns_ < static_cast<std::int64_t>(opts_.flush_ms) * 1000000) return;
  if (b_t_.empty()) return;
  last_flush_ns_ = now_ns;
  flush(false);
}

}  // namespace matbench::http
