#pragma once
// The control-loop runner of `matbench serve`: one thread owns the Rig and the active Run and
// calls Run::step once per period (the Run wires read -> sequence -> control -> safety -> write
// -> publish inside step). Two paces:
//   realtime: absolute deadlines on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME), SCHED_FIFO
//             + mlockall when permitted, timer slack 1 ns, the loop alone on the last CPU (every
//             other thread moved off it); it sleeps until spin_us before each deadline and
//             busy-waits the rest (RealtimeConfig). The wake-up latency (wake - deadline)
//             goes into a fixed histogram; a cycle that ends after the next deadline is an
//             overrun, and the deadlines it missed are skipped (not caught up). The MEASURED
//             period (wake - previous wake) is passed to Run::step, clamped to
//             [0.5, 2] x nominal so that one late cycle cannot destabilise the controller.
//   fast:     simulated rig only; nominal period, no sleeping (same numbers as `matbench run`).
// Inside the period nothing blocks, allocates, logs or throws: samples go to the Recorder and to
// the live ring (both bounded, drops counted); events (state, phase, alarm, run end) go to a
// separate event ring that a publisher thread drains every millisecond into the run store
// (add_event) and the live listener, so they are never dropped in practice (a full event ring
// would be counted as events_lost).
#include <nlohmann/json.hpp>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "db/run_store.h"
#include "server/core/rig_interface.h"
#include "server/core/run.h"
#include "server/core/sample.h"
#include "server/runtime/latency_histogram.h"
#include "server/runtime/realtime.h"
#include "server/runtime/spsc_ring.h"

namespace matbench::runtime {

enum class Pace { realtime, fast };
const char* pace_name(Pace p);
std::optional<Pace> parse_pace(std::string_view s);

//! One published sample with its run and the CLOCK_MONOTONIC time it left the loop [ns].
struct LiveSample {
  core::Sample s;
  std::int64_t run_id = 0;
  std::int64_t pub_ns = 0;
};

enum class EventKind : int { state, phase, alarm, run_end };

//! The rig's interlock: latched by every E-STOP and by every run that ends `faulted`; while it
//! is latched no run may start. Only Runner::reset() (POST /api/v1/reset) clears it, and only
//! once the rig is in its safe state.
struct Interlock {
  bool latched = false;
  std::string reason;       //!< "estop" or the alarm of the faulted run ("" when clear)
  std::int64_t run = 0;     //!< the run it stopped (0: none)
  std::string since;        //!< ISO-8601 UTC time it latched ("" when clear)
};

//! Why a claim was refused.
enum class ClaimResult { ok, busy, interlocked, shutting_down };
const char* event_kind_name(EventKind k);

//! Plain event record written by the loop (no allocation): names are static strings or copied
//! into the fixed buffer.
struct LoopEvent {
  EventKind kind = EventKind::state;
  std::int64_t run_id = 0;
  double t = 0;                //!< [s] run time
  const char* name = "";       //!< state / alarm name or final status (static strings)
  char reason[160] = {};       //!< run_end: reason ("" when completed), truncated
  int phase_index = -1;        //!< phase: metrics phase index
  char phase[48] = {};         //!< phase: name (truncated)
  std::uint64_t after_samples = 0;  //!< live samples pushed before it: the publisher sends it
                                    //!< only after those, so run_end follows its run's samples
};

//! Receives what the publisher thread drains. All calls come from that one thread.
class LiveListener {
 public:
  virtual ~LiveListener() = default;
  virtual void on_samples(std::span<const LiveSample> batch) = 0;
  //! An event as JSON {"type":"event","event":...,"run":id,"t":...,...}; already stored.
  virtual void on_event(const nlohmann::json& event) = 0;
  //! Called about every millisecond with CLOCK_MONOTONIC now [ns] (for batching).
  virtual void on_tick(std::int64_t now_ns) = 0;
};

using RigFactory =
    std::function<std::unique_ptr<core::Rig>(const plant::RigConfig& cfg, std::uint64_t seed)>;

struct RunnerOptions {
  std::string rig_kind = "sim";        //!< "sim" allows fast pace
  //! The drive link's state for GET /status ("rig"."link"; CAN rig), empty = none. Thread-safe.
  std::function<nlohmann::json()> link_status;
  //! Adjusts a run's configuration to the rig before it starts (CAN rig: geometry and
  //! feedback limits from the rig configuration), empty = none.
  std::function<void(core::RunConfig&, std::int64_t run_id)> prepare_run;
  std::size_t live_capacity = 1 << 15; //!< [samples] loop -> publisher ring
  std::size_t event_capacity = 4096;   //!< [events] loop -> publisher ring
  RealtimeConfig realtime;             //!< realtime pace: SCHED_FIFO priority, spin, affinity
};

//! CLOCK_MONOTONIC now [ns].
std::int64_t mono_ns();

//! The period the realtime loop hands to Run::step: the measured time between two wake-ups
//! [ns], clamped to [0.5, 2] x the nominal `period_s` so that one late cycle (a hiccup of the
//! machine) cannot destabilise the controller [s].
double measured_period(std::int64_t wake_gap_ns, double period_s);

class Runner {
 public:
  Runner(db::RunStore& store, RigFactory factory, RunnerOptions opts = {});
  ~Runner();  //!< shutdown()
  Runner(const Runner&) = delete;
  Runner& operator=(const Runner&) = delete;

