#include "server/can/master.h"

#include <cmath>
#include <cstdio>

namespace matbench::can {

using namespace canopen;

const char* link_fault_name(LinkFault f) {
  switch (f) {
    case LinkFault::none: return "none";
    case LinkFault::tpdo_timeout: return "tpdo_timeout";
    case LinkFault::heartbeat_timeout: return "heartbeat_timeout";
    case LinkFault::nmt_state: return "nmt_state";
    case LinkFault::emcy: return "emcy";
    case LinkFault::drive_fault: return "drive_fault";
    case LinkFault::frozen_feedback: return "frozen_feedback";
    case LinkFault::bus_off: return "bus_off";
    case LinkFault::link_lost: return "link_lost";
    case LinkFault::config: return "config";
  }
  return "unknown";
}

namespace {
std::vector<std::uint8_t> le(std::uint32_t v, int n) {
  std::vector<std::uint8_t> b(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) b[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
  return b;
}
//! The first 4 bytes of an upload (fewer: zero-extended), little-endian.
std::uint32_t le_u32(const std::vector<std::uint8_t>& data) {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < data.size() && i < 4; ++i) v |= static_cast<std::uint32_t>(data[i]) << (8 * i);
  return v;
}
std::string hex(unsigned v, int digits) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%0*X", digits, v);
  return buf;
}
//! "0x2080:01"
std::string object_id(unsigned index, unsigned sub) { return hex(index, 4) + ":" + hex(sub, 2).substr(2); }
//! A CiA 301 mapping entry spelt out: "0x20800110 (0x2080:01, 16 bits)", with `what` after the object.
std::string entry_text(std::uint32_t e, const char* what = nullptr) {
  return hex(e, 8) + " (" + object_id(e >> 16, (e >> 8) & 0xFF) + (what ? std::string(" ") + what : "") + ", " +
         std::to_string(e & 0xFF) + " bits)";
}
}  // namespace

SpeedBandRaw encode_speed_band(double min_rpm, double max_rpm) {
  const auto one = [](double rpm, std::int16_t open) -> std::int16_t {
    if (std::isnan(rpm)) return open;
    if (rpm >= INT16_MAX) return INT16_MAX;  // +inf too: saturate, never wrap
    if (rpm <= INT16_MIN) return INT16_MIN;
    return static_cast<std::int16_t>(std::lround(rpm));
  };
  return {one(min_rpm, INT16_MIN), one(max_rpm, INT16_MAX)};
}

Master::Master(const RigLinkConfig& cfg) : cfg_(cfg), roller_drv_(0x70) {
  const TimeNs sdo_timeout = static_cast<TimeNs>(cfg.sdo_timeout_ms) * kMs;
  sdo_.emplace_back(cfg.wheel.node, sdo_timeout);
  sdo_.emplace_back(cfg.roller.node, sdo_timeout);
  sdo_.emplace_back(cfg.spray_node, sdo_timeout);
  wheel_torque_scale_ = {cfg.wheel.rated_torque_Nm / 1000.0, -1000, 1000};
  wheel_speed_scale_ = {cfg.wheel.velocity_unit_rpm, INT32_MIN, INT32_MAX};
  roller_speed_scale_ = {cfg.roller.velocity_unit_rpm, INT16_MIN, INT16_MAX};
}

const char* Master::node_name(std::uint8_t node) const {
  if (node == cfg_.wheel.node) return "wheel";
  if (node == cfg_.roller.node) return "roller";
  if (node == cfg_.spray_node) return "spray";
  return "bus";
}

void Master::push(const Frame& f) {
  if (tx_count_ == tx_.size()) {
    ++tx_overflow_;  // the oldest frame is stale: overwrite it
    tx_head_ = (tx_head_ + 1) % tx_.size();
    --tx_count_;
  }
  tx_[(tx_head_ + tx_count_) % tx_.size()] = f;
  ++tx_count_;
}

bool Master::pop_tx(Frame& f) {
  for (auto& c : sdo_)
    if (c.pop_tx(f)) return true;
  if (tx_count_ == 0) return false;
  f = tx_[tx_head_];
  tx_head_ = (tx_head_ + 1) % tx_.size();
  --tx_count_;
  return true;
}

