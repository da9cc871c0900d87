#include "server/runtime/realtime.h"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <cerrno>
#include <cstring>

namespace matbench::runtime {

namespace {
// Under a sanitizer (scripts/sanitize, scripts/fuzz) the process maps terabytes of shadow
// memory: locking it all would exhaust RAM, so memory is not locked there (and /status says so).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif
}  // namespace

RealtimeReport enter_realtime(int priority) {
  RealtimeReport r;
  // Memory first, so that the page faults of a later first touch cannot stall a period.
  // MCL_CURRENT only: MCL_FUTURE would pin everything the server allocates afterwards too
  // (350 MB after one run, measured), and leave_realtime() gives it all back.
  if (kSanitized) {
    r.note += "mlockall: skipped under a sanitizer (shadow memory); ";
  } else {
    const int lock_result = mlockall(MCL_CURRENT) == 0 ? 0 : errno;
    r.memory_locked = lock_result == 0;
    if (!r.memory_locked) r.note += std::string("mlockall: ") + std::strerror(lock_result) + "; ";
  }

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
  if (!kSanitized) munlockall();
  sched_param sp{};
  sp.sched_priority = 0;
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
}

}  // namespace matbench::runtime
