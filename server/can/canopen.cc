#include "server/can/canopen.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace matbench::can::canopen {

const char* nmt_state_name(NmtState s) {
  switch (s) {
    case NmtState::boot: return "boot";
    case NmtState::stopped: return "stopped";
    case NmtState::operational: return "operational";
    case NmtState::preop: return "pre-operational";
    case NmtState::unknown: return "unknown";
  }
  return "unknown";
}

Frame nmt_frame(NmtCommand cs, std::uint8_t node) {
  return make_frame(cob::kNmt, {static_cast<std::uint8_t>(cs), node});
}
Frame heartbeat_frame(std::uint8_t node, NmtState s) {
  return make_frame(cob::heartbeat(node), {static_cast<std::uint8_t>(s)});
}
Frame sync_frame() { return make_frame(cob::kSync, nullptr, 0); }

std::optional<Frame> SyncProducer::poll(TimeNs now) {
  if (!running_ || now < next_) return std::nullopt;
  const TimeNs late = (now - next_) / period_;
  skipped_ += static_cast<std::uint64_t>(late);
  next_ += (late + 1) * period_;
  ++sent_;
  return sync_frame();
}

void HeartbeatConsumer::watch(std::uint8_t node, TimeNs timeout_ns, TimeNs now) {
  Node& n = nodes_[node & 0x7F];
  n.timeout = timeout_ns;
  n.last = now;
  n.timed_out = false;
}

bool HeartbeatConsumer::on_frame(const Frame& f, TimeNs now) {
  if (is_error_frame(f) || is_rtr(f) || is_eff(f)) return false;
  const std::uint32_t id = frame_id(f);
  if (id <= 0x700 || id > 0x77F || f.len < 1) return false;
  Node& n = nodes_[id - 0x700];
  n.last = now;
  n.state = static_cast<NmtState>(f.data[0] & 0x7F);
  n.timed_out = false;
  return true;
}

int HeartbeatConsumer::on_time(TimeNs now) {
  int count = 0;
  for (auto& n : nodes_)
    if (n.timeout > 0 && !n.timed_out && now - n.last > n.timeout) {
      n.timed_out = true;
      ++count;
    }
  return count;
}

TimeNs HeartbeatConsumer::next_deadline() const {
  TimeNs d = kNever;
  for (const auto& n : nodes_)
    if (n.timeout > 0 && !n.timed_out) d = std::min(d, n.last + n.timeout + 1);
  return d;
}

const char* emcy_text(std::uint16_t code) {
  switch (code) {
    case 0x0000: return "error reset or no error";
    case 0x1000: return "generic error";
    case 0x2310: return "continuous over-current";
    case 0x2320: return "short circuit at outputs";
    case 0x3210: return "DC link over-voltage";
    case 0x3220: return "DC link under-voltage";
    case 0x4210: return "excess temperature device";
    case 0x4310: return "excess temperature drive";
    case 0x5000: return "device hardware";
    case 0x5530: return "data storage";
    case 0x6100: return "internal software";
    case 0x7121: return "motor blocked";
    case 0x7300: return "sensor";
    case 0x7305: return "incremental sensor 1 faulty";
    case 0x8110: return "CAN overrun (objects lost)";
    case 0x8120: return "CAN in error passive mode";
    case 0x8130: return "life guard or heartbeat error";
    case 0x8140: return "recovered from bus off";
    case 0x8210: return "PDO not processed due to length error";
    case 0x8611: return "following error";
    case 0xFF00: return "device specific";
  }
  switch (code & 0xF000) {
    case 0x2000: return "current";
    case 0x3000: return "voltage";
    case 0x4000: return "temperature";
    case 0x5000: return "device hardware";
    case 0x6000: return "device software";
    case 0x7000: return "additional modules";
    case 0x8000: return "monitoring";
    case 0x9000: return "external error";
    case 0xF000: return "additional functions";
  }
  return "generic error";
}

std::string Emcy::describe() const {
  char buf[128];
  std::snprintf(buf, sizeof buf, "0x%04X %s (register 0x%02X)", code, emcy_text(code), error_register);
  return buf;
}

