#include "server/runtime/realtime.h"

#include <dirent.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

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

void RealtimeConfig::validate() const {
  check_param(kSpinUsSpec, spin_us);
  if (priority < 1 || priority > 99)
    throw ParamError("priority", "priority = " + std::to_string(priority) + " is not a SCHED_FIFO priority in [1, 99]");
}

namespace {

//! What enter_realtime changed about affinity, for leave_realtime to undo (loop thread only:
//! both are called from the one loop thread).
struct Pinning {
  bool active = false;
  cpu_set_t self_mask{};                              // the loop thread's mask before
  std::vector<std::pair<pid_t, cpu_set_t>> others;    // other threads' masks before
};
Pinning g_pin;

pid_t gettid_() { return static_cast<pid_t>(::syscall(SYS_gettid)); }

//! Thread ids of this process (from /proc/self/task), the calling thread excluded.
std::vector<pid_t> other_threads() {
  std::vector<pid_t> out;
  const pid_t self = gettid_();
  DIR* d = ::opendir("/proc/self/task");
  if (!d) return out;
  while (const dirent* e = ::readdir(d)) {
    const pid_t tid = static_cast<pid_t>(std::atoi(e->d_name));
    if (tid > 0 && tid != self) out.push_back(tid);
  }
  ::closedir(d);
  return out;
}

//! Pins the calling thread to the last CPU it may use and moves every other thread of the
//! process off that CPU. Fills r.cpu / r.others_moved / r.affinity_note.
void pin_loop(RealtimeReport& r) {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof allowed, &allowed) != 0) {
    r.affinity_note = std::string("sched_getaffinity: ") + std::strerror(errno);
    return;
  }
  const int n = CPU_COUNT(&allowed);
  if (n < 2) {
    r.affinity_note = "one CPU allowed (" + std::to_string(sysconf(_SC_NPROCESSORS_ONLN)) +
                      " online): nothing to keep off the loop's CPU";
    return;
  }
  int cpu = -1;
  for (int c = CPU_SETSIZE - 1; c >= 0 && cpu < 0; --c)
    if (CPU_ISSET(c, &allowed)) cpu = c;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(cpu, &one);
  if (sched_setaffinity(0, sizeof one, &one) != 0) {
    r.affinity_note = std::string("sched_setaffinity(loop, cpu ") + std::to_string(cpu) + "): " + std::strerror(errno);
    return;
  }
  g_pin.active = true;
  g_pin.self_mask = allowed;
  g_pin.others.clear();
  r.cpu = cpu;
  int failed = 0, last_errno = 0;
  for (const pid_t tid : other_threads()) {
    cpu_set_t m;
    CPU_ZERO(&m);
    if (sched_getaffinity(tid, sizeof m, &m) != 0) continue;  // exited meanwhile
    if (!CPU_ISSET(cpu, &m)) continue;
    cpu_set_t off = m;
    CPU_CLR(cpu, &off);
    if (CPU_COUNT(&off) == 0) continue;  // a thread pinned to that CPU alone by someone else: leave it
    if (sched_setaffinity(tid, sizeof off, &off) == 0) {
      g_pin.others.emplace_back(tid, m);
      ++r.others_moved;
    } else {
      ++failed;
      last_errno = errno;
    }
  }
  if (failed > 0)
    r.affinity_note = std::to_string(failed) + " other threads could not be moved off cpu " + std::to_string(cpu) +
                      ": " + std::strerror(last_errno);
}

void unpin_loop() {
  if (!g_pin.active) return;
  sched_setaffinity(0, sizeof g_pin.self_mask, &g_pin.self_mask);
  // Threads started during the run inherited a mask without the loop's CPU: every thread not
  // saved goes back to what the loop thread was allowed.
  for (const pid_t tid : other_threads()) {
    const cpu_set_t* m = &g_pin.self_mask;
    for (const auto& [t, saved] : g_pin.others)
      if (t == tid) m = &saved;
    sched_setaffinity(tid, sizeof *m, m);  // ESRCH (exited) is fine
  }
  g_pin.others.clear();
  g_pin.active = false;
}

}  // namespace

RealtimeReport enter_realtime(const RealtimeConfig& cfg) {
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
  sp.sched_priority = cfg.priority;
  const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  r.sched_fifo = e == 0;
  r.priority = r.sched_fifo ? cfg.priority : 0;
  if (!r.sched_fifo) r.note += std::string("SCHED_FIFO: ") + std::strerror(e) + "; ";

  r.timer_slack_1ns = prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL) == 0;
  if (!r.timer_slack_1ns) r.note += std::string("PR_SET_TIMERSLACK: ") + std::strerror(errno) + "; ";

  if (cfg.pin_cpu) pin_loop(r);
  else r.affinity_note = "off (not asked for)";
  if (r.cpu < 0) r.note += "affinity: " + r.affinity_note + "; ";
  if (r.note.size() >= 2) r.note.resize(r.note.size() - 2);
  return r;
}

RealtimeReport enter_realtime(int priority) {
  RealtimeConfig cfg;
  cfg.priority = priority;
  cfg.pin_cpu = false;
  return enter_realtime(cfg);
}

void leave_realtime() {
  if (!kSanitized) munlockall();
  sched_param sp{};
  sp.sched_priority = 0;
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
  unpin_loop();
}

}  // namespace matbench::runtime
