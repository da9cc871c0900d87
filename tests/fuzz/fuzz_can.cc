// The CAN frame decoders as the master meets them on a hostile or broken bus: the input is a
// list of 17-byte records [op, struct can_frame (16 bytes)], fed to a CANopen master that is
// either starting up (SDO configuration: the fuzzer answers the SDOs) or running (brought up
// once against the emulator, then copied for every input). Error frames, EMCY, heartbeats,
// TPDOs and SDO responses all go through Master::on_frame; the op byte interleaves time steps
// and control cycles. Invariant checked (domain.md section 5, fail-safe): once the master has
// a fault, every wheel RPDO it sends commands zero torque.
#include <cstdint>
#include <cstring>

#include "server/can/canopen.h"
#include "server/can/emulator.h"
#include "server/can/master.h"
#include "server/can/socketcan.h"

namespace {
using namespace matbench::can;

//! The emulator's and the master's frames exchanged until neither has anything to send.
void pump(Master& m, Emulator& e, TimeNs t) {
  Frame f;
  for (int guard = 0; guard < 64; ++guard) {
    bool moved = false;
    while (m.pop_tx(f)) e.on_frame(f, t), moved = true;
    e.on_time(t);
    while (e.pop_tx(f)) m.on_frame(f, t), moved = true;
    if (!moved) break;
  }
}

struct Prototype {
  RigLinkConfig link;
  Master running{link};
  TimeNs t = 1'000'000'000;
  Prototype() {
    EmulatorConfig ec;
    ec.link = link;
    Emulator emu(ec);
    emu.boot(t);
    running.start(t);
    for (int i = 0; i < 20000 && running.phase() == Master::Phase::configuring; ++i) {
      t += 100'000;
      running.on_time(t);
      pump(running, emu, t);
    }
    if (running.phase() != Master::Phase::running) __builtin_trap();  // the harness itself is broken
    Setpoints sp;
    sp.wheel_enable = sp.roller_enable = true;
    for (int i = 0; i < 50; ++i) {
      running.check_feedback();
      running.cycle(sp, t);
      t += 1'000'000;
      pump(running, emu, t);
    }
  }
};

//! Wheel RPDO1 = 0x200 + node: [controlword LE, target torque per-mille LE].
bool commands_torque(const Frame& f, const RigLinkConfig& link) {
  if ((f.can_id & CAN_EFF_MASK) != 0x200u + link.wheel.node || f.len < 4) return false;
  return (f.data[2] | f.data[3]) != 0;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const Prototype* proto = new Prototype;
  if (size < 1) return 0;
  const bool starting = data[0] & 1;
  Master m = starting ? Master(proto->link) : proto->running;
  TimeNs t = proto->t;
  if (starting) m.start(t);
  Setpoints sp;
  sp.wheel_enable = sp.roller_enable = true;
  sp.wheel_torque_Nm = 5;
  sp.roller_motor_rpm = 500;
  for (std::size_t at = 1; at + 17 <= size; at += 17) {
    const std::uint8_t op = data[at];
    Frame f;
    std::memcpy(&f, data + at + 1, sizeof f);
    // The pure decoders on their own (the master calls them too; here any frame reaches them).
    (void)canopen::decode_emcy(f);
    if (is_error_frame(f)) (void)next_bus_state(BusState::active, decode_error_frame(f));
    m.on_frame(f, t);
    switch (op & 3) {
      case 1:
        t += static_cast<TimeNs>(op >> 2) * 1'000'000;  // up to 63 ms
        m.on_time(t);
        break;
      case 2:
        m.check_feedback();
        if (m.phase() == Master::Phase::running) m.cycle(sp, t);
        break;
      case 3:
        m.send_safe_state();
        break;
      default:
        break;
    }
    const bool faulted = m.faulted() || m.phase() == Master::Phase::failed;
    Frame out;
    while (m.pop_tx(out))
      if (faulted && commands_torque(out, proto->link)) __builtin_trap();
  }
  (void)m.status(t);
  (void)m.fault_text();
  return 0;
}
