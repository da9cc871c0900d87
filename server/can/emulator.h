#pragma once
// The rig emulator's CANopen side, I/O-free: three emulated nodes in front of the simulated
// rig (plant::RollerRig), frames and time in, frames out.
//   wheel  (node 1): CiA 402 drive in CST: RPDO1 [controlword, target torque per-mille of
//                    0x6076], TPDO1 [statusword, torque actual, velocity actual INT32];
//                    0x6080 max motor speed [rpm] (0 = none) is the plant's speed band
//                    +-0x6080 (RigInputs::wheel_speed_min/max_rad_s), and statusword bit 11
//                    (internal limit active) is set while it holds the torque; the
//                    manufacturer-specific speed band (wheel.speed_band_object, else 0x2080)
//                    sub 1 / sub 2 min / max motor speed INTEGER16 rpm, narrows it further: an
//                    8-byte RPDO1 carries them in bytes 4..7 each SYNC; with the default
//                    2-entry mapping (4 bytes) the band is the full INT16 range (only 0x6080
//                    limits), and a 4-byte RPDO1 against the band's 4 entries is not processed
//   roller (node 2): VACON-like CiA 402 VL: RPDO2 0x300+n [controlword, VL target rpm],
//                    TPDO2 0x280+n [statusword, VL actual rpm]; ramps to 0 when its ramp bits
//                    (controlword bits 4..6) are not all set or it is not enabled
//   spray  (node 3): CiA 401 digital outputs: RPDO1 byte 0 bit 0 = valve open
// Each has its NMT state machine (boot-up heartbeat, then pre-operational), a heartbeat
// producer (0x1017), an SDO server over its object dictionary (CiA 301 abort codes), PDOs on
// SYNC (only when operational) and an EMCY on a fault. On SYNC k every drive sends its TPDO of
// the feedback sampled at SYNC k, then takes the RPDO received before SYNC k as its set-point,
// and the plant advances one period: a command sent with SYNC k acts after it, so the master
// reads its effect in the TPDO of SYNC k+1, received in its cycle k+2.
// PDO mapping (CiA 301): every PDO has its communication parameter (0x1400.. / 0x1800.., sub 1
// COB-ID with bit 31 = PDO off) and mapping parameter (0x1600.. / 0x1A00.., sub 0 count, subs
// 1..8 entries index << 16 | sub << 8 | bits), readable and writable in the CiA 301 sequence:
// entries and count only while the PDO is off (COB-ID bit 31) and in pre-operational, entries
// only while the count is 0 (else abort 0x08000022, the present device state), an entry the node
// cannot map 0x06040041, a count whose entries do not fit 8 bytes 0x06040042, the COB-ID only
// with its own CAN-ID or the one it holds, and bits 0..29 only while the PDO is invalid (else
// 0x06090030, as CANopenNode). The wheel's RPDO1 maps any of controlword, target torque and
// the speed band's sub 1 / sub 2 in any order and decodes what its mapping says (the default: the
// layout of its configuration, with or without the band); every other PDO implements one layout
// (eds.h pdo_layouts) and is off (neither sent nor taken) while its mapping is another one.
// An RPDO with fewer data bytes than its mapping is not processed (CiA 301) and the node sends
// EMCY 0x8210 "PDO not processed due to length error" (register 0x11) once, then EMCY 0x0000 on
// the first RPDO long enough again; a longer one is processed (the bytes past the mapping unused).
// Store (CiA 301 0x1010:01 = "save", 0x65766173; sub 1 reads 1: saves on command): each node's
// communication parameters (heartbeat 0x1017, PDO COB-IDs, transmission types, inhibit times and
// mappings) are kept as the ones it boots with; NMT reset node / reset communication restores
// them (the boot values until a store), so an unstored mapping is lost at a reset.
// Fault injection: drop or delay a node's TPDOs, freeze the wheel's feedback, a drive fault
// with EMCY, heartbeat stop, bus-off.
#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "plant/rig.h"
#include "server/can/canopen.h"
#include "server/can/cia402.h"
#include "server/can/rig_config.h"

