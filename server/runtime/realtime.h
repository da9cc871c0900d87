#pragma once
// Real-time setup of the control-loop thread, each step optional: SCHED_FIFO, mlockall, minimal
// timer slack, and CPU affinity (the loop alone on the last allowed CPU, every other thread of
// the process off it). Without the privileges, or on one CPU, each call fails cleanly and the
// loop runs without it; the report says what it got and why not, for GET /status.
//
// Only the loop thread is raised: the publisher (hub), recorder, HTTP and export threads stay
// SCHED_OTHER at nice 0 (they are created before the loop enters real time, or by threads that
// are not real-time, and SCHED_FIFO is set per thread, never inherited by them).
#include <string>

#include "control/params.h"

namespace matbench::runtime {

//! Early wake-up of the realtime loop: it sleeps until `spin_us` before each deadline and busy-
//! waits the rest, so the timer's own wake-up latency is hidden. Chosen from measurements
//! (README, "Real-time loop"); 0 turns it off.
inline constexpr ParamSpec kSpinUsSpec{
    "spin_us", "us", 200, 0, 500,
    "the realtime loop wakes this early and spins to the deadline (0: off); costs this much CPU per period"};

//! What the real-time loop is asked to get (each part optional, see RealtimeReport).
struct RealtimeConfig {
  int priority = 80;                             //!< SCHED_FIFO priority of the loop, [1, 99]
  double spin_us = kSpinUsSpec.default_value;    //!< [us] early wake-up and spin before each deadline
  bool pin_cpu = true;                           //!< pin the loop to the last allowed CPU, others off it
  //! Throws ParamError naming the field, value and limit.
  void validate() const;
};

struct RealtimeReport {
  bool sched_fifo = false;     //!< the loop thread runs SCHED_FIFO
  int priority = 0;            //!< its SCHED_FIFO priority (0 when not)
  bool memory_locked = false;  //!< mlockall(MCL_CURRENT) succeeded
  bool timer_slack_1ns = false;//!< prctl(PR_SET_TIMERSLACK, 1) succeeded
  int cpu = -1;                //!< the CPU the loop is pinned to (-1: not pinned)
  int others_moved = 0;        //!< other threads of the process moved off that CPU
  std::string affinity_note;   //!< why it is not pinned, or what failed moving the others ("" when ok)
  std::string note;            //!< what failed and why ("" when everything succeeded)
};

//! Calling thread: SCHED_FIFO at `cfg.priority` if permitted, timer slack 1 ns, pinned to the
//! last allowed CPU with every other thread of the process moved off it (cfg.pin_cpu, two or
//! more allowed CPUs); process: mlockall(MCL_CURRENT) for the run. Never throws.
RealtimeReport enter_realtime(const RealtimeConfig& cfg);
//! The same without pinning (the CLI's headless CAN tools): SCHED_FIFO, mlockall, timer slack.
RealtimeReport enter_realtime(int priority);
//! Calling thread back to SCHED_OTHER, every thread back on all the CPUs it was allowed
//! (when enter_realtime pinned), and the process's memory unlocked: after every realtime run,
//! and before fast-paced runs (which must not starve the server).
void leave_realtime();

}  // namespace matbench::runtime
