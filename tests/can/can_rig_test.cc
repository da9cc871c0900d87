// The CAN rig against the emulated bench in one process, over the socketpair transport, in
// lockstep on one simulated clock: start-up configuration, paper-dry-wet with every strategy
// against the in-process simulated rig, and the fault paths (TPDO loss, frozen feedback, EMCY,
// heartbeat loss, bus-off, lost link) with their detection latency in periods.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <cstdio>
#include <unistd.h>

#include "control/strategy.h"
#include "server/can/can_rig.h"
#include "server/can/emulator.h"
#include "server/can/unix_bus.h"
#include "server/core/run.h"
#include "server/core/sim_rig.h"

using namespace matbench;
using namespace matbench::can;
using namespace matbench::core;

namespace {

constexpr double kPeriod = 1e-3;

//! Master and emulator on a socketpair, one simulated clock [ns].
struct Bench {
  //! `emu_cfg` changes the emulator's configuration (by default the master's) before it starts.
  explicit Bench(const Sequence& seq, RigLinkConfig link = {}, std::uint64_t seed = 1,
                 const std::function<void(EmulatorConfig&)>& emu_cfg = {}) {
    auto [a, b] = socketpair_bus();
    emu_side = std::move(b);
    EmulatorConfig ec;
    ec.link = link;
    ec.seed = seed;
    if (emu_cfg) emu_cfg(ec);
    emu = std::make_unique<Emulator>(ec);
    emu->plant().set_normal_force(seq.normal_force_N);
    emu->plant().set_dry_curve(plant::AdhesionCurve(seq.dry));
    emu->plant().set_wet_curve(plant::AdhesionCurve(seq.wet));
    emu->boot(t);
    rig = std::make_unique<CanRig>(link, std::move(a), [this] { return t; });
    pump();
  }
  //! The emulator's turn: everything the master sent, then its heartbeats, then its answers.
  void pump() {
    Frame f;
    std::int64_t ts;
    while (emu_side->receive(f, ts)) {
      from_master.push_back(f);
      emu->on_frame(f, t);
    }
    emu->on_time(t);
    while (emu->pop_tx(f)) {
      if (rewrite) rewrite(f);
      to_master.push_back(f);
      emu_side->send(f);
    }
  }
  //! Test hook: changes a frame of the emulator's on its way to the master.
  std::function<void(Frame&)> rewrite;
  //! A new master on the same emulator (as `serve` starts one per run), not yet connected.
  void restart_master(const RigLinkConfig& link) {
    auto [a, b2] = socketpair_bus();
    emu_side = std::move(b2);
    rig = std::make_unique<CanRig>(link, std::move(a), [this] { return t; });
    from_master.clear();
    to_master.clear();
  }
  void connect() {
    rig->connect(5.0, [this] {
      t += 100'000;  // 0.1 ms per SDO round trip
      pump();
    });
    pump();  // the NMT start
  }
  TimeNs t = 1'000'000'000;
  std::unique_ptr<SeqpacketTransport> emu_side;
  std::unique_ptr<Emulator> emu;
  std::unique_ptr<CanRig> rig;
  std::vector<Frame> from_master;  //!< every frame the master sent, in order
  std::vector<Frame> to_master;    //!< every frame the emulator sent, in order
};

//! The EMCYs (0x080 + node) the emulator sent, as "node:code", in order.
std::vector<std::string> emcys(const std::vector<Frame>& frames) {
  std::vector<std::string> out;
  for (const Frame& f : frames)
    if (frame_id(f) > 0x080 && frame_id(f) < 0x100 && f.len == 8) {
      char b[16];
      std::snprintf(b, sizeof b, "%u:%04X", frame_id(f) - 0x080, get_u16(f.data));
      out.push_back(b);
    }
  return out;
}

//! The SDO requests to `node` that write object `index`:00 (expedited download, any size).
std::vector<Frame> sdo_writes(const std::vector<Frame>& frames, std::uint8_t node, std::uint16_t index) {
  std::vector<Frame> out;
  for (const Frame& f : frames)
    if (frame_id(f) == 0x600u + node && f.len == 8 && (f.data[0] & 0xE0) == 0x20 && f.data[1] == (index & 0xFF) &&
        f.data[2] == (index >> 8) && f.data[3] == 0)
      out.push_back(f);
  return out;
}

RunConfig config(const std::string& strategy, const Sequence& seq, const RigLinkConfig& link = {}) {
  RunConfig c;
  c.strategy = strategy;
  c.sequence = seq;
  c.seed = 1;
  apply_geometry(link, c.rig);
  return c;
}

//! One step of the run and the emulator's turn, 1 ms of simulated time.
const Sample& step(core::Run& run, Bench& b) {
  const Sample& s = run.step(kPeriod);
  b.t += static_cast<TimeNs>(kPeriod * 1e9);
  b.pump();
  return s;
}

}  // namespace

TEST(CanRig, StartUpConfiguresEveryNodeBySdoAndStartsThem) {
  Bench b(builtin_sequence("paper-dry-wet"));
  b.connect();
  const Master& m = b.rig->master();
  EXPECT_EQ(m.phase(), Master::Phase::running);
  EXPECT_NEAR(m.wheel_rated_torque(), 28.1, 1e-9) << "read back from 0x6076";
  for (std::uint8_t n : {1, 2, 3}) EXPECT_EQ(b.emu->nmt(n), canopen::NmtState::operational) << int(n);
  const auto st = b.rig->link_status();
  EXPECT_EQ(st["nodes"][0]["device_name"], "matbench emulated wheel drive (CiA 402 CST)") << "segmented upload of 0x1008";
  // The emulator holds what the master wrote.
  EXPECT_EQ(st["phase"], "running");
  EXPECT_EQ(st["bus_state"], "error-active");
}

// 0x6080 max motor speed: 1146 rpm by default (120 rad/s x 60 / 2 pi = 1145.9), expedited
// 4-byte download (command 0x23) 0x601 [23 80 60 00 7A 04 00 00] after 0x6060; 0 = not written.
TEST(CanRig, StartUpWritesTheWheelsMaxMotorSpeedOr0x6080IsLeftAlone) {
  {
    Bench b(builtin_sequence("paper-dry-wet"));
    b.connect();
    const auto w = sdo_writes(b.from_master, 1, 0x6080);
    ASSERT_EQ(w.size(), 1u);
    const std::uint8_t want[8] = {0x23, 0x80, 0x60, 0x00, 0x7A, 0x04, 0x00, 0x00};
    for (int i = 0; i < 8; ++i) EXPECT_EQ(w[0].data[i], want[i]) << "byte " << i;
    EXPECT_EQ(b.emu->wheel_max_motor_speed_rpm(), 1146u);
    EXPECT_TRUE(sdo_writes(b.from_master, 2, 0x6080).empty()) << "the roller's speed is its own set-point";
    // after the mode of operation, before the PDO setup
    std::size_t at_6060 = 0, at_6080 = 0, at_1800 = 0;
    for (std::size_t i = 0; i < b.from_master.size(); ++i) {
      const Frame& f = b.from_master[i];
      if (frame_id(f) != 0x601 || (f.data[0] & 0xE0) != 0x20) continue;
      const unsigned idx = f.data[1] | f.data[2] << 8;
      if (idx == 0x6060) at_6060 = i;
      if (idx == 0x6080) at_6080 = i;
      if (idx == 0x1800) at_1800 = i;
    }
    EXPECT_LT(at_6060, at_6080);
    EXPECT_LT(at_6080, at_1800);
  }
  {
    RigLinkConfig link;
    link.wheel.max_motor_speed_rpm = 70000;  // 0x00011170: all four bytes
    Bench b(builtin_sequence("paper-dry-wet"), link);
    b.connect();
    const auto w = sdo_writes(b.from_master, 1, 0x6080);
    ASSERT_EQ(w.size(), 1u);
    EXPECT_EQ(w[0].data[4], 0x70);
    EXPECT_EQ(w[0].data[5], 0x11);
    EXPECT_EQ(w[0].data[6], 0x01);
    EXPECT_EQ(w[0].data[7], 0x00);
    EXPECT_EQ(b.emu->wheel_max_motor_speed_rpm(), 70000u);
  }
  {
    RigLinkConfig link;
    link.wheel.max_motor_speed_rpm = 0;
    Bench b(builtin_sequence("paper-dry-wet"), link);
    b.connect();
    EXPECT_EQ(b.rig->master().phase(), Master::Phase::running);
    EXPECT_TRUE(sdo_writes(b.from_master, 1, 0x6080).empty());
    EXPECT_EQ(b.emu->wheel_max_motor_speed_rpm(), 0u);
  }
}

TEST(CanRig, StartUpErrorsNameTheNodeTheObjectAndTheAbortCode) {
  {
    RigLinkConfig link;
    link.roller.tpdo_inhibit_100us = 20000;  // 2 s: beyond the emulated VACON's 1 s limit
    Bench b(builtin_sequence("paper-dry-wet"), link);
    try {
      b.connect();
      FAIL() << "start-up accepted an inhibit time the drive refuses";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "CAN start-up: roller (node 2): write 0x1801:03 TPDO2 inhibit time (100 us): "
                             "abort 0x06090030 invalid value for parameter (download only)");
    }
  }
  {
    RigLinkConfig link;
    link.wheel.rated_torque_Nm = 20;
    Bench b(builtin_sequence("paper-dry-wet"), link);
    try {
      b.connect();
      FAIL() << "start-up accepted a rated torque that disagrees with the drive";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("wheel (node 1): 0x6076 rated torque 28100 mN*m differs"), std::string::npos)
          << e.what();
    }
  }
  {
    Bench b(builtin_sequence("paper-dry-wet"));
    try {
      b.rig->connect(5.0, [&] { b.t += 10'000'000; });  // the emulator never answers
      FAIL() << "start-up without a drive";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "CAN start-up: wheel (node 1): write 0x1017:00 heartbeat producer time: no answer within "
                             "200 ms (abort 0x05040000 SDO protocol timed out)");
    }
  }
}

TEST(CanRig, AnEdsWithoutAnObjectStopsStartUpBeforeTheFirstSdo) {
  const std::string path = "/tmp/matbench-can-eds-" + std::to_string(::getpid()) + ".eds";
  {
    std::FILE* f = std::fopen(path.c_str(), "w");
    std::fputs("[6041]\nDataType=0x0006\nAccessType=ro\n", f);
    std::fclose(f);
  }
  RigLinkConfig link;
  link.wheel.eds = path;
  Bench b(builtin_sequence("paper-dry-wet"), link);
  Frame f;
  std::int64_t ts;
  while (b.emu_side->receive(f, ts)) {}
  try {
    b.connect();
    FAIL() << "start-up with an incomplete EDS";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("CAN start-up: wheel (node 1): EDS '" + path +
                                          "': 0x1017:00 producer heartbeat time: missing;", 0), 0u)
        << e.what();
  }
  EXPECT_FALSE(b.emu_side->receive(f, ts)) << "no frame went out before the EDS check";
  std::remove(path.c_str());
}