namespace matbench::can {

//! A node's PDO mapping parameter (0x1600.. / 0x1A00..) and what it holds.
struct SavedMapping {
  std::uint8_t node = 0;
  std::uint16_t map_index = 0;
  std::vector<std::uint32_t> entries;  //!< CiA 301 entries, index << 16 | sub << 8 | bits
};

//! A node's PDO COB-ID (communication parameter 0x1400.. / 0x1800.. sub 1) and what it holds.
struct SavedCobId {
  std::uint8_t node = 0;
  std::uint16_t comm_index = 0;
  std::uint32_t cob_id = 0;
};

struct EmulatorConfig {
  RigLinkConfig link;
  plant::RigConfig rig;                //!< the simulated rig (normal force, curves set by the caller)
  std::uint64_t seed = 1;
  //! Test hook: mappings held at boot instead of the layouts the nodes implement by default, as a
  //! drive whose saved mapping differs from its EDS (e.g. the wheel's RPDO1 with the band's
  //! entries swapped, or 2 entries where the master wants 4). Unknown node or index: invalid_argument.
  std::vector<SavedMapping> saved_mappings;
  //! Test hook: mapping parameters a node lacks (a drive with static PDOs; SDO abort 0x06020000),
  //! as SavedMapping without entries.
  std::vector<SavedMapping> absent_mappings;
  //! Test hook: COB-IDs (communication parameter sub 1, 0x1400.. / 0x1800..) held at boot instead
  //! of the default (RPDO 0x200 / 0x300 + node, TPDO 0x40000180 / 0x40000280 + node: bit 30 set,
  //! no remote request), e.g. a PDO left invalid (bit 31) or on another CAN-ID. A PDO whose COB-ID
  //! is invalid or not its own CAN-ID (11-bit) is off. Unknown node or index: invalid_argument.
  std::vector<SavedCobId> saved_cob_ids;
  //! Test hook: what 0x1010:01 (store parameters, save all) reads: 1 = saves on command (the
  //! default), 0 = does not (a write of the signature aborts 0x08000020), -1 = no 0x1010.
  std::int64_t store_capability = 1;
};

//! `matbench emulate` flags for the test hooks above, nodes named as in `link` (wheel, roller,
//! spray) or by id, indices and values hex (0x..) or decimal; std::invalid_argument naming the text:
//!   --saved-mapping NODE:INDEX=ENTRY[,ENTRY...]  "wheel:0x1600=0x60710010,0x60400010" (or
//!                                                "wheel:0x1600=" for a count of 0)
//!   --absent-mapping NODE:INDEX                  "wheel:0x1A00"
//!   --saved-cob-id NODE:INDEX=COBID              "roller:0x1801=0x80000282"
//! Whether the node has that parameter is checked when the Emulator is built (invalid_argument).
SavedMapping parse_saved_mapping(const std::string& text, const RigLinkConfig& link);
SavedMapping parse_absent_mapping(const std::string& text, const RigLinkConfig& link);
SavedCobId parse_saved_cob_id(const std::string& text, const RigLinkConfig& link);

//! What to inject, per node (node id as in the rig configuration).
struct Injection {
  enum class Kind { drop_tpdo, delay_tpdo, freeze_feedback, drive_fault, heartbeat_stop, bus_off, clear };
  Kind kind = Kind::clear;
  std::uint8_t node = 0;         //!< 0 = every node / the bus
  int periods = 0;               //!< delay in SYNC periods (delay_tpdo)
  std::uint16_t emcy_code = 0x2310;  //!< drive_fault: EMCY code sent
};
//! "drop-tpdo:1", "delay-tpdo:2:5", "freeze:1", "fault:1[:0x2310]", "heartbeat-stop:3", "bus-off"
//! -> Injection; throws std::invalid_argument naming the text.
Injection parse_injection(const std::string& text);

class Emulator {
 public:
  explicit Emulator(const EmulatorConfig& cfg);
  Emulator(const Emulator&) = delete;  // the SDO servers' validate hooks hold `this`
  Emulator& operator=(const Emulator&) = delete;

  //! Boot-up: every node sends its boot-up heartbeat and enters pre-operational.
  void boot(TimeNs now);
  void on_frame(const Frame& f, TimeNs now);
  //! Heartbeats due at `now`.
  void on_time(TimeNs now);
  bool pop_tx(Frame& f);
  TimeNs next_deadline() const;

  void inject(const Injection& inj);

  plant::RollerRig& plant() { return rig_; }
  std::uint64_t syncs() const { return syncs_; }
  //! Set-points in force (for tests): wheel torque [N*m], roller motor rpm, spray.
  double wheel_torque_cmd() const { return in_.wheel_torque_cmd_Nm; }
  bool spray_on() const { return in_.spray_on; }
  cia402::State wheel_state() const { return wheel_.state; }
  //! [rpm] the wheel's 0x6080 max motor speed (what the master wrote; 0 = no limit).
  std::uint32_t wheel_max_motor_speed_rpm() const;
  //! [rpm] the wheel's speed-band object, sub 1 (min) and sub 2 (max) motor speed.
  std::int16_t wheel_speed_band_min_rpm() const;
  std::int16_t wheel_speed_band_max_rpm() const;
  //! [rad/s] the plant's speed band in force (motor side): 0x6080 and the speed-band object.
  double wheel_speed_min_rad_s() const { return in_.wheel_speed_min_rad_s; }
  double wheel_speed_max_rad_s() const { return in_.wheel_speed_max_rad_s; }
  //! The wheel's 0x6041 statusword object as an SDO upload would read it.
  std::int64_t wheel_statusword_object() const;
  cia402::State roller_state() const { return roller_.state; }
  //! The entries `node`'s mapping parameter `map_index` holds (sub 1..count); empty when none.
  std::vector<std::uint32_t> mapping(std::uint8_t node, std::uint16_t map_index) const;
  canopen::NmtState nmt(std::uint8_t node) const;
  nlohmann::json status() const;

