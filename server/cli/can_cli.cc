#include "server/cli/can_cli.h"

#include <libsocketcan.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <vector>

#include "server/can/can_rig.h"
#include "server/can/emulator.h"
#include "server/can/socketcan.h"
#include "server/can/traffic_log.h"
#include "server/can/unix_bus.h"
#include "server/runtime/realtime.h"

namespace matbench::cli {

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

can::TimeNs mono_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<can::TimeNs>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void log_frame(can::TrafficLog* log, const can::Frame& fr) {
  if (log) log->add(fr);
}

const char* kEmulateHelp =
    "usage: matbench emulate --can unix:PATH|IFACE [--rig-config FILE] [--sequence NAME|FILE] [--seed N]\n"
    "                        [--inject SPEC]... [--inject-after-syncs N] [--control PATH] [--log FILE]\n"
    "                        [--saved-mapping NODE:INDEX=ENTRY,...]... [--absent-mapping NODE:INDEX]...\n"
    "                        [--saved-cob-id NODE:INDEX=COBID]...\n"
    "Runs the simulated rig behind three emulated CANopen nodes (CiA 402 CST wheel drive, VACON-like\n"
    "VL roller drive, CiA 401 spray valve). For unix:PATH it creates the local bus at PATH.\n"
    "  --can SPEC             unix:PATH (local bus, created here) or a SocketCAN interface\n"
    "  --rig-config FILE      rig configuration JSON (node ids, scaling, timeouts; default: the bench)\n"
    "  --sequence NAME|FILE   the contact's curves and normal force (default paper-dry-wet); its steps\n"
    "                         are not played here: the master plays them, the spray arrives over CAN\n"
    "  --seed N               sensor-noise seed (default 1)\n"
    "  --inject SPEC          fault injection: drop-tpdo:N, delay-tpdo:N:PERIODS, freeze:N,\n"
    "                         fault:N[:CODE], heartbeat-stop:N, bus-off, clear (repeatable)\n"
    "  --inject-after-syncs N apply the --inject faults after N SYNCs (default 0: at once)\n"
    "  --control PATH         unix datagram socket: each datagram is one SPEC, answered 'ok' or the error\n"
    "  --log FILE             record every frame in candump -L format\n"
    "  --saved-mapping NODE:INDEX=ENTRY,...\n"
    "                         boot NODE (wheel, roller, spray or its id) with these CiA 301 entries\n"
    "                         (index << 16 | sub << 8 | bits) in mapping parameter INDEX, as a drive\n"
    "                         whose saved mapping differs, e.g. wheel:0x1600=0x60710010,0x60400010\n"
    "                         (controlword and target torque swapped); '=' alone: count 0 (repeatable)\n"
    "  --absent-mapping NODE:INDEX\n"
    "                         NODE has no mapping parameter INDEX (static PDO: abort 0x06020000)\n"
    "  --saved-cob-id NODE:INDEX=COBID\n"
    "                         boot with COB-ID COBID in communication parameter INDEX sub 1, e.g.\n"
    "                         wheel:0x1400=0x80000201 (RPDO1 invalid) (repeatable)\n";

}  // namespace