namespace {

//! A Command with the wheel enabled, no torque and the supervisor's speed band [lo, hi] (motor
//! rad/s).
core::Command enabled_with_band(double lo, double hi) {
  core::Command cmd;
  cmd.wheel_enable = true;
  cmd.wheel_speed_min_rad_s = lo;
  cmd.wheel_speed_max_rad_s = hi;
  return cmd;
}
struct FreeRun {
  double truth_rpm = 0;     //!< [rpm] true wheel motor speed at the end
  double reported_rpm = 0;  //!< [rpm] CanRig's wheel speed at the end (encoder estimate over CAN)
  int limited_reads = 0;    //!< reads with Feedback::speed_limited
  int first_limited = -1;   //!< period of the first of them
  bool bit11_last = false;  //!< statusword bit 11 in the master's last wheel TPDO
  std::int64_t emu_6041 = 0;
};
//! The wheel without normal force (free-running) under a constant torque command for `periods`,
//! with the Command's speed band [band_min, band_max] rad/s of the motor (none by default).
FreeRun free_run(const RigLinkConfig& link, double torque_Nm, int periods,
                 double band_min_rad_s = -std::numeric_limits<double>::infinity(),
                 double band_max_rad_s = std::numeric_limits<double>::infinity()) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  Bench b(seq, link);
  b.emu->plant().set_normal_force(0);
  b.connect();
  FreeRun out;
  core::Command cmd = enabled_with_band(band_min_rad_s, band_max_rad_s);
  for (int i = 0; i < periods; ++i) {
    const core::Feedback fb = b.rig->read();
    if (fb.speed_limited && out.limited_reads++ == 0) out.first_limited = i;
    cmd.wheel_torque_Nm = fb.wheel_enabled ? torque_Nm : 0.0;
    b.rig->write(cmd);
    b.rig->sync(kPeriod);
    b.t += static_cast<TimeNs>(kPeriod * 1e9);
    b.pump();
  }
  const core::Feedback fb = b.rig->read();
  out.truth_rpm = b.emu->plant().truth().omega_W * 60 / (2 * M_PI);
  out.reported_rpm = fb.wheel_speed_rad_s * 60 / (2 * M_PI);
  out.bit11_last = (b.rig->master().wheel().statusword & 0x0800) != 0;
  out.emu_6041 = b.emu->wheel_statusword_object();
  return out;
}
FreeRun free_run(std::uint32_t max_motor_speed_rpm, double torque_Nm, int periods) {
  RigLinkConfig link;
  link.wheel.max_motor_speed_rpm = max_motor_speed_rpm;
  return free_run(link, torque_Nm, periods);
}
}  // namespace

// 0x6080 = 600 rpm = 62.832 rad/s as the plant's speed band: the drive's speed loop (gain
// g = 1 N*m*s/rad) holds the free wheel where g (w_max - w) = beta_W w, w = w_max g / (g + beta_W)
// = 62.832 / 1.001 = 62.769 rad/s = 599.40 rpm (torque 2 N*m would reach it in ~63 ms; 300 ms
// settle the 2 ms speed loop). The encoder estimate over 10 ms resolves 3 rpm. Statusword bit 11
// is set in TPDO1 and 0x6041 and CanRig reports it as speed_limited. Without 0x6080 (0) the same
// torque accelerates the wheel past 2000 rpm (2/beta_W (1 - e^(-0.15)) = 278.6 rad/s = 2660 rpm at 0.3 s).
TEST(CanRig, MaxMotorSpeedHoldsAFreeWheelAtItAndSetsStatuswordBit11) {
  const FreeRun lim = free_run(600, 2.0, 300);
  RecordProperty("limited_truth_rpm", std::to_string(lim.truth_rpm));
  RecordProperty("limited_reported_rpm", std::to_string(lim.reported_rpm));
  RecordProperty("limited_reads", lim.limited_reads);
  RecordProperty("first_limited_period", lim.first_limited);
  EXPECT_NEAR(lim.truth_rpm, 599.40, 0.5);
  EXPECT_NEAR(lim.reported_rpm, 599.40, 3.5);
  EXPECT_TRUE(lim.bit11_last);
  EXPECT_EQ(lim.emu_6041 & 0x0800, 0x0800);
  EXPECT_EQ(lim.emu_6041 & 0x006F, 0x0027) << "operation enabled besides the limit bit";
  EXPECT_GT(lim.limited_reads, 150) << "held at the limit for the last ~230 periods";
  EXPECT_GT(lim.first_limited, 40) << "not before the wheel reached ~600 rpm (~63 ms)";
  const FreeRun free = free_run(0, 2.0, 300);
  RecordProperty("unlimited_truth_rpm", std::to_string(free.truth_rpm));
  EXPECT_GT(free.truth_rpm, 2000);
  EXPECT_EQ(free.limited_reads, 0);
  EXPECT_FALSE(free.bit11_last);
  EXPECT_EQ(free.emu_6041 & 0x0800, 0);
}

// ---- The supervisor's dynamic speed band over CAN (wheel.speed_band_object, docs/can.md) ------

namespace {
constexpr double kVR = 2 * M_PI * 0.25;         // [m/s] roller surface speed at 60 rpm (r_R 0.25 m)
constexpr double kToMotor = 3.75 / 0.125;       // [rad/s per m/s] Rg_W / r_W: wheel surface -> motor
constexpr double kRadSPerRpm = 2 * M_PI / 60;

RigLinkConfig band_on() {
  RigLinkConfig link;
  link.wheel.speed_band_object = 0x2080;
  return link;
}

//! The wheel RPDO1 frames (0x201) the master sent, in order.
std::vector<Frame> wheel_rpdos(const std::vector<Frame>& frames) {
  std::vector<Frame> out;
  for (const Frame& f : frames)
    if (frame_id(f) == 0x201) out.push_back(f);
  return out;
}

//! Command -> read, write, sync and the emulator's turn, `periods` times.
void exchange(Bench& b, const core::Command& cmd, int periods) {
  for (int i = 0; i < periods; ++i) {
    b.rig->read();
    b.rig->write(cmd);
    b.rig->sync(kPeriod);
    b.t += static_cast<TimeNs>(kPeriod * 1e9);
    b.pump();
  }
}
}  // namespace

// Rounded to the nearest rpm, saturated at the INTEGER16 limits and never wrapped (40000 rpm
// would wrap to -25536): an infinite bound (no band) is its side's limit, a NaN one opens it.
TEST(SpeedBand, EncodesRoundedIntegerRpmAndSaturatesNeverWraps) {
  // Roller 60 rpm: v_R = 1.5708 m/s; wheel motor 60 x (0.25 / 0.125) x 3.75 = 450 rpm; the band
  // +-2 m/s = +-2 x 30 rad/s = +-572.96 rpm: [-122.96, 1022.96] rpm -> [-123, 1023].
  const double lo = (kVR - 2.0) * kToMotor / kRadSPerRpm, hi = (kVR + 2.0) * kToMotor / kRadSPerRpm;
  EXPECT_NEAR(lo, -122.958, 1e-3);
  EXPECT_NEAR(hi, 1022.958, 1e-3);
  const SpeedBandRaw b = encode_speed_band(lo, hi);
  EXPECT_EQ(b.min_rpm, -123);
  EXPECT_EQ(b.max_rpm, 1023);
  const SpeedBandRaw big = encode_speed_band(-40000, 40000);
  EXPECT_EQ(big.min_rpm, -32768);
  EXPECT_EQ(big.max_rpm, 32767);
  const double inf = std::numeric_limits<double>::infinity();
  const SpeedBandRaw none = encode_speed_band(-inf, inf);
  EXPECT_EQ(none.min_rpm, -32768);
  EXPECT_EQ(none.max_rpm, 32767);
  const SpeedBandRaw nan = encode_speed_band(std::nan(""), std::nan(""));
  EXPECT_EQ(nan.min_rpm, -32768);
  EXPECT_EQ(nan.max_rpm, 32767);
  EXPECT_EQ(encode_speed_band(inf, -inf).min_rpm, 32767) << "saturated on the side it is, not opened";
  EXPECT_EQ(encode_speed_band(-32767.6, 32766.6).min_rpm, -32768);
  EXPECT_EQ(encode_speed_band(-32767.6, 32766.6).max_rpm, 32767);
  EXPECT_EQ(encode_speed_band(-32767.4, 32766.4).min_rpm, -32767);
  EXPECT_EQ(encode_speed_band(-32767.4, 32766.4).max_rpm, 32766);
  EXPECT_EQ(encode_speed_band(0.4, -0.4).min_rpm, 0);
  EXPECT_EQ(encode_speed_band(0.4, -0.4).max_rpm, 0);
}

// With wheel.speed_band_object every wheel RPDO1 is 8 bytes [controlword, target torque, band
// min, band max], the band of that period's Command (rad/s of the motor -> rpm), INTEGER16 little
// endian: -123 = 85 FF, 1023 = FF 03. The emulated drive takes it at the SYNC and the plant's
// band in force is it, within +-0x6080 (1146 rpm).
TEST(CanRig, SpeedBandGoesInRpdo1EverySyncAsIntegerRpmOfTheMotor) {
  Bench b(builtin_sequence("paper-dry-wet"), band_on());
  b.connect();
  core::Command cmd;
  cmd.wheel_enable = true;
  for (int i = 0; i < 4; ++i) {  // a different band each period: 1000..1003 rpm
    cmd.wheel_speed_min_rad_s = -(100.0 + i) * kRadSPerRpm;
    cmd.wheel_speed_max_rad_s = (1000.0 + i) * kRadSPerRpm;
    exchange(b, cmd, 1);
  }
  cmd.wheel_speed_min_rad_s = (kVR - 2.0) * kToMotor;  // -12.876 rad/s
  cmd.wheel_speed_max_rad_s = (kVR + 2.0) * kToMotor;  // 107.124 rad/s
  exchange(b, cmd, 1);
  const auto w = wheel_rpdos(b.from_master);
  ASSERT_EQ(w.size(), 5u);
  std::size_t syncs = 0;
  for (const Frame& f : b.from_master) syncs += frame_id(f) == 0x080;
  EXPECT_EQ(syncs, w.size()) << "one RPDO1 per SYNC";
  for (int i = 0; i < 4; ++i) {
    ASSERT_EQ(w[i].len, 8) << i;
    EXPECT_EQ(get_i16(w[i].data + 4), -100 - i) << i;
    EXPECT_EQ(get_i16(w[i].data + 6), 1000 + i) << i;
  }
  const std::uint8_t band[4] = {0x85, 0xFF, 0xFF, 0x03};
  for (int i = 0; i < 4; ++i) EXPECT_EQ(w[4].data[4 + i], band[i]) << "byte " << 4 + i;
  EXPECT_EQ(b.emu->wheel_speed_band_min_rpm(), -123);
  EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 1023);
  EXPECT_NEAR(b.emu->wheel_speed_max_rad_s(), 1023 * kRadSPerRpm, 1e-12);   // 107.128 rad/s
  EXPECT_NEAR(b.emu->wheel_speed_min_rad_s(), -123 * kRadSPerRpm, 1e-12);   // -12.881 rad/s
  // No band (drive_slip_band_mps 0: infinite bounds): the INTEGER16 limits, 0x6080 alone holds.
  cmd.wheel_speed_min_rad_s = -std::numeric_limits<double>::infinity();
  cmd.wheel_speed_max_rad_s = std::numeric_limits<double>::infinity();
  exchange(b, cmd, 1);
  const Frame last = wheel_rpdos(b.from_master).back();
  EXPECT_EQ(get_i16(last.data + 4), -32768);
  EXPECT_EQ(get_i16(last.data + 6), 32767);
  EXPECT_NEAR(b.emu->wheel_speed_max_rad_s(), 1146 * kRadSPerRpm, 1e-12);
  EXPECT_NEAR(b.emu->wheel_speed_min_rad_s(), -1146 * kRadSPerRpm, 1e-12);
  // The safe state keeps the mapped length and the last band.
  b.rig->safe_stop();
  const Frame safe = wheel_rpdos(b.from_master).back();
  EXPECT_EQ(safe.len, 8);
  EXPECT_EQ(get_i16(safe.data + 6), 32767);
}

// The band is asymmetric, which 0x6080 (a magnitude) cannot be: a free wheel under +2 N*m is held
// at the upper bound and under -2 N*m (braking: a wheel going to lock) at the lower one, each at
// w = w_band g / (g + beta_W) = w_band / 1.001: 1023 / 1.001 = 1021.98 rpm and -123 / 1.001 =
// -122.88 rpm (0x6080 alone would let the braking wheel reach -1146 / 1.001 = -1144.86 rpm).
TEST(CanRig, SpeedBandHoldsAFreeWheelAtEitherBoundAndSetsStatuswordBit11) {
  const double lo = (kVR - 2.0) * kToMotor, hi = (kVR + 2.0) * kToMotor;
  const FreeRun up = free_run(band_on(), 2.0, 300, lo, hi);
  RecordProperty("up_truth_rpm", std::to_string(up.truth_rpm));
  EXPECT_NEAR(up.truth_rpm, 1023 / 1.001, 0.5);
  EXPECT_NEAR(up.reported_rpm, 1023 / 1.001, 3.5);
  EXPECT_TRUE(up.bit11_last);
  EXPECT_GT(up.limited_reads, 150);
  const FreeRun down = free_run(band_on(), -2.0, 300, lo, hi);
  RecordProperty("down_truth_rpm", std::to_string(down.truth_rpm));
  EXPECT_NEAR(down.truth_rpm, -123 / 1.001, 0.5);
  EXPECT_NEAR(down.reported_rpm, -123 / 1.001, 3.5);
  EXPECT_TRUE(down.bit11_last);
  EXPECT_EQ(down.emu_6041 & 0x0800, 0x0800);
  EXPECT_GT(down.limited_reads, 250) << "from ~13 ms on";
}