void Master::start(TimeNs now) {
  jobs_.clear();
  job_ = 0;
  error_.clear();
  fault_ = {};
  const auto hb = static_cast<std::uint32_t>(cfg_.heartbeat_producer_ms);
  const std::uint8_t w = cfg_.wheel.node, r = cfg_.roller.node, s = cfg_.spray_node;
  // wheel: CiA 402 CST
  jobs_.push_back({w, true, 0x1017, 0, le(hb, 2), "heartbeat producer time"});
  jobs_.push_back({w, true, 0x6060, 0, le(10, 1), "mode of operation (10 = CST)"});
  if (cfg_.wheel.max_motor_speed_rpm != 0)
    jobs_.push_back({w, true, 0x6080, 0, le(cfg_.wheel.max_motor_speed_rpm, 4), "max motor speed (rpm)"});
  jobs_.push_back({w, true, 0x1800, 2, le(1, 1), "TPDO1 transmission type (1 = on SYNC)"});
  jobs_.push_back({w, true, 0x1400, 2, le(1, 1), "RPDO1 transmission type (1 = on SYNC)"});
  add_pdo_jobs(w, cfg_.wheel.pdo_mapping, pdo_layouts(cfg_.wheel.profile, cfg_.wheel.speed_band_object));
  jobs_.push_back({w, false, 0x6076, 0, {}, "rated torque"});
  jobs_.push_back({w, false, 0x1008, 0, {}, "device name"});
  // roller: VACON NXP, CiA 402 drive profile VL
  jobs_.push_back({r, true, 0x1017, 0, le(hb, 2), "heartbeat producer time"});
  jobs_.push_back({r, true, 0x6060, 0, le(2, 1), "mode of operation (2 = VL)"});
  jobs_.push_back({r, true, 0x1801, 2, le(1, 1), "TPDO2 transmission type (1 = on SYNC)"});
  jobs_.push_back({r, true, 0x1801, 3, le(static_cast<std::uint32_t>(cfg_.roller.tpdo_inhibit_100us), 2),
                   "TPDO2 inhibit time (100 us)"});
  jobs_.push_back({r, true, 0x1401, 2, le(1, 1), "RPDO2 transmission type (1 = on SYNC)"});
  add_pdo_jobs(r, cfg_.roller.pdo_mapping, pdo_layouts(cfg_.roller.profile));
  jobs_.push_back({r, false, 0x6076, 0, {}, "rated torque"});
  // spray valve: CiA 401 I/O
  jobs_.push_back({s, true, 0x1017, 0, le(hb, 2), "heartbeat producer time"});
  add_pdo_jobs(s, cfg_.spray_pdo_mapping, pdo_layouts("cia401-do"));
  push(nmt_frame(NmtCommand::enter_preop, 0));
  wheel_drv_.request_fault_reset();  // a drive left in fault by a previous run is reset once
  roller_drv_.request_fault_reset();
  const TimeNs hb_timeout = static_cast<TimeNs>(cfg_.heartbeat_timeout_ms) * kMs;
  // Generous until the nodes produce at the configured rate.
  hb_.watch(w, hb_timeout + static_cast<TimeNs>(cfg_.sdo_timeout_ms) * kMs * 20, now);
  hb_.watch(r, hb_timeout + static_cast<TimeNs>(cfg_.sdo_timeout_ms) * kMs * 20, now);
  hb_.watch(s, hb_timeout + static_cast<TimeNs>(cfg_.sdo_timeout_ms) * kMs * 20, now);
  phase_ = Phase::configuring;
  next_job(now);
}

void Master::add_pdo_jobs(std::uint8_t node, PdoMapping mode, const std::vector<PdoLayout>& pdos) {
  if (mode == PdoMapping::off) return;
  if (mode == PdoMapping::store) {
    // Write them all, then store (CiA 301 0x1010:01 "save all parameters", signature "save" =
    // 0x65766173, after reading that the drive saves on command), then read them all back: the
    // check reads what the drive holds after the store, which it boots with from then on.
    for (const PdoLayout& p : pdos) add_pdo_write_jobs(node, p);
    jobs_.push_back({node, false, 0x1010, 1, {}, "store parameters (save all)", Check::store_cap});
    jobs_.push_back({node, true, 0x1010, 1, le(kStoreSignature, 4), "store parameters (save all) = 0x65766173 (\"save\")"});
    for (const PdoLayout& p : pdos) add_pdo_check_jobs(node, p);
    return;
  }
  for (const PdoLayout& p : pdos) {
    if (mode == PdoMapping::write) add_pdo_write_jobs(node, p);
    add_pdo_check_jobs(node, p);
  }
}