std::optional<Emcy> decode_emcy(const Frame& f) {
  if (is_error_frame(f) || is_rtr(f) || is_eff(f)) return std::nullopt;
  const std::uint32_t id = frame_id(f);
  if (id <= 0x080 || id > 0x0FF || f.len != 8) return std::nullopt;
  Emcy e;
  e.node = static_cast<std::uint8_t>(id - 0x080);
  e.code = get_u16(f.data);
  e.error_register = f.data[2];
  std::copy(f.data + 3, f.data + 8, e.vendor);
  return e;
}

Frame emcy_frame(std::uint8_t node, std::uint16_t code, std::uint8_t error_register) {
  Frame f = make_frame(cob::emcy(node), {0, 0, error_register, 0, 0, 0, 0, 0});
  put_u16(f.data, code);
  return f;
}

const char* sdo_abort_text(std::uint32_t code) {
  switch (code) {
    case abort::toggle: return "toggle bit not alternated";
    case abort::timeout: return "SDO protocol timed out";
    case abort::bad_command: return "client/server command specifier not valid or unknown";
    case 0x05040005: return "out of memory";
    case abort::unsupported_access: return "unsupported access to an object";
    case abort::write_only: return "attempt to read a write only object";
    case abort::read_only: return "attempt to write a read only object";
    case abort::no_object: return "object does not exist in the object dictionary";
    case abort::not_mappable: return "object cannot be mapped to the PDO";
    case 0x06040042: return "number and length of mapped objects would exceed PDO length";
    case 0x06040043: return "general parameter incompatibility";
    case 0x06060000: return "access failed due to a hardware error";
    case abort::type_mismatch: return "data type does not match, length of service parameter does not match";
    case abort::too_long: return "data type does not match, length of service parameter too high";
    case abort::too_short: return "data type does not match, length of service parameter too low";
    case abort::no_subindex: return "sub-index does not exist";
    case abort::out_of_range: return "invalid value for parameter (download only)";
    case abort::too_high: return "value of parameter written too high";
    case abort::too_low: return "value of parameter written too low";
    case abort::general: return "general error";
    case 0x08000020: return "data cannot be transferred or stored to the application";
    case 0x08000021: return "data cannot be transferred because of local control";
    case abort::device_state: return "data cannot be transferred because of the present device state";
  }
  return "unknown abort code";
}

Frame sdo_abort_frame(std::uint32_t cob_id, std::uint16_t index, std::uint8_t sub, std::uint32_t code) {
  Frame f = make_frame(cob_id, {0x80, 0, 0, sub, 0, 0, 0, 0});
  put_u16(f.data + 1, index);
  put_u32(f.data + 4, code);
  return f;
}

const char* sdo_status_name(SdoStatus s) {
  switch (s) {
    case SdoStatus::idle: return "idle";
    case SdoStatus::busy: return "busy";
    case SdoStatus::done: return "done";
    case SdoStatus::aborted_by_server: return "aborted by server";
    case SdoStatus::aborted_by_client: return "aborted by client";
    case SdoStatus::timed_out: return "timed out";
  }
  return "unknown";
}

// ---- SdoClient -------------------------------------------------------------------------------

void SdoClient::send(const Frame& f, TimeNs now) {
  tx_.push_back(f);
  deadline_ = now + timeout_;
}

void SdoClient::fail(SdoStatus s, std::uint32_t code, bool send_abort) {
  if (send_abort) tx_.push_back(sdo_abort_frame(cob::sdo_rx(node_), index_, sub_, code));
  status_ = s;
  abort_ = code;
  phase_ = Phase::none;
}

bool SdoClient::download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data, TimeNs now) {
  if (busy()) return false;
  index_ = index;
  sub_ = sub;
  abort_ = 0;
  data_.assign(data.begin(), data.end());
  status_ = SdoStatus::busy;
  Frame f = make_frame(cob::sdo_rx(node_), {0, 0, 0, sub, 0, 0, 0, 0});
  put_u16(f.data + 1, index);
  if (!data_.empty() && data_.size() <= 4) {
    // expedited, size indicated: 0x23 | (4 - n) << 2 -> 0x23 / 0x27 / 0x2B / 0x2F
    f.data[0] = static_cast<std::uint8_t>(0x23 | ((4 - data_.size()) << 2));
    std::copy(data_.begin(), data_.end(), f.data + 4);
    phase_ = Phase::dl_initiate;
    pos_ = data_.size();
  } else {
    f.data[0] = 0x21;  // segmented, size indicated
    put_u32(f.data + 4, static_cast<std::uint32_t>(data_.size()));
    phase_ = Phase::dl_initiate;
    pos_ = 0;
  }
  toggle_ = false;
  send(f, now);
  return true;
}

