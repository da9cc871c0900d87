#pragma once
// CANopen master of the rig, I/O-free (lely-core style): frames and time in, frames and the
// next deadline out. Two phases:
//  1. start-up configuration by SDO from the rig configuration (rig_config.h), node by node:
//       wheel  (cia402-cst):   0x1017 heartbeat, 0x6060 = 10 (CST), 0x6080 = max_motor_speed_rpm
//                              (the drive's torque-mode speed limit; not written when 0),
//                              0x1800:02 = 1 and 0x1400:02 = 1 (TPDO1/RPDO1 on SYNC), read 0x6076
//                              rated torque, read 0x1008 name
//       roller (vacon-nxp-vl): 0x1017, 0x6060 = 2 (VL), 0x1801:02 = 1, 0x1801:03 = inhibit time
//                              (VACON's 100 ms default lowered), 0x1401:02 = 1, read 0x6076
//       spray  (CiA 401):      0x1017
//     and per node, after its transmission types, its PDO mappings (`pdo_mapping`, rig_config.h):
//       "check" reads each mapping parameter the master uses (wheel 0x1600 RPDO1, 0x1A00 TPDO1;
//       roller 0x1601 RPDO2, 0x1A01 TPDO2; spray 0x1600 RPDO1): sub 0 (count) and every entry
//       (index << 16 | sub << 8 | bits), against the layout it encodes / decodes (eds.h
//       pdo_layouts), after the PDO's COB-ID (communication parameter sub 1: bit 31 clear = valid,
//       bit 29 clear = 11-bit, the CAN-ID the master listens / sends on; bit 30 either); "write"
//       first reads the COB-ID, then writes them (CiA 301: COB-ID bit 31 set, count 0, the
//       entries, count n, COB-ID bit 31 clear, both COB-IDs keeping the drive's bit 30), then
//       reads them back; "store" writes them all, reads 0x1010:01 (bit 0: the drive saves on
//       command), writes 0x1010:01 = 0x65766173 ("save": save all parameters), then reads them
//       all back; "off" does neither.
//     then NMT start; an SDO abort or timeout ends start-up naming the node, object and code, a
//     mapping that differs names the object:sub, the value read and the value the master needs.
//  2. cyclic: cycle() queues the RPDOs (wheel RPDO1 [controlword, target torque per-mille], with
//     wheel.speed_band_object set also [.., band min rpm, band max rpm] (INTEGER16, 8 bytes),
//     roller RPDO2 0x300+n [controlword, VL target rpm], spray RPDO1 [outputs]) and then SYNC;
//     the TPDOs that answer SYNC k are read in cycle k+1 (the extra cycle of CAN delay, docs/can.md).
// Faults (sticky, first one kept): a TPDO missing feedback_timeout_periods periods in a row, a
// heartbeat timeout, a node leaving operational, an EMCY, a statusword fault bit, frozen wheel
// feedback, bus-off. After a fault cycle() sends only the safe state: wheel quick stop at zero
// torque, roller speed target zero (the drive ramps down).
#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "server/can/canopen.h"
#include "server/can/cia402.h"
#include "server/can/eds.h"
#include "server/can/rig_config.h"
#include "server/can/socketcan.h"

namespace matbench::can {

//! Set-points of one period, in engineering units at the motor shafts.
struct Setpoints {
  bool wheel_enable = false;
  double wheel_torque_Nm = 0;   //!< [N*m] wheel motor torque
  bool roller_enable = false;
  double roller_motor_rpm = 0;  //!< [rpm] roller motor speed
  bool spray_on = false;
  //! [rpm] the wheel drive's torque-mode speed band, motor side (core::Command::wheel_speed_min/
  //! max_rad_s); sent in RPDO1 only with wheel.speed_band_object. Infinite = that side open.
  double wheel_speed_min_rpm = -std::numeric_limits<double>::infinity();
  double wheel_speed_max_rpm = std::numeric_limits<double>::infinity();
};

//! The speed band as RPDO1 bytes 4..7 (wheel.speed_band_object sub 1 / sub 2, INTEGER16 rpm of
//! the motor). Each bound is rounded to the nearest rpm and saturated to [-32768, 32767], never
//! wrapped: an infinite bound (no band) saturates to its side's limit, a NaN one opens its side.
struct SpeedBandRaw {
  std::int16_t min_rpm = INT16_MIN;
  std::int16_t max_rpm = INT16_MAX;
};
SpeedBandRaw encode_speed_band(double min_rpm, double max_rpm);

//! Latest feedback of one drive.
struct DriveFeedback {
  bool seen = false;             //!< at least one TPDO arrived
  std::uint16_t statusword = 0;
  cia402::State state = cia402::State::unknown;
  double torque_Nm = 0;          //!< [N*m] actual torque (wheel only)
  double speed_rpm = 0;          //!< [rpm] motor speed
  TimeNs rx_time = 0;            //!< [ns] master time of the last TPDO
  std::uint64_t rx_cycle = 0;    //!< SYNCs sent when the last TPDO arrived (it answers the last of them)
  std::uint64_t count = 0;       //!< TPDOs received
  int missed = 0;                //!< consecutive periods without a TPDO
  bool ready = false;            //!< reported a state other than fault since start-up
};

enum class LinkFault : std::uint8_t { none, tpdo_timeout, heartbeat_timeout, nmt_state, emcy, drive_fault,
                                      frozen_feedback, bus_off, link_lost, config };
const char* link_fault_name(LinkFault f);

struct FaultInfo {
  LinkFault kind = LinkFault::none;
  std::uint8_t node = 0;          //!< 0 = the bus / the master
  std::uint16_t emcy_code = 0;
  std::uint8_t emcy_register = 0;
  std::uint16_t statusword = 0;
  std::uint64_t period = 0;       //!< cycle count when detected
  canopen::NmtState nmt = canopen::NmtState::unknown;  //!< nmt_state: the state reported
};
//! "wheel (node 1): EMCY 0x2310 continuous over-current (register 0x03)"; "" for none.
std::string describe_fault(const FaultInfo& f, const RigLinkConfig& cfg);

class Master {
 public:
  enum class Phase { idle, configuring, running, failed };