namespace {
//! The COB-ID of PDO `p` the master sends (RPDO) or listens (TPDO) on: bit 31 and 30 clear, an
//! 11-bit CAN-ID (CiA 301 pre-defined connection set, 0x180 / 0x200 / 0x280 / 0x300 + node).
std::uint32_t master_cob(const PdoLayout& p, std::uint8_t node) {
  const unsigned number = (p.map_index & 0x1FFu) + 1;
  return p.map_index < 0x1A00 ? cob::rpdo(number, node) : cob::tpdo(number, node);
}
//! "RPDO1 COB-ID = 0x80000201 (bit 31: PDO off while it is mapped)" / "... = 0x00000201 (PDO on)"
std::string cob_write_what(const std::string& name, std::uint32_t v) {
  return name + " COB-ID = " + hex(v, 8) + (v & 0x80000000u ? " (bit 31: PDO off while it is mapped)" : " (PDO on)");
}
//! A COB-ID spelt out: "0x80000201 (PDO invalid: bit 31 set; 11-bit CAN-ID 0x201)",
//! "0x20000201 (29-bit CAN-ID 0x00000201)", "0x40000191 (11-bit CAN-ID 0x191)".
std::string cob_text(std::uint32_t v) {
  const bool eff = v & 0x20000000u;
  std::string s = hex(v, 8) + " (";
  if (v & 0x80000000u) s += "PDO invalid: bit 31 set; ";
  s += eff ? "29-bit CAN-ID " + hex(v & 0x1FFFFFFFu, 8) : "11-bit CAN-ID " + hex(v & 0x1FFFFFFFu, 3);
  return s + ")";
}
}  // namespace

PdoMapping Master::pdo_mode(std::uint8_t node) const {
  return node == cfg_.wheel.node ? cfg_.wheel.pdo_mapping : node == cfg_.roller.node ? cfg_.roller.pdo_mapping
                                                                                     : cfg_.spray_pdo_mapping;
}

void Master::add_pdo_write_jobs(std::uint8_t node, const PdoLayout& p) {
  // CiA 301: the PDO off (COB-ID bit 31), the mapping off (count 0), the entries, count n, the
  // PDO on again with the COB-ID the master sends or listens on. The COB-ID is read first: the
  // master owns bit 31 (valid), bit 29 (0: 11-bit frames, the only ones it sends and takes) and
  // bits 28..0 (the CAN-ID, bits 28..11 0); bit 30 (a TPDO's "no remote request", an RPDO's
  // reserved bit) is the drive's, kept as read (keep_cob_bits), since the master never sends a
  // remote request and drives default it and refuse it either way.
  const std::string name = p.name;
  const auto n = static_cast<std::uint8_t>(p.entries.size());
  const std::uint32_t cob = master_cob(p, node);
  const auto comm = static_cast<std::uint16_t>(p.map_index - 0x200);  // 0x1600 -> 0x1400, 0x1A00 -> 0x1800
  Job keep{node, false, comm, 1, {}, name + " COB-ID (before the mapping write)", Check::cob_keep};
  keep.label = name;
  jobs_.push_back(keep);
  // (keep_cob_bits replaces the data of both COB-ID writes once the read has answered.)
  jobs_.push_back({node, true, comm, 1, le(cob | 0x80000000u, 4), cob_write_what(name, cob | 0x80000000u)});
  const std::size_t first_off = jobs_.size();  // every step from here on has the PDO off
  jobs_.push_back({node, true, p.map_index, 0, le(0, 1), name + " mapping count = 0 (mapping off)"});
  for (std::uint8_t i = 1; i <= n; ++i) {
    const PdoEntry& e = p.entries[i - 1];
    jobs_.push_back({node, true, p.map_index, i, le(e.entry(), 4),
                     name + " mapping entry " + std::to_string(i) + " = " + entry_text(e.entry(), e.what)});
  }
  jobs_.push_back({node, true, p.map_index, 0, le(n, 1), name + " mapping count = " + std::to_string(n)});
  Job on{node, true, comm, 1, le(cob, 4), cob_write_what(name, cob)};
  on.expected = cob;
  jobs_.push_back(on);
  for (std::size_t k = first_off; k < jobs_.size(); ++k) jobs_[k].leaves_pdo_off = true;
}