// Band off (the default): RPDO1 keeps domain.md section 5's 4 bytes whatever band the Command
// carries, the emulated drive's band objects stay at the full range and only 0x6080 holds the
// wheel (1146 / 1.001 = 1144.86 rpm), as before the band existed. An emulator that served a
// master sending the band returns to the full range on the first 4-byte RPDO1 (no stale band).
TEST(CanRig, SpeedBandOffKeepsTheFourByteRpdo1AndOnly0x6080Limits) {
  const double lo = (kVR - 2.0) * kToMotor, hi = (kVR + 2.0) * kToMotor;
  {
    Bench b(builtin_sequence("paper-dry-wet"));
    b.connect();
    const core::Command cmd = enabled_with_band(lo, hi);
    exchange(b, cmd, 5);
    const auto w = wheel_rpdos(b.from_master);
    ASSERT_EQ(w.size(), 5u);
    for (const Frame& f : w) EXPECT_EQ(f.len, 4);
    EXPECT_EQ(b.emu->wheel_speed_band_min_rpm(), -32768);
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 32767);
    EXPECT_NEAR(b.emu->wheel_speed_max_rad_s(), 1146 * kRadSPerRpm, 1e-12);
    EXPECT_NEAR(b.emu->wheel_speed_min_rad_s(), -1146 * kRadSPerRpm, 1e-12);
  }
  RigLinkConfig off;
  const FreeRun fr = free_run(off, 2.0, 300, lo, hi);
  EXPECT_NEAR(fr.truth_rpm, 1146 / 1.001, 0.5) << "the Command's band does not reach the drive";
  EXPECT_TRUE(fr.bit11_last);
  {
    Bench b(builtin_sequence("paper-dry-wet"), band_on());
    b.connect();
    const core::Command cmd = enabled_with_band(lo, hi);
    exchange(b, cmd, 3);
    ASSERT_EQ(b.emu->wheel_speed_band_max_rpm(), 1023);
    // A master with the default layout against the band's mapping: its 4-byte RPDO1 is shorter
    // than the 8 bytes mapped, so it is not processed (CiA 301) and the band stays.
    b.emu->on_frame(make_frame(0x201, {0x0F, 0x00, 0x00, 0x00}), b.t);
    b.emu->on_frame(canopen::sync_frame(), b.t);
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 1023);
    // The next run's master writes its own 2-entry mapping: the band is no longer mapped and
    // returns to the full range on its first RPDO1 (no stale band), only 0x6080 limits.
    RigLinkConfig plain;
    plain.wheel.pdo_mapping = PdoMapping::write;
    b.restart_master(plain);
    b.connect();
    exchange(b, cmd, 3);
    EXPECT_EQ(b.emu->mapping(1, 0x1600), (std::vector<std::uint32_t>{0x60400010, 0x60710010}));
    EXPECT_EQ(b.emu->wheel_speed_band_min_rpm(), -32768);
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 32767);
    EXPECT_NEAR(b.emu->wheel_speed_max_rad_s(), 1146 * kRadSPerRpm, 1e-12);
  }
}

namespace {
struct HeldRun {
  RunState state = RunState::idle;
  Alarm alarm = Alarm::none;
  double t_end = 0;          //!< [s] run time at the end
  double omega_held = 0;     //!< [rad/s] true wheel motor speed, mean of 0.6 .. 0.1 s before the end
  double slip_held = 0;      //!< [m/s] measured slip, the same mean
  int limited_periods = 0;   //!< CAN: periods with statusword bit 11 in the wheel TPDO
};

//! paper-dry-wet with the constant-slip strategy asking 3 m/s of slip; the contact's normal
//! force is taken off when the torque ramp starts (5 s, the wheel rolling with the roller), so the
//! wheel runs away free: the drive's band holds it, the slip watchdog (1.5 m/s for 2 s) ends the run.
constexpr double kLiftAt = 5.0;  // [s]
RunConfig runaway_config(const RigLinkConfig& link) {
  RunConfig cfg = config("constant", builtin_sequence("paper-dry-wet"), link);
  cfg.params.push_back({"v_slip_ref", 3.0});
  return cfg;
}

//! Means over the last 0.5 s before the end (the last 0.1 s apart).
void held_means(const std::vector<std::pair<double, double>>& hist, HeldRun& out) {
  if (hist.size() < 600) return;
  for (std::size_t i = hist.size() - 600; i < hist.size() - 100; ++i) {
    out.omega_held += hist[i].first / 500;
    out.slip_held += hist[i].second / 500;
  }
}

HeldRun held_on_can(const RigLinkConfig& link) {
  const RunConfig cfg = runaway_config(link);
  Bench b(cfg.sequence, link);
  b.connect();
  core::Run run(cfg, *b.rig);
  HeldRun out;
  std::vector<std::pair<double, double>> hist;  // (omega_W, v_slip)
  while (!run.finished() && hist.size() < 30'000) {
    if (run.t() >= kLiftAt) b.emu->plant().set_normal_force(0);
    const Sample& s = step(run, b);
    hist.emplace_back(b.emu->plant().truth().omega_W, s.v_slip);
    out.limited_periods += (b.rig->master().wheel().statusword & 0x0800) != 0;
  }
  out.state = run.state();
  out.alarm = run.alarm();
  out.t_end = run.t();
  held_means(hist, out);
  return out;
}

HeldRun held_on_sim(const RigLinkConfig& link) {
  const RunConfig cfg = runaway_config(link);
  SimRig sim(cfg.rig, cfg.seed);
  core::Run run(cfg, sim);
  HeldRun out;
  std::vector<std::pair<double, double>> hist;
  while (!run.finished() && hist.size() < 30'000) {
    if (run.t() >= kLiftAt) sim.plant().set_normal_force(0);
    const Sample& s = run.step(kPeriod);
    hist.emplace_back(sim.plant().truth().omega_W, s.v_slip);
  }
  out.state = run.state();
  out.alarm = run.alarm();
  out.t_end = run.t();
  held_means(hist, out);
  return out;
}
}  // namespace

// End to end in lockstep: the supervisor's band (measured roller speed + 2 m/s, as wheel motor
// speed) holds a runaway free wheel (the contact's normal force taken off at 5 s, as the torque
// ramp starts) over CAN where it holds it on the simulated rig. Roller 60
// rpm: w_band = (1.5708 + 2) x 30 = 107.12 rad/s (1023 rpm over CAN = 107.13), the wheel held at
// w_band / 1.001 = 107.02 rad/s (the speed loop's g = 1 N*m*s/rad against beta_W), a slip of
// 107.02 / 30 - 1.5708 = 2.00 m/s; bit 11 keeps the supervisor's torque-tracking check off,
// and the slip watchdog (1.5 m/s for 2 s) ends the run faulted, as on the simulated rig at the
// same time. Band off, 0x6080 alone holds the wheel at 1146 rpm / 1.001 = 119.89 rad/s (slip
// 2.43 m/s), and the run ends the same way (the watchdog starts counting before either limit).
TEST(CanRig, TheDynamicBandHoldsARunawayFreeWheelAtRollerPlusBandAndTheRunEndsAsOnTheSimulatedRig) {
  const HeldRun sim = held_on_sim(band_on());
  const HeldRun can = held_on_can(band_on());
  const HeldRun off = held_on_can(RigLinkConfig{});
  std::printf("sim: %s %s at %.3f s, held %.3f rad/s slip %.3f m/s\n", run_state_name(sim.state), alarm_name(sim.alarm),
              sim.t_end, sim.omega_held, sim.slip_held);
  std::printf("can: %s %s at %.3f s, held %.3f rad/s slip %.3f m/s, bit 11 in %d periods\n", run_state_name(can.state),
              alarm_name(can.alarm), can.t_end, can.omega_held, can.slip_held, can.limited_periods);
  std::printf("off: %s %s at %.3f s, held %.3f rad/s slip %.3f m/s, bit 11 in %d periods\n", run_state_name(off.state),
              alarm_name(off.alarm), off.t_end, off.omega_held, off.slip_held, off.limited_periods);
  ASSERT_EQ(sim.state, RunState::faulted);
  EXPECT_EQ(sim.alarm, Alarm::slip_watchdog);
  EXPECT_NEAR(sim.omega_held, (kVR + 2.0) * kToMotor / 1.001, 0.02);
  ASSERT_EQ(can.state, RunState::faulted);
  EXPECT_EQ(can.alarm, Alarm::slip_watchdog);
  EXPECT_NEAR(can.omega_held, 1023 * kRadSPerRpm / 1.001, 0.02);
  EXPECT_NEAR(can.slip_held, 2.0, 0.02);
  EXPECT_NEAR(can.t_end, sim.t_end, 0.02);
  EXPECT_GT(can.limited_periods, 1500) << "held at the band for most of the watchdog's 2 s";
  ASSERT_EQ(off.state, RunState::faulted);
  EXPECT_EQ(off.alarm, Alarm::slip_watchdog);
  EXPECT_NEAR(off.omega_held, 1146 * kRadSPerRpm / 1.001, 0.02);
  EXPECT_NEAR(off.t_end, sim.t_end, 0.02);
}

TEST(CanRig, RefusesSetAdhesionStepsNamingTheStep) {
  Bench b(builtin_sequence("paper-sim"));
  try {
    core::Run run(config("constant", builtin_sequence("paper-sim")), *b.rig);
    FAIL() << "a CAN rig took a set_adhesion step";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field().rfind("sequence.steps[", 0), 0u) << e.field();
    EXPECT_NE(std::string(e.what()).find("set_adhesion needs the simulated rig; this rig is 'can'"), std::string::npos);
  }
}

// paper-dry-wet over CAN against the in-process simulated rig. The CAN path adds one period of
// delay (docs/can.md), 1-rpm quantisation of the roller speed and per-mille torque steps; the
// steady adhesion it reaches must agree with the simulated rig's within these bands (measured:
// at most 0.0006 in mu_hat and 0.0024 in utilisation, SG's wet phase; the run is deterministic).
constexpr double kMuTol = 0.005;         // |mu_hat(CAN) - mu_hat(sim)|, steady window, per phase
constexpr double kUtilisationTol = 0.01; // |utilisation(CAN) - utilisation(sim)|

class CanRigStrategies : public ::testing::TestWithParam<std::string> {};

namespace {
void agrees_with_the_simulated_rig(const std::string& strategy, const RigLinkConfig& link) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  const RunConfig cfg = config(strategy, seq, link);
  const RunResult sim = run_simulated(cfg);
  ASSERT_EQ(sim.state, RunState::completed);

  Bench b(seq, link);
  b.connect();
  core::Run run(cfg, *b.rig);
  // Truth from the emulated plant over each phase's steady window (the CAN rig has none).
  struct Acc { double mu = 0, peak = 0; int n = 0; };
  std::vector<Acc> acc(sim.phases.size());
  std::size_t steps = 0;
  while (!run.finished() && steps < 120'000) {
    const Sample& s = step(run, b);
    ++steps;
    if (run.state() != RunState::running) continue;
    const auto tr = b.emu->plant().truth();
    for (std::size_t i = 0; i < sim.phases.size(); ++i) {
      const auto& p = sim.phases[i];
      const double w = std::min(5.0, 0.5 * (p.t_end - p.t_start));
      if (s.t >= p.t_end - w && s.t < p.t_end) {
        acc[i].mu += tr.mu;
        acc[i].peak += tr.mu_peak;
        ++acc[i].n;
      }
    }
  }
  ASSERT_EQ(run.state(), RunState::completed) << alarm_name(run.alarm()) << " " << b.rig->fault_detail();
  const auto can = run.metrics();
  ASSERT_EQ(can.size(), sim.phases.size());
  for (std::size_t i = 0; i < can.size(); ++i) {
    const auto& p = sim.phases[i];
    if (std::isnan(p.utilisation)) continue;  // coasting
    const double util = acc[i].mu / acc[i].peak;
    std::printf("%-8s %-5s mu_hat sim %.4f can %.4f | utilisation sim %.4f can %.4f\n", strategy.c_str(),
                p.name.c_str(), p.mu_hat, can[i].mu_hat, p.utilisation, util);
    EXPECT_NEAR(can[i].mu_hat, p.mu_hat, kMuTol) << p.name;
    EXPECT_NEAR(util, p.utilisation, kUtilisationTol) << p.name;
  }
  EXPECT_TRUE(std::isnan(can[0].mu_true)) << "no ground truth over CAN";
  EXPECT_EQ(b.rig->transport().stats().tx_dropped, 0u);
}
}  // namespace