  //! Before start(): where live samples and events go (may stay null).
  void set_listener(LiveListener* l) { listener_ = l; }
  //! Creates the rig and starts the loop and publisher threads.
  void start();
  //! E-stops an active run (reason "server shutdown"), waits for it to be recorded, joins.
  void shutdown();
  //! First step of a shutdown, callable from a signal handler's context: no new runs, and the
  //! active run is e-stopped at once (reason "server shutdown"). shutdown() then joins.
  void begin_shutdown();

  //! Claims the rig for a new run: refused while another run holds it, while the interlock is
  //! latched (REST 409 for both) and during shutdown.
  ClaimResult claim();
  bool try_claim() { return claim() == ClaimResult::ok; }
  //! The interlock now, and as JSON for /status and the live stream.
  Interlock interlock() const;
  nlohmann::json interlock_json() const;
  //! Clears the interlock. Returns "" when cleared (or already clear), else why not: a run is
  //! still active or being started, the e-stop is still being applied, the rig is not safe.
  std::string reset();
  //! Store writes that failed (disk full): the end of a run, its events. Retried about every
  //! second by the publisher; retry_unstored() tries now. Returns the id of the oldest run
  //! whose end is still not stored (0: nothing pending).
  std::int64_t retry_unstored();
  //! Gives a claim back without starting (e.g. the run could not be created).
  void release_claim();
  //! Starts a claimed run (already created in the store as `queued`).
  void submit(std::int64_t id, core::RunConfig cfg, Pace pace);

  //! Forwards an operator abort to the active run; false if `id` is not the active run.
  bool abort(std::int64_t id);
  //! Emergency stop: latches the interlock, then forwards to the active run (or the run being
  //! started), or Rig::safe_stop() when idle. Returns the run it stopped (0 when none).
  //! Idempotent, always accepted; only the loop's transition to the safe state consumes it.
  std::int64_t estop();

  std::int64_t active_id() const { return active_id_.load(); }
  const std::string& rig_kind() const { return opts_.rig_kind; }
  bool supports_fast() const { return opts_.rig_kind == "sim"; }
  //! GET /status fragments: "rig", "run", "loop", "queues" (recorder/live/events).
  nlohmann::json status_json() const;
  LatencyStats latency() const { return hist_.snapshot(); }
  std::uint64_t overruns() const { return overruns_.load(); }