void Master::keep_cob_bits(const Job& j, std::uint32_t got) {
  // The first write (PDO off) sets only bit 31 of what the drive holds: CiA 301 allows no change
  // of bits 0..29 while the PDO is valid (CANopenNode aborts 0x06090030), so a valid COB-ID on
  // another CAN-ID or with bit 29 set is made invalid as it is; the second (PDO on) then writes
  // the master's CAN-ID and clears bit 31 together, allowed since the PDO is invalid by then.
  int patched = 0;
  for (std::size_t k = job_ + 1; k < jobs_.size() && patched < 2; ++k) {
    Job& w = jobs_[k];
    if (!w.write || w.node != j.node || w.index != j.index || w.sub != 1) continue;
    const std::uint32_t v = patched == 0 ? got | 0x80000000u : w.expected | (got & 0x40000000u);
    w.data = le(v, 4);
    w.what = cob_write_what(j.label, v);
    ++patched;
  }
}

void Master::add_pdo_check_jobs(std::uint8_t node, const PdoLayout& p) {
  const std::string name = p.name;
  const auto n = static_cast<std::uint8_t>(p.entries.size());
  const std::uint32_t cob = master_cob(p, node);
  const auto comm = static_cast<std::uint16_t>(p.map_index - 0x200);
  jobs_.push_back({node, false, comm, 1, {}, name + " COB-ID", Check::cob_id, cob, name,
                   hex(cob, 8) + " or " + hex(cob | 0x40000000u, 8) + " (PDO valid, 11-bit CAN-ID " + hex(cob, 3) +
                       ", bit 30 either)"});
  std::string all;
  for (const PdoEntry& e : p.entries) all += (all.empty() ? "" : ", ") + hex(e.entry(), 8);
  jobs_.push_back({node, false, p.map_index, 0, {}, name + " mapping count", Check::count, n, name,
                   std::to_string(n) + " entries (" + all + ")"});
  for (std::uint8_t i = 1; i <= n; ++i) {
    const PdoEntry& e = p.entries[i - 1];
    jobs_.push_back({node, false, p.map_index, i, {}, name + " mapping entry " + std::to_string(i), Check::entry,
                     e.entry(), name + " entry " + std::to_string(i), entry_text(e.entry(), e.what)});
  }
}

bool Master::check_cob_id(const Job& j, std::uint32_t got) {
  if ((got & ~0x40000000u) == j.expected) return true;
  const bool tpdo = j.index >= 0x1800;
  fail_startup(j.node, object_id(j.index, j.sub) + " " + j.label + " COB-ID is " + cob_text(got) + ", the master " +
                           (tpdo ? "listens on " : "sends on ") + hex(j.expected, 3) + ": it needs " + j.need +
                           mismatch_hint(j.node));
  return false;
}

std::string Master::mismatch_hint(std::uint8_t node) const {
  return writes_pdos(pdo_mode(node)) ? "; read back after the master wrote it"
                                     : std::string("; ") + node_name(node) + ".pdo_mapping \"write\" makes the master write it";
}

bool Master::check_mapping(const Job& j, const std::vector<std::uint8_t>& data) {
  const std::uint32_t got = le_u32(data);
  if (got == j.expected && data.size() <= 4) return true;
  const std::string is = j.check == Check::count ? std::to_string(got) + " entries" : entry_text(got);
  fail_startup(j.node, object_id(j.index, j.sub) + " " + j.label + " maps " + is + ", the master needs " + j.need +
                           mismatch_hint(j.node));
  return false;
}

std::string Master::pending() const {
  if (phase_ != Phase::configuring || job_ >= jobs_.size()) return {};
  const Job& j = jobs_[job_];
  return std::string(node_name(j.node)) + " (node " + std::to_string(j.node) + "): " + (j.write ? "write " : "read ") +
         object_id(j.index, j.sub) + " " + j.what + ", transfer " + std::to_string(job_ + 1) + " of " +
         std::to_string(jobs_.size());
}

void Master::fail_startup(std::uint8_t node, const std::string& text) {
  error_ = std::string(node_name(node)) + " (node " + std::to_string(node) + "): " + text;
  phase_ = Phase::failed;
  fault_.kind = LinkFault::config;
  fault_.node = node;
}

