#pragma once
// CiA 402 power state machine, master side (after ros2_canopen's driver): the statusword is
// decoded into a state, and the controlword that moves the drive toward the wanted target is
// a table over the states. Pure code.
//
//   statusword mask/value (domain.md section 5):
//     not ready to switch on 0x4F/0x00   switch on disabled 0x4F/0x40   ready to switch on 0x6F/0x21
//     switched on 0x6F/0x23              operation enabled 0x6F/0x27    quick stop active 0x6F/0x07
//     fault reaction active 0x4F/0x0F    fault 0x4F/0x08
//   controlword: shutdown 0x06, switch on 0x07, enable operation 0x0F, quick stop 0x02,
//                disable voltage 0x00, fault reset 0x80 (acts on the rising edge of bit 7)
#include <cstdint>

namespace matbench::can::cia402 {

enum class State : std::uint8_t { not_ready_to_switch_on, switch_on_disabled, ready_to_switch_on, switched_on,
                                  operation_enabled, quick_stop_active, fault_reaction_active, fault, unknown };
const char* state_name(State s);
State decode_statusword(std::uint16_t sw);
//! A statusword that decodes to `s` (for emulated drives; voltage-enabled bit 4 set when powered).
std::uint16_t statusword_for(State s);

namespace sw {
//! Statusword bit 11, internal limit active: the drive limits its set-point (here: the wheel's
//! torque, held under 0x6080 max motor speed).
inline constexpr std::uint16_t internal_limit_active = 0x0800;
}  // namespace sw

namespace cw {
inline constexpr std::uint16_t disable_voltage = 0x00;
inline constexpr std::uint16_t quick_stop = 0x02;
inline constexpr std::uint16_t shutdown = 0x06;
inline constexpr std::uint16_t switch_on = 0x07;
inline constexpr std::uint16_t enable_operation = 0x0F;
inline constexpr std::uint16_t fault_reset = 0x80;
}  // namespace cw

//! What the master wants of the drive.
enum class Target : std::uint8_t {
  disabled,   //!< power stage off (ready to switch on): no torque
  enabled,    //!< operation enabled
  quick_stop  //!< quick stop (drive decelerates, then switch on disabled)
};

//! Master-side driver: step(statusword, target) returns the controlword of this period.
//! From any state it walks 0x06 -> 0x07 -> 0x0F to operation enabled; out of fault only after
//! request_fault_reset(), by one rising edge of bit 7 (0x00 one period, then 0x80).
class Driver {
 public:
  //! `mode_bits` are OR-ed into the controlword in operation (e.g. VL's rfg bits 4..6 = 0x70).
  explicit Driver(std::uint16_t mode_bits = 0) : mode_bits_(mode_bits) {}
  std::uint16_t step(std::uint16_t statusword, Target target);
  void request_fault_reset() { reset_pending_ = true; }
  State state() const { return state_; }
  std::uint16_t last_controlword() const { return last_cw_; }

 private:
  std::uint16_t mode_bits_;
  State state_ = State::unknown;
  std::uint16_t last_cw_ = 0;
  bool reset_pending_ = false;
};

//! Drive side, for emulated drives: the state that controlword `cw` moves `s` to (CiA 402
//! transitions 2-12, 15; fault handling is the drive's: set_fault()).
State next_state(State s, std::uint16_t cw, std::uint16_t prev_cw);

}  // namespace matbench::can::cia402