 private:
  struct Job {
    std::int64_t id = 0;
    core::RunConfig cfg;
    Pace pace = Pace::realtime;
  };
  //! What the end of a run stores, handed from the loop thread to the publisher, which stores
  //! it after the run's last events and before its run_end (so the record is in order).
  struct Finish {
    std::int64_t id = 0;
    std::string status, reason, verdict;
    nlohmann::json metrics, timing;
    double t = 0;
  };
  //! A store write the publisher could not do (disk full), kept to retry in order.
  struct StoreOp {
    std::int64_t run = 0;
    double t = 0;
    std::string type;      //!< event type; "" = a Finish
    nlohmann::json data;
    Finish fin;
  };
  struct Active;  // one run being stepped (runner.cc)
  void loop_main();
  void run_job(Job& job);
  std::unique_ptr<Active> claim_job(Job& job);
  void step_loop(Active& a);
  void finish_job(Active& a);
  void publisher_main();
  void push_event(const LoopEvent& e);
  void push_simple(EventKind k, std::int64_t run, double t, const char* name);
  nlohmann::json event_json(const LoopEvent& e) const;
  void latch(const std::string& reason, std::int64_t run);
  bool store_op(StoreOp& op);       // publisher: true when stored
  void store_or_keep(StoreOp op);   // publisher: store now, or keep for a retry

  db::RunStore& store_;
  RigFactory factory_;
  RunnerOptions opts_;
  LiveListener* listener_ = nullptr;
  std::unique_ptr<core::Rig> rig_;  // loop thread only (after start)

  SpscRing<LiveSample> live_;
  SpscRing<LoopEvent> events_;

  std::mutex m_;
  std::condition_variable cv_;
  std::optional<Job> pending_;   // guarded by m_
  bool stop_ = false;            // guarded by m_
  std::atomic<bool> stopping_{false};

  std::atomic<bool> claimed_{false};
  std::atomic<std::int64_t> active_id_{0};
  std::atomic<std::int64_t> queued_id_{0};  // submitted, not yet stepping
  std::atomic<bool> abort_req_{false};
  std::atomic<bool> estop_req_{false};
  std::atomic<bool> publisher_stop_{false};

  // Live view of the active run (written by the loop thread).
  std::atomic<double> run_t_{0};
  std::atomic<int> run_phase_{-1};
  std::atomic<int> run_state_{0};
  std::atomic<int> run_pace_{0};
  std::atomic<int> rig_state_{0};  // 0 idle, 1 running, 2 safe-stopped
  mutable std::mutex info_m_;
  std::vector<std::string> phase_names_;  // guarded by info_m_
  std::string run_strategy_;              // guarded by info_m_
  RealtimeReport rt_report_;              // guarded by info_m_
  bool rt_tried_ = false;                 // guarded by info_m_
  double period_s_ = 1e-3;                // guarded by info_m_

  LatencyHistogram hist_;
  std::atomic<std::uint64_t> overruns_{0};
  std::atomic<std::uint64_t> missed_periods_{0};
  std::atomic<std::uint64_t> cycles_{0};
  std::atomic<std::uint64_t> live_dropped_{0};
  std::atomic<std::uint64_t> events_lost_{0};
  std::uint64_t live_pushed_ = 0;  // loop thread only: live samples pushed so far
  std::atomic<std::uint64_t> recorder_dropped_{0};
  std::atomic<std::uint64_t> recorder_dropped_run_{0};
  std::atomic<std::int64_t> max_cycle_ns_{0};
  std::atomic<std::int64_t> counters_run_{0};  // the run the per-run counters above belong to
  // Since the server started (all runs): the per-run counters are added at each run's end.
  std::atomic<std::uint64_t> total_runs_{0}, total_cycles_{0}, total_overruns_{0}, total_missed_{0};

  mutable std::mutex il_m_;
  Interlock interlock_;                  // guarded by il_m_
  std::atomic<std::uint64_t> interlock_seq_{0};  // bumped on every change (publisher tells clients)

  std::mutex fin_m_;
  std::vector<Finish> finishes_;         // guarded by fin_m_: ends waiting for their run_end
  mutable std::mutex unstored_m_;
  std::vector<StoreOp> unstored_;        // guarded by unstored_m_ (bounded: kMaxUnstored)
  std::atomic<std::uint64_t> store_failures_{0};

  std::thread loop_thread_, publisher_thread_;
};

}  // namespace matbench::runtime