bool SdoClient::upload(std::uint16_t index, std::uint8_t sub, TimeNs now) {
  if (busy()) return false;
  index_ = index;
  sub_ = sub;
  abort_ = 0;
  data_.clear();
  status_ = SdoStatus::busy;
  phase_ = Phase::ul_initiate;
  toggle_ = false;
  Frame f = make_frame(cob::sdo_rx(node_), {0x40, 0, 0, sub, 0, 0, 0, 0});
  put_u16(f.data + 1, index);
  send(f, now);
  return true;
}

void SdoClient::send_next_download_segment(TimeNs now) {
  const std::size_t n = std::min<std::size_t>(7, data_.size() - pos_);
  const bool last = pos_ + n >= data_.size();
  Frame f = make_frame(cob::sdo_rx(node_), {0, 0, 0, 0, 0, 0, 0, 0});
  f.data[0] = static_cast<std::uint8_t>((toggle_ ? 0x10 : 0) | ((7 - n) << 1) | (last ? 1 : 0));
  std::copy(data_.begin() + static_cast<std::ptrdiff_t>(pos_), data_.begin() + static_cast<std::ptrdiff_t>(pos_ + n),
            f.data + 1);
  pos_ += n;
  send(f, now);
}

bool SdoClient::on_frame(const Frame& f, TimeNs now) {
  if (is_error_frame(f) || is_rtr(f) || is_eff(f) || frame_id(f) != cob::sdo_tx(node_)) return false;
  if (!busy()) return true;  // a late answer to a transfer that ended: ignore
  if (f.len != 8) {
    fail(SdoStatus::aborted_by_client, abort::bad_command, true);
    return true;
  }
  const std::uint8_t cmd = f.data[0];
  if (cmd == 0x80) {
    status_ = SdoStatus::aborted_by_server;
    abort_ = get_u32(f.data + 4);
    phase_ = Phase::none;
    return true;
  }
  const auto same_object = [&] { return get_u16(f.data + 1) == index_ && f.data[3] == sub_; };
  switch (phase_) {
    case Phase::dl_initiate:
      if (cmd != 0x60 || !same_object()) return fail(SdoStatus::aborted_by_client, abort::bad_command, true), true;
      if (pos_ >= data_.size() && !data_.empty()) {  // expedited: done
        status_ = SdoStatus::done;
        phase_ = Phase::none;
      } else {
        phase_ = Phase::dl_segment;
        send_next_download_segment(now);
      }
      return true;
    case Phase::dl_segment: {
      if ((cmd & 0xE0) != 0x20) return fail(SdoStatus::aborted_by_client, abort::bad_command, true), true;
      if (((cmd & 0x10) != 0) != toggle_) return fail(SdoStatus::aborted_by_client, abort::toggle, true), true;
      toggle_ = !toggle_;
      if (pos_ >= data_.size()) {
        status_ = SdoStatus::done;
        phase_ = Phase::none;
      } else {
        send_next_download_segment(now);
      }
      return true;
    }
    case Phase::ul_initiate: {
      if ((cmd & 0xE0) != 0x40 || !same_object())
        return fail(SdoStatus::aborted_by_client, abort::bad_command, true), true;
      if (cmd & 0x02) {  // expedited
        const std::size_t n = (cmd & 0x01) ? 4 - ((cmd >> 2) & 0x03) : 4;
        data_.assign(f.data + 4, f.data + 4 + n);
        status_ = SdoStatus::done;
        phase_ = Phase::none;
        return true;
      }
      expected_size_ = (cmd & 0x01) ? get_u32(f.data + 4) : 0;
      phase_ = Phase::ul_segment;
      Frame r = make_frame(cob::sdo_rx(node_), {0x60, 0, 0, 0, 0, 0, 0, 0});
      send(r, now);
      return true;
    }
    case Phase::ul_segment: {
      if ((cmd & 0xE0) != 0x00) return fail(SdoStatus::aborted_by_client, abort::bad_command, true), true;
      if (((cmd & 0x10) != 0) != toggle_) return fail(SdoStatus::aborted_by_client, abort::toggle, true), true;
      const std::size_t n = 7 - ((cmd >> 1) & 0x07);
      data_.insert(data_.end(), f.data + 1, f.data + 1 + n);
      toggle_ = !toggle_;
      if (cmd & 0x01) {
        if (expected_size_ != 0 && data_.size() != expected_size_)
          return fail(SdoStatus::aborted_by_client, data_.size() > expected_size_ ? abort::too_long : abort::too_short,
                      true),
                 true;
        status_ = SdoStatus::done;
        phase_ = Phase::none;
      } else {
        Frame r = make_frame(cob::sdo_rx(node_), {static_cast<std::uint8_t>(0x60 | (toggle_ ? 0x10 : 0)), 0, 0, 0, 0,
                                                  0, 0, 0});
        send(r, now);
      }
      return true;
    }
    case Phase::none: break;
  }
  return true;
}