TEST_P(CanRigStrategies, PaperDryWetAgreesWithTheSimulatedRig) { agrees_with_the_simulated_rig(GetParam(), {}); }

// With the supervisor's band over CAN, as the simulated rig always has it: the same agreement
// (on paper-dry-wet the band does not bind, the slip stays far below 2 m/s: the five strategies
// gave the same figures to 4 digits as without it, measured; one is kept as the test).
TEST(CanRigSpeedBand, PaperDryWetWithTheBandAgreesWithTheSimulatedRig) { agrees_with_the_simulated_rig("flc", band_on()); }

INSTANTIATE_TEST_SUITE_P(EveryStrategy, CanRigStrategies,
                         ::testing::Values("constant", "po", "sg", "flc", "pso"),
                         [](const auto& i) { return i.param; });

// Fault injection in the dry phase: periods from the injection to the run's fault, and the
// wheel torque the emulated drive applies afterwards.
struct FaultCase {
  const char* injection;
  const char* expected_detail;  // start of fault_detail()
  int max_periods;              // the stated detection bound: the period whose TPDO was already
                                // on the wire when the fault was injected, plus the timeout
};

class CanRigFaults : public ::testing::TestWithParam<FaultCase> {};

TEST_P(CanRigFaults, InjectedFaultFaultsTheRunWithTorqueZeroNamingNodeAndReason) {
  const FaultCase fc = GetParam();
  const Sequence seq = builtin_sequence("paper-dry-wet");
  Bench b(seq);
  b.connect();
  core::Run run(config("flc", seq), *b.rig);
  while (!(run.state() == RunState::running && run.t() >= 8.0)) {
    step(run, b);
    ASSERT_FALSE(run.finished()) << alarm_name(run.alarm()) << " " << b.rig->fault_detail();
  }
  ASSERT_GT(b.emu->wheel_torque_cmd(), 1.0) << "torque on before the fault";
  b.emu->inject(parse_injection(fc.injection));
  int periods = 0;
  while (!run.finished() && periods < 1000) {
    step(run, b);
    ++periods;
  }
  std::printf("%-16s detected after %d periods: %s / %s\n", fc.injection, periods, alarm_name(run.alarm()),
              b.rig->fault_detail().c_str());
  ASSERT_EQ(run.state(), RunState::faulted);
  EXPECT_EQ(run.alarm(), Alarm::drive_fault);
  EXPECT_LE(periods, fc.max_periods);
  EXPECT_EQ(b.rig->fault_detail().rfind(fc.expected_detail, 0), 0u) << b.rig->fault_detail();
  EXPECT_EQ(run.last().torque_cmd, 0.0);
  // The emulated wheel drive has zero torque once the safe state has reached it (unless the
  // bus is gone, when no frame reaches it: then only the drive's own timeouts help).
  if (std::string(fc.injection) != "bus-off") {
    for (int i = 0; i < 3; ++i) b.pump();
    EXPECT_EQ(b.emu->wheel_torque_cmd(), 0.0);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Injections, CanRigFaults,
    ::testing::Values(FaultCase{"drop-tpdo:1", "wheel (node 1): no TPDO for 3 periods", 1 + 3},
                      FaultCase{"drop-tpdo:2", "roller (node 2): no TPDO for 3 periods", 1 + 3},
                      FaultCase{"delay-tpdo:1:10", "wheel (node 1): no TPDO for 3 periods", 1 + 3},
                      FaultCase{"freeze:1", "wheel (node 1): feedback frozen", 1 + 50},
                      FaultCase{"fault:1", "wheel (node 1): EMCY 0x2310 continuous over-current", 2},
                      FaultCase{"fault:2:0x3210", "roller (node 2): EMCY 0x3210 DC link over-voltage", 2},
                      FaultCase{"heartbeat-stop:3", "spray (node 3): heartbeat timeout (100 ms)", 100 + 20 + 2},
                      FaultCase{"bus-off", "bus: bus-off", 2}),
    [](const auto& i) {
      std::string n = i.param.injection;
      for (auto& c : n)
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      return n;
    });

TEST(CanRig, LostLinkFaultsTheRunAtTheNextPeriod) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  Bench b(seq);
  b.connect();
  core::Run run(config("constant", seq), *b.rig);
  while (!(run.state() == RunState::running && run.t() >= 6.0)) step(run, b);
  b.emu_side.reset();  // the emulator's end closes: the bus is gone
  int periods = 0;
  while (!run.finished() && periods < 100) {
    run.step(kPeriod);
    b.t += 1'000'000;
    ++periods;
  }
  EXPECT_EQ(run.state(), RunState::faulted);
  EXPECT_LE(periods, 2);
  EXPECT_EQ(b.rig->fault_detail(), "bus: link lost (the bus closed)");
}

// A stall of the whole host (this loop and the drives alike: a VM descheduled) sends no SYNC,
// so the drives owe no TPDO: the first read after it finds one SYNC unanswered, an age of one
// period, not the stall's 100 ms (which faulted the run `stale_feedback` before the drives had a
// period to answer). Drives that really fall silent still fault it, named, by the master's
// count of unanswered SYNCs.
TEST(CanRig, AHostStallIsOnePeriodOfFeedbackAgeAndSilentDrivesStillFaultNamed) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  RigLinkConfig link;  // the limits of tests/can/test_can_link.py
  link.feedback_timeout_periods = 20;
  link.heartbeat_timeout_ms = 300;
  Bench b(seq, link);
  b.connect();
  RunConfig cfg = config("constant", seq, link);
  cfg.safety.max_feedback_age_s = (link.feedback_timeout_periods + 1) * kPeriod;  // as CanRigService::prepare
  core::Run run(cfg, *b.rig);
  while (!(run.state() == RunState::running && run.t() >= 0.5)) step(run, b);
  // This period's SYNC goes out, then everything stops for 100 ms before the drives answer it.
  run.step(kPeriod);
  b.t += 1'000'000 + 100'000'000;
  run.step(kPeriod);  // the loop runs first after the stall: the answer is not there yet
  EXPECT_EQ(run.state(), RunState::running) << core::alarm_name(run.alarm());
  EXPECT_NEAR(b.rig->read().age_s, 2 * kPeriod, 1e-12);  // two SYNCs unanswered, not 100 ms
  b.t += 1'000'000;
  b.pump();
  for (int i = 0; i < 200; ++i) step(run, b);  // the drives answer; the run goes on
  EXPECT_EQ(run.state(), RunState::running) << core::alarm_name(run.alarm());
  EXPECT_NEAR(b.rig->read().age_s, 0.0, 1e-12);

  b.emu->inject(parse_injection("drop-tpdo:1"));
  int periods = 0;
  while (!run.finished() && periods < 1000) {
    step(run, b);
    ++periods;
  }
  EXPECT_EQ(run.state(), RunState::faulted);
  EXPECT_EQ(run.alarm(), Alarm::drive_fault);
  EXPECT_EQ(b.rig->fault_detail(), "wheel (node 1): no TPDO for 20 periods");
  EXPECT_LE(periods, link.feedback_timeout_periods + 2);
}

// Bus load at 1 kHz from the frames the master and the drives actually put on the bus in one
// period (plus 3 heartbeats at 20 ms): SYNC (0 bytes) 47 bits, wheel RPDO1 (4) 79, roller RPDO2
// (4) 79, spray RPDO1 (1) 55, wheel TPDO1 (8) 111, roller TPDO2 (4) 79 = 450 bits; worst-case
// stuffing adds 8 + 16 + 16 + 10 + 24 + 16 = 90; heartbeats 150/s x 55 (+10) bits.
namespace {
struct PeriodBits {
  int bits = 0, worst = 0, frames = 0;
};
//! The frames of one period of the cyclic exchange (heartbeats apart), counted on the
//! emulator's side of the wire: what the master sent, what the drives answered.
PeriodBits one_period_on_the_wire(const RigLinkConfig& link) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  Bench b(seq, link);
  b.connect();
  core::Run run(config("constant", seq, link), *b.rig);
  for (int i = 0; i < 50; ++i) step(run, b);  // into the cyclic exchange
  run.step(kPeriod);
  PeriodBits out;
  Frame f;
  std::int64_t ts;
  std::vector<Frame> seen;
  while (b.emu_side->receive(f, ts)) seen.push_back(f);
  for (const auto& x : seen) b.emu->on_frame(x, b.t);
  while (b.emu->pop_tx(f)) seen.push_back(f);
  for (const auto& x : seen) {
    if (frame_id(x) >= 0x700) continue;  // heartbeats: counted per second by the callers
    out.bits += frame_bits(x, false);
    out.worst += frame_bits(x, true);
    ++out.frames;
  }
  return out;
}
}  // namespace

TEST(CanRig, BusLoadAtOneKilohertzIsTheFramesOfOnePeriod) {
  const auto [bits, worst, frames] = one_period_on_the_wire(RigLinkConfig{});
  EXPECT_EQ(frames, 6);
  EXPECT_EQ(bits, 450);
  EXPECT_EQ(worst, 540);
  const double hb_bits_per_s = 3 * 50 * 55.0, hb_worst_per_s = 3 * 50 * 65.0;
  for (const double bitrate : {500e3, 1e6}) {
    const double load = (bits * 1000.0 + hb_bits_per_s) / bitrate;
    const double load_worst = (worst * 1000.0 + hb_worst_per_s) / bitrate;
    std::printf("bus load at 1 kHz, %.0f kbit/s: %.1f %% (worst-case stuffing %.1f %%)\n", bitrate / 1e3, 100 * load,
                100 * load_worst);
  }
  EXPECT_NEAR((bits * 1000.0 + hb_bits_per_s) / 1e6, 0.458, 0.001);
}

// With the speed band the wheel RPDO1 is 8 bytes: 111 bits instead of 79 (135 instead of 95 with
// worst-case stuffing), 482 bits a period: 49.0 % of 1 Mbit/s at 1 kHz (59.0 % worst case).
TEST(CanRig, BusLoadWithTheSpeedBandIsThirtyTwoBitsMoreAPeriod) {
  const auto [bits, worst, frames] = one_period_on_the_wire(band_on());
  EXPECT_EQ(frames, 6);
  EXPECT_EQ(bits, 450 + 32);
  EXPECT_EQ(worst, 540 + 40);
  const double hb_bits_per_s = 3 * 50 * 55.0, hb_worst_per_s = 3 * 50 * 65.0;
  std::printf("bus load at 1 kHz with the speed band, 1 Mbit/s: %.1f %% (worst-case stuffing %.1f %%)\n",
              (bits * 1000.0 + hb_bits_per_s) / 1e4, (worst * 1000.0 + hb_worst_per_s) / 1e4);
  EXPECT_NEAR((bits * 1000.0 + hb_bits_per_s) / 1e6, 0.490, 0.001);
  EXPECT_NEAR((worst * 1000.0 + hb_worst_per_s) / 1e6, 0.590, 0.001);
}

TEST(Emulator, FaultInjectionTextIsParsedOrRejectedNamingIt) {
  const auto d = parse_injection("delay-tpdo:2:5");
  EXPECT_EQ(d.kind, Injection::Kind::delay_tpdo);
  EXPECT_EQ(d.node, 2);
  EXPECT_EQ(d.periods, 5);
  EXPECT_EQ(parse_injection("fault:1:0x3210").emcy_code, 0x3210);
  EXPECT_EQ(parse_injection("bus-off").kind, Injection::Kind::bus_off);
  try {
    parse_injection("drop-tpdo:200");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "fault injection 'drop-tpdo:200': '200' must be an integer in [1, 127]");
  }
  EXPECT_THROW(parse_injection("explode:1"), std::invalid_argument);
}