  explicit Master(const RigLinkConfig& cfg);

  //! Begins start-up at `now`: NMT pre-operational to all, then the SDO configuration.
  void start(TimeNs now);
  Phase phase() const { return phase_; }
  //! Why start-up failed: "wheel (node 1): write 0x6060:00 = 10: abort 0x06090030 invalid value..."
  const std::string& error() const { return error_; }
  //! While configuring: the SDO transfer start-up waits for ("wheel (node 1): read 0x1008:00
  //! device name, transfer 16 of 34"); empty otherwise.
  std::string pending() const;

  //! Feed one received frame (data or error frame).
  void on_frame(const Frame& f, TimeNs now);
  //! Timeouts (SDO, heartbeat) at `now`.
  void on_time(TimeNs now);
  //! The next frame to send.
  bool pop_tx(Frame& f);
  TimeNs next_deadline() const;

  //! Start of a control period (after the received frames were fed): counts the drives whose
  //! TPDO answering the last SYNC did not arrive, faulting after feedback_timeout_periods.
  void check_feedback();
  //! End of a control period while running: queues the RPDOs and SYNC. Never allocates.
  void cycle(const Setpoints& sp, TimeNs now);
  //! Safe state now, outside the cycle (core::Rig::safe_stop): wheel quick stop / shutdown at
  //! zero torque, roller target zero, spray off, and a SYNC so that they act. Never allocates.
  void send_safe_state();
  //! The link (transport) is gone: a fault.
  void link_lost(std::uint64_t period);

  const DriveFeedback& wheel() const { return wheel_; }
  const DriveFeedback& roller() const { return roller_; }
  const FaultInfo& fault() const { return fault_; }
  bool faulted() const { return fault_.kind != LinkFault::none; }
  //! "wheel (node 1): EMCY 0x2310 continuous over-current (register 0x03)"
  std::string fault_text() const;
  BusState bus_state() const { return bus_; }
  //! Error frames received, and the controller's error counters of the last one that carried
  //! them (transmit / receive error counter, 0 before).
  std::uint64_t error_frames() const { return error_frames_; }
  std::uint8_t tx_error_counter() const { return tx_errors_; }
  std::uint8_t rx_error_counter() const { return rx_errors_; }
  //! [N*m] rated torque the wheel / roller reported (0x6076), 0 before start-up read it.
  double wheel_rated_torque() const { return wheel_rated_Nm_; }
  std::uint64_t cycles() const { return cycles_; }
  //! Node states, last EMCY, TPDO ages, bus state and fault as JSON.
  nlohmann::json status(TimeNs now) const;
  const RigLinkConfig& config() const { return cfg_; }
  canopen::NmtState nmt(std::uint8_t node) const { return hb_.state(node); }
  bool heartbeat_timed_out(std::uint8_t node) const { return hb_.timed_out(node); }
  //! [ns] master time of the node's last heartbeat (or of the start of its watch).
  TimeNs heartbeat_last_seen(std::uint8_t node) const { return hb_.last_seen(node); }
  //! The last EMCY received (any node), or null.
  const canopen::Emcy* last_emcy() const { return have_emcy_ ? &last_emcy_ : nullptr; }