 private:
  struct Node {
    std::uint8_t id = 0;
    std::string name;
    canopen::NmtState nmt = canopen::NmtState::boot;
    canopen::SdoServer sdo{0};
    TimeNs next_hb = 0;
    bool hb_stopped = false;
    bool drop_tpdo = false;
    int delay_periods = 0;
    std::deque<Frame> delayed;
    // drives
    cia402::State state = cia402::State::switch_on_disabled;
    std::uint16_t cw = 0, prev_cw = 0;
    std::int16_t target = 0;     //!< latched RPDO value (torque per-mille or VL rpm)
    bool rpdo_new = false;
    std::uint16_t cw_latched = 0;
    std::int16_t target_latched = 0;
    bool band_new = false;       //!< wheel: the RPDO carried the speed band (8 bytes)
    std::int16_t band_min_latched = 0, band_max_latched = 0;
    bool frozen = false;
    std::array<std::uint8_t, 8> frozen_bytes{};
    bool pdo_length_error = false;  //!< the last RPDO was shorter than its mapping (EMCY 0x8210 sent)
    //! The communication parameters it boots with (0x1017, each PDO's sub 1..3 and mapping sub
    //! 0..8): those of its configuration and the saved_* hooks, replaced by a 0x1010:01 store;
    //! restored by NMT reset node / reset communication.
    std::vector<std::pair<canopen::OdEntry*, std::int64_t>> stored;
  };
  //! A PDO of a node: communication and mapping parameter, COB-ID, the layout it implements and
  //! (the wheel's RPDO1 only) the entries it maps in any order.
  struct Pdo {
    Node* node;
    std::uint16_t comm, map;
    std::uint32_t cob;
    std::vector<std::uint32_t> layout;
    std::vector<std::uint32_t> mappable;  // empty: exactly `layout`
  };
  enum PdoId : std::size_t { kWheelRpdo1, kWheelTpdo1, kRollerRpdo2, kRollerTpdo2, kSprayRpdo1 };
  void setup_od();
  void setup_pdos();
  void add_pdo(Node& n, std::uint16_t comm, std::uint32_t cob, std::vector<std::uint32_t> layout,
               std::vector<std::uint32_t> mappable, std::int64_t inhibit, std::int64_t inhibit_max);
  //! 0 or the abort code refusing a write of `v` to a PDO parameter of `n` (SdoServer::validate).
  std::uint32_t check_pdo_write(Node& n, const canopen::OdEntry& e, std::int64_t v);
  std::uint32_t check_pdo_count(const Pdo& p, std::int64_t count);
  static bool can_map(const Pdo& p, std::uint8_t sub, std::int64_t entry);
  //! The PDO is on: COB-ID valid, a count > 0 and (a fixed one) the layout it implements.
  bool active(const Pdo& p) const;
  //! The PDO of `node` whose communication or mapping parameter is `index`; nullptr when none.
  const Pdo* pdo_at(std::uint8_t node, std::uint16_t index) const;
  //! Throws invalid_argument "<hook>: node N has no PDO <kind> parameter 0xIIII<tail>".
  [[noreturn]] static void no_parameter(const char* hook, std::uint8_t node, const char* kind, std::uint16_t index,
                                        const char* tail = "");
  //! The data bytes the PDO's mapping holds (its entries' bits / 8, rounded up).
  std::size_t mapped_bytes(const Pdo& p) const;
  //! An RPDO of `len` bytes for `p`: true to process it; false (shorter than its mapping, CiA
  //! 301: not processed) after an EMCY 0x8210 on the first of a run of them; the first one long
  //! enough again sends EMCY 0x0000 (error reset). 0x1001 carries bit 4 (communication) meanwhile.
  bool rpdo_length_ok(const Pdo& p, std::uint8_t len);
  void take_wheel_rpdo1(const Frame& f);
  Node* node_by_id(std::uint8_t id);
  void on_sync(TimeNs now);
  void send_tpdo(Node& n, const Frame& f);
  std::uint16_t wheel_statusword() const;
  void set_wheel_speed_limit();
  void nmt_command(Node& n, std::uint8_t cs, TimeNs now);
  //! The current values of n's communication parameters (Node::stored).
  std::vector<std::pair<canopen::OdEntry*, std::int64_t>> comm_parameters(Node& n);
  std::uint16_t hb_ms(Node& n);

  EmulatorConfig cfg_;
  plant::RollerRig rig_;
  plant::RigInputs in_;
  plant::RigSensors sensors_;
  Node wheel_, roller_, spray_;
  std::uint16_t band_index_ = kDefaultSpeedBandObject;  //!< the wheel's speed-band object
  std::vector<Pdo> pdos_;                                //!< indexed by PdoId
  bool bus_off_ = false;
  std::uint64_t syncs_ = 0;
  std::vector<Frame> tx_;
  std::size_t tx_pos_ = 0;
};

}  // namespace matbench::can