TEST(CanRig, TheLinkBoardShowsHeartbeatAgesErrorCountersAndTheBusOff) {
  const Sequence seq = builtin_sequence("paper-dry-wet");
  const RigLinkConfig link;
  Bench b(seq, link);
  auto board = std::make_shared<LinkBoard>(link, "unix:test");
  b.rig->set_board(board);
  b.connect();
  core::Run run(config("constant", seq), *b.rig);
  while (!(run.state() == RunState::running && run.t() >= 1.0)) step(run, b);
  nlohmann::json j = board->json();
  EXPECT_EQ(j["state"], "running");
  EXPECT_EQ(j["error_frames"], 0);
  EXPECT_EQ(j["error_counters"], nlohmann::json({{"tx", 0}, {"rx", 0}}));
  ASSERT_EQ(j["nodes"].size(), 3u);
  for (const auto& n : j["nodes"]) {
    // Every node beats every heartbeat_producer_ms (20 ms); the board is at most 100 periods old.
    ASSERT_TRUE(n["heartbeat_age_ms"].is_number()) << n.dump();
    EXPECT_GE(n["heartbeat_age_ms"].get<double>(), 0.0) << n.dump();
    EXPECT_LE(n["heartbeat_age_ms"].get<double>(), link.heartbeat_producer_ms + 1.0) << n.dump();
    EXPECT_EQ(n["nmt"], "operational") << n.dump();
  }
  b.emu->inject(parse_injection("bus-off"));
  while (!run.finished()) step(run, b);
  j = board->json();
  EXPECT_EQ(j["bus_state"], "bus-off");
  EXPECT_EQ(j["error_frames"], 1);
  EXPECT_EQ(j["fault"]["reason"], "bus_off");
}

// ---- PDO mappings read back (and written) by SDO at start-up (rig config pdo_mapping) ---------

namespace {
//! The expedited upload requests (command 0x40) to `node` of object `index`, as sub-indices in order.
std::vector<int> sdo_read_subs(const std::vector<Frame>& frames, std::uint8_t node, std::uint16_t index) {
  std::vector<int> out;
  for (const Frame& f : frames)
    if (frame_id(f) == 0x600u + node && f.len == 8 && f.data[0] == 0x40 && get_u16(f.data + 1) == index)
      out.push_back(f.data[3]);
  return out;
}

//! Every SDO request the master sent to any node (0x601..0x67F).
std::size_t sdo_requests(const std::vector<Frame>& frames) {
  std::size_t n = 0;
  for (const Frame& f : frames) n += frame_id(f) > 0x600 && frame_id(f) < 0x680;
  return n;
}

//! The expedited downloads to `node` of PDO COB-IDs (0x1400.. / 0x1800.. sub 1) and mapping
//! parameters (0x1600.. / 0x1A00..), in order, as "1400:01=80000201".
std::vector<std::string> pdo_writes(const std::vector<Frame>& frames, std::uint8_t node) {
  std::vector<std::string> out;
  for (const Frame& f : frames) {
    const unsigned index = get_u16(f.data + 1);
    const bool comm = (index >= 0x1400 && index < 0x1600) || (index >= 0x1800 && index < 0x1A00);
    const bool map = (index >= 0x1600 && index < 0x1800) || (index >= 0x1A00 && index < 0x1C00);
    if (frame_id(f) != 0x600u + node || f.len != 8 || (f.data[0] & 0xE3) != 0x23 || !((comm && f.data[3] == 1) || map))
      continue;
    const int bytes = 4 - ((f.data[0] >> 2) & 3);
    const std::uint32_t mask = bytes == 4 ? ~0u : (1u << (8 * bytes)) - 1;
    char b[32];
    std::snprintf(b, sizeof b, "%04X:%02X=%X", index, f.data[3], get_u32(f.data + 4) & mask);
    out.push_back(b);
  }
  return out;
}

//! Start-up's error text, "" when it succeeded.
std::string startup_error(Bench& b) {
  try {
    b.connect();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

using Mapping = std::vector<std::uint32_t>;
const Mapping kBandSwapped{0x60400010, 0x60710010, 0x20800210, 0x20800110};  // sub 2 before sub 1
// The wheel's CiA 301 write sequence with the band on, as "object:sub=value": RPDO1 off (its
// COB-ID read first, bit 31 set), count 0, the four entries, count 4, on again; then TPDO1 the same
// way with its three entries, bit 30 kept set (no RTR).
const std::vector<std::string> kWheelPdoWrites{
    "1400:01=80000201", "1600:00=0",        "1600:01=60400010", "1600:02=60710010", "1600:03=20800110",
    "1600:04=20800210", "1600:00=4",        "1400:01=201",      "1800:01=C0000181", "1A00:00=0",
    "1A00:01=60410010", "1A00:02=60770010", "1A00:03=606C0020", "1A00:00=3",        "1800:01=40000181"};
}  // namespace

// "check" (the default): after its transmission types each node's mapping parameters are read,
// sub 0 then every entry, and agree with the layouts of domain.md section 5 (CiA 301 entries
// index << 16 | sub << 8 | bits): wheel RPDO1 0x60400010 0x60710010, TPDO1 0x60410010 0x60770010
// 0x606C0020; roller RPDO2 0x60400010 0x60420010, TPDO2 0x60410010 0x60440010; spray RPDO1
// 0x62000108 (0x6200:01 write outputs, 8 bits). Nothing is written to them.
TEST(CanRigPdoMapping, CheckReadsEveryMappingTheMasterUsesAndPassesOnTheDefaultLayout) {
  Bench b(builtin_sequence("paper-dry-wet"));
  b.connect();
  EXPECT_EQ(b.rig->master().phase(), Master::Phase::running);
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1600), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1A00), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(sdo_read_subs(b.from_master, 2, 0x1601), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(sdo_read_subs(b.from_master, 2, 0x1A01), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(sdo_read_subs(b.from_master, 3, 0x1600), (std::vector<int>{0, 1}));
  EXPECT_EQ(b.emu->mapping(1, 0x1600), (Mapping{0x60400010, 0x60710010}));
  EXPECT_EQ(b.emu->mapping(1, 0x1A00), (Mapping{0x60410010, 0x60770010, 0x606C0020}));
  EXPECT_EQ(b.emu->mapping(2, 0x1601), (Mapping{0x60400010, 0x60420010}));
  EXPECT_EQ(b.emu->mapping(2, 0x1A01), (Mapping{0x60410010, 0x60440010}));
  EXPECT_EQ(b.emu->mapping(3, 0x1600), (Mapping{0x62000108}));
  for (std::uint8_t n : {1, 2, 3}) EXPECT_TRUE(pdo_writes(b.from_master, n).empty()) << int(n);
}

TEST(CanRigPdoMapping, CheckPassesOnTheBandLayoutOfFourEntries) {
  Bench b(builtin_sequence("paper-dry-wet"), band_on());
  b.connect();
  EXPECT_EQ(b.rig->master().phase(), Master::Phase::running);
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1600), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(b.emu->mapping(1, 0x1600), (Mapping{0x60400010, 0x60710010, 0x20800110, 0x20800210}));
}

// A drive whose saved mapping is not the one the master encodes or decodes stops start-up at
// the first entry that differs, naming node, object:sub, the value read and the one needed.
TEST(CanRigPdoMapping, CheckEndsStartUpNamingTheEntryOfASavedMappingThatDiffers) {
  {
    Bench b(builtin_sequence("paper-dry-wet"), band_on(), 1,
            [](EmulatorConfig& ec) { ec.saved_mappings = {{1, 0x1600, kBandSwapped}}; });
    EXPECT_EQ(startup_error(b),
              "CAN start-up: wheel (node 1): 0x1600:03 RPDO1 entry 3 maps 0x20800210 (0x2080:02, 16 bits), the master "
              "needs 0x20800110 (0x2080:01 speed band min motor speed, 16 bits); wheel.pdo_mapping \"write\" makes the "
              "master write it");
    EXPECT_EQ(b.rig->master().phase(), Master::Phase::failed);
    for (std::uint8_t n : {1, 2, 3}) EXPECT_NE(b.emu->nmt(n), canopen::NmtState::operational) << "no NMT start";
  }
  {
    // The band on at the master, a drive saved with domain.md's two entries: caught at the count.
    Bench b(builtin_sequence("paper-dry-wet"), band_on(), 1,
            [](EmulatorConfig& ec) { ec.link.wheel.speed_band_object = 0; });
    EXPECT_EQ(startup_error(b),
              "CAN start-up: wheel (node 1): 0x1600:00 RPDO1 maps 2 entries, the master needs 4 entries (0x60400010, "
              "0x60710010, 0x20800110, 0x20800210); wheel.pdo_mapping \"write\" makes the master write it");
  }
  {
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1,
            [](EmulatorConfig& ec) { ec.saved_mappings = {{2, 0x1A01, {0x60410010, 0x606C0020}}}; });
    EXPECT_EQ(startup_error(b),
              "CAN start-up: roller (node 2): 0x1A01:02 TPDO2 entry 2 maps 0x606C0020 (0x606C:00, 32 bits), the master "
              "needs 0x60440010 (0x6044:00 vl velocity actual, 16 bits); roller.pdo_mapping \"write\" makes the master "
              "write it");
  }
}

// The existing start-up error path: an abort of the read names object and code (a drive with
// static PDOs has no 0x1A00; "off" is the way to run it).
TEST(CanRigPdoMapping, AnSdoAbortOnAMappingReadEndsStartUpNamingTheObjectAndTheCode) {
  const auto no_1a00 = [](EmulatorConfig& ec) { ec.absent_mappings = {{1, 0x1A00, {}}}; };
  {
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1, no_1a00);
    EXPECT_EQ(startup_error(b), "CAN start-up: wheel (node 1): read 0x1A00:00 TPDO1 mapping count: abort 0x06020000 "
                                "object does not exist in the object dictionary; wheel.pdo_mapping \"off\" skips the "
                                "mapping check");
  }
  RigLinkConfig off;
  off.wheel.pdo_mapping = PdoMapping::off;
  Bench b(builtin_sequence("paper-dry-wet"), off, 1, no_1a00);
  EXPECT_EQ(startup_error(b), "");
  EXPECT_TRUE(sdo_read_subs(b.from_master, 1, 0x1A00).empty());
}

// "write": per PDO the CiA 301 sequence (COB-ID bit 31 set, count 0, the entries, count n,
// COB-ID 0x201 again; a TPDO's with bit 30 set, no remote request), then the read-back. It repairs the swapped band, and the band then
// arrives in the right objects: [-123, 1023] rpm (bytes 85 FF FF 03). Control: the same drive
// with "off" takes byte 4..5 as its max and 6..7 as its min.
TEST(CanRigPdoMapping, WriteRepairsASwappedBandAndTheBandThenArrivesDecodedRight) {
  const double lo = (kVR - 2.0) * kToMotor, hi = (kVR + 2.0) * kToMotor;
  const auto swapped = [](EmulatorConfig& ec) { ec.saved_mappings = {{1, 0x1600, kBandSwapped}}; };
  RigLinkConfig link = band_on();
  link.wheel.pdo_mapping = PdoMapping::write;
  {
    Bench b(builtin_sequence("paper-dry-wet"), link, 1, swapped);
    ASSERT_EQ(startup_error(b), "");
    EXPECT_EQ(pdo_writes(b.from_master, 1), kWheelPdoWrites);
    EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1600), (std::vector<int>{0, 1, 2, 3, 4})) << "read back after";
    EXPECT_EQ(b.emu->mapping(1, 0x1600), (Mapping{0x60400010, 0x60710010, 0x20800110, 0x20800210}));
    exchange(b, enabled_with_band(lo, hi), 3);
    EXPECT_EQ(b.emu->wheel_speed_band_min_rpm(), -123);
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 1023);
    EXPECT_TRUE(pdo_writes(b.from_master, 2).empty()) << "the roller's pdo_mapping is check";
  }
  {
    RigLinkConfig off = band_on();
    off.wheel.pdo_mapping = PdoMapping::off;
    Bench b(builtin_sequence("paper-dry-wet"), off, 1, swapped);
    ASSERT_EQ(startup_error(b), "");
    exchange(b, enabled_with_band(lo, hi), 3);
    EXPECT_EQ(b.emu->wheel_speed_band_min_rpm(), 1023) << "the swapped saved mapping is in force";
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), -123);
  }
  {
    // Saved with 2 entries, the master wants 4: written, the band arrives.
    Bench b(builtin_sequence("paper-dry-wet"), link, 1, [](EmulatorConfig& ec) { ec.link.wheel.speed_band_object = 0; });
    ASSERT_EQ(startup_error(b), "");
    EXPECT_EQ(b.emu->mapping(1, 0x1600), (Mapping{0x60400010, 0x60710010, 0x20800110, 0x20800210}));
    exchange(b, enabled_with_band(lo, hi), 3);
    EXPECT_EQ(b.emu->wheel_speed_band_max_rpm(), 1023);
  }
}

