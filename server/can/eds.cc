#include "server/can/eds.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>

namespace matbench::can {

namespace {
std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const auto b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}
bool parse_hex(const std::string& s, unsigned long& v) {
  if (s.empty()) return false;
  std::size_t used = 0;
  try {
    v = std::stoul(s, &used, 16);
  } catch (const std::exception&) {
    return false;
  }
  return used == s.size();
}
const char* type_name(std::uint16_t t) {
  switch (t) {
    case 0x0002: return "INTEGER8";
    case 0x0003: return "INTEGER16";
    case 0x0004: return "INTEGER32";
    case 0x0005: return "UNSIGNED8";
    case 0x0006: return "UNSIGNED16";
    case 0x0007: return "UNSIGNED32";
    case 0x0009: return "VISIBLE_STRING";
  }
  return "type";
}
}  // namespace

std::map<std::uint32_t, EdsObject> parse_eds(const std::string& text) {
  std::map<std::uint32_t, EdsObject> od;
  std::istringstream in(text);
  std::string line;
  bool in_object = false;
  std::uint32_t key = 0;
  while (std::getline(in, line)) {
    line = trim(line);
    if (line.empty() || line[0] == ';') continue;
    if (line.front() == '[' && line.back() == ']') {
      const std::string name = lower(line.substr(1, line.size() - 2));
      const auto subpos = name.find("sub");
      unsigned long idx = 0, sub = 0;
      in_object = false;
      if (subpos == std::string::npos) {
        if (name.size() == 4 && parse_hex(name, idx)) in_object = true;
      } else if (subpos == 4 && parse_hex(name.substr(0, 4), idx) && parse_hex(name.substr(7), sub) && sub <= 0xFF) {
        in_object = true;
      }
      if (in_object) {
        key = static_cast<std::uint32_t>(idx << 8 | sub);
        od[key];
      }
      continue;
    }
    if (!in_object) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string k = lower(trim(line.substr(0, eq))), v = trim(line.substr(eq + 1));
    if (k == "datatype") {
      unsigned long t = 0;
      std::string h = lower(v);
      if (h.rfind("0x", 0) == 0) h = h.substr(2);
      if (parse_hex(h, t)) od[key].data_type = static_cast<std::uint16_t>(t);
    } else if (k == "accesstype") {
      od[key].access = lower(v);
    } else if (k == "pdomapping") {
      od[key].pdo_mapping = v == "1";
    } else if (k == "defaultvalue") {
      od[key].default_value = v;
    }
  }
  return od;
}

std::vector<EdsNeed> eds_needs(const std::string& profile, bool max_motor_speed, std::uint16_t speed_band_object) {
  if (profile == "cia402-cst") {
    std::vector<EdsNeed> needs{{0x1017, 0, 0x0006, true, "producer heartbeat time"}, {0x6060, 0, 0x0002, true, "modes of operation"},
            {0x1800, 2, 0x0005, true, "TPDO1 transmission type"}, {0x1400, 2, 0x0005, true, "RPDO1 transmission type"},
            {0x6076, 0, 0x0007, false, "motor rated torque"}, {0x1008, 0, 0x0009, false, "device name"},
            {0x6040, 0, 0x0006, true, "controlword (RPDO1)"}, {0x6071, 0, 0x0003, true, "target torque (RPDO1)"},
            {0x6041, 0, 0x0006, false, "statusword (TPDO1)"}, {0x6077, 0, 0x0003, false, "torque actual (TPDO1)"},
            {0x606C, 0, 0x0004, false, "velocity actual (TPDO1)"}};
    if (max_motor_speed)
      needs.push_back({0x6080, 0, 0x0007, true, "max motor speed (wheel.max_motor_speed_rpm; 0 = not written)"});
    if (speed_band_object != 0) {
      needs.push_back({speed_band_object, 1, 0x0003, true, "speed band min motor speed (RPDO1; wheel.speed_band_object)"});
      needs.push_back({speed_band_object, 2, 0x0003, true, "speed band max motor speed (RPDO1; wheel.speed_band_object)"});
    }
    return needs;
  }
  return {{0x1017, 0, 0x0006, true, "producer heartbeat time"}, {0x6060, 0, 0x0002, true, "modes of operation"},
          {0x1801, 2, 0x0005, true, "TPDO2 transmission type"}, {0x1801, 3, 0x0006, true, "TPDO2 inhibit time"},
          {0x1401, 2, 0x0005, true, "RPDO2 transmission type"}, {0x6076, 0, 0x0007, false, "motor rated torque"},
          {0x6040, 0, 0x0006, true, "controlword (RPDO2)"}, {0x6042, 0, 0x0003, true, "vl target velocity (RPDO2)"},
          {0x6041, 0, 0x0006, false, "statusword (TPDO2)"}, {0x6044, 0, 0x0003, false, "vl velocity actual (TPDO2)"}};
}

