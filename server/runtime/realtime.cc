#include "server/runtime/realtime.h"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <cerrno>
#include <cstring>

namespace matbench::runtime {

RealtimeReport enter_realtime(int priority) {
  RealtimeReport r;
  // Memory first, so that the page faults of a later first touch cannot stall a period.
  // MCL_CURRENT only: MCL_FUTURE would pin everything the server allocates afterwards too
  // (350 MB after one run, measured), and leave_realtime() gives it all back.
  const int lock_result = mlockall(MCL_CURRENT) == 0 ? 0 : errno;
  r.memory_locked = lock_result == 0;
  if (!r.memory_locked) r.note += std::string("mlockall: ") + std::strerror(lock_result) + "; ";

  sched_param sp{};
  sp.sched_priority = priority;
  const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  r.sched_fifo = e == 0;
  r.priority = r.sched_fifo ? priority : 0;
  if (!r.sched_fifo) r.note += std::string("SCHED_FIFO: ") + std::strerror(e) + "; ";

  r.timer_slack_1ns = prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL) == 0;
  if (!r.timer_slack_1ns) r.note += std::string("PR_SET_TIMERSLACK: ") + std::strerror(errno) + "; ";
  if (r.note.size() >= 2) r.note.resize(r.note.size() - 2);
  return r;
}

void leave_realtime() {
  munlockall();
  sched_param sp{};
  sp.sched_priority = 0;
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
}

}  // namespace matbench::runtime