// A layout the drive cannot implement: the write of the entry is refused (0x06040041) and
// start-up ends naming it.
TEST(CanRigPdoMapping, WriteEndsStartUpNamingAnEntryTheDriveCannotMap) {
  RigLinkConfig link;
  link.wheel.speed_band_object = 0x2090;  // the drive's band object is 0x2080
  link.wheel.pdo_mapping = PdoMapping::write;
  Bench b(builtin_sequence("paper-dry-wet"), link, 1, [](EmulatorConfig& ec) { ec.link.wheel.speed_band_object = 0x2080; });
  EXPECT_EQ(startup_error(b), "CAN start-up: wheel (node 1): write 0x1600:03 RPDO1 mapping entry 3 = 0x20900110 "
                              "(0x2090:01 speed band min motor speed, 16 bits): abort 0x06040041 object cannot be mapped "
                              "to the PDO; that PDO is left off (COB-ID bit 31 set) until a start-up maps it again");
}

// A start-up that outlasts its limit names the SDO transfer it was waiting for. The default
// configuration is 34 transfers (20 of them the COB-ID and mapping reads of "check"); at 0.1 ms
// of simulated time per round trip the limit is passed after 21 round trips: the wheel's 5 writes
// and 9 reads (COB-ID, count and entries of RPDO1 and TPDO1) and 0x6076 take 15, 0x1008's 43-byte
// name 8 (initiate + 7 segments of 7 bytes), so the master is in the 16th transfer.
TEST(CanRigPdoMapping, AStartUpOverItsTimeLimitNamesTheTransferItWaitedFor) {
  Bench b(builtin_sequence("paper-dry-wet"));
  try {
    b.rig->connect(0.002, [&b] {
      b.t += 100'000;
      b.pump();
    });
    FAIL() << "start-up finished within 2 ms";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "CAN start-up did not finish within 0.002 s; waiting for wheel (node 1): read 0x1008:00 "
                           "device name, transfer 16 of 34");
  }
}

// "off" on every node: no mapping parameter nor COB-ID is read. The check costs 20 uploads: per
// PDO its COB-ID, count and entries: wheel (1 + 1 + 2) + (1 + 1 + 3), roller (1 + 1 + 2) +
// (1 + 1 + 2), spray 1 + 1 + 1 = 9 + 8 + 3 (15 before the COB-IDs were read).
TEST(CanRigPdoMapping, OffReadsNoMappingParameterAndCheckCostsTwentyUploads) {
  RigLinkConfig off;
  off.wheel.pdo_mapping = off.roller.pdo_mapping = off.spray_pdo_mapping = PdoMapping::off;
  Bench a(builtin_sequence("paper-dry-wet"), off);
  a.connect();
  Bench c(builtin_sequence("paper-dry-wet"));
  c.connect();
  for (std::uint16_t index : {0x1600, 0x1A00, 0x1601, 0x1A01, 0x1400, 0x1800, 0x1401, 0x1801})
    for (std::uint8_t n : {1, 2, 3}) EXPECT_TRUE(sdo_read_subs(a.from_master, n, index).empty()) << int(n) << " " << index;
  EXPECT_EQ(sdo_requests(c.from_master) - sdo_requests(a.from_master), 20u);
  // "write" everywhere: one upload more per PDO (its COB-ID before the write), 25.
  RigLinkConfig write;
  write.wheel.pdo_mapping = write.roller.pdo_mapping = write.spray_pdo_mapping = PdoMapping::write;
  Bench w(builtin_sequence("paper-dry-wet"), write);
  w.connect();
  const auto uploads = [](const std::vector<Frame>& frames) {
    std::size_t n = 0;
    for (const Frame& f : frames) n += frame_id(f) > 0x600 && frame_id(f) < 0x680 && f.data[0] == 0x40;
    return n;
  };
  EXPECT_EQ(uploads(w.from_master) - uploads(a.from_master), 25u);
  EXPECT_EQ(uploads(c.from_master) - uploads(a.from_master), 20u);
  EXPECT_EQ(a.rig->master().phase(), Master::Phase::running);
}

// "check" reads each PDO's COB-ID (sub 1 of 0x1400.. / 0x1800..) before its mapping, and ends
// start-up when the PDO is invalid (bit 31), 29-bit (bit 29) or on a CAN-ID other than the one
// the master sends or listens on, naming node, object:sub, the value read and the values it
// needs. Bit 30 (no remote request / reserved) is the drive's: either passes.
TEST(CanRigPdoMapping, CheckReadsEveryCobIdAndEndsStartUpNamingAnInvalidOrForeignOne) {
  {
    Bench b(builtin_sequence("paper-dry-wet"));
    ASSERT_EQ(startup_error(b), "");
    for (std::uint16_t index : {0x1400, 0x1800}) EXPECT_EQ(sdo_read_subs(b.from_master, 1, index), std::vector<int>{1});
    for (std::uint16_t index : {0x1401, 0x1801}) EXPECT_EQ(sdo_read_subs(b.from_master, 2, index), std::vector<int>{1});
    EXPECT_EQ(sdo_read_subs(b.from_master, 3, 0x1400), std::vector<int>{1});
  }
  const auto with = [](std::uint8_t node, std::uint16_t comm, std::uint32_t v) {
    return [=](EmulatorConfig& ec) { ec.saved_cob_ids = {{node, comm, v}}; };
  };
  {
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1, with(1, 0x1400, 0x80000201));
    EXPECT_EQ(startup_error(b),
              "CAN start-up: wheel (node 1): 0x1400:01 RPDO1 COB-ID is 0x80000201 (PDO invalid: bit 31 set; 11-bit "
              "CAN-ID 0x201), the master sends on 0x201: it needs 0x00000201 or 0x40000201 (PDO valid, 11-bit CAN-ID "
              "0x201, bit 30 either); wheel.pdo_mapping \"write\" makes the master write it");
    EXPECT_TRUE(sdo_read_subs(b.from_master, 1, 0x1600).empty()) << "the COB-ID is read before the mapping";
    for (std::uint8_t n : {1, 2, 3}) EXPECT_NE(b.emu->nmt(n), canopen::NmtState::operational) << "no NMT start";
  }
  {
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1, with(2, 0x1801, 0x40000292));
    EXPECT_EQ(startup_error(b),
              "CAN start-up: roller (node 2): 0x1801:01 TPDO2 COB-ID is 0x40000292 (11-bit CAN-ID 0x292), the master "
              "listens on 0x282: it needs 0x00000282 or 0x40000282 (PDO valid, 11-bit CAN-ID 0x282, bit 30 either); "
              "roller.pdo_mapping \"write\" makes the master write it");
  }
  {
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1, with(3, 0x1400, 0x20000203));
    EXPECT_EQ(startup_error(b),
              "CAN start-up: spray (node 3): 0x1400:01 RPDO1 COB-ID is 0x20000203 (29-bit CAN-ID 0x00000203), the "
              "master sends on 0x203: it needs 0x00000203 or 0x40000203 (PDO valid, 11-bit CAN-ID 0x203, bit 30 "
              "either); spray.pdo_mapping \"write\" makes the master write it");
  }
  {
    // Bit 30 clear on the wheel's TPDO1 (remote requests allowed): the master does not care.
    Bench b(builtin_sequence("paper-dry-wet"), {}, 1, with(1, 0x1800, 0x181));
    EXPECT_EQ(startup_error(b), "");
  }
  {
    // "off" does not read it: the invalid TPDO then stays silent and the run faults on its absence.
    RigLinkConfig off;
    off.wheel.pdo_mapping = PdoMapping::off;
    Bench b(builtin_sequence("paper-dry-wet"), off, 1, with(1, 0x1800, 0xC0000181));
    EXPECT_EQ(startup_error(b), "");
    EXPECT_TRUE(sdo_read_subs(b.from_master, 1, 0x1800).empty());
    exchange(b, enabled_with_band(0, 0), 6);
    EXPECT_EQ(b.rig->master().wheel().count, 0u);
    EXPECT_EQ(b.rig->master().fault_text(), "wheel (node 1): no TPDO for 3 periods");
  }
  EXPECT_THROW(Emulator({.saved_cob_ids = {{1, 0x1600, 0x201}}}), std::invalid_argument) << "a mapping parameter";
}

// "write" reads each COB-ID before it writes it and keeps the drive's bit 30 (an RPDO's reserved
// bit, a TPDO's no-remote-request) in both writes; bit 31 is the sequence's, bit 29 and the
// CAN-ID the master's (11-bit 0x200 / 0x180 + node), so an invalid 29-bit COB-ID is repaired.
// Per PDO one upload more than "check": the COB-ID before and after the write.
TEST(CanRigPdoMapping, WriteReadsTheCobIdFirstKeepsItsBit30AndRepairsAnInvalidOne) {
  RigLinkConfig link;
  link.wheel.pdo_mapping = link.roller.pdo_mapping = PdoMapping::write;
  Bench b(builtin_sequence("paper-dry-wet"), link, 1, [](EmulatorConfig& ec) {
    ec.saved_cob_ids = {{1, 0x1400, 0x40000201}, {1, 0x1800, 0x181}, {2, 0x1401, 0xA0000302}};
  });
  ASSERT_EQ(startup_error(b), "");
  EXPECT_EQ(pdo_writes(b.from_master, 1),
            (std::vector<std::string>{"1400:01=C0000201", "1600:00=0", "1600:01=60400010", "1600:02=60710010",
                                      "1600:00=2", "1400:01=40000201", "1800:01=80000181", "1A00:00=0",
                                      "1A00:01=60410010", "1A00:02=60770010", "1A00:03=606C0020", "1A00:00=3",
                                      "1800:01=181"}));
  const std::vector<std::string> roller = pdo_writes(b.from_master, 2);
  ASSERT_GE(roller.size(), 5u);
  EXPECT_EQ(roller.front(), "1401:01=A0000302") << "PDO off: the drive's own value, bits 0..29 as read";
  EXPECT_EQ(roller[5], "1401:01=302") << "bit 29 cleared: the master sends 11-bit frames";
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1400), (std::vector<int>{1, 1})) << "before and after the write";
  EXPECT_EQ(sdo_read_subs(b.from_master, 2, 0x1801), (std::vector<int>{1, 1}));
  // The read comes first: the first request to 0x1400:01 is an upload (0x40), not a download.
  const auto first = std::find_if(b.from_master.begin(), b.from_master.end(), [](const Frame& f) {
    return frame_id(f) == 0x601 && get_u16(f.data + 1) == 0x1400 && f.data[3] == 1;
  });
  ASSERT_NE(first, b.from_master.end());
  EXPECT_EQ(first->data[0], 0x40);
  exchange(b, enabled_with_band(0, 0), 4);  // the TPDOs of the first 3 SYNCs read
  EXPECT_EQ(b.rig->master().wheel().count, 3u) << "TPDO1 on, 0x181";
  EXPECT_EQ(b.rig->master().roller().count, 3u) << "TPDO2 on, 0x282";
  EXPECT_FALSE(b.rig->master().faulted()) << b.rig->master().fault_text();
}