void Master::next_job(TimeNs now) {
  if (job_ >= jobs_.size()) {
    push(nmt_frame(NmtCommand::start, 0));
    const TimeNs hb_timeout = static_cast<TimeNs>(cfg_.heartbeat_timeout_ms) * kMs;
    hb_.watch(cfg_.wheel.node, hb_timeout, now);
    hb_.watch(cfg_.roller.node, hb_timeout, now);
    hb_.watch(cfg_.spray_node, hb_timeout, now);
    phase_ = Phase::running;
    return;
  }
  const Job& j = jobs_[job_];
  SdoClient& c = sdo_[j.node == cfg_.wheel.node ? 0 : j.node == cfg_.roller.node ? 1 : 2];
  if (j.write)
    c.download(j.index, j.sub, j.data, now);
  else
    c.upload(j.index, j.sub, now);
}

void Master::on_frame(const Frame& f, TimeNs now) {
  if (is_error_frame(f)) {
    const ErrorInfo e = decode_error_frame(f);
    bus_ = next_bus_state(bus_, e);
    ++error_frames_;
    if (f.can_id & (CAN_ERR_CRTL | CAN_ERR_CNT)) {
      tx_errors_ = e.tx_errors;
      rx_errors_ = e.rx_errors;
    }
    if (bus_ == BusState::bus_off) set_fault(LinkFault::bus_off, 0);
    return;
  }
  if (phase_ == Phase::configuring) {
    for (std::size_t i = 0; i < sdo_.size(); ++i) {
      SdoClient& c = sdo_[i];
      const bool was_busy = c.busy();
      if (!c.on_frame(f, now)) continue;
      if (was_busy && !c.busy()) {
        if (!on_job_done(jobs_[job_], c)) return;
        ++job_;
        next_job(now);
      }
      return;
    }
  }
  if (hb_.on_frame(f, now)) {
    const std::uint8_t node = static_cast<std::uint8_t>(frame_id(f) - 0x700);
    if (phase_ == Phase::running && cycles_ > 0 && hb_.state(node) != NmtState::operational)
      if (!faulted()) {
        set_fault(LinkFault::nmt_state, node);
        fault_.nmt = hb_.state(node);
      }
    return;
  }
  if (auto e = decode_emcy(f)) {
    last_emcy_ = *e;
    have_emcy_ = true;
    if (e->code != 0 && phase_ == Phase::running) set_fault(LinkFault::emcy, e->node, e->code, e->error_register);
    return;
  }
  decode_tpdos(f, now);
}

bool Master::on_job_done(const Job& j, const SdoClient& c) {
  if (c.status() != SdoStatus::done) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "abort 0x%08X ", c.abort_code());
    std::string hint;
    if (j.check != Check::none)
      hint = std::string("; ") + node_name(j.node) + ".pdo_mapping \"off\" skips the mapping check";
    if (j.leaves_pdo_off) hint = "; that PDO is left off (COB-ID bit 31 set) until a start-up maps it again";
    if (j.index == 0x1010)
      hint = std::string("; the mapping is written but not stored; ") + node_name(j.node) +
             ".pdo_mapping \"write\" maps without storing";
    fail_startup(j.node, std::string(j.write ? "write " : "read ") + object_id(j.index, j.sub) + " " + j.what + ": " + buf +
                             sdo_abort_text(c.abort_code()) + hint);
    return false;
  }
  if ((j.check == Check::store_cap || j.check == Check::cob_id || j.check == Check::cob_keep) && c.data().size() != 4) {
    // Both are UNSIGNED32: a reply of another length is no value of them (a 2-byte 0x0201
    // passed as a COB-ID before).
    fail_startup(j.node, "read " + object_id(j.index, j.sub) + " " + j.what + ": " + std::to_string(c.data().size()) +
                             " bytes, an UNSIGNED32 has 4");
    return false;
  }
  if (j.check == Check::store_cap) {
    const std::uint32_t got = le_u32(c.data());
    if (got & 1) return true;
    fail_startup(j.node, object_id(j.index, j.sub) + " " + j.what + " reads " + hex(got, 8) +
                             ": the drive does not save on command (bit 0 clear); " + node_name(j.node) +
                             ".pdo_mapping \"write\" maps without storing");
    return false;
  }
  if (j.check == Check::cob_id || j.check == Check::cob_keep) {
    const std::uint32_t got = le_u32(c.data());
    if (j.check == Check::cob_id) return check_cob_id(j, got);
    keep_cob_bits(j, got);
    return true;
  }
  if (j.check != Check::none) return check_mapping(j, c.data());
  if (!j.write && j.index == 0x6076 && c.data().size() == 4) {
    const double rated = get_u32(c.data().data()) * 1e-3;  // mN*m
    const DriveConfig& d = j.node == cfg_.wheel.node ? cfg_.wheel : cfg_.roller;
    if (std::abs(rated - d.rated_torque_Nm) > 0.01 * d.rated_torque_Nm) {
      fail_startup(j.node, "0x6076 rated torque " + std::to_string(get_u32(c.data().data())) +
                               " mN*m differs from the configuration's " + std::to_string(d.rated_torque_Nm) +
                               " N*m by more than 1 %");
      return false;
    }
    (j.node == cfg_.wheel.node ? wheel_rated_Nm_ : roller_rated_Nm_) = rated;
    if (j.node == cfg_.wheel.node) wheel_torque_scale_.unit = rated / 1000.0;
  }
  if (!j.write && j.index == 0x1008) device_name_.assign(c.data().begin(), c.data().end());
  return true;
}

