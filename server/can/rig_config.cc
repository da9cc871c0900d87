#include "server/can/rig_config.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "control/params.h"

namespace matbench::can {

using nlohmann::json;
using matbench::ParamError;
using matbench::format_number;

namespace {

double number(const json& j, const std::string& key, const std::string& path, double def, double lo, double hi) {
  if (!j.contains(key)) return def;
  const json& v = j.at(key);
  const std::string field = path + key;
  if (!v.is_number()) throw ParamError(field, field + " must be a number, got " + v.dump());
  const double x = v.get<double>();
  if (!std::isfinite(x)) throw ParamError(field, field + " = " + v.dump() + " is not a finite number");
  if (x < lo) throw ParamError(field, field + " = " + format_number(x) + " is below the minimum " + format_number(lo));
  if (x > hi) throw ParamError(field, field + " = " + format_number(x) + " is above the maximum " + format_number(hi));
  return x;
}

int integer(const json& j, const std::string& key, const std::string& path, int def, int lo, int hi) {
  const double x = number(j, key, path, def, lo, hi);
  if (x != std::floor(x)) throw ParamError(path + key, path + key + " = " + format_number(x) + " must be an integer");
  return static_cast<int>(x);
}

std::string text(const json& j, const std::string& key, const std::string& path, const std::string& def) {
  if (!j.contains(key)) return def;
  if (!j.at(key).is_string()) throw ParamError(path + key, path + key + " must be a string, got " + j.at(key).dump());
  return j.at(key).get<std::string>();
}

//! A manufacturer-specific object index written "0x2080" (0x2000..0x5FFF), or "" for none (0).
std::uint16_t object_index(const json& j, const std::string& key, const std::string& path, std::uint16_t def) {
  if (!j.contains(key)) return def;
  const std::string field = path + key;
  const std::string hint = " (sub 1 min, sub 2 max motor speed, INTEGER16 rpm), or \"\" for none";
  const json& v = j.at(key);
  if (!v.is_string())
    throw ParamError(field, field + " must be a string naming an object index such as \"0x2080\"" + hint + ", got " + v.dump());
  const std::string s = v.get<std::string>();
  if (s.empty()) return 0;
  bool hex = s.size() == 6 && (s.rfind("0x", 0) == 0 || s.rfind("0X", 0) == 0);
  for (std::size_t i = 2; hex && i < s.size(); ++i) hex = std::isxdigit(static_cast<unsigned char>(s[i])) != 0;
  if (!hex)
    throw ParamError(field, field + " = '" + s + "' must be an object index of 4 hex digits such as \"0x2080\"" + hint);
  const auto index = static_cast<std::uint16_t>(std::stoul(s.substr(2), nullptr, 16));
  if (index < 0x2000 || index > 0x5FFF)
    throw ParamError(field, field + " = '" + s + "' must be a manufacturer-specific index 0x2000..0x5FFF" + hint);
  return index;
}

//! "check" | "write" | "store" | "off" (PdoMapping).
PdoMapping pdo_mapping(const json& j, const std::string& path, PdoMapping def) {
  const std::string field = path + "pdo_mapping";
  const std::string allowed = "'check' (read the PDO mappings back and compare), 'write' (write them, then check), "
                              "'store' (write them, store them in the drive (0x1010:01 save all), then check) or "
                              "'off' (neither)";
  if (!j.contains("pdo_mapping")) return def;
  const json& v = j.at("pdo_mapping");
  if (!v.is_string()) throw ParamError(field, field + " must be one of " + allowed + ", got " + v.dump());
  const std::string s = v.get<std::string>();
  for (PdoMapping m : {PdoMapping::check, PdoMapping::write, PdoMapping::off, PdoMapping::store})
    if (s == pdo_mapping_name(m)) return m;
  throw ParamError(field, field + " = '" + s + "' must be one of " + allowed);
}

std::string index_text(std::uint16_t index) {
  if (index == 0) return "";
  char b[8];
  std::snprintf(b, sizeof b, "0x%04X", index);
  return b;
}

void only_keys(const json& j, const std::string& path, std::initializer_list<const char*> keys) {
  if (!j.is_object()) throw ParamError(path.empty() ? "rig_config" : path.substr(0, path.size() - 1),
                                       (path.empty() ? std::string("rig configuration") : path.substr(0, path.size() - 1)) +
                                           " must be an object");
  for (const auto& [k, v] : j.items()) {
    bool known = false;
    for (const char* x : keys) known |= k == x;
    if (!known) throw ParamError(path + k, path + k + " is not a known key");
  }
}

DriveConfig drive(const json& j, const std::string& path, DriveConfig d, const char* profile) {
  const bool wheel = std::string(profile) == "cia402-cst";
  if (wheel)
    only_keys(j, path, {"node", "profile", "rated_torque_Nm", "rated_speed_rpm", "gear_ratio", "radius_m",
                        "velocity_unit_rpm", "tpdo_inhibit_100us", "eds", "max_motor_speed_rpm", "speed_band_object",
                        "pdo_mapping"});
  else
    only_keys(j, path, {"node", "profile", "rated_torque_Nm", "rated_speed_rpm", "gear_ratio", "radius_m",
                        "velocity_unit_rpm", "tpdo_inhibit_100us", "eds", "pdo_mapping"});
  d.node = static_cast<std::uint8_t>(integer(j, "node", path, d.node, 1, 127));
  d.profile = text(j, "profile", path, d.profile);
  if (d.profile != profile)
    throw ParamError(path + "profile", path + "profile = '" + d.profile + "': this drive supports only '" + profile + "'");
  d.rated_torque_Nm = number(j, "rated_torque_Nm", path, d.rated_torque_Nm, 0.1, 10000);
  d.rated_speed_rpm = number(j, "rated_speed_rpm", path, d.rated_speed_rpm, 1, 100000);
  d.gear_ratio = number(j, "gear_ratio", path, d.gear_ratio, 0.01, 1000);
  d.radius_m = number(j, "radius_m", path, d.radius_m, 0.001, 10);
  d.velocity_unit_rpm = number(j, "velocity_unit_rpm", path, d.velocity_unit_rpm, 1e-6, 100);
  d.tpdo_inhibit_100us = integer(j, "tpdo_inhibit_100us", path, d.tpdo_inhibit_100us, 0, 65535);
  d.eds = text(j, "eds", path, d.eds);
  d.pdo_mapping = pdo_mapping(j, path, d.pdo_mapping);
  if (wheel)
    d.max_motor_speed_rpm = static_cast<std::uint32_t>(integer(j, "max_motor_speed_rpm", path,
                                                               static_cast<int>(d.max_motor_speed_rpm), 0,
                                                               static_cast<int>(kMaxMotorSpeedLimitRpm)));
  if (wheel) d.speed_band_object = object_index(j, "speed_band_object", path, d.speed_band_object);
  return d;
}

}  // namespace

const char* pdo_mapping_name(PdoMapping m) {
  switch (m) {
    case PdoMapping::check: return "check";
    case PdoMapping::write: return "write";
    case PdoMapping::off: return "off";
    case PdoMapping::store: return "store";
  }
  return "check";
}

RigLinkConfig parse_rig_link_config(const json& j) {
  RigLinkConfig c;
  only_keys(j, "", {"bus", "bitrate", "period_s", "feedback_timeout_periods", "frozen_feedback_periods", "heartbeat_producer_ms",
                    "heartbeat_timeout_ms", "sdo_timeout_ms", "wheel", "roller", "spray"});
  c.bus = text(j, "bus", "", c.bus);
  c.bitrate = integer(j, "bitrate", "", c.bitrate, 10'000, 1'000'000);
  c.period_s = number(j, "period_s", "", c.period_s, 1e-4, 0.1);
  c.feedback_timeout_periods = integer(j, "feedback_timeout_periods", "", c.feedback_timeout_periods, 1, 1000);
  c.frozen_feedback_periods = integer(j, "frozen_feedback_periods", "", c.frozen_feedback_periods, 2, 100000);
  c.heartbeat_producer_ms = integer(j, "heartbeat_producer_ms", "", c.heartbeat_producer_ms, 1, 65535);
  c.heartbeat_timeout_ms = integer(j, "heartbeat_timeout_ms", "", c.heartbeat_timeout_ms, 1, 65535);
  c.sdo_timeout_ms = integer(j, "sdo_timeout_ms", "", c.sdo_timeout_ms, 1, 60000);
  if (c.heartbeat_timeout_ms <= c.heartbeat_producer_ms)
    throw ParamError("heartbeat_timeout_ms", "heartbeat_timeout_ms = " + std::to_string(c.heartbeat_timeout_ms) +
                                                 " must exceed heartbeat_producer_ms = " +
                                                 std::to_string(c.heartbeat_producer_ms));
  if (j.contains("wheel")) c.wheel = drive(j.at("wheel"), "wheel.", c.wheel, "cia402-cst");
  if (j.contains("roller")) c.roller = drive(j.at("roller"), "roller.", c.roller, "vacon-nxp-vl");
  if (j.contains("spray")) {
    only_keys(j.at("spray"), "spray.", {"node", "pdo_mapping"});
    c.spray_node = static_cast<std::uint8_t>(integer(j.at("spray"), "node", "spray.", c.spray_node, 1, 127));
    c.spray_pdo_mapping = pdo_mapping(j.at("spray"), "spray.", c.spray_pdo_mapping);
  }
  if (c.wheel.node == c.roller.node || c.wheel.node == c.spray_node || c.roller.node == c.spray_node)
    throw ParamError("roller.node", "node ids must differ: wheel " + std::to_string(c.wheel.node) + ", roller " +
                                        std::to_string(c.roller.node) + ", spray " + std::to_string(c.spray_node));
  return c;
}

RigLinkConfig load_rig_link_config(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw ParamError("rig_config", "rig configuration '" + path + "' is not a readable file");
  json j;
  try {
    j = json::parse(f);
  } catch (const json::parse_error& e) {
    throw ParamError("rig_config", "rig configuration '" + path + "': " + e.what());
  }
  return parse_rig_link_config(j);
}

json to_json(const RigLinkConfig& c) {
  auto drive_json = [](const DriveConfig& d) {
    json j = {{"node", d.node}, {"profile", d.profile}, {"rated_torque_Nm", d.rated_torque_Nm},
              {"rated_speed_rpm", d.rated_speed_rpm}, {"gear_ratio", d.gear_ratio}, {"radius_m", d.radius_m},
              {"velocity_unit_rpm", d.velocity_unit_rpm}, {"tpdo_inhibit_100us", d.tpdo_inhibit_100us}};
    if (!d.eds.empty()) j["eds"] = d.eds;
    j["pdo_mapping"] = pdo_mapping_name(d.pdo_mapping);
    return j;
  };
  json wheel = drive_json(c.wheel);
  wheel["max_motor_speed_rpm"] = c.wheel.max_motor_speed_rpm;
  wheel["speed_band_object"] = index_text(c.wheel.speed_band_object);
  return {{"bus", c.bus}, {"bitrate", c.bitrate}, {"period_s", c.period_s},
          {"feedback_timeout_periods", c.feedback_timeout_periods},
          {"frozen_feedback_periods", c.frozen_feedback_periods}, {"heartbeat_producer_ms", c.heartbeat_producer_ms},
          {"heartbeat_timeout_ms", c.heartbeat_timeout_ms}, {"sdo_timeout_ms", c.sdo_timeout_ms},
          {"wheel", wheel}, {"roller", drive_json(c.roller)}, {"spray", {{"node", c.spray_node}, {"pdo_mapping", pdo_mapping_name(c.spray_pdo_mapping)}}}};
}

}  // namespace matbench::can