std::vector<std::string> check_eds(const std::map<std::uint32_t, EdsObject>& od, const std::vector<EdsNeed>& needs) {
  std::vector<std::string> problems;
  for (const auto& n : needs) {
    char id[32];
    std::snprintf(id, sizeof id, "0x%04X:%02X", n.index, n.sub);
    const std::string head = std::string(id) + " " + n.what + ": ";
    const auto it = od.find(static_cast<std::uint32_t>(n.index) << 8 | n.sub);
    if (it == od.end()) {
      problems.push_back(head + "missing");
      continue;
    }
    const EdsObject& o = it->second;
    if (o.data_type != n.data_type) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "DataType 0x%04X, the master uses 0x%04X %s", o.data_type, n.data_type,
                    type_name(n.data_type));
      problems.push_back(head + buf);
    }
    const bool can_read = o.access == "ro" || o.access == "rw" || o.access == "rwr" || o.access == "rww" ||
                          o.access == "const";
    const bool can_write = o.access == "rw" || o.access == "wo" || o.access == "rwr" || o.access == "rww";
    if (n.write && !can_write) problems.push_back(head + "AccessType " + o.access + ", the master writes it");
    if (!n.write && !can_read) problems.push_back(head + "AccessType " + o.access + ", the master reads it");
  }
  return problems;
}

std::vector<PdoLayout> pdo_layouts(const std::string& profile, std::uint16_t speed_band_object) {
  if (profile == "cia402-cst") {
    std::vector<PdoLayout> out{
        {"RPDO1", 0x1600, {{0x6040, 0, 16, "controlword"}, {0x6071, 0, 16, "target torque"}}},
        {"TPDO1", 0x1A00,
         {{0x6041, 0, 16, "statusword"}, {0x6077, 0, 16, "torque actual"}, {0x606C, 0, 32, "velocity actual"}}}};
    if (speed_band_object != 0) {
      out[0].entries.push_back({speed_band_object, 1, 16, "speed band min motor speed"});
      out[0].entries.push_back({speed_band_object, 2, 16, "speed band max motor speed"});
    }
    return out;
  }
  if (profile == "cia401-do") return {{"RPDO1", 0x1600, {{0x6200, 1, 8, "write outputs 1..8"}}}};
  return {{"RPDO2", 0x1601, {{0x6040, 0, 16, "controlword"}, {0x6042, 0, 16, "vl target velocity"}}},
          {"TPDO2", 0x1A01, {{0x6041, 0, 16, "statusword"}, {0x6044, 0, 16, "vl velocity actual"}}}};
}