void Master::decode_tpdos(const Frame& f, TimeNs now) {
  if (is_rtr(f) || is_eff(f)) return;
  const std::uint32_t id = frame_id(f);
  if (id == cob::tpdo(1, cfg_.wheel.node) && f.len >= 8) {
    wheel_.statusword = get_u16(f.data);
    wheel_.state = cia402::decode_statusword(wheel_.statusword);
    wheel_.torque_Nm = decode(get_i16(f.data + 2), wheel_torque_scale_);
    wheel_.speed_rpm = decode(get_i32(f.data + 4), wheel_speed_scale_);
    wheel_.rx_time = now;
    wheel_.rx_cycle = cycles_;
    wheel_.seen = true;
    ++wheel_.count;
    std::array<std::uint8_t, 8> b;
    std::copy(f.data, f.data + 8, b.begin());
    wheel_same_ = b == wheel_last_bytes_ ? wheel_same_ + 1 : 0;
    wheel_last_bytes_ = b;
    // A drive found in fault at start-up gets its fault reset first (start()): its fault bit
    // counts once it has been out of fault, or when the reset has not taken in 100 periods.
    if (!(wheel_.statusword & 0x0008)) wheel_.ready = true;
    if ((wheel_.statusword & 0x0008) && (wheel_.ready || cycles_ > 100))
      set_fault(LinkFault::drive_fault, cfg_.wheel.node, 0, 0, wheel_.statusword);
  } else if (id == cob::tpdo(2, cfg_.roller.node) && f.len >= 4) {
    roller_.statusword = get_u16(f.data);
    roller_.state = cia402::decode_statusword(roller_.statusword);
    roller_.speed_rpm = decode(get_i16(f.data + 2), roller_speed_scale_);
    roller_.rx_time = now;
    roller_.rx_cycle = cycles_;
    roller_.seen = true;
    ++roller_.count;
    if (!(roller_.statusword & 0x0008)) roller_.ready = true;
    if ((roller_.statusword & 0x0008) && (roller_.ready || cycles_ > 100))
      set_fault(LinkFault::drive_fault, cfg_.roller.node, 0, 0, roller_.statusword);
  }
}

void Master::on_time(TimeNs now) {
  for (auto& c : sdo_) {
    const bool was_busy = c.busy();
    c.on_time(now);
    if (was_busy && !c.busy() && phase_ == Phase::configuring) {
      const Job& j = jobs_[job_];
      fail_startup(j.node, std::string(j.write ? "write " : "read ") + object_id(j.index, j.sub) + " " + j.what +
                               ": no answer within " + std::to_string(cfg_.sdo_timeout_ms) +
                               " ms (abort 0x05040000 SDO protocol timed out)");
    }
  }
  if (hb_.on_time(now) > 0 && phase_ == Phase::running) {
    for (std::uint8_t n : {cfg_.wheel.node, cfg_.roller.node, cfg_.spray_node})
      if (hb_.timed_out(n)) {
        set_fault(LinkFault::heartbeat_timeout, n);
        break;
      }
  }
}

TimeNs Master::next_deadline() const {
  TimeNs d = hb_.next_deadline();
  for (const auto& c : sdo_) d = std::min(d, c.next_deadline());
  return d;
}

void Master::set_fault(LinkFault k, std::uint8_t node, std::uint16_t code, std::uint8_t reg, std::uint16_t sw) {
  if (fault_.kind != LinkFault::none) return;
  fault_ = {k, node, code, reg, sw, cycles_};
}

