#include "server/runtime/runner.h"

#include <time.h>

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

namespace {

constexpr std::int64_t kNsPerS = 1000000000LL;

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

bool Runner::try_claim() {
  if (stopping_) return false;
  bool expected = false;
  if (!claimed_.compare_exchange_strong(expected, true)) return false;
  abort_req_ = false;  // a fresh claim: no abort or e-stop carried over from before it
  estop_req_ = false;
  return true;
}

void Runner::release_claim() { claimed_ = false; }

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
  estop_req_ = true;
  cv_.notify_all();
  return active_id_.load();
}

void Runner::push_event(const LoopEvent& e) {
  LoopEvent ordered = e;
  ordered.after_samples = live_pushed_;
  if (!events_.push(ordered)) events_lost_.fetch_add(1, std::memory_order_relaxed);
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
      // E-stop with no run: the rig goes to its safe state all the same.
      if (estop_req_.exchange(false)) {
        rig_->safe_stop();
        rig_state_ = 2;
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

void Runner::run_job(Job& job) {
  const std::int64_t id = job.id;
  const double period = job.cfg.period_s > 0 ? job.cfg.period_s : 1e-3;
  const std::int64_t period_ns = static_cast<std::int64_t>(period * 1e9 + 0.5);
  const double dt_min = 0.5 * period, dt_max = 2.0 * period;
  const bool realtime = job.pace == Pace::realtime;

  // --- setup (outside the period: may allocate, lock, do I/O) ---
  std::unique_ptr<core::Run> run;
  std::unique_ptr<db::Recorder> rec;
  std::string error;
  try {
    // A fresh simulated rig per run, built from the run's rig overrides and seed, so that a
    // server run is the same computation as `matbench run` with the same seed.
    // (A CAN rig too: a fresh SDO start-up per run.)
    if (opts_.prepare_run) opts_.prepare_run(job.cfg, id);
    if (opts_.rig_kind == "sim" || opts_.rig_kind == "can") rig_ = factory_(job.cfg.rig, job.cfg.seed);
    run = std::make_unique<core::Run>(job.cfg, *rig_);
    rec = std::make_unique<db::Recorder>(store_, id);
    store_.set_status(id, db::kStatusRunning);
  } catch (const std::exception& e) {
    error = e.what();
  }
  if (!run || !rec) {
    queued_id_ = 0;
    try { store_.finish_run(id, db::kStatusFaulted, "start failed: " + error, nlohmann::json::array()); }
    catch (...) {}
    rig_->safe_stop();
    claimed_ = false;
    LoopEvent e;
    e.kind = EventKind::run_end;
    e.run_id = id;
    e.name = db::kStatusFaulted;
    std::snprintf(e.reason, sizeof e.reason, "%s", "start failed");
    push_event(e);
    return;
  }
  {
    std::lock_guard lk(info_m_);
    phase_names_.clear();
    for (const auto& p : job.cfg.sequence.phases()) phase_names_.push_back(p.name);
    run_strategy_ = job.cfg.strategy;
    period_s_ = period;
    if (realtime) {
      rt_report_ = enter_realtime(opts_.rt_priority);
      rt_tried_ = true;
    } else {
      leave_realtime();
    }
  }
  hist_.reset();
  overruns_ = 0;
  missed_periods_ = 0;
  cycles_ = 0;
  max_cycle_ns_ = 0;
  recorder_dropped_run_ = 0;
  run_t_ = 0;
  run_phase_ = -1;
  run_state_ = static_cast<int>(run->state());
  run_pace_ = realtime ? 0 : 1;
  rig_state_ = 1;
  active_id_ = id;
  queued_id_ = 0;

  bool shutdown_stop = false;
  std::int64_t prev_wake = mono_ns();
  std::int64_t deadline = prev_wake + period_ns;
  std::uint64_t rec_drops = 0, live_drops = 0;

  // Bounded like run_simulated: the sequence plus arming and stopping never take longer.
  const double limit_s = job.cfg.sequence.duration_s + job.cfg.safety.arming_timeout_s + 60.0;
  const auto max_steps = static_cast<std::uint64_t>(limit_s / period);
  std::uint64_t steps = 0;

  bool loop_exception = false;
  // --- the loop: no allocation, lock, I/O, log or throw below this line until it ends ---
  // (fast pace alone may sleep below, waiting for the recorder: it has no deadline to keep)
  try {
  while (!run->finished() && steps++ < max_steps) {
    double dt = period;
    if (realtime) {
      const timespec ts = to_timespec(deadline);
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      }
      const std::int64_t wake = mono_ns();
      hist_.add(wake - deadline);
      dt = std::clamp(static_cast<double>(wake - prev_wake) * 1e-9, dt_min, dt_max);
      prev_wake = wake;
    }
    if (estop_req_.exchange(false, std::memory_order_relaxed)) {
      run->request_estop();
      if (stopping_.load(std::memory_order_relaxed)) shutdown_stop = true;
    }
    if (abort_req_.exchange(false, std::memory_order_relaxed)) run->request_abort();

    core::StepEvents ev;
    const core::Sample& s = run->step(dt, &ev);
    const std::int64_t now = mono_ns();

    // Arming (roller spin-up before the sequence clock starts) is not recorded or plotted,
    // exactly like `matbench run`: the sequence time t starts with the running state.
    const bool arming = static_cast<core::RunState>(static_cast<int>(s.state)) == core::RunState::arming;
    if (!arming && !rec->push(s)) {
      if (realtime) {
        ++rec_drops;
        recorder_dropped_run_.store(rec_drops, std::memory_order_relaxed);
      } else {
        // Fast pace has no deadline to keep: wait for the recorder rather than lose samples,
        // so a fast run's history is complete (bounded: the writer drains the ring or fails).
        for (int tries = 0; !rec->push(s); ++tries) {
          if (tries > 20000) {  // ~4 s without progress: the store is stuck; count and go on
            ++rec_drops;
            recorder_dropped_run_.store(rec_drops, std::memory_order_relaxed);
            break;
          }
          std::this_thread::sleep_for(std::chrono::microseconds(200));
        }
      }
    }
    if (!arming) {
      if (live_.push(LiveSample{s, id, now})) {
        ++live_pushed_;
      } else {
        ++live_drops;
        live_dropped_.fetch_add(1, std::memory_order_relaxed);
      }
    }
    if (ev.state_changed) {
      LoopEvent e;
      e.kind = EventKind::state;
      e.run_id = id;
      e.t = s.t;
      e.name = core::run_state_name(run->state());
      push_event(e);
    }
    if (ev.phase_changed) {
      LoopEvent e;
      e.kind = EventKind::phase;
      e.run_id = id;
      e.t = s.t;
      e.phase_index = static_cast<int>(s.phase);
      const std::string& ph = run->phase();
      const std::size_t n = std::min(ph.size(), sizeof e.phase - 1);
      std::memcpy(e.phase, ph.data(), n);
      e.phase[n] = '\0';
      push_event(e);
    }
    if (ev.alarm != core::Alarm::none) {
      LoopEvent e;
      e.kind = EventKind::alarm;
      e.run_id = id;
      e.t = s.t;
      e.name = core::alarm_name(ev.alarm);
      push_event(e);
    }
    run_t_.store(s.t, std::memory_order_relaxed);
    run_phase_.store(static_cast<int>(s.phase), std::memory_order_relaxed);
    run_state_.store(static_cast<int>(run->state()), std::memory_order_relaxed);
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
    loop_exception = true;
  }
  // --- end of the real-time part ---

  recorder_dropped_run_ = 0;
  const core::RunState st = run->state();
  const core::Alarm alarm = run->alarm();
  const char* status = run->finished() && !loop_exception ? final_status(st, alarm) : db::kStatusFaulted;
  std::string reason;
  if (loop_exception) reason = "exception in the control loop";
  else if (shutdown_stop) reason = "server shutdown";
  else if (!run->finished()) reason = "step limit";
  else if (alarm != core::Alarm::none) reason = core::alarm_name(alarm);
  if (alarm == core::Alarm::drive_fault && !rig_->fault_detail().empty()) reason += ": " + rig_->fault_detail();
  if (std::strcmp(status, db::kStatusCompleted) != 0) rig_->safe_stop();

  nlohmann::json metrics = nlohmann::json::array();
  std::string record_error;
  try {
    rec->close();
  } catch (const std::exception& e) {
    record_error = e.what();
  }
  // Samples the store refused (a failed batch) are lost too: say so in the run's reason.
  const std::uint64_t rec_lost = std::max<std::uint64_t>(rec->dropped(), rec_drops);
  if (record_error.empty()) record_error = rec->last_error();
  if (rec_lost > rec_drops || !record_error.empty()) {
    reason += std::string(reason.empty() ? "" : "; ") + "recording incomplete: " + std::to_string(rec_lost) +
              " samples not stored" + (record_error.empty() ? "" : " (" + record_error + ")");
    std::cerr << "matbench serve: run " << id << ": " << reason << "\n";
  }
  rec_drops = rec_lost;
  try {
    for (const auto& m : run->metrics()) metrics.push_back(core::to_json(m));
  } catch (const std::exception&) {
  }
  try {
    store_.finish_run(id, status, reason, metrics);
    const LatencyStats ls = hist_.snapshot();
    store_.add_event(id, run->t(), "timing",
                     {{"pace", pace_name(job.pace)}, {"cycles", cycles_.load()},
                      {"wake_latency_us", {{"p50", ls.p50_us}, {"p99", ls.p99_us}, {"max", ls.max_us},
                                           {"count", ls.count}}},
                      {"overruns", overruns_.load()}, {"missed_periods", missed_periods_.load()},
                      {"recorder_dropped", rec_drops}, {"live_dropped", live_drops},
                      {"max_cycle_us", static_cast<double>(max_cycle_ns_.load()) / 1000.0},
                      {"sched_fifo", realtime && rt_report_.sched_fifo},
                      {"memory_locked", realtime && rt_report_.memory_locked},
                      {"timer_slack_1ns", realtime && rt_report_.timer_slack_1ns}});
  } catch (const std::exception& e) {
    std::cerr << "matbench serve: run " << id << ": could not store its end: " << e.what() << "\n";
  }
  recorder_dropped_.fetch_add(rec_drops);
  rec.reset();
  const double t_end = run->t();
  run.reset();
  rig_state_ = std::strcmp(status, db::kStatusCompleted) == 0 ? 0 : 2;
  active_id_ = 0;
  claimed_ = false;  // the rig is free before run_end reaches clients, so they may start the next

  LoopEvent e;
  e.kind = EventKind::run_end;
  e.run_id = id;
  e.t = t_end;
  e.name = status;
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

void Runner::publisher_main() {
  std::vector<LiveSample> buf(4096);
  LoopEvent evs[64];
  std::vector<LoopEvent> pending;  // events waiting for the samples pushed before them
  std::uint64_t consumed = 0;      // live samples drained so far
  const auto deliver = [&](const LoopEvent& ev) {
    nlohmann::json j = event_json(ev);
    try {
      nlohmann::json data = j;
      data.erase("type");
      data.erase("event");
      data.erase("run");
      data.erase("t");
      store_.add_event(ev.run_id, ev.t, event_kind_name(ev.kind), data);
    } catch (const std::exception&) {
    }
    try {
      if (listener_) listener_->on_event(j);
    } catch (const std::exception&) {  // a live-stream failure must not take the publisher down
    }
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
    if (listener_) listener_->on_tick(mono_ns());
    if (stop && live_.size() == 0 && events_.size() == 0 && pending.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

nlohmann::json Runner::status_json() const {
  static const char* rig_states[] = {"idle", "running", "safe_stopped"};
  nlohmann::json out;
  out["rig"] = {{"kind", opts_.rig_kind}, {"state", rig_states[std::clamp(rig_state_.load(), 0, 2)]}};
  if (opts_.link_status) out["rig"]["link"] = opts_.link_status();
  const std::int64_t id = active_id_.load();
  std::lock_guard lk(info_m_);
  if (id != 0) {
    const int ph = run_phase_.load();
    std::string phase;
    if (ph >= 0 && static_cast<std::size_t>(ph) < phase_names_.size()) phase = phase_names_[ph];
    out["run"] = {{"id", id}, {"phase", phase.empty() ? nlohmann::json(nullptr) : nlohmann::json(phase)},
                  {"t", run_t_.load()},
                  {"state", core::run_state_name(static_cast<core::RunState>(run_state_.load()))},
                  {"strategy", run_strategy_}, {"pace", run_pace_.load() ? "fast" : "realtime"}};
  } else {
    out["run"] = nullptr;
  }
  const LatencyStats ls = hist_.snapshot();
  out["loop"] = {
      {"pace", run_pace_.load() ? "fast" : "realtime"},
      {"period_s", period_s_},
      {"cycles", cycles_.load()},
      {"wake_latency_us", {{"p50", ls.p50_us}, {"p99", ls.p99_us}, {"max", ls.max_us}, {"count", ls.count}}},
      {"max_cycle_us", static_cast<double>(max_cycle_ns_.load()) / 1000.0},
      {"overruns", overruns_.load()},
      {"missed_periods", missed_periods_.load()},
      {"realtime", {{"tried", rt_tried_}, {"sched_fifo", rt_report_.sched_fifo},
                    {"priority", rt_report_.priority}, {"memory_locked", rt_report_.memory_locked},
                    {"timer_slack_1ns", rt_report_.timer_slack_1ns}, {"note", rt_report_.note}}}};
  out["queues"] = {{"recorder_dropped", recorder_dropped_.load() + (id ? recorder_dropped_run_.load() : 0)},
                   {"live_dropped", live_dropped_.load()},
                   {"events_lost", events_lost_.load()},
                   {"live_capacity", live_.capacity()},
                   {"event_capacity", events_.capacity()}};
  return out;
}

}  // namespace matbench::runtime
