#include "server/can/cia402.h"

namespace matbench::can::cia402 {

const char* state_name(State s) {
  switch (s) {
    case State::not_ready_to_switch_on: return "not_ready_to_switch_on";
    case State::switch_on_disabled: return "switch_on_disabled";
    case State::ready_to_switch_on: return "ready_to_switch_on";
    case State::switched_on: return "switched_on";
    case State::operation_enabled: return "operation_enabled";
    case State::quick_stop_active: return "quick_stop_active";
    case State::fault_reaction_active: return "fault_reaction_active";
    case State::fault: return "fault";
    case State::unknown: return "unknown";
  }
  return "unknown";
}

State decode_statusword(std::uint16_t sw) {
  if ((sw & 0x4F) == 0x00) return State::not_ready_to_switch_on;
  if ((sw & 0x4F) == 0x40) return State::switch_on_disabled;
  if ((sw & 0x6F) == 0x21) return State::ready_to_switch_on;
  if ((sw & 0x6F) == 0x23) return State::switched_on;
  if ((sw & 0x6F) == 0x27) return State::operation_enabled;
  if ((sw & 0x6F) == 0x07) return State::quick_stop_active;
  if ((sw & 0x4F) == 0x0F) return State::fault_reaction_active;
  if ((sw & 0x4F) == 0x08) return State::fault;
  return State::unknown;
}

std::uint16_t statusword_for(State s) {
  switch (s) {
    case State::not_ready_to_switch_on: return 0x0000;
    case State::switch_on_disabled: return 0x0040;
    case State::ready_to_switch_on: return 0x0031;
    case State::switched_on: return 0x0033;
    case State::operation_enabled: return 0x0037;
    case State::quick_stop_active: return 0x0017;
    case State::fault_reaction_active: return 0x001F;
    case State::fault: return 0x0008;
    case State::unknown: return 0xFFFF;
  }
  return 0xFFFF;
}

std::uint16_t Driver::step(std::uint16_t statusword, Target target) {
  state_ = decode_statusword(statusword);
  std::uint16_t cw = cw::disable_voltage;
  switch (state_) {
    case State::fault:
      if (reset_pending_) {
        // Rising edge of bit 7: the period after a controlword without it.
        if (last_cw_ & cw::fault_reset) {
          cw = cw::disable_voltage;
        } else {
          cw = cw::fault_reset;
        }
      }
      break;
    case State::not_ready_to_switch_on:
    case State::fault_reaction_active:
    case State::unknown:
      cw = cw::disable_voltage;  // nothing the master can do: the drive moves on by itself
      break;
    case State::switch_on_disabled:
      reset_pending_ = false;
      cw = target == Target::quick_stop ? cw::disable_voltage : cw::shutdown;
      break;
    case State::ready_to_switch_on:
      cw = target == Target::enabled ? cw::switch_on : target == Target::quick_stop ? cw::quick_stop : cw::shutdown;
      break;
    case State::switched_on:
      cw = target == Target::enabled ? static_cast<std::uint16_t>(cw::enable_operation | mode_bits_)
           : target == Target::quick_stop ? cw::quick_stop
                                          : cw::shutdown;
      break;
    case State::operation_enabled:
      cw = target == Target::enabled ? static_cast<std::uint16_t>(cw::enable_operation | mode_bits_)
           : target == Target::quick_stop ? cw::quick_stop
                                          : cw::shutdown;
      break;
    case State::quick_stop_active:
      cw = target == Target::quick_stop ? cw::quick_stop : cw::disable_voltage;
      break;
  }
  last_cw_ = cw;
  return cw;
}

State next_state(State s, std::uint16_t c, std::uint16_t prev_cw) {
  const bool rising_reset = (c & 0x80) && !(prev_cw & 0x80);
  const std::uint16_t cmd = c & 0x8F;
  const bool is_disable_voltage = (c & 0x02) == 0;
  const bool is_quick_stop = (c & 0x06) == 0x02;
  const bool is_shutdown = (c & 0x87) == 0x06;
  const bool is_switch_on = (c & 0x8F) == 0x07;
  const bool is_enable_op = (c & 0x8F) == 0x0F;
  (void)cmd;
  switch (s) {
    case State::fault: return rising_reset ? State::switch_on_disabled : s;
    case State::fault_reaction_active: return State::fault;
    case State::not_ready_to_switch_on: return State::switch_on_disabled;
    case State::switch_on_disabled: return is_shutdown ? State::ready_to_switch_on : s;
    case State::ready_to_switch_on:
      if (is_disable_voltage || is_quick_stop) return State::switch_on_disabled;
      if (is_switch_on) return State::switched_on;
      if (is_enable_op) return State::switched_on;  // 0x0F from ready: switch on first (transition 3)
      return s;
    case State::switched_on:
      if (is_disable_voltage || is_quick_stop) return State::switch_on_disabled;
      if (is_shutdown) return State::ready_to_switch_on;
      if (is_enable_op) return State::operation_enabled;
      return s;
    case State::operation_enabled:
      if (is_disable_voltage) return State::switch_on_disabled;
      if (is_quick_stop) return State::quick_stop_active;
      if (is_shutdown) return State::ready_to_switch_on;
      if (is_switch_on) return State::switched_on;
      return s;
    case State::quick_stop_active:
      if (is_disable_voltage) return State::switch_on_disabled;
      if (is_enable_op) return State::operation_enabled;  // transition 16 (quick stop option 5..8)
      return s;
    case State::unknown: return s;
  }
  return s;
}

}  // namespace matbench::can::cia402