void Master::link_lost(std::uint64_t period) {
  if (fault_.kind == LinkFault::none) fault_ = {LinkFault::link_lost, 0, 0, 0, 0, period};
}

void Master::check_feedback() {
  // Once per SYNC sent: the TPDOs that answered it should be here by now.
  if (phase_ != Phase::running || cycles_ == 0 || checked_cycle_ == cycles_) return;
  checked_cycle_ = cycles_;
  wheel_.missed = wheel_.count != wheel_seen_at_cycle_ ? 0 : wheel_.missed + 1;
  roller_.missed = roller_.count != roller_seen_at_cycle_ ? 0 : roller_.missed + 1;
  wheel_seen_at_cycle_ = wheel_.count;
  roller_seen_at_cycle_ = roller_.count;
  if (wheel_.missed >= cfg_.feedback_timeout_periods) set_fault(LinkFault::tpdo_timeout, cfg_.wheel.node);
  if (roller_.missed >= cfg_.feedback_timeout_periods) set_fault(LinkFault::tpdo_timeout, cfg_.roller.node);
  if (wheel_same_ >= cfg_.frozen_feedback_periods && wheel_.state == cia402::State::operation_enabled)
    set_fault(LinkFault::frozen_feedback, cfg_.wheel.node);
}

void Master::cycle(const Setpoints& in, TimeNs now) {
  (void)now;
  if (phase_ != Phase::running) return;
  Setpoints sp = in;
  const bool safe = faulted();
  if (safe) {
    sp.wheel_enable = false;
    sp.wheel_torque_Nm = 0;
    sp.roller_motor_rpm = 0;  // the roller drive ramps down on its own ramp
    sp.spray_on = false;
  }
  // wheel RPDO1 [controlword, target torque per-mille(, band min rpm, band max rpm)]
  const cia402::Target wt = safe ? cia402::Target::quick_stop
                                 : sp.wheel_enable ? cia402::Target::enabled : cia402::Target::disabled;
  const std::uint16_t wcw = wheel_drv_.step(wheel_.statusword, wt);
  const bool torque_allowed = !safe && sp.wheel_enable && wheel_.state == cia402::State::operation_enabled;
  const auto traw = torque_allowed ? encode(sp.wheel_torque_Nm, wheel_torque_scale_) : 0;
  Frame w = make_frame(cob::rpdo(1, cfg_.wheel.node), {0, 0, 0, 0});
  put_u16(w.data, wcw);
  put_u16(w.data + 2, static_cast<std::uint16_t>(static_cast<std::int16_t>(traw)));
  if (cfg_.wheel.speed_band_object != 0) {
    // The supervisor's band every SYNC, also in the safe state (it holds a wheel going to lock).
    last_band_ = encode_speed_band(sp.wheel_speed_min_rpm, sp.wheel_speed_max_rpm);
    put_band(w);
  }
  push(w);
  // roller RPDO2 (VACON PDO6 Rx, 0x300+n) [controlword, VL target rpm]
  const cia402::Target rt = sp.roller_enable || safe ? cia402::Target::enabled : cia402::Target::disabled;
  const std::uint16_t rcw = roller_drv_.step(roller_.statusword, rt);
  const auto vraw = encode(sp.roller_enable ? sp.roller_motor_rpm : 0.0, roller_speed_scale_);
  Frame r = make_frame(cob::rpdo(2, cfg_.roller.node), {0, 0, 0, 0});
  put_u16(r.data, rcw);
  put_u16(r.data + 2, static_cast<std::uint16_t>(static_cast<std::int16_t>(vraw)));
  push(r);
  // spray valve RPDO1 [outputs: bit 0 = valve open]
  push(make_frame(cob::rpdo(1, cfg_.spray_node), {static_cast<std::uint8_t>(sp.spray_on ? 1 : 0)}));
  push(sync_frame());
  ++cycles_;
}

void Master::put_band(Frame& w) const {
  w.len = 8;
  put_u16(w.data + 4, static_cast<std::uint16_t>(last_band_.min_rpm));
  put_u16(w.data + 6, static_cast<std::uint16_t>(last_band_.max_rpm));
}