 private:
  //! A read whose value is compared: none, a mapping count (sub 0), a mapping entry, a PDO's
  //! COB-ID (sub 1 of 0x1400.. / 0x1800..: valid, 11-bit, the CAN-ID the master uses), or (keep)
  //! the COB-ID read before "write" writes it, whose bit 30 the two COB-ID writes that follow keep.
  //! store_cap: 0x1010:01 read before "store" writes the signature (bit 0: saves on command).
  enum class Check : std::uint8_t { none, count, entry, cob_id, cob_keep, store_cap };
  struct Job {
    std::uint8_t node;
    bool write;
    std::uint16_t index;
    std::uint8_t sub;
    std::vector<std::uint8_t> data;
    std::string what;  // for errors
    Check check = Check::none;
    std::uint32_t expected = 0;  // the value the master needs (Check::count / entry / cob_id; the
                                 // PDO-on COB-ID write: the value before the drive's bit 30 is added)
    std::string label;           // "RPDO1", "RPDO1 entry 3" (for a mismatch)
    std::string need;            // "4 (0x60400010, ...)", "0x20800110 (0x2080:01 ..., 16 bits)"
    bool leaves_pdo_off = false; // a step of the mapping write after the PDO was turned off
  };
  void push(const Frame& f);
  void next_job(TimeNs now);
  //! The jobs that write (PdoMapping::write) and read back (check, write) `node`'s PDO mappings.
  void add_pdo_jobs(std::uint8_t node, PdoMapping mode, const std::vector<PdoLayout>& pdos);
  void add_pdo_write_jobs(std::uint8_t node, const PdoLayout& p);  // the CiA 301 sequence
  void add_pdo_check_jobs(std::uint8_t node, const PdoLayout& p);  // count, then every entry
  //! A finished read or write: false when it ended start-up (error_ set).
  bool on_job_done(const Job& j, const canopen::SdoClient& c);
  //! A mapping read back against what the master needs: false (and start-up failed) when it differs.
  bool check_mapping(const Job& j, const std::vector<std::uint8_t>& data);
  //! A COB-ID read back (Check::cob_id): false (and start-up failed) when the PDO is invalid
  //! (bit 31), 29-bit (bit 29) or on another CAN-ID than the master's; bit 30 is not compared.
  bool check_cob_id(const Job& j, std::uint32_t got);
  //! Check::cob_keep: the drive's bit 30 of `got` into the COB-ID writes of that PDO after job_.
  void keep_cob_bits(const Job& j, std::uint32_t got);
  PdoMapping pdo_mode(std::uint8_t node) const;
  //! What a read-back that differs adds to its error: "; read back after the master wrote it", or
  //! how to make the master write it.
  std::string mismatch_hint(std::uint8_t node) const;
  //! Start-up ends: error_ = "<node> (node n): <text>", phase failed, fault config.
  void fail_startup(std::uint8_t node, const std::string& text);
  void set_fault(LinkFault k, std::uint8_t node, std::uint16_t code = 0, std::uint8_t reg = 0, std::uint16_t sw = 0);
  const char* node_name(std::uint8_t node) const;
  void decode_tpdos(const Frame& f, TimeNs now);
  void put_band(Frame& w) const;  // RPDO1 bytes 4..7 = last_band_, length 8

  RigLinkConfig cfg_;
  Phase phase_ = Phase::idle;
  std::string error_;
  std::vector<Job> jobs_;
  std::size_t job_ = 0;
  std::vector<canopen::SdoClient> sdo_;  // one per node: wheel, roller, spray
  canopen::HeartbeatConsumer hb_;
  cia402::Driver wheel_drv_, roller_drv_;
  DriveFeedback wheel_, roller_;
  std::uint64_t wheel_seen_at_cycle_ = 0, roller_seen_at_cycle_ = 0;
  std::array<std::uint8_t, 8> wheel_last_bytes_{};
  int wheel_same_ = 0;
  canopen::Emcy last_emcy_{};
  bool have_emcy_ = false;
  FaultInfo fault_;
  BusState bus_ = BusState::active;
  std::uint64_t error_frames_ = 0;
  std::uint8_t tx_errors_ = 0, rx_errors_ = 0;
  std::string device_name_;
  double wheel_rated_Nm_ = 0, roller_rated_Nm_ = 0;
  canopen::Scale wheel_torque_scale_, wheel_speed_scale_, roller_speed_scale_;
  std::uint64_t cycles_ = 0;
  SpeedBandRaw last_band_{};         // the band of the last RPDO1 (send_safe_state repeats it)
  std::uint64_t checked_cycle_ = 0;  // cycle count at the last check_feedback()
  // Outgoing frames: a fixed ring so cycle() never allocates.
  std::array<Frame, 64> tx_{};
  std::size_t tx_head_ = 0, tx_count_ = 0;
  std::uint64_t tx_overflow_ = 0;
};

}  // namespace matbench::can