int emulate_main(int argc, char** argv) {
  std::string spec, rig_config, sequence = "paper-dry-wet", control, log_path;
  long long seed = 1, inject_after = 0;
  std::vector<can::Injection> injections;
  std::vector<std::string> saved_mappings, absent_mappings, saved_cob_ids;  // parsed once the nodes are known
  const auto bad = [](const std::string& m) {
    std::cerr << "matbench emulate: " << m << "\n(see 'matbench emulate --help')\n";
    return 2;
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kEmulateHelp;
      return 0;
    }
    if (i + 1 >= argc) return bad(a + " needs a value");
    const std::string v = argv[++i];
    try {
      if (a == "--can") spec = v;
      else if (a == "--rig-config") rig_config = v;
      else if (a == "--sequence") sequence = v;
      else if (a == "--control") control = v;
      else if (a == "--log") log_path = v;
      else if (a == "--seed" || a == "--inject-after-syncs") {
        std::size_t used = 0;
        const long long n = std::stoll(v, &used);
        if (used != v.size() || n < 0) return bad(a + " = " + v + " must be an integer >= 0");
        (a == "--seed" ? seed : inject_after) = n;
      } else if (a == "--inject") injections.push_back(can::parse_injection(v));
      else if (a == "--saved-mapping") saved_mappings.push_back(v);
      else if (a == "--absent-mapping") absent_mappings.push_back(v);
      else if (a == "--saved-cob-id") saved_cob_ids.push_back(v);
      else return bad("unknown option " + a);
    } catch (const std::invalid_argument& e) {
      return bad(e.what());
    } catch (const std::out_of_range&) {
      return bad(a + " = " + v + " is out of range");
    }
  }
  if (spec.empty()) return bad("--can is required (unix:PATH or a CAN interface)");
  try {
    can::EmulatorConfig ec;
    if (!rig_config.empty()) ec.link = can::load_rig_link_config(rig_config);
    try {
      for (const auto& t : saved_mappings) ec.saved_mappings.push_back(can::parse_saved_mapping(t, ec.link));
      for (const auto& t : absent_mappings) ec.absent_mappings.push_back(can::parse_absent_mapping(t, ec.link));
      for (const auto& t : saved_cob_ids) ec.saved_cob_ids.push_back(can::parse_saved_cob_id(t, ec.link));
      can::Emulator probe(ec);  // a node without that parameter: named before the bus is created
    } catch (const std::invalid_argument& e) {
      return bad(e.what());
    }
    ec.seed = static_cast<std::uint64_t>(seed);
    ec.rig.T_rated_W = ec.link.wheel.rated_torque_Nm;
    ec.rig.T_rated_R = ec.link.roller.rated_torque_Nm;
    ec.rig.r_W = ec.link.wheel.radius_m;
    ec.rig.Rg_W = ec.link.wheel.gear_ratio;
    ec.rig.r_R = ec.link.roller.radius_m;
    ec.rig.Rg_R = ec.link.roller.gear_ratio;
    const core::Sequence seq = core::load_sequence(sequence);
    can::Emulator emu(ec);
    emu.plant().set_normal_force(seq.normal_force_N);
    emu.plant().set_dry_curve(plant::AdhesionCurve(seq.dry));
    emu.plant().set_wet_curve(plant::AdhesionCurve(seq.wet));

    // The emulated drives answer each SYNC within the period: SCHED_FIFO where permitted (the
    // hub's forwarding thread inherits it).
    const auto rt = runtime::enter_realtime(70);
    if (!rt.sched_fifo) std::cerr << "matbench emulate: no SCHED_FIFO (" << rt.note << "): TPDOs may be late under load\n";
    std::unique_ptr<can::UnixBusHub> hub;
    std::unique_ptr<can::Transport> bus;
    std::string iface = spec;
    if (spec.rfind("unix:", 0) == 0) {
      hub = std::make_unique<can::UnixBusHub>(spec.substr(5));
      bus = hub->local_peer();
      iface = "unix";
    } else {
      bus = std::make_unique<can::SocketCanTransport>(spec);
    }
    int ctl = -1;
    if (!control.empty()) {
      ctl = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
      sockaddr_un addr{};
      addr.sun_family = AF_UNIX;
      if (control.size() >= sizeof addr.sun_path) return bad("--control path is too long");
      std::memcpy(addr.sun_path, control.c_str(), control.size() + 1);
      ::unlink(control.c_str());
      if (ctl < 0 || ::bind(ctl, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0)
        throw std::runtime_error("--control " + control + ": " + std::strerror(errno));
    }
    std::unique_ptr<can::TrafficLog> log;
    if (!log_path.empty()) log = std::make_unique<can::TrafficLog>(log_path, iface);
    ::signal(SIGINT, on_signal);
    ::signal(SIGTERM, on_signal);
    ::signal(SIGPIPE, SIG_IGN);
    emu.boot(mono_ns());
    std::cout << "emulating on " << spec << ": wheel node " << int(ec.link.wheel.node) << ", roller node "
              << int(ec.link.roller.node) << ", spray node " << int(ec.link.spray_node) << ", sequence " << seq.name
              << std::endl;
    bool injected = injections.empty();
    while (!g_stop) {
      const can::TimeNs now = mono_ns();
      const can::TimeNs next = emu.next_deadline();
      int timeout_ms = next == can::kNever ? 100 : static_cast<int>(std::clamp<can::TimeNs>((next - now) / 1'000'000, 0, 100));
      pollfd p[2] = {{bus->fd(), POLLIN, 0}, {ctl, POLLIN, 0}};
      ::poll(p, ctl >= 0 ? 2 : 1, timeout_ms);
      const can::TimeNs t = mono_ns();
      can::Frame f;
      std::int64_t ts;
      while (bus->receive(f, ts)) {
        log_frame(log.get(), f);
        emu.on_frame(f, t);
      }
      if (!injected && emu.syncs() >= static_cast<std::uint64_t>(inject_after)) {
        for (const auto& inj : injections) emu.inject(inj);
        injected = true;
        std::cerr << "matbench emulate: faults injected after " << emu.syncs() << " SYNCs\n";
      }
      if (ctl >= 0 && (p[1].revents & POLLIN)) {
        char buf[256];
        sockaddr_un from{};
        socklen_t flen = sizeof from;
        const ssize_t n = ::recvfrom(ctl, buf, sizeof buf - 1, 0, reinterpret_cast<sockaddr*>(&from), &flen);
        if (n > 0) {
          std::string cmd(buf, static_cast<std::size_t>(n));
          while (!cmd.empty() && (cmd.back() == '\n' || cmd.back() == '\r')) cmd.pop_back();
          std::string reply = "ok";
          try {
            emu.inject(can::parse_injection(cmd));
            std::cerr << "matbench emulate: injected " << cmd << " at SYNC " << emu.syncs() << "\n";
          } catch (const std::exception& e) {
            reply = e.what();
          }
          if (flen > sizeof(sa_family_t))
            ::sendto(ctl, reply.data(), reply.size(), 0, reinterpret_cast<sockaddr*>(&from), flen);
        }
      }
      emu.on_time(t);
      while (emu.pop_tx(f)) {
        log_frame(log.get(), f);
        bus->send(f);
      }
      if (!bus->link_up()) throw std::runtime_error("the bus " + spec + " closed");
    }
    log.reset();
    if (ctl >= 0) {
      ::close(ctl);
      ::unlink(control.c_str());
    }
    std::cerr << "matbench emulate: stopped after " << emu.syncs() << " SYNCs\n";
    return 0;
  } catch (const ParamError& e) {
    return bad(e.what());
  } catch (const std::exception& e) {
    std::cerr << "matbench emulate: " << e.what() << "\n";
    return 1;
  }
}