// A drive whose saved RPDO1 is valid on another CAN-ID (0x292): CiA 301 lets bits 0..29 change only
// while the PDO is invalid, so "write" first sets bit 31 of what the drive holds (0x80000292) and
// then writes the master's 0x201 valid; writing 0x80000201 at once would change the CAN-ID of a
// valid PDO, which the drive refuses (0x06090030), and start-up ends naming the write.
TEST(CanRigPdoMapping, WriteTurnsAValidPdoOnAnotherCanIdOffAsItIsBeforeMovingIt) {
  RigLinkConfig link;
  link.wheel.pdo_mapping = PdoMapping::write;
  Bench b(builtin_sequence("paper-dry-wet"), link, 1,
          [](EmulatorConfig& ec) { ec.saved_cob_ids = {{1, 0x1400, 0x00000292}}; });
  ASSERT_EQ(startup_error(b), "");
  const std::vector<std::string> w = pdo_writes(b.from_master, 1);
  ASSERT_GE(w.size(), 6u);
  EXPECT_EQ(w.front(), "1400:01=80000292");
  EXPECT_EQ(w[5], "1400:01=201");
  exchange(b, enabled_with_band(0, 0), 3);
  EXPECT_FALSE(b.rig->master().faulted()) << b.rig->master().fault_text();
}

// CiA 301: an RPDO with fewer data bytes than its mapping is not processed, and the drive says
// so with EMCY 0x8210 (register 0x11: generic + communication), once. A master without the band
// ("off", so nothing checks) against a drive mapping it: its 4-byte RPDO1s never reach the drive
// (it stays switch-on disabled, no torque), and the master faults the run on the EMCY, naming it.
TEST(CanRig, AnRpdoShorterThanTheDrivesMappingIsNotProcessedAndItsEmcy8210FaultsTheRun) {
  RigLinkConfig off;
  off.wheel.pdo_mapping = PdoMapping::off;
  Bench b(builtin_sequence("paper-dry-wet"), off, 1, [](EmulatorConfig& ec) { ec.link.wheel.speed_band_object = 0x2080; });
  ASSERT_EQ(startup_error(b), "");
  core::Command cmd = enabled_with_band(0, 0);
  cmd.wheel_torque_Nm = 5;
  exchange(b, cmd, 1);  // the first RPDO1 and SYNC; the EMCY answers the RPDO1
  EXPECT_FALSE(b.rig->master().faulted());
  exchange(b, cmd, 1);  // read at the start of the next period
  EXPECT_TRUE(b.rig->master().faulted());
  exchange(b, cmd, 8);
  ASSERT_EQ(wheel_rpdos(b.from_master).size(), 10u);
  EXPECT_EQ(wheel_rpdos(b.from_master)[0].len, 4);
  EXPECT_EQ(emcys(b.to_master), std::vector<std::string>{"1:8210"}) << "one EMCY for 10 short RPDOs";
  EXPECT_EQ(b.emu->wheel_state(), cia402::State::switch_on_disabled);
  EXPECT_EQ(b.emu->wheel_torque_cmd(), 0.0);
  EXPECT_EQ(b.rig->master().fault().kind, LinkFault::emcy);
  EXPECT_EQ(b.rig->master().fault_text(), "wheel (node 1): EMCY 0x8210 PDO not processed due to length error (register 0x11)");
  EXPECT_EQ(b.rig->master().status(b.t)["last_emcy"],
            "0x8210 PDO not processed due to length error (register 0x11) from node 1");
  // Control: the same drive with the master's mapping written takes the same RPDO1s.
  RigLinkConfig write = off;
  write.wheel.pdo_mapping = PdoMapping::write;
  Bench w(builtin_sequence("paper-dry-wet"), write, 1, [](EmulatorConfig& ec) { ec.link.wheel.speed_band_object = 0x2080; });
  ASSERT_EQ(startup_error(w), "");
  exchange(w, cmd, 10);
  EXPECT_TRUE(emcys(w.to_master).empty());
  EXPECT_EQ(w.emu->wheel_state(), cia402::State::operation_enabled);
  EXPECT_FALSE(w.rig->master().faulted()) << w.rig->master().fault_text();
}

namespace {
//! One expedited SDO download straight to the emulator: 0 when it answered 0x60, else the abort code.
std::uint32_t emu_write(Emulator& e, std::uint8_t node, std::uint16_t index, std::uint8_t sub, std::uint32_t v, int bytes) {
  Frame f = make_frame(0x600u + node, {static_cast<std::uint8_t>(0x23 | (4 - bytes) << 2), 0, 0, sub, 0, 0, 0, 0});
  put_u16(f.data + 1, index);
  put_u32(f.data + 4, v);
  e.on_frame(f, 0);
  Frame out;
  std::uint32_t code = 0xFFFFFFFF;
  while (e.pop_tx(out))
    if (frame_id(out) == 0x580u + node) code = out.data[0] == 0x60 ? 0 : get_u32(out.data + 4);
  return code;
}
}  // namespace

// The emulated drives refuse a mapping written out of the CiA 301 sequence: entries or count
// while the PDO is on (COB-ID bit 31 clear) or in operational, entries while the count is not 0
// (0x08000022, the present device state, as drive manuals citing CiA 301 give it), an entry
// they cannot map (0x06040041), a count whose entries are not a mapping they implement
// (0x06040041 for an unmappable entry, 0x06040043 for a fixed PDO's other count), and a COB-ID
// with another CAN-ID (0x06090030).
// The COB-ID is UNSIGNED32: an expedited upload reply of 2 bytes (command 0x4B: expedited, size
// indicated, 2 bytes unused) is no value of it, even when its bytes read 0x0201, the CAN-ID
// wanted; start-up ends naming the object and the length.
TEST(CanRigPdoMapping, ACobIdReplyThatIsNotFourBytesEndsStartUp) {
  Bench b(builtin_sequence("paper-dry-wet"));
  b.rewrite = [](Frame& f) {
    if (frame_id(f) == 0x581 && f.data[0] == 0x43 && get_u16(f.data + 1) == 0x1400 && f.data[3] == 1) {
      f.data[0] = 0x4B;
      f.data[6] = f.data[7] = 0;
    }
  };
  EXPECT_EQ(startup_error(b), "CAN start-up: wheel (node 1): read 0x1400:01 RPDO1 COB-ID: 2 bytes, an UNSIGNED32 has 4");
}

TEST(Emulator, AValidPdosCanIdChangesOnlyOnceThePdoIsInvalid) {
  EmulatorConfig ec;
  ec.saved_cob_ids = {{1, 0x1400, 0x00000292}};
  Emulator e(ec);
  e.boot(0);
  Frame out;
  while (e.pop_tx(out)) {
  }
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000201, 4), 0x06090030u) << "valid: bits 0..29 fixed";
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000303, 4), 0x06090030u);
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000292, 4), 0u) << "off, as it is";
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000303, 4), 0x06090030u) << "invalid, but a CAN-ID it does not take";
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x201, 4), 0u) << "invalid: moved to its own CAN-ID and on";
}

TEST(Emulator, RefusesPdoMappingWritesOutOfTheCiA301Sequence) {
  EmulatorConfig ec;
  Emulator e(ec);
  e.boot(0);
  Frame out;
  while (e.pop_tx(out)) {
  }
  EXPECT_EQ(emu_write(e, 1, 0x1600, 0, 0, 1), 0x08000022u) << "the PDO is on";
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000202, 4), 0x06090030u) << "another CAN-ID";
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x80000201, 4), 0u);
  EXPECT_EQ(emu_write(e, 1, 0x1600, 1, 0x60400010, 4), 0x08000022u) << "the count is 2";
  EXPECT_EQ(emu_write(e, 1, 0x1600, 0, 0, 1), 0u);
  EXPECT_EQ(emu_write(e, 1, 0x1600, 1, 0x60770010, 4), 0x06040041u) << "torque actual in the RPDO";
  EXPECT_EQ(emu_write(e, 1, 0x1600, 1, 0x20800210, 4), 0u) << "the band's max first: this RPDO maps in any order";
  EXPECT_EQ(emu_write(e, 1, 0x1600, 0, 3, 1), 0x06040041u) << "sub 3 holds no mappable entry";
  EXPECT_EQ(emu_write(e, 1, 0x1600, 0, 9, 1), 0x06040042u);
  EXPECT_EQ(emu_write(e, 1, 0x1600, 0, 2, 1), 0u);
  EXPECT_EQ(e.mapping(1, 0x1600), (std::vector<std::uint32_t>{0x20800210, 0x60710010}));
  EXPECT_EQ(emu_write(e, 1, 0x1400, 1, 0x201, 4), 0u);
  // TPDO1 implements one layout: the same entries in the same places, all three.
  EXPECT_EQ(emu_write(e, 1, 0x1800, 1, 0x80000181, 4), 0u);
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 0, 0, 1), 0u);
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 3, 0x606C0010, 4), 0x06040041u) << "velocity actual is 32 bits here";
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 3, 0x606C0020, 4), 0u);
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 0, 2, 1), 0x06040043u);
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 0, 3, 1), 0u);
  // In operational the mapping is fixed (CiA 301 allows it only in pre-operational here).
  e.on_frame(canopen::nmt_frame(canopen::NmtCommand::start, 0), 0);
  EXPECT_EQ(emu_write(e, 1, 0x1A00, 0, 0, 1), 0x08000022u);
}

namespace {
//! An expedited upload straight to the emulator: the value answered (up to 4 bytes), or -1.
std::int64_t emu_read(Emulator& e, std::uint8_t node, std::uint16_t index, std::uint8_t sub) {
  Frame f = make_frame(0x600u + node, {0x40, 0, 0, sub, 0, 0, 0, 0});
  put_u16(f.data + 1, index);
  e.on_frame(f, 0);
  Frame out;
  std::int64_t v = -1;
  while (e.pop_tx(out))
    if (frame_id(out) == 0x580u + node && (out.data[0] & 0xE0) == 0x40) v = get_u32(out.data + 4);
  return v;
}
//! Feeds `f` to the emulator and returns the EMCYs it sent ("node:code").
std::vector<std::string> emu_emcys(Emulator& e, const Frame& f) {
  e.on_frame(f, 0);
  std::vector<Frame> out;
  Frame o;
  while (e.pop_tx(o)) out.push_back(o);
  return emcys(out);
}
}  // namespace

// Each emulated node: an RPDO shorter than its mapping (wheel RPDO1 2 entries = 4 bytes, roller
// RPDO2 4 bytes, spray RPDO1 1 byte) is not processed; the first of a run of them sends EMCY
// 0x8210 with 0x1001 = 0x11, the next ones nothing; the first long enough again is processed and
// sends EMCY 0x0000 (error reset) with 0x1001 back to 0. A longer one is processed (CiA 301).
TEST(Emulator, AnRpdoShorterThanItsMappingIsNotProcessedWithOneEmcy8210UntilALongEnoughOne) {
  EmulatorConfig ec;
  Emulator e(ec);
  e.boot(0);
  e.on_frame(canopen::nmt_frame(canopen::NmtCommand::start, 0), 0);
  Frame o;
  while (e.pop_tx(o)) {
  }
  EXPECT_EQ(emu_emcys(e, make_frame(0x302, {0x06, 0x00, 0x10})), std::vector<std::string>{"2:8210"});
  EXPECT_EQ(emu_read(e, 2, 0x1001, 0), 0x11);
  EXPECT_TRUE(emu_emcys(e, make_frame(0x302, {0x06, 0x00, 0x10})).empty()) << "once per run of short RPDOs";
  e.on_frame(canopen::sync_frame(), 0);
  EXPECT_EQ(e.roller_state(), cia402::State::switch_on_disabled) << "not processed";
  EXPECT_EQ(emu_emcys(e, make_frame(0x302, {0x06, 0x00, 0x10, 0x00})), std::vector<std::string>{"2:0000"});
  EXPECT_EQ(emu_read(e, 2, 0x1001, 0), 0);
  e.on_frame(canopen::sync_frame(), 0);
  EXPECT_EQ(e.roller_state(), cia402::State::ready_to_switch_on) << "controlword 0x06 taken";
  // Spray: an empty RPDO1 is short, a 2-byte one is taken (byte 0 bit 0 = valve open).
  EXPECT_EQ(emu_emcys(e, make_frame(0x203, {})), std::vector<std::string>{"3:8210"});
  e.on_frame(canopen::sync_frame(), 0);
  EXPECT_FALSE(e.spray_on());
  EXPECT_EQ(emu_emcys(e, make_frame(0x203, {0x01, 0x00})), std::vector<std::string>{"3:0000"});
  e.on_frame(canopen::sync_frame(), 0);
  EXPECT_TRUE(e.spray_on());
  // Wheel: 3 bytes for its 4 mapped is short; 8 bytes for 4 mapped is taken, bytes 4..7 unused.
  EXPECT_EQ(emu_emcys(e, make_frame(0x201, {0x06, 0x00, 0x00})), std::vector<std::string>{"1:8210"});
  EXPECT_EQ(emu_emcys(e, make_frame(0x201, {0x06, 0x00, 0x00, 0x00, 0x10, 0x00, 0x20, 0x00})),
            std::vector<std::string>{"1:0000"});
  e.on_frame(canopen::sync_frame(), 0);
  EXPECT_EQ(e.wheel_state(), cia402::State::ready_to_switch_on);
  EXPECT_EQ(e.wheel_speed_band_min_rpm(), -32768) << "the band is not mapped";
}

