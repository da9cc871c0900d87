#pragma once
// The CAN rig's configuration (`--rig-config FILE`, shown in GET /status): bus, bitrate, node
// ids, per-drive profile, rated values, gear ratios and radii, PDO scaling, feedback and
// heartbeat timeouts. Validated like sequences: ParamError whose field() is the JSON path
// ("wheel.node") and whose message names the value and the limit.
//
// {"bus": "unix:/tmp/matbench-can", "bitrate": 1000000, "period_s": 0.001,
//  "feedback_timeout_periods": 3, "frozen_feedback_periods": 50, "heartbeat_producer_ms": 20, "heartbeat_timeout_ms": 100,
//  "sdo_timeout_ms": 200,
//  "wheel":  {"node": 1, "profile": "cia402-cst", "rated_torque_Nm": 28.1, "rated_speed_rpm": 604.8,
//             "gear_ratio": 3.75, "radius_m": 0.125, "velocity_unit_rpm": 0.001, "max_motor_speed_rpm": 1146,
//             "speed_band_object": "", "eds": "wheel.eds", "pdo_mapping": "check"},
//  "roller": {"node": 2, "profile": "vacon-nxp-vl", "rated_torque_Nm": 28.5, "rated_speed_rpm": 595.5,
//             "gear_ratio": 7.3846, "radius_m": 0.25, "velocity_unit_rpm": 1, "tpdo_inhibit_100us": 0,
//             "pdo_mapping": "check"},
//  "spray":  {"node": 3, "pdo_mapping": "check"}}
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

namespace matbench::can {

//! [rpm] default wheel 0x6080 max motor speed: 120 rad/s x 60 / (2 pi) = 1145.9 rpm, rounded; the
//! drive's torque-mode speed limit, under the host's 130 rad/s overspeed trip (as
//! SafetyConfig::drive_speed_limit_rad_s on the simulated rig).
inline constexpr std::uint32_t kDefaultWheelMaxMotorSpeedRpm = 1146;
//! [rpm] largest accepted max_motor_speed_rpm (as rated_speed_rpm).
inline constexpr std::uint32_t kMaxMotorSpeedLimitRpm = 100000;
//! The emulated wheel drive's manufacturer-specific speed-band object (sub 1 min, sub 2 max motor
//! speed, INTEGER16 rpm), used when the configuration names none (docs/can.md "Speed band").
inline constexpr std::uint16_t kDefaultSpeedBandObject = 0x2080;

//! What start-up does with a node's PDO mappings (the `pdo_mapping` field of each node).
enum class PdoMapping : std::uint8_t {
  check,  //!< read every mapping the master uses back by SDO and compare (the default)
  write,  //!< write them by SDO (CiA 301: COB-ID bit 31 set, count 0, entries, count, bit 31 clear), then check
  off,    //!< neither: trust the drive (and its EDS, when named)
  store,  //!< write, then store them in the drive (0x1010:01 "save all" = "save"), then check
};
//! "check", "write", "off", "store".
const char* pdo_mapping_name(PdoMapping m);
//! The master writes the node's PDO mappings at start-up ("write", "store").
inline bool writes_pdos(PdoMapping m) { return m == PdoMapping::write || m == PdoMapping::store; }

struct DriveConfig {
  std::uint8_t node = 1;            //!< CANopen node id 1..127
  std::string profile;              //!< "cia402-cst" (wheel) or "vacon-nxp-vl" (roller)
  double rated_torque_Nm = 28.1;    //!< [N*m] motor rated torque (0x6076; per-mille base)
  double rated_speed_rpm = 604.8;   //!< [rpm] motor rated speed
  double gear_ratio = 3.75;         //!< [-] motor speed / wheel or roller speed
  double radius_m = 0.125;          //!< [m] wheel or roller radius
  double velocity_unit_rpm = 0.001; //!< [rpm] motor speed per count of the velocity objects
  int tpdo_inhibit_100us = 0;       //!< [100 us] TPDO inhibit time written at start-up (VACON: 1000 = 100 ms default)
  std::string eds;                  //!< optional EDS file (CiA 306) to check the objects against
  //! [rpm] wheel only: 0x6080 max motor speed written at start-up, the drive's torque-mode speed
  //! limit (statusword bit 11 while it limits); 0 = not written (the drive keeps its own).
  std::uint32_t max_motor_speed_rpm = 0;
  //! wheel only: manufacturer-specific object (0x2000..0x5FFF) whose sub 1 / sub 2 are the min /
  //! max motor speed (INTEGER16 rpm) of the supervisor's dynamic speed band, mapped into RPDO1
  //! bytes 4..7 after controlword and target torque and sent every SYNC; 0 = off (the default:
  //! RPDO1 keeps domain.md section 5's 4-byte layout and only 0x6080 limits the speed).
  std::uint16_t speed_band_object = 0;
  PdoMapping pdo_mapping = PdoMapping::check;  //!< start-up check / write of its PDO mappings
};

struct RigLinkConfig {
  std::string bus;                  //!< "unix:PATH" or a SocketCAN interface (informational here)
  int bitrate = 1'000'000;          //!< [bit/s] (for the bus-load figure; the interface owns it)
  double period_s = 0.001;          //!< [s] SYNC period = control period
  int feedback_timeout_periods = 3; //!< a TPDO missing this many periods in a row is a fault
  int frozen_feedback_periods = 50; //!< wheel TPDO bytes unchanged this long while enabled: frozen -> fault
  int heartbeat_producer_ms = 20;   //!< [ms] written to 0x1017 of every node
  int heartbeat_timeout_ms = 100;   //!< [ms] consumer timeout per node
  int sdo_timeout_ms = 200;         //!< [ms] per SDO request
  DriveConfig wheel{1, "cia402-cst", 28.1, 604.8, 3.75, 0.125, 0.001, 0, "", kDefaultWheelMaxMotorSpeedRpm};
  DriveConfig roller{2, "vacon-nxp-vl", 28.5, 595.5, 192.0 / 26.0, 0.25, 1.0, 0, "", 0};
  std::uint8_t spray_node = 3;      //!< CiA 401 digital-output node (RPDO1 byte 0 bit 0 = valve open)
  PdoMapping spray_pdo_mapping = PdoMapping::check;  //!< spray.pdo_mapping
};

//! Parses and validates (unknown keys are rejected, naming them). Throws ParamError.
RigLinkConfig parse_rig_link_config(const nlohmann::json& j);
//! Reads a JSON file (ParamError field "rig_config" when unreadable or not JSON).
RigLinkConfig load_rig_link_config(const std::string& path);
nlohmann::json to_json(const RigLinkConfig& c);

}  // namespace matbench::can
