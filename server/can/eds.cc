#include "server/can/eds.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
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
    }
  }
  return od;
}

std::vector<EdsNeed> eds_needs(const std::string& profile) {
  if (profile == "cia402-cst")
    return {{0x1017, 0, 0x0006, true, "producer heartbeat time"}, {0x6060, 0, 0x0002, true, "modes of operation"},
            {0x1800, 2, 0x0005, true, "TPDO1 transmission type"}, {0x1400, 2, 0x0005, true, "RPDO1 transmission type"},
            {0x6076, 0, 0x0007, false, "motor rated torque"}, {0x1008, 0, 0x0009, false, "device name"},
            {0x6040, 0, 0x0006, true, "controlword (RPDO1)"}, {0x6071, 0, 0x0003, true, "target torque (RPDO1)"},
            {0x6041, 0, 0x0006, false, "statusword (TPDO1)"}, {0x6077, 0, 0x0003, false, "torque actual (TPDO1)"},
            {0x606C, 0, 0x0004, false, "velocity actual (TPDO1)"}};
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

void check_eds_file(const std::string& path, const std::string& profile, const std::string& who) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(who + ": EDS '" + path + "' is not a readable file");
  std::stringstream ss;
  ss << f.rdbuf();
  const auto problems = check_eds(parse_eds(ss.str()), eds_needs(profile));
  if (problems.empty()) return;
  std::string msg = who + ": EDS '" + path + "':";
  for (const auto& p : problems) msg += " " + p + ";";
  msg.pop_back();
  throw std::runtime_error(msg);
}

}  // namespace matbench::can