namespace {
//! DefaultValue as a number: 0x hex, else decimal; nullopt for anything else ($NODEID+...).
std::optional<std::uint64_t> default_number(const std::string& v) {
  std::string t = lower(trim(v));
  if (t.empty()) return std::nullopt;
  const bool hex = t.rfind("0x", 0) == 0;
  if (hex) t = t.substr(2);
  if (t.empty()) return std::nullopt;
  std::size_t used = 0;
  try {
    const std::uint64_t n = std::stoull(t, &used, hex ? 16 : 10);
    if (used == t.size()) return n;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

std::string hex32(std::uint64_t v) {
  char b[24];
  std::snprintf(b, sizeof b, "0x%08llX", static_cast<unsigned long long>(v));
  return b;
}

std::string object_id(std::uint16_t index, std::uint8_t sub) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%04X:%02X", index, sub);
  return b;
}

//! The mapping parameter's problems: count (sub 0) and each entry's DefaultValue.
void check_mapping_parameter(const std::map<std::uint32_t, EdsObject>& od, const PdoLayout& p, bool reads_back,
                             std::vector<std::string>& problems) {
  const auto at = [&](std::uint8_t sub) { return od.find(static_cast<std::uint32_t>(p.map_index) << 8 | sub); };
  const auto comm = static_cast<std::uint16_t>(p.map_index - 0x200);
  const auto cob = od.find(static_cast<std::uint32_t>(comm) << 8 | 1);
  if (reads_back && cob != od.end() && cob->second.access == "wo")
    problems.push_back(object_id(comm, 1) + " " + p.name + " COB-ID: AccessType wo, the master reads it back");
  std::string expected;
  for (const auto& e : p.entries) expected += (expected.empty() ? "" : ", ") + hex32(e.entry());
  const std::string head = object_id(p.map_index, 0).substr(0, 6) + " " + p.name + " mapping";
  const auto count = at(0);
  if (count == od.end()) {
    problems.push_back(head + ": missing (the master " + (p.name[0] == 'R' ? "encodes " : "decodes ") + expected + ")");
    return;
  }
  const auto n = default_number(count->second.default_value);
  if (n != p.entries.size())
    problems.push_back(object_id(p.map_index, 0) + " " + p.name + " mapping count: DefaultValue " +
                       (count->second.default_value.empty() ? std::string("none") : count->second.default_value) +
                       ", the master uses " + std::to_string(p.entries.size()) + " entries (" + expected + ")");
  for (std::size_t i = 0; i < p.entries.size(); ++i) {
    const PdoEntry& e = p.entries[i];
    const auto sub = static_cast<std::uint8_t>(i + 1);
    const std::string id = object_id(p.map_index, sub) + " " + p.name + " mapping entry " + std::to_string(i + 1);
    const std::string want = hex32(e.entry()) + " (" + object_id(e.index, e.sub) + ", " + std::to_string(e.bits) + " bits)";
    const auto it = at(sub);
    if (it == od.end()) {
      problems.push_back(id + ": missing, the master " + (p.name[0] == 'R' ? "encodes " : "decodes ") + want);
      continue;
    }
    const auto v = default_number(it->second.default_value);
    if (v != e.entry())
      problems.push_back(id + ": DefaultValue " +
                         (it->second.default_value.empty() ? std::string("none") : it->second.default_value) +
                         ", the master " + (p.name[0] == 'R' ? "encodes " : "decodes ") + want);
  }
}
bool writable(const std::string& access) {
  return access == "rw" || access == "wo" || access == "rwr" || access == "rww";
}

//! The master writes the mapping (pdo_mapping "write"): the COB-ID (communication parameter sub
//! 1), the count and the entries must be there and writable; their DefaultValues do not matter.
void check_mapping_writable(const std::map<std::uint32_t, EdsObject>& od, const PdoLayout& p,
                            std::vector<std::string>& problems) {
  const auto comm = static_cast<std::uint16_t>(p.map_index - 0x200);
  // The count and the entries are read back after the write ("check"), so write-only will not do.
  const auto need = [&](std::uint16_t index, std::uint8_t sub, const std::string& what, bool read_back) {
    const auto it = od.find(static_cast<std::uint32_t>(index) << 8 | sub);
    const std::string head = object_id(index, sub) + " " + p.name + " " + what + ": ";
    const std::string does = read_back ? "the master writes it and reads it back" : "the master writes it";
    if (it == od.end())
      problems.push_back(head + "missing, " + does + " (pdo_mapping \"write\")");
    else if (!writable(it->second.access) || (read_back && it->second.access == "wo"))
      problems.push_back(head + "AccessType " + it->second.access + ", " + does + " (pdo_mapping \"write\")");
  };
  need(comm, 1, "COB-ID", false);
  // The COB-ID is read before it is written (its bit 30 kept) and read back after.
  const auto cob = od.find(static_cast<std::uint32_t>(comm) << 8 | 1);
  if (cob != od.end() && cob->second.access == "wo")
    problems.push_back(object_id(comm, 1) + " " + p.name +
                       " COB-ID: AccessType wo, the master reads it before and after writing it (pdo_mapping \"write\")");
  need(p.map_index, 0, "mapping count", true);
  for (std::size_t i = 1; i <= p.entries.size(); ++i)
    need(p.map_index, static_cast<std::uint8_t>(i), "mapping entry " + std::to_string(i), true);
}
}  // namespace

std::vector<std::string> check_pdo_mapping(const std::map<std::uint32_t, EdsObject>& od,
                                           const std::vector<PdoLayout>& pdos, bool writes_mapping, bool reads_back) {
  std::vector<std::string> problems;
  for (const auto& p : pdos) {
    unsigned bits = 0;
    for (const auto& e : p.entries) {
      bits += e.bits;
      const auto it = od.find(static_cast<std::uint32_t>(e.index) << 8 | e.sub);
      if (it == od.end()) continue;  // check_eds names it
      if (!it->second.pdo_mapping)
        problems.push_back(object_id(e.index, e.sub) + " " + e.what + " (" + p.name +
                           "): not PDO-mappable (PDOMapping=0), the master maps it into " + p.name);
    }
    if (bits > 64) problems.push_back(std::string(p.name) + ": " + std::to_string(bits) + " bits mapped, a CAN frame has 64");
    if (writes_mapping)
      check_mapping_writable(od, p, problems);
    else
      check_mapping_parameter(od, p, reads_back, problems);
  }
  return problems;
}

void check_eds_file(const std::string& path, const std::string& profile, const std::string& who, bool max_motor_speed,
                    std::uint16_t speed_band_object, bool writes_mapping, bool reads_back) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(who + ": EDS '" + path + "' is not a readable file");
  std::stringstream ss;
  ss << f.rdbuf();
  const auto od = parse_eds(ss.str());
  auto problems = check_eds(od, eds_needs(profile, max_motor_speed, speed_band_object));
  for (auto& p : check_pdo_mapping(od, pdo_layouts(profile, speed_band_object), writes_mapping, reads_back)) problems.push_back(std::move(p));
  if (problems.empty()) return;
  std::string msg = who + ": EDS '" + path + "':";
  for (const auto& p : problems) msg += " " + p + ";";
  msg.pop_back();
  throw std::runtime_error(msg);
}

}  // namespace matbench::can
