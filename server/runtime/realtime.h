#pragma once
// Real-time setup of the control-loop thread, each step optional: SCHED_FIFO, mlockall, minimal
// timer slack. Without the privileges each call fails cleanly and the loop runs at normal
// priority; the report says what it got, for GET /status.
#include <string>

namespace matbench::runtime {

struct RealtimeReport {
  bool sched_fifo = false;     //!< the loop thread runs SCHED_FIFO
  int priority = 0;            //!< its SCHED_FIFO priority (0 when not)
  bool memory_locked = false;  //!< mlockall(MCL_CURRENT) succeeded
  bool timer_slack_1ns = false;//!< prctl(PR_SET_TIMERSLACK, 1) succeeded
  std::string note;            //!< what failed and why ("" when everything succeeded)
};

//! Calling thread: SCHED_FIFO at `priority` if permitted, timer slack 1 ns; process:
//! mlockall(MCL_CURRENT) for the run. Never throws.
RealtimeReport enter_realtime(int priority);
//! Calling thread back to SCHED_OTHER and the process's memory unlocked: after every realtime
//! run, and before fast-paced runs (which must not starve the server).
void leave_realtime();

}  // namespace matbench::runtime