void SdoClient::on_time(TimeNs now) {
  if (busy() && now >= deadline_) fail(SdoStatus::timed_out, abort::timeout, true);
}

bool SdoClient::pop_tx(Frame& out) {
  if (tx_.empty()) return false;
  out = tx_.front();
  tx_.erase(tx_.begin());
  return true;
}

// ---- SdoServer -------------------------------------------------------------------------------

OdEntry& SdoServer::add(const OdEntry& e) {
  od_.push_back(e);
  return od_.back();
}

OdEntry* SdoServer::find(std::uint16_t index, std::uint8_t sub) {
  for (auto& e : od_)
    if (e.index == index && e.sub == sub) return &e;
  return nullptr;
}

namespace {
std::vector<std::uint8_t> entry_bytes(const OdEntry& e) {
  if (e.size == 0) return {e.text.begin(), e.text.end()};
  std::vector<std::uint8_t> b(e.size);
  for (std::size_t i = 0; i < e.size; ++i) b[i] = static_cast<std::uint8_t>(static_cast<std::uint64_t>(e.value) >> (8 * i));
  return b;
}
}  // namespace

bool SdoServer::on_frame(const Frame& f, Frame& out) {
  if (is_error_frame(f) || is_rtr(f) || is_eff(f) || frame_id(f) != cob::sdo_rx(node_)) return false;
  const std::uint32_t tx = cob::sdo_tx(node_);
  if (f.len != 8) {
    out = sdo_abort_frame(tx, 0, 0, abort::bad_command);
    return true;
  }
  const std::uint8_t cmd = f.data[0];
  const std::uint16_t index = get_u16(f.data + 1);
  const std::uint8_t sub = f.data[3];
  const auto abort_with = [&](std::uint32_t code) {
    out = sdo_abort_frame(tx, seg_ ? seg_->index : index, seg_ ? seg_->sub : sub, code);
    seg_ = nullptr;
  };
  const auto lookup = [&]() -> OdEntry* {
    OdEntry* e = find(index, sub);
    if (e) return e;
    bool index_exists = false;
    for (const auto& x : od_) index_exists |= x.index == index;
    out = sdo_abort_frame(tx, index, sub, index_exists ? abort::no_subindex : abort::no_object);
    return nullptr;
  };
  const auto store = [&](OdEntry& e, const std::vector<std::uint8_t>& b) -> bool {
    if (e.size == 0) {
      e.text.assign(b.begin(), b.end());
    } else {
      if (b.size() != e.size) {
        out = sdo_abort_frame(tx, e.index, e.sub, b.size() > e.size ? abort::too_long : abort::too_short);
        return false;
      }
      std::uint64_t u = 0;
      for (std::size_t i = 0; i < b.size(); ++i) u |= static_cast<std::uint64_t>(b[i]) << (8 * i);
      std::int64_t v = static_cast<std::int64_t>(u);
      if (e.is_signed && e.size < 8 && (u >> (8 * e.size - 1)) & 1) v = static_cast<std::int64_t>(u | (~0ULL << (8 * e.size)));
      if (v < e.min || v > e.max) {
        out = sdo_abort_frame(tx, e.index, e.sub, abort::out_of_range);
        return false;
      }
      if (const std::uint32_t code = validate ? validate(e, v) : 0; code != 0) {
        out = sdo_abort_frame(tx, e.index, e.sub, code);
        return false;
      }
      e.value = v;
    }
    if (on_write) on_write(e);
    return true;
  };
  const std::uint8_t ccs = cmd >> 5;
  if (cmd == 0x80) {  // client abort
    seg_ = nullptr;
    return false;  // nothing to answer
  }
  switch (ccs) {
    case 1: {  // initiate download
      seg_ = nullptr;
      OdEntry* e = lookup();
      if (!e) return true;
      if (!e->writable) {
        out = sdo_abort_frame(tx, index, sub, abort::read_only);
        return true;
      }
      if (cmd & 0x02) {  // expedited
        const std::size_t n = (cmd & 0x01) ? 4 - ((cmd >> 2) & 0x03) : 4;
        if (!store(*e, std::vector<std::uint8_t>(f.data + 4, f.data + 4 + n))) return true;
        out = make_frame(tx, {0x60, f.data[1], f.data[2], sub, 0, 0, 0, 0});
        return true;
      }
      seg_ = e;
      seg_upload_ = false;
      toggle_ = false;
      buf_.clear();
      out = make_frame(tx, {0x60, f.data[1], f.data[2], sub, 0, 0, 0, 0});
      return true;
    }
    case 0: {  // download segment
      if (!seg_ || seg_upload_) return abort_with(abort::bad_command), true;
      if (((cmd & 0x10) != 0) != toggle_) return abort_with(abort::toggle), true;
      const std::size_t n = 7 - ((cmd >> 1) & 0x07);
      buf_.insert(buf_.end(), f.data + 1, f.data + 1 + n);
      out = make_frame(tx, {static_cast<std::uint8_t>(0x20 | (toggle_ ? 0x10 : 0)), 0, 0, 0, 0, 0, 0, 0});
      toggle_ = !toggle_;
      if (cmd & 0x01) {
        OdEntry* e = seg_;
        seg_ = nullptr;
        Frame ok = out;
        if (store(*e, buf_)) out = ok;
      }
      return true;
    }
    case 2: {  // initiate upload
      seg_ = nullptr;
      OdEntry* e = lookup();
      if (!e) return true;
      if (!e->readable) {
        out = sdo_abort_frame(tx, index, sub, abort::write_only);
        return true;
      }
      const auto b = entry_bytes(*e);
      if (!b.empty() && b.size() <= 4) {
        out = make_frame(tx, {static_cast<std::uint8_t>(0x43 | ((4 - b.size()) << 2)), f.data[1], f.data[2], sub, 0, 0,
                              0, 0});
        std::copy(b.begin(), b.end(), out.data + 4);
        return true;
      }
      seg_ = e;
      seg_upload_ = true;
      toggle_ = false;
      buf_ = b;
      pos_ = 0;
      out = make_frame(tx, {0x41, f.data[1], f.data[2], sub, 0, 0, 0, 0});
      put_u32(out.data + 4, static_cast<std::uint32_t>(b.size()));
      return true;
    }
    case 3: {  // upload segment
      if (!seg_ || !seg_upload_) return abort_with(abort::bad_command), true;
      if (((cmd & 0x10) != 0) != toggle_) return abort_with(abort::toggle), true;
      const std::size_t n = std::min<std::size_t>(7, buf_.size() - pos_);
      const bool last = pos_ + n >= buf_.size();
      out = make_frame(tx, {0, 0, 0, 0, 0, 0, 0, 0});
      out.data[0] = static_cast<std::uint8_t>((toggle_ ? 0x10 : 0) | ((7 - n) << 1) | (last ? 1 : 0));
      std::copy(buf_.begin() + static_cast<std::ptrdiff_t>(pos_), buf_.begin() + static_cast<std::ptrdiff_t>(pos_ + n),
                out.data + 1);
      pos_ += n;
      toggle_ = !toggle_;
      if (last) seg_ = nullptr;
      return true;
    }
    default:
      abort_with(abort::bad_command);
      return true;
  }
}

// ---- scaling ---------------------------------------------------------------------------------

std::int64_t encode(double value, const Scale& s, bool* saturated) {
  if (saturated) *saturated = false;
  if (!std::isfinite(value) || !(s.unit > 0)) {
    if (saturated) *saturated = true;
    return 0;
  }
  const double r = std::round(value / s.unit);
  if (r > static_cast<double>(s.max_raw)) {
    if (saturated) *saturated = true;
    return s.max_raw;
  }
  if (r < static_cast<double>(s.min_raw)) {
    if (saturated) *saturated = true;
    return s.min_raw;
  }
  return static_cast<std::int64_t>(r);
}

double decode(std::int64_t raw, const Scale& s) { return static_cast<double>(raw) * s.unit; }

}  // namespace matbench::can::canopen