// `matbench emulate --saved-mapping / --absent-mapping / --saved-cob-id`: nodes by name (as the
// rig configuration numbers them) or id, hex or decimal; every malformed text is named.
TEST(Emulator, SavedMappingAndCobIdFlagsAreParsedOrRejectedNamingTheText) {
  RigLinkConfig link;
  link.roller.node = 5;
  const SavedMapping m = parse_saved_mapping("wheel:0x1600=0x60710010,1614807056", link);
  EXPECT_EQ(m.node, 1);
  EXPECT_EQ(m.map_index, 0x1600);
  EXPECT_EQ(m.entries, (std::vector<std::uint32_t>{0x60710010, 0x60400010}));
  EXPECT_TRUE(parse_saved_mapping("3:0x1600=", link).entries.empty()) << "a count of 0";
  EXPECT_EQ(parse_absent_mapping("roller:0x1A01", link).node, 5);
  const SavedCobId c = parse_saved_cob_id("roller:6145=0x80000285", link);
  EXPECT_EQ(c.node, 5);
  EXPECT_EQ(c.comm_index, 0x1801);
  EXPECT_EQ(c.cob_id, 0x80000285u);
  // Decimal unless "0x": a leading zero is no octal (0640 is 640, not 416).
  EXPECT_EQ(parse_saved_cob_id("wheel:0x1400=0640", link).cob_id, 640u);
  const auto error = [&](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(error([&] { parse_saved_cob_id("wheel:0x1400= 513", link); }), "") << "no blanks";
  EXPECT_NE(error([&] { parse_saved_cob_id("wheel:0x1400=0x", link); }), "");
  EXPECT_NE(error([&] { parse_saved_cob_id("wheel:0x1400=0x-1", link); }), "");
  EXPECT_EQ(error([&] { parse_saved_mapping("wheel=0x1600", link); }),
            "saved mapping 'wheel=0x1600': expected NODE:INDEX=ENTRY[,ENTRY...], e.g. wheel:0x1600=0x60710010,0x60400010");
  EXPECT_EQ(error([&] { parse_saved_mapping("2:0x1601=1", link); }),
            "saved mapping '2:0x1601=1': node '2' is none of wheel (1), roller (5) or spray (3)");
  EXPECT_EQ(error([&] { parse_saved_mapping("wheel:0x1600=0x60710010,", link); }),
            "saved mapping 'wheel:0x1600=0x60710010,': '' is not an unsigned 32-bit integer (hex 0x.. or decimal)");
  EXPECT_EQ(error([&] { parse_saved_mapping("wheel:0x10000=1", link); }),
            "saved mapping 'wheel:0x10000=1': index '0x10000' is not a 16-bit object index");
  EXPECT_EQ(error([&] { parse_absent_mapping("wheel:0x1A00=1", link); }),
            "absent mapping 'wheel:0x1A00=1': expected NODE:INDEX, e.g. wheel:0x1A00");
  EXPECT_EQ(error([&] { parse_saved_cob_id("wheel:0x1400=0x100000000", link); }),
            "saved COB-ID 'wheel:0x1400=0x100000000': '0x100000000' is not an unsigned 32-bit integer (hex 0x.. or "
            "decimal)");
  EmulatorConfig ec;
  ec.absent_mappings = {{2, 0x1600, {}}};
  EXPECT_EQ(error([&] { Emulator e(ec); }), "absent mapping: node 2 has no PDO mapping parameter 0x1600");
}

// ---- "store": write, store (0x1010:01 = "save"), check; the drive boots with what was stored --

namespace {
//! Index in `frames` of the first SDO request to `node` for index:sub with command byte `cmd`
//! (0x40 upload, 0x23 4-byte download), or -1.
long first_request(const std::vector<Frame>& frames, std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                   std::uint8_t cmd, long from = 0) {
  for (std::size_t i = static_cast<std::size_t>(from); i < frames.size(); ++i) {
    const Frame& f = frames[i];
    if (frame_id(f) == 0x600u + node && f.len == 8 && f.data[0] == cmd && get_u16(f.data + 1) == index && f.data[3] == sub)
      return static_cast<long>(i);
  }
  return -1;
}
}  // namespace

// "store" on the wheel of a drive whose saved RPDO1 has the band swapped: the 15 writes of
// "write", then 0x1010:01 read (1: saves on command) and written 0x65766173 ("save" in ASCII,
// little-endian: 73 61 76 65), then the read-back of both PDOs (two SDO requests more than
// "write": 0x1010:01 read and written). After an NMT reset node the drive keeps the stored mapping;
// with "write" (not stored) the saved swapped one returns at the reset and the next "check"
// start-up refuses it.
TEST(CanRigPdoMapping, StoreWritesThenSavesAllWithTheSignatureThenChecksAndTheDriveKeepsItAcrossAReset) {
  const auto swapped = [](EmulatorConfig& ec) { ec.saved_mappings = {{1, 0x1600, kBandSwapped}}; };
  const Mapping master{0x60400010, 0x60710010, 0x20800110, 0x20800210};
  RigLinkConfig link = band_on();
  link.wheel.pdo_mapping = PdoMapping::store;
  Bench b(builtin_sequence("paper-dry-wet"), link, 1, swapped);
  ASSERT_EQ(startup_error(b), "");
  EXPECT_EQ(pdo_writes(b.from_master, 1), kWheelPdoWrites);
  const long on = first_request(b.from_master, 1, 0x1800, 1, 0x23, first_request(b.from_master, 1, 0x1800, 1, 0x23) + 1);
  const long cap = first_request(b.from_master, 1, 0x1010, 1, 0x40);
  const long save = first_request(b.from_master, 1, 0x1010, 1, 0x23);
  const long check = first_request(b.from_master, 1, 0x1400, 1, 0x40, save);
  ASSERT_GT(on, 0);
  EXPECT_GT(cap, on) << "after the last write";
  EXPECT_GT(save, cap);
  EXPECT_GT(check, save) << "the check after the store";
  EXPECT_EQ(get_u32(b.from_master[static_cast<std::size_t>(save)].data + 4), 0x65766173u);
  EXPECT_EQ(b.from_master[static_cast<std::size_t>(save)].data[4], 's');
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1600), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(sdo_read_subs(b.from_master, 1, 0x1010), std::vector<int>{1});
  EXPECT_TRUE(sdo_read_subs(b.from_master, 2, 0x1010).empty()) << "the roller's pdo_mapping is check";
  b.emu->on_frame(canopen::nmt_frame(canopen::NmtCommand::reset_node, 1), b.t);
  EXPECT_EQ(b.emu->mapping(1, 0x1600), master) << "stored";
  b.restart_master(band_on());
  EXPECT_EQ(startup_error(b), "") << "check passes on the stored mapping";

  RigLinkConfig write = band_on();
  write.wheel.pdo_mapping = PdoMapping::write;
  Bench w(builtin_sequence("paper-dry-wet"), write, 1, swapped);
  ASSERT_EQ(startup_error(w), "");
  EXPECT_EQ(w.emu->mapping(1, 0x1600), master);
  const std::size_t write_requests = sdo_requests(w.from_master);
  w.emu->on_frame(canopen::nmt_frame(canopen::NmtCommand::reset_node, 0), w.t);
  EXPECT_EQ(w.emu->mapping(1, 0x1600), kBandSwapped) << "not stored: the saved mapping returns at a reset";
  w.restart_master(band_on());
  EXPECT_EQ(startup_error(w),
            "CAN start-up: wheel (node 1): 0x1600:03 RPDO1 entry 3 maps 0x20800210 (0x2080:02, 16 bits), the master "
            "needs 0x20800110 (0x2080:01 speed band min motor speed, 16 bits); wheel.pdo_mapping \"write\" makes the "
            "master write it");
  Bench again(builtin_sequence("paper-dry-wet"), link, 1, swapped);
  ASSERT_EQ(startup_error(again), "");
  EXPECT_EQ(sdo_requests(again.from_master) - write_requests, 2u) << "0x1010:01 read and written";
}

// A drive that does not save on command (0x1010:01 bit 0 clear), or has no 0x1010, stops a
// "store" start-up before the signature is sent, naming it; the mapping is written by then.
TEST(CanRigPdoMapping, StoreEndsStartUpNamingADriveThatDoesNotSaveOnCommand) {
  RigLinkConfig link;
  link.wheel.pdo_mapping = PdoMapping::store;
  {
    Bench b(builtin_sequence("paper-dry-wet"), link, 1, [](EmulatorConfig& ec) { ec.store_capability = 0; });
    EXPECT_EQ(startup_error(b), "CAN start-up: wheel (node 1): 0x1010:01 store parameters (save all) reads 0x00000000: "
                                "the drive does not save on command (bit 0 clear); wheel.pdo_mapping \"write\" maps "
                                "without storing");
    EXPECT_EQ(first_request(b.from_master, 1, 0x1010, 1, 0x23), -1) << "no signature sent";
  }
  {
    Bench b(builtin_sequence("paper-dry-wet"), link, 1, [](EmulatorConfig& ec) { ec.store_capability = -1; });
    EXPECT_EQ(startup_error(b), "CAN start-up: wheel (node 1): read 0x1010:01 store parameters (save all): abort "
                                "0x06020000 object does not exist in the object dictionary; the mapping is written but "
                                "not stored; wheel.pdo_mapping \"write\" maps without storing");
  }
}

// The emulator's 0x1010:01: reads 1 (saves on command), takes only the signature "save"
// (0x08000020 otherwise), reads 1 again after a store; a reset restores the stored
// communication parameters (heartbeat time, COB-IDs, mappings), the boot ones until a store.
TEST(Emulator, StoresTheCommunicationParametersOnSaveAndRestoresThemAtAReset) {
  EmulatorConfig ec;
  Emulator e(ec);
  e.boot(0);
  Frame o;
  while (e.pop_tx(o)) {
  }
  EXPECT_EQ(emu_read(e, 2, 0x1010, 1), 1);
  EXPECT_EQ(emu_write(e, 2, 0x1017, 0, 20, 2), 0u);
  EXPECT_EQ(emu_write(e, 2, 0x1010, 1, 0x64616F6C, 4), 0x08000020u) << "'load' is not 'save'";
  e.on_frame(canopen::nmt_frame(canopen::NmtCommand::reset_comm, 2), 0);
  EXPECT_EQ(emu_read(e, 2, 0x1017, 0), 0) << "not stored: the boot value";
  EXPECT_EQ(emu_write(e, 2, 0x1017, 0, 20, 2), 0u);
  EXPECT_EQ(emu_write(e, 2, 0x1801, 1, 0xC0000282, 4), 0u);
  EXPECT_EQ(emu_write(e, 2, 0x1010, 1, 0x65766173, 4), 0u);
  EXPECT_EQ(emu_read(e, 2, 0x1010, 1), 1);
  EXPECT_EQ(emu_write(e, 2, 0x1017, 0, 50, 2), 0u);
  e.on_frame(canopen::nmt_frame(canopen::NmtCommand::reset_node, 2), 0);
  EXPECT_EQ(emu_read(e, 2, 0x1017, 0), 20) << "stored";
  EXPECT_EQ(emu_read(e, 2, 0x1801, 1), 0xC0000282);
  EXPECT_EQ(emu_read(e, 1, 0x1017, 0), 0) << "another node: its own";
}