int can_status_main(int argc, char** argv) {
  if (argc != 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::cout << "usage: matbench can-status IFACE\n"
                 "Prints a SocketCAN interface's controller state, bitrate and error counters (libsocketcan).\n";
    return argc == 2 ? 0 : 2;
  }
  const std::string iface = argv[1];
  if (iface.rfind("unix:", 0) == 0) {
    std::cout << iface << ": local unix bus (no controller: no state, bitrate or error counters)\n";
    return 0;
  }
  int state = 0;
  if (can_get_state(iface.c_str(), &state) != 0) {
    std::cerr << "matbench can-status: " << iface << ": cannot read the CAN state (no such CAN interface, "
              << "or this kernel has no SocketCAN)\n";
    return 1;
  }
  static const char* names[] = {"error-active", "error-warning", "error-passive", "bus-off", "stopped", "sleeping"};
  can_bittiming bt{};
  can_berr_counter bc{};
  const bool have_bt = can_get_bittiming(iface.c_str(), &bt) == 0;
  const bool have_bc = can_get_berr_counter(iface.c_str(), &bc) == 0;
  std::cout << iface << ": state " << (state >= 0 && state < 6 ? names[state] : "unknown");
  if (have_bt) std::cout << ", bitrate " << bt.bitrate << " bit/s, sample point " << bt.sample_point / 10.0 << " %";
  if (have_bc) std::cout << ", tx errors " << bc.txerr << ", rx errors " << bc.rxerr;
  std::cout << "\n";
  return 0;
}

core::RunResult run_on_can(core::RunConfig cfg, const std::string& spec, const std::string& rig_config,
                           const std::function<void(const core::Sample&)>& on_sample) {
  const can::RigLinkConfig link = rig_config.empty() ? can::RigLinkConfig{} : can::load_rig_link_config(rig_config);
  can::apply_geometry(link, cfg.rig);
  cfg.period_s = link.period_s;
  // The link's freshness limit is the rig configuration's (the master enforces it per drive);
  // the supervisor's own limit must not be tighter than that (as CanRigService::prepare).
  cfg.safety.max_feedback_age_s =
      std::max(cfg.safety.max_feedback_age_s, (link.feedback_timeout_periods + 1) * link.period_s);
  can::CanRig rig(link, can::open_transport(spec.substr(4)));
  rig.connect(5.0);
  core::Run run(cfg, rig);
  const auto rt = runtime::enter_realtime(80);
  if (!rt.sched_fifo) std::cerr << "matbench run: no SCHED_FIFO (" << rt.note << ")\n";
  core::RunResult r{};
  const auto period_ns = static_cast<can::TimeNs>(cfg.period_s * 1e9);
  const double limit_s = cfg.sequence.duration_s + cfg.safety.arming_timeout_s + 60.0;
  const auto max_steps = static_cast<std::size_t>(limit_s / cfg.period_s);
  // Absolute deadlines; a period missed (the process was descheduled) is skipped, never caught
  // up in a burst: each SYNC must leave the drives a period to answer.
  can::TimeNs next = mono_ns();
  for (std::size_t k = 0; k < max_steps && !run.finished(); ++k) {
    const core::Sample& s = run.step(cfg.period_s);
    if (static_cast<core::RunState>(static_cast<int>(s.state)) != core::RunState::arming) {
      ++r.samples;
      if (on_sample) on_sample(s);
    }
    next += period_ns;
    const can::TimeNs now = mono_ns();
    if (now > next) next = now + period_ns / 2;  // late: re-anchor, half a period for the answers
    const timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
    ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
  }
  r.state = run.state();
  r.alarm = run.alarm();
  r.phases = run.metrics();
  if (!rig.fault_detail().empty()) std::cerr << "matbench run: " << rig.fault_detail() << "\n";
  if (std::getenv("MATBENCH_CAN_DEBUG")) std::cerr << rig.link_status().dump() << "\n";
  return r;
}

}  // namespace matbench::cli
