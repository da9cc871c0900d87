#include "server/runtime/runner.h"

#include "server/core/criteria.h"

#include <pthread.h>
#include <time.h>

#include <ctime>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <chrono>
#include <exception>
#include <iostream>
#include <thread>

#include "db/recorder.h"

namespace matbench::runtime {

const char* pace_name(Pace p) { return p == Pace::fast ? "fast" : "realtime"; }

std::optional<Pace> parse_pace(std::string_view s) {
  if (s == "realtime") return Pace::realtime;
  if (s == "fast") return Pace::fast;
  return std::nullopt;
}

const char* event_kind_name(EventKind k) {
  switch (k) {
    case EventKind::state: return "state";
    case EventKind::phase: return "phase";
    case EventKind::alarm: return "alarm";
    case EventKind::run_end: return "run_end";
  }
  return "state";
}

std::int64_t mono_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

double measured_period(std::int64_t wake_gap_ns, double period_s) {
  return std::clamp(static_cast<double>(wake_gap_ns) * 1e-9, 0.5 * period_s, 2.0 * period_s);
}

namespace {

constexpr std::int64_t kNsPerS = 1000000000LL;

//! Tells the CPU this is a spin-wait (saves power, yields the core's pipeline to its sibling).
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

timespec to_timespec(std::int64_t ns) {
  timespec ts;
  ts.tv_sec = static_cast<time_t>(ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(ns % kNsPerS);
  return ts;
}

//! Final REST status of a finished run. Operator abort and e-stop are `aborted` whatever
//! state the Run ended in; any other alarm is `faulted`.
const char* final_status(core::RunState s, core::Alarm a) {
  if (a == core::Alarm::abort_requested || a == core::Alarm::estop) return db::kStatusAborted;
  switch (s) {
    case core::RunState::completed: return db::kStatusCompleted;
    case core::RunState::aborted: return db::kStatusAborted;
    default: return db::kStatusFaulted;
  }
}

}  // namespace

Runner::Runner(db::RunStore& store, RigFactory factory, RunnerOptions opts)
    : store_(store), factory_(std::move(factory)), opts_(std::move(opts)),
      live_(opts_.live_capacity), events_(opts_.event_capacity) {}

Runner::~Runner() { shutdown(); }

void Runner::start() {
  rig_ = factory_(plant::RigConfig{}, 1);
  loop_thread_ = std::thread([this] { loop_main(); });
  publisher_thread_ = std::thread([this] { publisher_main(); });
  // Names for ps -L / top -H (15 characters at most): which thread is the loop.
  pthread_setname_np(loop_thread_.native_handle(), "matbench-loop");
  pthread_setname_np(publisher_thread_.native_handle(), "matbench-pub");
}

void Runner::shutdown() {
  {
    std::lock_guard lk(m_);
    stop_ = true;
  }
  stopping_ = true;
  estop_req_ = true;
  cv_.notify_all();
  if (loop_thread_.joinable()) loop_thread_.join();
  publisher_stop_ = true;
  if (publisher_thread_.joinable()) publisher_thread_.join();
}

ClaimResult Runner::claim() {
  if (stopping_) return ClaimResult::shutting_down;
  // Under the interlock's lock: an e-stop either latched before this (refused) or comes after
  // the claim, and then the loop applies it to this run before its first period.
  std::lock_guard lk(il_m_);
  if (interlock_.latched) return ClaimResult::interlocked;
  bool expected = false;
  if (!claimed_.compare_exchange_strong(expected, true)) return ClaimResult::busy;
  abort_req_ = false;  // a fresh claim: no abort carried over from before it
  return ClaimResult::ok;
}

void Runner::release_claim() { claimed_ = false; }

void Runner::latch(const std::string& reason, std::int64_t run) {
  {
    std::lock_guard lk(il_m_);
    if (interlock_.latched) return;  // the first cause stays until a reset
    interlock_.latched = true;
    interlock_.reason = reason;
    interlock_.run = run;
    interlock_.since = db::iso8601_now();
  }
  interlock_seq_.fetch_add(1);
}

Interlock Runner::interlock() const {
  std::lock_guard lk(il_m_);
  return interlock_;
}

nlohmann::json Runner::interlock_json() const {
  const Interlock il = interlock();
  return {{"latched", il.latched},
          {"reason", il.latched ? nlohmann::json(il.reason) : nlohmann::json(nullptr)},
          {"run", il.run ? nlohmann::json(il.run) : nlohmann::json(nullptr)},
          {"since", il.latched ? nlohmann::json(il.since) : nlohmann::json(nullptr)}};
}

std::string Runner::reset() {
  // The e-stop is applied by the loop thread within a period or two; give it up to 1 s (a
  // loaded machine).
  for (int i = 0; i < 1000 && estop_req_.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  {
    std::lock_guard lk(il_m_);
    if (!interlock_.latched) return "";
    if (claimed_.load() || active_id_.load() != 0 || queued_id_.load() != 0)
      return "a run is still active: wait until it has ended";
    if (estop_req_.load()) return "the e-stop is still being applied";
    if (rig_state_.load() == 1) return "the rig is not in its safe state";
    interlock_ = Interlock{};
  }
  interlock_seq_.fetch_add(1);
  return "";
}

void Runner::submit(std::int64_t id, core::RunConfig cfg, Pace pace) {
  {
    std::lock_guard lk(m_);
    pending_ = Job{id, std::move(cfg), pace};
  }
  queued_id_ = id;
  cv_.notify_all();
}

bool Runner::abort(std::int64_t id) {
  if (id == 0 || (active_id_.load() != id && queued_id_.load() != id)) return false;
  abort_req_ = true;
  return true;
}

void Runner::begin_shutdown() {
  stopping_ = true;
  estop_req_ = true;
  cv_.notify_all();
}

std::int64_t Runner::estop() {
  std::int64_t id = active_id_.load();
  if (id == 0) id = queued_id_.load();
  latch("estop", id);
  estop_req_ = true;
  cv_.notify_all();
  return id;
}

void Runner::push_event(const LoopEvent& e) {
  LoopEvent ordered = e;
  ordered.after_samples = live_pushed_;
  if (!events_.push(ordered)) events_lost_.fetch_add(1, std::memory_order_relaxed);
}

void Runner::push_simple(EventKind k, std::int64_t run, double t, const char* name) {
  LoopEvent e;
  e.kind = k;
  e.run_id = run;
  e.t = t;
  e.name = name;
  push_event(e);
}

void Runner::loop_main() {
  for (;;) {
    std::optional<Job> job;
    {
      std::unique_lock lk(m_);
      cv_.wait(lk, [&] { return stop_ || pending_.has_value() || estop_req_.load(); });
      if (pending_) {
        job = std::move(pending_);
        pending_.reset();
      } else if (stop_) {
        break;
      }
    }
    if (!job) {
      // E-stop with no run: the rig goes to its safe state (the interlock is latched already,
      // so a run claimed meanwhile will not start).
      if (estop_req_.load()) {
        rig_->safe_stop();
        rig_state_ = 2;
        estop_req_ = false;
      }
      continue;
    }
    run_job(*job);
    if (stopping_) {
      std::lock_guard lk(m_);
      if (!pending_) break;
    }
  }
  if (rig_) rig_->safe_stop();
}

//! One run being stepped: what claim_job built and the loop and finish_job share.
struct Runner::Active {
  std::int64_t id = 0;
  Pace pace = Pace::realtime;
  double period = 1e-3;
  std::unique_ptr<core::Run> run;
  std::unique_ptr<db::Recorder> rec;
  std::uint64_t max_steps = 0;
  std::uint64_t tail_steps = 0;   // post-stop recording after a run that did not complete
  // what the loop found
  bool shutdown_stop = false;
  bool loop_exception = false;
  bool recording_failed = false;
  std::uint64_t rec_drops = 0, live_drops = 0;
};

void Runner::run_job(Job& job) {
  auto a = claim_job(job);
  if (!a) return;
  step_loop(*a);
  finish_job(*a);
}

std::unique_ptr<Runner::Active> Runner::claim_job(Job& job) {
  auto a = std::make_unique<Active>();
  a->id = job.id;
  a->pace = job.pace;
  a->period = job.cfg.period_s > 0 ? job.cfg.period_s : 1e-3;
  std::string error;
  try {
    // A fresh simulated rig per run, built from the run's rig overrides and seed, so that a
    // server run is the same computation as `matbench run` with the same seed.
    // (A CAN rig too: a fresh SDO start-up per run.)
    if (opts_.prepare_run) opts_.prepare_run(job.cfg, a->id);
    if (opts_.rig_kind == "sim" || opts_.rig_kind == "can") rig_ = factory_(job.cfg.rig, job.cfg.seed);
    a->run = std::make_unique<core::Run>(job.cfg, *rig_);
    a->rec = std::make_unique<db::Recorder>(store_, a->id);
    store_.set_status(a->id, db::kStatusRunning);
  } catch (const std::exception& e) {
    error = e.what();
  }
  const Interlock il = interlock();
  if (!a->run || !a->rec || il.latched) {
    // Not started: an e-stop latched between the claim and here, or it could not be built.
    const bool interlocked = a->run && a->rec && il.latched;
    queued_id_ = 0;
    rig_->safe_stop();
    rig_state_ = 2;
    if (interlocked && estop_req_.load()) estop_req_ = false;  // applied: the rig is safe
    a->rec.reset();
    Finish f;
    f.id = a->id;
    f.status = interlocked ? db::kStatusAborted : db::kStatusFaulted;
    f.reason = interlocked ? "interlocked (" + il.reason + ") before it started" : "start failed: " + error;
    f.metrics = nlohmann::json::array();
    {
      std::lock_guard lk(fin_m_);
      finishes_.push_back(std::move(f));
    }
    claimed_ = false;
    LoopEvent e;
    e.kind = EventKind::run_end;
    e.run_id = a->id;
    e.name = interlocked ? db::kStatusAborted : db::kStatusFaulted;
    std::snprintf(e.reason, sizeof e.reason, "%s", interlocked ? "interlocked" : "start failed");
    push_event(e);
    return nullptr;
  }
  {
    std::lock_guard lk(info_m_);
    phase_names_.clear();
    for (const auto& p : job.cfg.sequence.phases()) phase_names_.push_back(p.name);
    run_strategy_ = job.cfg.strategy;
    period_s_ = a->period;
    if (a->pace == Pace::realtime) {
      rt_report_ = enter_realtime(opts_.realtime);
      rt_tried_ = true;
    } else {
      leave_realtime();
    }
  }
  // Bounded like run_simulated: the sequence plus arming and stopping never take longer.
  const double limit_s = job.cfg.sequence.duration_s + job.cfg.safety.arming_timeout_s + 60.0;
  a->max_steps = static_cast<std::uint64_t>(limit_s / a->period);
  a->tail_steps = static_cast<std::uint64_t>(job.cfg.safety.tail_record_s / a->period + 0.5);
  hist_.reset();
  overruns_ = 0;
  missed_periods_ = 0;
  cycles_ = 0;
  max_cycle_ns_ = 0;
  counters_run_ = a->id;
  recorder_dropped_run_ = 0;
  run_t_ = 0;
  run_phase_ = -1;
  run_state_ = static_cast<int>(a->run->state());
  run_pace_ = a->pace == Pace::realtime ? 0 : 1;
  rig_state_ = 1;
  active_id_ = a->id;
  queued_id_ = 0;
  return a;
}

void Runner::step_loop(Active& a) {
  core::Run& run = *a.run;
  db::Recorder& rec = *a.rec;
  const std::int64_t id = a.id;
  const double period = a.period;
  const std::int64_t period_ns = static_cast<std::int64_t>(period * 1e9 + 0.5);
  const bool realtime = a.pace == Pace::realtime;
  const std::int64_t spin_ns = static_cast<std::int64_t>(opts_.realtime.spin_us * 1000.0 + 0.5);
  std::int64_t prev_wake = mono_ns();
  std::int64_t deadline = prev_wake + period_ns;
  std::uint64_t steps = 0, tail = 0;

  // --- the loop: no allocation, lock, I/O, log, store or throw below this line until it ends ---
  // (fast pace alone may sleep below, waiting for the recorder: it has no deadline to keep)
  try {
  // After a run that did not complete, `tail_steps` more periods at zero torque are recorded
  // (Run::step keeps the drive disabled once final): the torque decay is in the record.
  while ((!run.finished() && steps++ < a.max_steps) ||
         (run.finished() && run.state() != core::RunState::completed && run.t() > 0 && tail++ < a.tail_steps &&
          !a.loop_exception)) {
    double dt = period;
    if (realtime) {
      // Sleep until spin_ns before the deadline, then spin: the timer's wake-up latency (tens
      // of us, more under load) falls inside the spin instead of after the deadline.
      const timespec ts = to_timespec(deadline - spin_ns);
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      }
      std::int64_t wake = mono_ns();
      while (wake < deadline) {
        cpu_relax();
        wake = mono_ns();
      }
      hist_.add(wake - deadline);
      dt = measured_period(wake - prev_wake, period);
      prev_wake = wake;
    }
    // The e-stop is consumed here and only here, by the run's transition to its safe state.
    if (estop_req_.exchange(false, std::memory_order_relaxed)) {
      run.request_estop();
      if (stopping_.load(std::memory_order_relaxed)) a.shutdown_stop = true;
    }
    if (abort_req_.exchange(false, std::memory_order_relaxed)) run.request_abort();
    if (!a.recording_failed && rec.failed()) {
      // The store refused a batch (disk full): a run that cannot be recorded is a fault. The
      // alarm goes live now; the torque ramps down and the run ends `faulted`.
      a.recording_failed = true;
      run.request_fault(core::Alarm::recording_failed);
      push_simple(EventKind::alarm, id, run.t(), core::alarm_name(core::Alarm::recording_failed));
    }

    core::StepEvents ev;
    const core::Sample& s = run.step(dt, &ev);
    const std::int64_t now = mono_ns();

    // Arming (roller spin-up before the sequence clock starts) is not recorded or plotted,
    // exactly like `matbench run`: the sequence time t starts with the running state.
    const bool arming = static_cast<core::RunState>(static_cast<int>(s.state)) == core::RunState::arming;
    if (!arming && !rec.try_push(s)) {
      // Fast pace has no deadline to keep: wait for the recorder rather than lose samples, so
      // a fast run's history is complete (bounded: ~4 s without progress, then it is a drop).
      bool stored = false;
      for (int tries = 0; !realtime && tries < 20000 && !stored; ++tries) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        stored = rec.try_push(s);
      }
      if (!stored && !rec.push(s)) ++a.rec_drops;  // push() counts it, once
    }
    recorder_dropped_run_.store(std::max<std::uint64_t>(a.rec_drops, rec.dropped()), std::memory_order_relaxed);
    if (!arming) {
      if (live_.push(LiveSample{s, id, now})) {
        ++live_pushed_;
      } else {
        ++a.live_drops;
        live_dropped_.fetch_add(1, std::memory_order_relaxed);
      }
    }
    if (ev.state_changed) push_simple(EventKind::state, id, s.t, core::run_state_name(run.state()));
    if (ev.phase_changed) {
      LoopEvent e;
      e.kind = EventKind::phase;
      e.run_id = id;
      e.t = s.t;
      e.phase_index = static_cast<int>(s.phase);
      const std::string& ph = run.phase();
      const std::size_t n = std::min(ph.size(), sizeof e.phase - 1);
      std::memcpy(e.phase, ph.data(), n);
      e.phase[n] = '\0';
      push_event(e);
    }
    if (ev.alarm != core::Alarm::none && ev.alarm != core::Alarm::recording_failed)
      push_simple(EventKind::alarm, id, s.t, core::alarm_name(ev.alarm));
    run_t_.store(s.t, std::memory_order_relaxed);
    run_phase_.store(static_cast<int>(s.phase), std::memory_order_relaxed);
    run_state_.store(static_cast<int>(run.state()), std::memory_order_relaxed);
    cycles_.fetch_add(1, std::memory_order_relaxed);

    if (realtime) {
      const std::int64_t end = mono_ns();
      const std::int64_t cyc = end - prev_wake;
      if (cyc > max_cycle_ns_.load(std::memory_order_relaxed))
        max_cycle_ns_.store(cyc, std::memory_order_relaxed);
      deadline += period_ns;
      if (end > deadline) {
        // Overrun: the cycle ended after the next deadline. Skip the deadlines already
        // missed instead of running a burst of catch-up periods.
        overruns_.fetch_add(1, std::memory_order_relaxed);
        const std::int64_t missed = (end - deadline) / period_ns + 1;
        missed_periods_.fetch_add(static_cast<std::uint64_t>(missed), std::memory_order_relaxed);
        deadline += missed * period_ns;
      }
    }
  }
  } catch (...) {
    // Nothing in the period should throw; if something does, the rig goes safe first.
    rig_->safe_stop();
    a.loop_exception = true;
  }
  // --- end of the real-time part ---
}

void Runner::finish_job(Active& a) {
  core::Run& run = *a.run;
  const core::RunState st = run.state();
  const core::Alarm alarm = run.alarm();
  Finish f;
  f.id = a.id;
  f.status = run.finished() && !a.loop_exception ? final_status(st, alarm) : db::kStatusFaulted;
  if (a.loop_exception) f.reason = "exception in the control loop";
  else if (a.shutdown_stop) f.reason = "server shutdown";
  else if (!run.finished()) f.reason = "step limit";
  else if (alarm != core::Alarm::none) f.reason = core::alarm_name(alarm);
  if (alarm == core::Alarm::drive_fault && !rig_->fault_detail().empty()) f.reason += ": " + rig_->fault_detail();
  if (f.status != db::kStatusCompleted) rig_->safe_stop();
  if (a.pace == Pace::realtime) leave_realtime();

  std::string record_error;
  try {
    a.rec->close();
  } catch (const std::exception& e) {
    record_error = e.what();
  }
  // Samples the store refused (a failed batch) are lost too: say so in the run's reason.
  const std::uint64_t rec_lost = std::max<std::uint64_t>(a.rec->dropped(), a.rec_drops);
  if (record_error.empty()) record_error = a.rec->last_error();
  if (rec_lost > 0 || !record_error.empty()) {
    // No SQL in a reason: the first line of the store's message, without the statement.
    std::string why = record_error.substr(0, record_error.find(" in: "));
    f.reason += std::string(f.reason.empty() ? "" : "; ") + "recording incomplete: " + std::to_string(rec_lost) +
                " samples not stored" + (why.empty() ? "" : " (" + why + ")");
    std::cerr << "matbench serve: run " << a.id << ": " << f.reason << "\n";
  }
  f.metrics = nlohmann::json::array();
  try {
    for (const auto& m : run.metrics()) f.metrics.push_back(core::to_json(m));
    // Each phase's criteria judged on its metrics (a run cut short cannot pass).
    f.verdict = core::apply_criteria(run.config().sequence, f.metrics, f.status == db::kStatusCompleted);
  } catch (const std::exception&) {
  }
  const bool realtime = a.pace == Pace::realtime;
  const LatencyStats ls = hist_.snapshot();
  const std::uint64_t cycles = cycles_.load(), missed = missed_periods_.load(), over = overruns_.load();
  // This run's own counts (the loop resets them at each run's start); "periods" is the number
  // of periods its time spanned, so cycles == periods means none was missed.
  f.timing = {{"pace", pace_name(a.pace)}, {"cycles", cycles}, {"periods", cycles + missed},
              {"wake_latency_us", {{"p50", ls.p50_us}, {"p99", ls.p99_us}, {"max", ls.max_us}, {"count", ls.count}}},
              {"overruns", over}, {"missed_periods", missed},
              {"recorder_dropped", rec_lost}, {"live_dropped", a.live_drops},
              {"max_cycle_us", static_cast<double>(max_cycle_ns_.load()) / 1000.0},
              {"sched_fifo", realtime && rt_report_.sched_fifo},
              {"memory_locked", realtime && rt_report_.memory_locked},
              {"timer_slack_1ns", realtime && rt_report_.timer_slack_1ns},
              {"cpu", realtime && rt_report_.cpu >= 0 ? nlohmann::json(rt_report_.cpu) : nlohmann::json(nullptr)},
              {"spin_us", realtime ? opts_.realtime.spin_us : 0.0}};
  total_runs_.fetch_add(1);
  total_cycles_.fetch_add(cycles);
  total_overruns_.fetch_add(over);
  total_missed_.fetch_add(missed);
  f.t = run.t();
  const std::string status = f.status, reason = f.reason;
  {
    std::lock_guard lk(fin_m_);
    finishes_.push_back(std::move(f));
  }
  recorder_dropped_run_ = 0;
  recorder_dropped_.fetch_add(rec_lost);
  a.rec.reset();
  const double t_end = run.t();
  a.run.reset();
  // Every run that ends faulted latches the interlock (an e-stop latched it already).
  if (status == db::kStatusFaulted) latch(reason.substr(0, reason.find(';')), a.id);
  rig_state_ = status == db::kStatusCompleted ? 0 : 2;
  active_id_ = 0;
  claimed_ = false;  // the rig is free before run_end reaches clients, so they may start the next

  LoopEvent e;
  e.kind = EventKind::run_end;
  e.run_id = a.id;
  e.t = t_end;
  e.name = status == db::kStatusCompleted ? db::kStatusCompleted
           : status == db::kStatusAborted ? db::kStatusAborted
                                          : db::kStatusFaulted;
  std::snprintf(e.reason, sizeof e.reason, "%s", reason.c_str());
  push_event(e);
}

nlohmann::json Runner::event_json(const LoopEvent& e) const {
  nlohmann::json j = {{"type", "event"}, {"event", event_kind_name(e.kind)}, {"run", e.run_id},
                      {"t", e.t}};
  switch (e.kind) {
    case EventKind::state: j["state"] = e.name; break;
    case EventKind::phase:
      j["phase"] = std::string(e.phase);
      j["index"] = e.phase_index;
      break;
    case EventKind::alarm: j["alarm"] = e.name; break;
    case EventKind::run_end:
      j["status"] = e.name;
      j["reason"] = e.reason;
      break;
  }
  return j;
}

namespace {
constexpr std::size_t kMaxUnstored = 100000;  // store writes kept for a retry (then counted lost)
}

bool Runner::store_op(StoreOp& op) {
  try {
    if (op.type.empty()) {  // the run's end: row, timing and run_end in one transaction
      const Finish& f = op.fin;
      store_.end_run(f.id, f.status, f.reason, f.metrics, f.verdict, f.t, f.timing, op.t, op.data);
    } else {
      store_.add_event(op.run, op.t, op.type, op.data);
    }
    return true;
  } catch (const db::RunNotFound&) {
    return true;  // deleted meanwhile: nothing to keep
  } catch (const std::exception&) {
    store_failures_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
}

void Runner::store_or_keep(StoreOp op) {
  std::lock_guard lk(unstored_m_);
  // In order: nothing overtakes a write that is waiting for its retry.
  if (unstored_.empty() && store_op(op)) return;
  if (unstored_.size() < kMaxUnstored) unstored_.push_back(std::move(op));
  else events_lost_.fetch_add(1, std::memory_order_relaxed);
}

std::int64_t Runner::retry_unstored() {
  std::lock_guard lk(unstored_m_);
  std::size_t done = 0;
  while (done < unstored_.size() && store_op(unstored_[done])) ++done;
  unstored_.erase(unstored_.begin(), unstored_.begin() + static_cast<std::ptrdiff_t>(done));
  for (const auto& op : unstored_)
    if (op.type.empty()) return op.fin.id;
  return unstored_.empty() ? 0 : unstored_.front().run;
}

void Runner::publisher_main() {
  std::vector<LiveSample> buf(4096);
  LoopEvent evs[64];
  std::vector<LoopEvent> pending;  // events waiting for the samples pushed before them
  std::uint64_t consumed = 0;      // live samples drained so far
  std::uint64_t interlock_seen = 0;
  std::int64_t last_retry_ns = 0;
  const auto tell = [&](const nlohmann::json& j) {
    try {
      if (listener_) listener_->on_event(j);
    } catch (const std::exception&) {  // a live-stream failure must not take the publisher down
    }
  };
  const auto deliver = [&](const LoopEvent& ev) {
    nlohmann::json j = event_json(ev);
    // The run's end is stored with its run_end, after every event it pushed before: the record
    // reads state, alarm, ..., timing, run_end in that order, and the final status never shows
    // without those two (one transaction, RunStore::end_run).
    std::optional<Finish> fin;
    if (ev.kind == EventKind::run_end) {
      std::lock_guard lk(fin_m_);
      for (auto it = finishes_.begin(); it != finishes_.end(); ++it)
        if (it->id == ev.run_id) {
          fin = std::move(*it);
          finishes_.erase(it);
          break;
        }
    }
    StoreOp op;
    op.run = ev.run_id;
    op.t = ev.t;
    op.type = event_kind_name(ev.kind);
    op.data = j;
    for (const char* k : {"type", "event", "run", "t"}) op.data.erase(k);
    if (fin) {  // the finish carries its run_end: stored together (store_op)
      op.type.clear();
      op.fin = std::move(*fin);
    }
    store_or_keep(std::move(op));
    tell(j);
  };
  for (;;) {
    const bool stop = publisher_stop_.load();
    std::size_t n;
    // Events after the samples the loop pushed before them: the events ring is drained second,
    // so an event can arrive here before the last samples of its period; it waits in `pending`
    // until those are delivered (a run_end then always follows its run's last samples).
    while ((n = events_.pop(evs, 64)) > 0) pending.insert(pending.end(), evs, evs + n);
    while ((n = live_.pop(buf.data(), buf.size())) > 0) {
      try {
        if (listener_) listener_->on_samples(std::span<const LiveSample>(buf.data(), n));
      } catch (const std::exception&) {
      }
      consumed += n;
    }
    std::size_t done = 0;
    while (done < pending.size() && (pending[done].after_samples <= consumed || stop)) deliver(pending[done++]);
    pending.erase(pending.begin(), pending.begin() + static_cast<std::ptrdiff_t>(done));
    if (const std::uint64_t seq = interlock_seq_.load(); seq != interlock_seen) {
      interlock_seen = seq;
      nlohmann::json j = interlock_json();
      j["type"] = "event";
      j["event"] = "interlock";
      tell(j);
    }
    const std::int64_t now = mono_ns();
    if (now - last_retry_ns > 1000000000LL) {  // the store refused writes: retry once a second
      last_retry_ns = now;
      bool any;
      {
        std::lock_guard lk(unstored_m_);
        any = !unstored_.empty();
      }
      if (any) retry_unstored();
    }
    if (listener_) listener_->on_tick(now);
    if (stop && live_.size() == 0 && events_.size() == 0 && pending.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  retry_unstored();
}

nlohmann::json Runner::status_json() const {
  static const char* rig_states[] = {"idle", "running", "safe_stopped"};
  nlohmann::json out;
  out["rig"] = {{"kind", opts_.rig_kind}, {"state", rig_states[std::clamp(rig_state_.load(), 0, 2)]}};
  if (opts_.link_status) out["rig"]["link"] = opts_.link_status();
  const std::int64_t id = active_id_.load();
  std::lock_guard lk(info_m_);
  const LatencyStats ls = hist_.snapshot();
  const nlohmann::json wake = {{"p50", ls.p50_us}, {"p99", ls.p99_us}, {"max", ls.max_us}, {"count", ls.count}};
  if (id != 0) {
    const int ph = run_phase_.load();
    std::string phase;
    if (ph >= 0 && static_cast<std::size_t>(ph) < phase_names_.size()) phase = phase_names_[ph];
    out["run"] = {{"id", id}, {"phase", phase.empty() ? nlohmann::json(nullptr) : nlohmann::json(phase)},
                  {"t", run_t_.load()},
                  {"state", core::run_state_name(static_cast<core::RunState>(run_state_.load()))},
                  {"strategy", run_strategy_}, {"pace", run_pace_.load() ? "fast" : "realtime"},
                  // This run's loop health so far (what its timing event will store).
                  {"cycles", cycles_.load()}, {"missed_periods", missed_periods_.load()},
                  {"overruns", overruns_.load()}, {"wake_latency_us", wake}};
  } else {
    out["run"] = nullptr;
  }
  const std::int64_t counted = counters_run_.load();
  const bool pinned = rt_report_.cpu >= 0;
  out["loop"] = {
      {"pace", run_pace_.load() ? "fast" : "realtime"},
      {"period_s", period_s_},
      {"run", counted ? nlohmann::json(counted) : nlohmann::json(nullptr)},
      {"cycles", cycles_.load()},
      {"wake_latency_us", wake},
      {"max_cycle_us", static_cast<double>(max_cycle_ns_.load()) / 1000.0},
      {"overruns", overruns_.load()},
      {"missed_periods", missed_periods_.load()},
      {"totals", {{"runs", total_runs_.load()}, {"cycles", total_cycles_.load()},
                  {"overruns", total_overruns_.load()}, {"missed_periods", total_missed_.load()}}},
      {"realtime", {{"tried", rt_tried_}, {"sched_fifo", rt_report_.sched_fifo},
                    {"priority", rt_report_.priority}, {"memory_locked", rt_report_.memory_locked},
                    {"timer_slack_1ns", rt_report_.timer_slack_1ns}, {"spin_us", opts_.realtime.spin_us},
                    {"affinity", {{"cpu", pinned ? nlohmann::json(rt_report_.cpu) : nlohmann::json(nullptr)},
                                  {"others_moved", rt_report_.others_moved},
                                  {"note", rt_tried_ ? rt_report_.affinity_note : std::string("no realtime run yet")}}},
                    {"note", rt_report_.note}}}};
  out["interlock"] = interlock_json();
  {
    std::lock_guard ulk(unstored_m_);
    out["store"] = {{"unstored_writes", unstored_.size()}, {"write_failures", store_failures_.load()}};
  }
  out["queues"] = {{"recorder_dropped", recorder_dropped_.load() + (id ? recorder_dropped_run_.load() : 0)},
                   {"live_dropped", live_dropped_.load()},
                   {"events_lost", events_lost_.load()},
                   {"live_capacity", live_.capacity()},
                   {"event_capacity", events_.capacity()}};
  return out;
}

}  // namespace matbench::runtime
