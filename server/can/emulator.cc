#include "server/can/emulator.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include "server/can/eds.h"

namespace matbench::can {

using namespace canopen;

Injection parse_injection(const std::string& text) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const auto colon = text.find(':', start);
    parts.push_back(text.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  auto num = [&](std::size_t i, long lo, long hi) -> long {
    if (i >= parts.size()) throw std::invalid_argument("fault injection '" + text + "': missing field " + std::to_string(i));
    std::size_t used = 0;
    long v = 0;
    try {
      v = std::stol(parts[i], &used, 0);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != parts[i].size() || v < lo || v > hi)
      throw std::invalid_argument("fault injection '" + text + "': '" + parts[i] + "' must be an integer in [" +
                                  std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return v;
  };
  Injection inj;
  const std::string& k = parts[0];
  if (k == "drop-tpdo") {
    inj.kind = Injection::Kind::drop_tpdo;
    inj.node = static_cast<std::uint8_t>(num(1, 1, 127));
  } else if (k == "delay-tpdo") {
    inj.kind = Injection::Kind::delay_tpdo;
    inj.node = static_cast<std::uint8_t>(num(1, 1, 127));
    inj.periods = static_cast<int>(num(2, 0, 10000));
  } else if (k == "freeze") {
    inj.kind = Injection::Kind::freeze_feedback;
    inj.node = static_cast<std::uint8_t>(num(1, 1, 127));
  } else if (k == "fault") {
    inj.kind = Injection::Kind::drive_fault;
    inj.node = static_cast<std::uint8_t>(num(1, 1, 127));
    if (parts.size() > 2) inj.emcy_code = static_cast<std::uint16_t>(num(2, 1, 0xFFFF));
  } else if (k == "heartbeat-stop") {
    inj.kind = Injection::Kind::heartbeat_stop;
    inj.node = static_cast<std::uint8_t>(num(1, 1, 127));
  } else if (k == "bus-off") {
    inj.kind = Injection::Kind::bus_off;
  } else if (k == "clear") {
    inj.kind = Injection::Kind::clear;
  } else {
    throw std::invalid_argument("fault injection '" + text +
                                "': expected drop-tpdo:N, delay-tpdo:N:PERIODS, freeze:N, fault:N[:CODE], "
                                "heartbeat-stop:N, bus-off or clear");
  }
  return inj;
}

namespace {
//! "NODE:INDEX[=VALUE]" -> node id, index, value text (npos when there is no '=').
struct HookText {
  std::uint8_t node = 0;
  std::uint16_t index = 0;
  bool has_value = false;
  std::string value;
};
std::uint32_t parse_u32(const std::string& v, const std::string& what) {
  std::size_t used = 0;
  unsigned long long n = 0;
  try {
    // Hex after "0x", decimal otherwise (a leading 0 is no octal here), no sign, no blanks.
    const bool hex = v.size() > 2 && v[0] == '0' && (v[1] == 'x' || v[1] == 'X');
    const std::string digits = hex ? v.substr(2) : v;
    if (!digits.empty() && std::isxdigit(static_cast<unsigned char>(digits[0])))
      n = std::stoull(digits, &used, hex ? 16 : 10);
    if (hex) used += 2;
  } catch (const std::exception&) {
    used = 0;
  }
  if (v.empty() || used != v.size() || n > 0xFFFFFFFFull)
    throw std::invalid_argument(what + ": '" + v + "' is not an unsigned 32-bit integer (hex 0x.. or decimal)");
  return static_cast<std::uint32_t>(n);
}
HookText parse_hook(const std::string& text, const RigLinkConfig& link, const char* kind, bool value, const char* form) {
  const std::string what = std::string(kind) + " '" + text + "'";
  const auto colon = text.find(':');
  const auto eq = text.find('=');
  if (colon == std::string::npos || (value && (eq == std::string::npos || eq < colon)) || (!value && eq != std::string::npos))
    throw std::invalid_argument(what + ": expected " + form);
  HookText h;
  const std::string node = text.substr(0, colon);
  if (node == "wheel") h.node = link.wheel.node;
  else if (node == "roller") h.node = link.roller.node;
  else if (node == "spray") h.node = link.spray_node;
  else {
    const std::uint32_t n = node.empty() || !std::isdigit(static_cast<unsigned char>(node[0])) ? 0 : parse_u32(node, what);
    if (n != link.wheel.node && n != link.roller.node && n != link.spray_node)
      throw std::invalid_argument(what + ": node '" + node + "' is none of wheel (" + std::to_string(link.wheel.node) +
                                  "), roller (" + std::to_string(link.roller.node) + ") or spray (" +
                                  std::to_string(link.spray_node) + ")");
    h.node = static_cast<std::uint8_t>(n);
  }
  const std::string index = text.substr(colon + 1, value ? eq - colon - 1 : std::string::npos);
  const std::uint32_t i = parse_u32(index, what);
  if (i > 0xFFFF) throw std::invalid_argument(what + ": index '" + index + "' is not a 16-bit object index");
  h.index = static_cast<std::uint16_t>(i);
  if (value) {
    h.has_value = true;
    h.value = text.substr(eq + 1);
  }
  return h;
}
}  // namespace

SavedMapping parse_saved_mapping(const std::string& text, const RigLinkConfig& link) {
  const HookText h = parse_hook(text, link, "saved mapping", true, "NODE:INDEX=ENTRY[,ENTRY...], e.g. wheel:0x1600=0x60710010,0x60400010");
  SavedMapping m{h.node, h.index, {}};
  for (std::size_t start = 0; !h.value.empty();) {  // "" = no entries (a count of 0)
    const auto comma = h.value.find(',', start);
    m.entries.push_back(parse_u32(h.value.substr(start, comma == std::string::npos ? std::string::npos : comma - start),
                                  "saved mapping '" + text + "'"));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return m;
}

SavedMapping parse_absent_mapping(const std::string& text, const RigLinkConfig& link) {
  const HookText h = parse_hook(text, link, "absent mapping", false, "NODE:INDEX, e.g. wheel:0x1A00");
  return {h.node, h.index, {}};
}

SavedCobId parse_saved_cob_id(const std::string& text, const RigLinkConfig& link) {
  const HookText h = parse_hook(text, link, "saved COB-ID", true, "NODE:INDEX=COBID, e.g. roller:0x1801=0x80000282");
  return {h.node, h.index, parse_u32(h.value, "saved COB-ID '" + text + "'")};
}

Emulator::Emulator(const EmulatorConfig& cfg) : cfg_(cfg), rig_(cfg.rig, cfg.seed) {
  if (cfg.link.wheel.speed_band_object != 0) band_index_ = cfg.link.wheel.speed_band_object;
  wheel_.id = cfg.link.wheel.node;
  wheel_.name = "wheel";
  roller_.id = cfg.link.roller.node;
  roller_.name = "roller";
  spray_.id = cfg.link.spray_node;
  spray_.name = "spray";
  setup_od();
  for (Node* n : {&wheel_, &roller_, &spray_}) n->stored = comm_parameters(*n);  // what it boots with
  sensors_ = rig_.sample(cfg.link.period_s);
}

void Emulator::setup_od() {
  auto common = [](Node& n, std::uint32_t device_type, const std::string& name) {
    n.sdo = SdoServer(n.id);
    n.sdo.add({0x1000, 0, 4, true, false, false, 0, 0xFFFFFFFF, device_type, ""});
    n.sdo.add({0x1001, 0, 1, true, false, false, 0, 255, 0, ""});
    n.sdo.add({0x1008, 0, 0, true, false, false, 0, 0, 0, name});
    n.sdo.add({0x1017, 0, 2, true, true, false, 0, 65535, 0, ""});
  };
  const auto store = [this](Node& n) {
    if (cfg_.store_capability < 0) return;
    n.sdo.add({0x1010, 0, 1, true, false, false, 0, 255, 1, ""});
    n.sdo.add({0x1010, 1, 4, true, true, false, 0, 0xFFFFFFFF, cfg_.store_capability, ""});
  };
  const auto mnm = [](double nm) { return static_cast<std::int64_t>(std::llround(nm * 1000)); };
  common(wheel_, 0x00020192, "matbench emulated wheel drive (CiA 402 CST)");
  store(wheel_);
  wheel_.sdo.add({0x6040, 0, 2, true, true, false, 0, 0xFFFF, 0, ""});
  wheel_.sdo.add({0x6041, 0, 2, true, false, false, 0, 0xFFFF, 0x40, ""});
  wheel_.sdo.add({0x6060, 0, 1, true, true, true, 1, 10, 0, ""});  // modes 1..10; the master wants 10 (CST)
  wheel_.sdo.add({0x6061, 0, 1, true, false, true, -128, 127, 0, ""});
  wheel_.sdo.add({0x6071, 0, 2, true, true, true, -1000, 1000, 0, ""});
  wheel_.sdo.add({0x6076, 0, 4, true, false, false, 0, 0xFFFFFFFF, mnm(cfg_.rig.T_rated_W), ""});
  wheel_.sdo.add({0x6077, 0, 2, true, false, true, -32768, 32767, 0, ""});
  wheel_.sdo.add({0x606C, 0, 4, true, false, true, INT32_MIN, INT32_MAX, 0, ""});
  wheel_.sdo.add({0x6080, 0, 4, true, true, false, 0, 0xFFFFFFFF, 0, ""});  // max motor speed [rpm], 0 = no limit
  // Manufacturer-specific speed band [rpm of the motor], PDO-mappable into RPDO1 bytes 4..7;
  // the full INTEGER16 range until a master sets it (then only 0x6080 limits).
  wheel_.sdo.add({band_index_, 0, 1, true, false, false, 0, 255, 2, ""});
  wheel_.sdo.add({band_index_, 1, 2, true, true, true, INT16_MIN, INT16_MAX, INT16_MIN, ""});
  wheel_.sdo.add({band_index_, 2, 2, true, true, true, INT16_MIN, INT16_MAX, INT16_MAX, ""});

  common(roller_, 0x00010192, "VACON NXP OPT-C6 (emulated, CiA 402 VL)");
  store(roller_);
  roller_.sdo.add({0x6040, 0, 2, true, true, false, 0, 0xFFFF, 0, ""});
  roller_.sdo.add({0x6041, 0, 2, true, false, false, 0, 0xFFFF, 0x40, ""});
  roller_.sdo.add({0x6060, 0, 1, true, true, true, 2, 2, 0, ""});  // VL only
  roller_.sdo.add({0x6042, 0, 2, true, true, true, -32768, 32767, 0, ""});
  roller_.sdo.add({0x6044, 0, 2, true, false, true, -32768, 32767, 0, ""});
  roller_.sdo.add({0x6076, 0, 4, true, false, false, 0, 0xFFFFFFFF, mnm(cfg_.rig.T_rated_R), ""});

  common(spray_, 0x000F0191, "matbench emulated spray valve (CiA 401)");
  store(spray_);
  spray_.sdo.add({0x6200, 0, 1, true, false, false, 0, 255, 1, ""});
  spray_.sdo.add({0x6200, 1, 1, true, true, false, 0, 255, 0, ""});
  setup_pdos();
}

namespace {
std::vector<std::uint32_t> entries_of(const PdoLayout& p) {
  std::vector<std::uint32_t> out;
  for (const auto& e : p.entries) out.push_back(e.entry());
  return out;
}
}  // namespace

void Emulator::setup_pdos() {
  pdos_.clear();
  pdos_.reserve(5);
  const auto wheel = pdo_layouts("cia402-cst", cfg_.link.wheel.speed_band_object);
  const std::uint32_t band = static_cast<std::uint32_t>(band_index_) << 16;
  add_pdo(wheel_, 0x1400, cob::rpdo(1, wheel_.id), entries_of(wheel[0]),
          {0x60400010, 0x60710010, band | 0x0110, band | 0x0210}, 0, 65535);
  add_pdo(wheel_, 0x1800, cob::tpdo(1, wheel_.id), entries_of(wheel[1]), {}, 0, 65535);
  const auto roller = pdo_layouts("vacon-nxp-vl");
  add_pdo(roller_, 0x1401, cob::rpdo(2, roller_.id), entries_of(roller[0]), {}, 0, 65535);
  // VACON's TPDOs default to event-driven (255) with a 100 ms inhibit time (1000 x 100 us).
  add_pdo(roller_, 0x1801, cob::tpdo(2, roller_.id), entries_of(roller[1]), {}, 1000, 10000);
  add_pdo(spray_, 0x1400, cob::rpdo(1, spray_.id), entries_of(pdo_layouts("cia401-do")[0]), {}, 0, 65535);
  for (Node* n : {&wheel_, &roller_, &spray_})
    n->sdo.validate = [this, n](const OdEntry& e, std::int64_t v) { return check_pdo_write(*n, e, v); };
  for (const SavedMapping& m : cfg_.absent_mappings) {
    const Pdo* p = pdo_at(m.node, m.map_index);
    if (!p || p->map != m.map_index) no_parameter("absent mapping", m.node, "mapping", m.map_index);
  }
  for (const SavedMapping& m : cfg_.saved_mappings) {
    const Pdo* p = pdo_at(m.node, m.map_index);
    OdEntry* count = p && p->map == m.map_index ? p->node->sdo.find(p->map, 0) : nullptr;  // none: absent
    if (!count || m.entries.size() > 8) no_parameter("saved mapping", m.node, "mapping", m.map_index, " of up to 8 entries");
    count->value = static_cast<std::int64_t>(m.entries.size());
    for (std::uint8_t i = 1; i <= 8; ++i) p->node->sdo.find(p->map, i)->value = i <= m.entries.size() ? m.entries[i - 1] : 0;
  }
  for (const SavedCobId& c : cfg_.saved_cob_ids) {
    const Pdo* p = pdo_at(c.node, c.comm_index);
    if (!p || p->comm != c.comm_index) no_parameter("saved COB-ID", c.node, "communication", c.comm_index);
    p->node->sdo.find(p->comm, 1)->value = c.cob_id;
  }
}

const Emulator::Pdo* Emulator::pdo_at(std::uint8_t node, std::uint16_t index) const {
  for (const Pdo& p : pdos_)
    if (p.node->id == node && (p.comm == index || p.map == index)) return &p;
  return nullptr;
}

void Emulator::no_parameter(const char* hook, std::uint8_t node, const char* kind, std::uint16_t index, const char* tail) {
  char b[128];
  std::snprintf(b, sizeof b, "%s: node %u has no PDO %s parameter 0x%04X%s", hook, static_cast<unsigned>(node), kind,
                static_cast<unsigned>(index), tail);
  throw std::invalid_argument(b);
}

void Emulator::add_pdo(Node& n, std::uint16_t comm, std::uint32_t cob, std::vector<std::uint32_t> layout,
                       std::vector<std::uint32_t> mappable, std::int64_t inhibit, std::int64_t inhibit_max) {
  const auto map = static_cast<std::uint16_t>(comm + 0x200);
  // COB-ID, bit 31 = PDO off; a TPDO's with bit 30 set (no remote request), as drives default it.
  const std::int64_t cob_default = comm >= 0x1800 ? (cob | 0x40000000u) : cob;
  n.sdo.add({comm, 1, 4, true, true, false, 0, 0xFFFFFFFF, cob_default, ""});
  n.sdo.add({comm, 2, 1, true, true, false, 0, 255, 255, ""});              // transmission type
  n.sdo.add({comm, 3, 2, true, true, false, 0, inhibit_max, inhibit, ""});  // inhibit time [100 us]
  bool absent = false;
  for (const SavedMapping& m : cfg_.absent_mappings) absent |= m.node == n.id && m.map_index == map;
  if (!absent) {
    n.sdo.add({map, 0, 1, true, true, false, 0, 64, static_cast<std::int64_t>(layout.size()), ""});
    for (std::uint8_t i = 1; i <= 8; ++i)
      n.sdo.add({map, i, 4, true, true, false, 0, 0xFFFFFFFF, i <= layout.size() ? layout[i - 1] : 0, ""});
  }
  pdos_.push_back({&n, comm, map, cob, std::move(layout), std::move(mappable)});
}

bool Emulator::can_map(const Pdo& p, std::uint8_t sub, std::int64_t entry) {
  if (!p.mappable.empty()) return std::find(p.mappable.begin(), p.mappable.end(), entry) != p.mappable.end();
  return sub >= 1 && sub <= p.layout.size() && entry == p.layout[sub - 1];
}

std::uint32_t Emulator::check_pdo_count(const Pdo& p, std::int64_t count) {
  if (count > 8) return 0x06040042;  // 8 entries of at least 8 bits fill a frame
  if (p.mappable.empty() && static_cast<std::size_t>(count) != p.layout.size()) return 0x06040043;
  unsigned bits = 0;
  for (std::uint8_t i = 1; i <= count; ++i) {
    const std::int64_t e = p.node->sdo.find(p.map, i)->value;
    if (!can_map(p, i, e)) return abort::not_mappable;
    bits += static_cast<unsigned>(e & 0xFF);
  }
  return bits > 64 ? 0x06040042 : 0;
}

std::uint32_t Emulator::check_pdo_write(Node& n, const OdEntry& e, std::int64_t v) {
  // Store parameters: only the signature "save", and only when the node saves on command.
  if (e.index == 0x1010 && e.sub == 1) return v == kStoreSignature && (cfg_.store_capability & 1) ? 0 : 0x08000020;
  for (const Pdo& p : pdos_) {
    if (p.node != &n) continue;
    if (e.index == p.comm && e.sub == 1) {
      // CiA 301: bits 0..29 change only while the PDO is invalid (bit 31 set); this drive takes
      // its own CAN-ID, or the one it holds made invalid as it is.
      const std::int64_t cur = e.value;
      if (!(cur & 0x80000000) && ((v ^ cur) & 0x3FFFFFFF)) return abort::out_of_range;
      return (v & 0x3FFFFFFF) == p.cob || (v & 0x3FFFFFFF) == (cur & 0x3FFFFFFF) ? 0 : abort::out_of_range;
    }
    if (e.index != p.map) continue;
    // CiA 301: the mapping changes only with the PDO off (COB-ID bit 31) and, here, in pre-operational.
    if (n.nmt == NmtState::operational || !(n.sdo.find(p.comm, 1)->value & 0x80000000)) return abort::device_state;
    if (e.sub == 0) return v == 0 ? 0 : check_pdo_count(p, v);
    if (n.sdo.find(p.map, 0)->value != 0) return abort::device_state;  // entries only while the count is 0
    return can_map(p, e.sub, v) ? 0 : abort::not_mappable;
  }
  return 0;
}

std::vector<std::pair<OdEntry*, std::int64_t>> Emulator::comm_parameters(Node& n) {
  std::vector<std::pair<OdEntry*, std::int64_t>> out;
  const auto add = [&](std::uint16_t index, std::uint8_t sub) {
    if (OdEntry* e = n.sdo.find(index, sub)) out.emplace_back(e, e->value);
  };
  add(0x1017, 0);
  for (const Pdo& p : pdos_) {
    if (p.node != &n) continue;
    for (std::uint8_t s = 1; s <= 3; ++s) add(p.comm, s);
    for (std::uint8_t s = 0; s <= 8; ++s) add(p.map, s);
  }
  return out;
}

bool Emulator::active(const Pdo& p) const {
  SdoServer& sdo = p.node->sdo;
  // Off while invalid (bit 31), and on a 29-bit (bit 29) or another CAN-ID, which this node
  // does not implement (it refuses to be written one; a saved one leaves the PDO off).
  const std::int64_t cob_id = sdo.find(p.comm, 1)->value;
  if ((cob_id & 0x80000000) || (cob_id & 0x3FFFFFFF) != p.cob) return false;
  const OdEntry* count = sdo.find(p.map, 0);
  if (!count) return true;  // no mapping parameter: a static PDO
  if (count->value == 0) return false;
  if (!p.mappable.empty()) return true;
  if (static_cast<std::size_t>(count->value) != p.layout.size()) return false;
  for (std::uint8_t i = 1; i <= count->value; ++i)
    if (sdo.find(p.map, i)->value != p.layout[i - 1]) return false;
  return true;
}

std::vector<std::uint32_t> Emulator::mapping(std::uint8_t node, std::uint16_t map_index) const {
  Node* n = const_cast<Emulator*>(this)->node_by_id(node);
  const OdEntry* count = n ? n->sdo.find(map_index, 0) : nullptr;
  std::vector<std::uint32_t> out;
  for (std::uint8_t i = 1; count && i <= count->value; ++i)
    out.push_back(static_cast<std::uint32_t>(n->sdo.find(map_index, i)->value));
  return out;
}

std::size_t Emulator::mapped_bytes(const Pdo& p) const {
  SdoServer& sdo = p.node->sdo;
  unsigned bits = 0;
  if (const OdEntry* count = sdo.find(p.map, 0))
    for (std::uint8_t i = 1; i <= count->value; ++i) bits += static_cast<unsigned>(sdo.find(p.map, i)->value & 0xFF);
  else  // no mapping parameter: the static layout
    for (std::uint32_t e : p.layout) bits += e & 0xFF;
  return (bits + 7) / 8;
}

bool Emulator::rpdo_length_ok(const Pdo& p, std::uint8_t len) {
  Node& n = *p.node;
  OdEntry* reg = n.sdo.find(0x1001, 0);
  if (len < mapped_bytes(p)) {
    if (!n.pdo_length_error) {
      n.pdo_length_error = true;
      reg->value |= 0x11;  // generic + communication error
      if (!bus_off_) tx_.push_back(emcy_frame(n.id, 0x8210, static_cast<std::uint8_t>(reg->value)));
    }
    return false;
  }
  if (n.pdo_length_error) {
    n.pdo_length_error = false;
    reg->value &= ~std::int64_t{0x11};
    if (!bus_off_) tx_.push_back(emcy_frame(n.id, 0x0000, static_cast<std::uint8_t>(reg->value)));
  }
  return true;
}

void Emulator::take_wheel_rpdo1(const Frame& f) {
  // What the mapping says, entry by entry (all of them 16 bits; the frame holds them all,
  // rpdo_length_ok); a band bound not mapped is its side's limit, so a band left from a run
  // that sent one does not linger into one whose mapping has no band.
  const Pdo& p = pdos_[kWheelRpdo1];
  const OdEntry* count = wheel_.sdo.find(p.map, 0);
  const std::uint32_t band = static_cast<std::uint32_t>(band_index_) << 16;
  wheel_.band_min_latched = INT16_MIN;
  wheel_.band_max_latched = INT16_MAX;
  const std::size_t n = count ? static_cast<std::size_t>(count->value) : p.layout.size();
  unsigned byte = 0;
  for (std::uint8_t i = 1; i <= n; ++i) {
    const auto e = count ? static_cast<std::uint32_t>(wheel_.sdo.find(p.map, i)->value) : p.layout[i - 1];
    if (byte + 2 > f.len) break;
    const std::int16_t v = get_i16(f.data + byte);
    if (e == 0x60400010) wheel_.cw_latched = static_cast<std::uint16_t>(v);
    if (e == 0x60710010) wheel_.target_latched = v;
    if (e == (band | 0x0110)) wheel_.band_min_latched = v;
    if (e == (band | 0x0210)) wheel_.band_max_latched = v;
    byte += (e & 0xFF) / 8;
  }
  wheel_.rpdo_new = true;
  wheel_.band_new = true;
}

Emulator::Node* Emulator::node_by_id(std::uint8_t id) {
  if (id == wheel_.id) return &wheel_;
  if (id == roller_.id) return &roller_;
  if (id == spray_.id) return &spray_;
  return nullptr;
}

NmtState Emulator::nmt(std::uint8_t node) const {
  if (node == wheel_.id) return wheel_.nmt;
  if (node == roller_.id) return roller_.nmt;
  if (node == spray_.id) return spray_.nmt;
  return NmtState::unknown;
}

std::uint16_t Emulator::hb_ms(Node& n) { return static_cast<std::uint16_t>(n.sdo.find(0x1017, 0)->value); }

void Emulator::boot(TimeNs now) {
  for (Node* n : {&wheel_, &roller_, &spray_}) {
    n->nmt = NmtState::boot;
    if (!bus_off_) tx_.push_back(heartbeat_frame(n->id, NmtState::boot));
    n->nmt = NmtState::preop;
    n->next_hb = now;
  }
}

void Emulator::nmt_command(Node& n, std::uint8_t cs, TimeNs now) {
  switch (cs) {
    case 0x01: n.nmt = NmtState::operational; break;
    case 0x02: n.nmt = NmtState::stopped; break;
    case 0x80: n.nmt = NmtState::preop; break;
    case 0x81:
    case 0x82:
      // Reset: the communication parameters it boots with (the stored ones); reset node also
      // resets the application (the power stage off).
      for (auto& [e, v] : n.stored) e->value = v;
      n.pdo_length_error = false;
      n.sdo.find(0x1001, 0)->value = 0;
      if (cs == 0x81 && n.state != cia402::State::fault) n.state = cia402::State::switch_on_disabled;
      n.nmt = NmtState::boot;
      if (!bus_off_) tx_.push_back(heartbeat_frame(n.id, NmtState::boot));
      n.nmt = NmtState::preop;
      break;
    default: return;
  }
  n.next_hb = now;
}

void Emulator::on_frame(const Frame& f, TimeNs now) {
  if (is_error_frame(f) || is_rtr(f) || is_eff(f)) return;
  const std::uint32_t id = frame_id(f);
  if (id == cob::kNmt && f.len >= 2) {
    for (Node* n : {&wheel_, &roller_, &spray_})
      if (f.data[1] == 0 || f.data[1] == n->id) nmt_command(*n, f.data[0], now);
    return;
  }
  if (id == cob::kSync) {
    on_sync(now);
    return;
  }
  for (Node* n : {&wheel_, &roller_, &spray_}) {
    if (id == cob::sdo_rx(n->id)) {
      if (n->nmt == NmtState::stopped) return;  // SDO is off in stopped
      Frame out;
      if (n->sdo.on_frame(f, out) && !bus_off_) tx_.push_back(out);
      if (OdEntry* s = n->sdo.find(0x1010, 1); s && s->value == kStoreSignature) {
        n->stored = comm_parameters(*n);  // saved: it boots with these from now on
        s->value = cfg_.store_capability;
      }
      return;
    }
  }
  // RPDOs, taken only when operational (CiA 301) and on (COB-ID valid, mapped), latched until
  // the next SYNC. The wheel's RPDO1 follows its mapping (take_wheel_rpdo1).
  // One shorter than its mapping is not processed (rpdo_length_ok: EMCY 0x8210).
  if (wheel_.nmt == NmtState::operational && id == cob::rpdo(1, wheel_.id) && active(pdos_[kWheelRpdo1])) {
    if (rpdo_length_ok(pdos_[kWheelRpdo1], f.len)) take_wheel_rpdo1(f);
  } else if (roller_.nmt == NmtState::operational && id == cob::rpdo(2, roller_.id) && active(pdos_[kRollerRpdo2])) {
    if (!rpdo_length_ok(pdos_[kRollerRpdo2], f.len)) return;
    roller_.cw_latched = get_u16(f.data);
    roller_.target_latched = get_i16(f.data + 2);
    roller_.rpdo_new = true;
  } else if (spray_.nmt == NmtState::operational && id == cob::rpdo(1, spray_.id) && active(pdos_[kSprayRpdo1])) {
    if (!rpdo_length_ok(pdos_[kSprayRpdo1], f.len)) return;
    spray_.sdo.find(0x6200, 1)->value = f.data[0];
  }
}

void Emulator::send_tpdo(Node& n, const Frame& f) {
  if (bus_off_ || n.drop_tpdo) return;
  if (n.delay_periods > 0) {
    n.delayed.push_back(f);
    while (static_cast<int>(n.delayed.size()) > n.delay_periods) {
      tx_.push_back(n.delayed.front());
      n.delayed.pop_front();
    }
    return;
  }
  tx_.push_back(f);
}

void Emulator::on_sync(TimeNs now) {
  (void)now;
  ++syncs_;
  const double dt = cfg_.link.period_s;
  // 1. TPDOs of the feedback sampled at this SYNC (only when operational).
  if (wheel_.nmt == NmtState::operational && active(pdos_[kWheelTpdo1])) {
    Frame t = make_frame(cob::tpdo(1, wheel_.id), {0, 0, 0, 0, 0, 0, 0, 0});
    put_u16(t.data, wheel_statusword());
    const Scale torque{cfg_.rig.T_rated_W / 1000.0, INT16_MIN, INT16_MAX};
    const Scale vel{cfg_.link.wheel.velocity_unit_rpm, INT32_MIN, INT32_MAX};
    put_u16(t.data + 2, static_cast<std::uint16_t>(static_cast<std::int16_t>(encode(sensors_.wheel_torque_est_Nm, torque))));
    put_u32(t.data + 4, static_cast<std::uint32_t>(static_cast<std::int32_t>(
                            encode(sensors_.wheel_speed_rad_s * 60.0 / (2 * M_PI), vel))));
    if (wheel_.frozen) std::copy(wheel_.frozen_bytes.begin() + 2, wheel_.frozen_bytes.end(), t.data + 2);
    else std::copy(t.data, t.data + 8, wheel_.frozen_bytes.begin());
    send_tpdo(wheel_, t);
  }
  if (roller_.nmt == NmtState::operational && active(pdos_[kRollerTpdo2])) {
    Frame t = make_frame(cob::tpdo(2, roller_.id), {0, 0, 0, 0});
    put_u16(t.data, cia402::statusword_for(roller_.state));
    const Scale vl{cfg_.link.roller.velocity_unit_rpm, INT16_MIN, INT16_MAX};
    put_u16(t.data + 2, static_cast<std::uint16_t>(static_cast<std::int16_t>(
                            encode(sensors_.roller_speed_rad_s * 60.0 / (2 * M_PI), vl))));
    if (roller_.frozen) std::copy(roller_.frozen_bytes.begin() + 2, roller_.frozen_bytes.begin() + 4, t.data + 2);
    else std::copy(t.data, t.data + 8, roller_.frozen_bytes.begin());
    send_tpdo(roller_, t);
  }
  // 2. The RPDOs received before this SYNC become the set-points.
  for (Node* n : {&wheel_, &roller_}) {
    if (n->nmt != NmtState::operational) {
      // Not operational: power stage off (a drive that leaves operational disables).
      if (n->state == cia402::State::operation_enabled || n->state == cia402::State::switched_on ||
          n->state == cia402::State::quick_stop_active)
        n->state = cia402::State::switch_on_disabled;
      continue;
    }
    if (n->rpdo_new) {
      n->prev_cw = n->cw;
      n->cw = n->cw_latched;
      n->target = n->target_latched;
      n->rpdo_new = false;
      if (n->band_new) {
        n->sdo.find(band_index_, 1)->value = n->band_min_latched;
        n->sdo.find(band_index_, 2)->value = n->band_max_latched;
        n->band_new = false;
      }
      if (n->state == cia402::State::quick_stop_active && (n->cw & 0x06) != 0x02) {
        n->state = cia402::next_state(n->state, n->cw, n->prev_cw);
      } else if (n->state == cia402::State::quick_stop_active) {
        n->state = cia402::State::switch_on_disabled;  // quick stop option 2: stopped, then disabled
      } else {
        n->state = cia402::next_state(n->state, n->cw, n->prev_cw);
      }
      n->sdo.find(0x6040, 0)->value = n->cw;
    }
    n->sdo.find(0x6041, 0)->value = n == &wheel_ ? wheel_statusword() : cia402::statusword_for(n->state);
  }
  const bool w_on = wheel_.state == cia402::State::operation_enabled;
  in_.wheel_enabled = w_on;
  in_.wheel_torque_cmd_Nm = w_on ? wheel_.target * cfg_.rig.T_rated_W / 1000.0 : 0.0;
  set_wheel_speed_limit();
  const bool r_on = roller_.state == cia402::State::operation_enabled;
  const bool ramp_bits = (roller_.cw & 0x70) == 0x70;
  // VL: enabled with the ramp bits follows the target; enabled without them, or quick stop,
  // ramps to zero on the drive's own ramp; disabled coasts.
  in_.roller_enabled = r_on || roller_.state == cia402::State::quick_stop_active;
  in_.roller_speed_rpm = r_on && ramp_bits ? roller_.target * cfg_.link.roller.velocity_unit_rpm / cfg_.rig.Rg_R : 0.0;
  in_.spray_on = spray_.nmt == NmtState::operational && (spray_.sdo.find(0x6200, 1)->value & 1);
  // 3. The plant advances one period; the sensors are read for the next SYNC.
  rig_.step(in_, dt);
  sensors_ = rig_.sample(dt);
  const Scale torque{cfg_.rig.T_rated_W / 1000.0, INT16_MIN, INT16_MAX};
  wheel_.sdo.find(0x6077, 0)->value = encode(sensors_.wheel_torque_est_Nm, torque);
  wheel_.sdo.find(0x606C, 0)->value = encode(sensors_.wheel_speed_rad_s * 60.0 / (2 * M_PI), {cfg_.link.wheel.velocity_unit_rpm, INT32_MIN, INT32_MAX});
  roller_.sdo.find(0x6044, 0)->value = encode(sensors_.roller_speed_rad_s * 60.0 / (2 * M_PI), {cfg_.link.roller.velocity_unit_rpm, INT16_MIN, INT16_MAX});
}

std::uint16_t Emulator::wheel_statusword() const {
  // Bit 11 (internal limit active) while the plant's speed band held the torque last period:
  // the state in the TPDO of this SYNC and the band's effect are of the same sample.
  const std::uint16_t limit = sensors_.speed_limit_active ? cia402::sw::internal_limit_active : 0;
  return static_cast<std::uint16_t>(cia402::statusword_for(wheel_.state) | limit);
}

std::uint32_t Emulator::wheel_max_motor_speed_rpm() const {
  return static_cast<std::uint32_t>(const_cast<Node&>(wheel_).sdo.find(0x6080, 0)->value);
}

std::int64_t Emulator::wheel_statusword_object() const { return const_cast<Node&>(wheel_).sdo.find(0x6041, 0)->value; }

std::int16_t Emulator::wheel_speed_band_min_rpm() const {
  return static_cast<std::int16_t>(const_cast<Node&>(wheel_).sdo.find(band_index_, 1)->value);
}
std::int16_t Emulator::wheel_speed_band_max_rpm() const {
  return static_cast<std::int16_t>(const_cast<Node&>(wheel_).sdo.find(band_index_, 2)->value);
}

void Emulator::set_wheel_speed_limit() {
  // The plant's torque-mode speed band, motor side: 0x6080 max motor speed [rpm] (0 = none) as
  // +-0x6080, within it the speed-band object's [min, max] (rpm; by default the full INT16 range).
  constexpr double kRpmToRadS = 2 * M_PI / 60.0;
  const auto rpm = static_cast<double>(wheel_.sdo.find(0x6080, 0)->value);
  const double v = rpm > 0 ? rpm * kRpmToRadS : std::numeric_limits<double>::infinity();
  const double lo = static_cast<double>(wheel_speed_band_min_rpm()) * kRpmToRadS;
  const double hi = static_cast<double>(wheel_speed_band_max_rpm()) * kRpmToRadS;
  in_.wheel_speed_max_rad_s = std::min(v, hi);
  in_.wheel_speed_min_rad_s = std::max(-v, lo);
}

void Emulator::on_time(TimeNs now) {
  if (bus_off_) return;
  for (Node* n : {&wheel_, &roller_, &spray_}) {
    const std::uint16_t ms = hb_ms(*n);
    if (ms == 0 || n->hb_stopped || now < n->next_hb) continue;
    tx_.push_back(heartbeat_frame(n->id, n->nmt));
    n->next_hb = now + static_cast<TimeNs>(ms) * kMs;
  }
}

TimeNs Emulator::next_deadline() const {
  TimeNs d = kNever;
  for (const Node* n : {&wheel_, &roller_, &spray_}) {
    const auto* e = const_cast<Node*>(n)->sdo.find(0x1017, 0);
    if (e->value > 0 && !n->hb_stopped) d = std::min(d, n->next_hb);
  }
  return d;
}

bool Emulator::pop_tx(Frame& f) {
  if (tx_pos_ >= tx_.size()) {
    tx_.clear();
    tx_pos_ = 0;
    return false;
  }
  f = tx_[tx_pos_++];
  return true;
}

void Emulator::inject(const Injection& inj) {
  Node* n = node_by_id(inj.node);
  switch (inj.kind) {
    case Injection::Kind::drop_tpdo:
      if (n) n->drop_tpdo = true;
      break;
    case Injection::Kind::delay_tpdo:
      if (n) n->delay_periods = inj.periods;
      break;
    case Injection::Kind::freeze_feedback:
      if (n) n->frozen = true;
      break;
    case Injection::Kind::drive_fault:
      if (n && n != &spray_) {
        n->state = cia402::State::fault;
        if (!bus_off_) tx_.push_back(emcy_frame(n->id, inj.emcy_code, 0x03));  // generic + current
      } else if (n) {
        if (!bus_off_) tx_.push_back(emcy_frame(n->id, inj.emcy_code, 0x01));
      }
      break;
    case Injection::Kind::heartbeat_stop:
      if (n) n->hb_stopped = true;
      break;
    case Injection::Kind::bus_off: {
      // What the master's controller reports when the bus fails; then the nodes fall silent.
      Frame e = make_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0});
      e.len = CAN_ERR_DLC;
      tx_.push_back(e);
      bus_off_ = true;
      break;
    }
    case Injection::Kind::clear:
      for (Node* x : {&wheel_, &roller_, &spray_}) {
        x->drop_tpdo = x->frozen = x->hb_stopped = false;
        x->delay_periods = 0;
        x->delayed.clear();
      }
      bus_off_ = false;
      break;
  }
}

nlohmann::json Emulator::status() const {
  nlohmann::json nodes = nlohmann::json::array();
  for (const Node* n : {&wheel_, &roller_, &spray_}) {
    nodes.push_back({{"name", n->name}, {"node", n->id}, {"nmt", nmt_state_name(n->nmt)},
                     {"cia402", n == &spray_ ? "" : cia402::state_name(n->state)}, {"drop_tpdo", n->drop_tpdo},
                     {"delay_periods", n->delay_periods}, {"frozen", n->frozen}, {"heartbeat_stopped", n->hb_stopped}});
  }
  return {{"syncs", syncs_}, {"bus_off", bus_off_}, {"nodes", nodes}, {"spray_on", in_.spray_on},
          {"wheel_speed_band_rpm", {wheel_speed_band_min_rpm(), wheel_speed_band_max_rpm()}}};
}

}  // namespace matbench::can