void Master::send_safe_state() {
  if (phase_ != Phase::running) return;
  const bool op = wheel_.state == cia402::State::operation_enabled || wheel_.state == cia402::State::quick_stop_active;
  Frame w = make_frame(cob::rpdo(1, cfg_.wheel.node), {0, 0, 0, 0});
  put_u16(w.data, op ? cia402::cw::quick_stop : cia402::cw::shutdown);
  if (cfg_.wheel.speed_band_object != 0) put_band(w);  // the mapped length; the last band
  push(w);
  Frame r = make_frame(cob::rpdo(2, cfg_.roller.node), {0, 0, 0, 0});
  put_u16(r.data, roller_drv_.last_controlword());  // keep its state; target 0 rpm: it ramps down
  push(r);
  push(make_frame(cob::rpdo(1, cfg_.spray_node), {0}));
  push(sync_frame());
}

std::string describe_fault(const FaultInfo& f, const RigLinkConfig& cfg) {
  if (f.kind == LinkFault::none) return "";
  const char* name = f.node == cfg.wheel.node ? "wheel" : f.node == cfg.roller.node ? "roller"
                     : f.node == cfg.spray_node ? "spray" : "bus";
  const std::string who = f.node == 0 ? std::string("bus") : std::string(name) + " (node " + std::to_string(f.node) + ")";
  switch (f.kind) {
    case LinkFault::tpdo_timeout: return who + ": no TPDO for " + std::to_string(cfg.feedback_timeout_periods) + " periods";
    case LinkFault::heartbeat_timeout: return who + ": heartbeat timeout (" + std::to_string(cfg.heartbeat_timeout_ms) + " ms)";
    case LinkFault::nmt_state: return who + ": left operational (NMT " + nmt_state_name(f.nmt) + ")";
    case LinkFault::emcy: {
      Emcy e;
      e.code = f.emcy_code;
      e.error_register = f.emcy_register;
      return who + ": EMCY " + e.describe();
    }
    case LinkFault::drive_fault: return who + ": statusword " + hex(f.statusword, 4) + " reports fault";
    case LinkFault::frozen_feedback:
      return who + ": feedback frozen (TPDO unchanged for " + std::to_string(cfg.frozen_feedback_periods) + " periods)";
    case LinkFault::bus_off: return "bus: bus-off";
    case LinkFault::link_lost: return "bus: link lost (the bus closed)";
    default: return who + ": " + link_fault_name(f.kind);
  }
}

std::string Master::fault_text() const {
  if (fault_.kind == LinkFault::config) return error_;
  return describe_fault(fault_, cfg_);
}

nlohmann::json Master::status(TimeNs now) const {
  using nlohmann::json;
  const auto age_ms = [&](const DriveFeedback& d) -> json {
    if (!d.seen) return nullptr;
    return static_cast<double>(now - d.rx_time) * 1e-6;
  };
  const auto node_json = [&](const char* name, std::uint8_t n) {
    json j = {{"name", name}, {"node", n}, {"nmt", nmt_state_name(hb_.state(n))}, {"heartbeat_timed_out", hb_.timed_out(n)}};
    return j;
  };
  json wheel = node_json("wheel", cfg_.wheel.node);
  wheel["cia402"] = cia402::state_name(wheel_.state);
  wheel["statusword"] = wheel_.statusword;
  wheel["tpdo_age_ms"] = age_ms(wheel_);
  wheel["rated_torque_Nm"] = wheel_rated_Nm_;
  if (!device_name_.empty()) wheel["device_name"] = device_name_;
  json roller = node_json("roller", cfg_.roller.node);
  roller["cia402"] = cia402::state_name(roller_.state);
  roller["statusword"] = roller_.statusword;
  roller["tpdo_age_ms"] = age_ms(roller_);
  roller["rated_torque_Nm"] = roller_rated_Nm_;
  json spray = node_json("spray", cfg_.spray_node);
  json out = {{"phase", phase_ == Phase::idle ? "idle" : phase_ == Phase::configuring ? "configuring"
                        : phase_ == Phase::running ? "running" : "failed"},
              {"bus_state", bus_state_name(bus_)},
              {"nodes", json::array({wheel, roller, spray})},
              {"cycles", cycles_},
              {"last_emcy", have_emcy_ ? json(last_emcy_.describe() + " from node " + std::to_string(last_emcy_.node)) : json(nullptr)},
              {"fault", faulted() ? json({{"reason", link_fault_name(fault_.kind)}, {"node", fault_.node}, {"text", fault_text()}})
                                  : json(nullptr)}};
  if (!error_.empty()) out["error"] = error_;
  return out;
}

}  // namespace matbench::can
