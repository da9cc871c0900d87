#pragma once
// Best-point memory shared by the MAT strategies SG, FLC and P&O, and ES for its scan and its
// restart after a large drop (issue 8, change detection): the best (slip, |mu^|) seen since the
// last detected change. When |mu^| falls below
// (1 - drop_rel) of the best, the strategy is told once to go back to the best point's slip (a
// sharp peak crossed in one step, or a drop of the curve: the search restarts where the peak
// was instead of walking down the falling side or to v_min). When |mu^| stays below for forget_s,
// the curve itself has dropped: the memory restarts from the present point and the strategy is
// told to restart its search at restart_rel of the present slip (on the flat far side of the new
// curve the slope is too small to find its peak; the rising side shows it). A rise replaces the
// best at once (and may start a scan, below). A return needs two consecutive updates
// below (one noisy sample of a low-adhesion torque must not move the command), a restart a drop of
// at least restart_drop (a large, sudden change: a gradual one, such as wetting, is followed by the
// search itself). drop_rel = 0 is off.
// Verification (Verify, off by default): a go-back (and optionally a restart) is a trial step,
// and the pair (the slip command the search left, |mu^| there) against (the target, |mu^| one
// update later) is a two-point gradient. When the target shows more than tol less than the point
// the search left, the jump went the wrong way (a curve that dropped at the same slip and now
// peaks at more slip, as paper-sim's P2 and P3 after P1's drop): the command goes back to where
// the search was, the memory restarts there, and the search continues away from the target,
// uphill by that gradient.
// Scan down after a rise (Scan; off at rise_rel 0, on by default in SG, FLC and P&O): a curve that
// rises may now peak at much less slip behind a flat tail (a table whose tail is flat from
// 0.29 m/s while its peak is at 0.06), where the local gradient is zero and no local search
// finds the peak. Once the memory has settled (its best point's slip has stayed within
// kScanSettleRel for settle_s), |mu^| above (1 + rise_rel) of the best of two updates before is
// a rise of the curve, whatever the slip does meanwhile: the wheel, caught by the higher
// adhesion, loses most of its slip for 0.1-0.3 s, so the command first holds the best point's slip until the slip is back within kScanSettleRel
// (at most kScanWaitS); there the memory restarts with the new curve's first point, and the
// command steps down to scan_rel of that slip, and on at each update while |mu^| stays within
// drop_rel of the best (the flat tail, or the rising peak), to v_floor; at the first worse point,
// or at the floor, it goes back to the best point seen and the search takes over. A rise whose
// peak is at the same or more slip costs the hold and one step down and back. Plain value
// type.
#include <cmath>

namespace matbench::control {

//! Schema descriptions of the two restart parameters, the same for every strategy that uses it.
inline constexpr const char* kRestartRelDoc =
    "change detection: after a detected drop (forget_s) the search restarts at this fraction "
    "of the present slip, on the new curve's rising side, where the slope shows the peak (on "
    "its flat far side it does not); 1 = stay";
inline constexpr const char* kRestartDropDoc =
    "the restart needs a drop of at least this fraction of the best (a sudden change); a "
    "smaller or gradual one (wetting) is left to the search, which the restart slowed "
    "(paper-sim P2 0.11 -> 0.64 s)";

inline constexpr const char* kVerifyDoc =
    "change detection, verification: 1 = a go-back of the memory is a trial: when one update "
    "later |mu^| there is lower by more than the tolerance than where the search was, the "
    "command goes back there, the memory restarts there and the search heads away from the "
    "best point's slip (after a drop at the same slip the new peak may lie at more slip: "
    "paper-sim P2/P3); 0 = go-backs are final (default: paper-sim P&O P2 0.34 -> 0.20 s, SG P3 "
    "0.30 -> 0.22 s with it, but the battery's misses and recovery medians move both ways by a "
    "few, docs/strategies.md)";
inline constexpr const char* kVerifyRestartDoc =
    "with verify: 1 = a restart lower is verified the same way; 0 = only go-backs (a jump down "
    "in slip reads low for a period while the wheel slows, so restarts after a fall to a lower "
    "peak were undone: battery misses up)";

inline constexpr const char* kScanRiseDoc =
    "change detection, scan after a rise: |mu^| this fraction above the best of two updates "
    "before, at nearly the same slip and once the best point has settled, is a rise of the "
    "curve; the command then scans down in slip (its new peak may lie at much less slip behind "
    "a flat tail, where the gradient is zero); 0 = off";
inline constexpr const char* kScanRelDoc =
    "scan after a rise: each scan step commands this fraction of the last; the scan goes on "
    "while |mu^| stays within drop_rel of the best, and returns to the best point at the first "
    "worse point or at the lowest slip";
inline constexpr const char* kScanSettleDoc =
    "scan after a rise: the best point's slip must have stayed within 20 % for this long before "
    "a rise counts (the search's own climb after engagement or a restart is no change)";

//! Slip band [-] relative to the best point's slip within which the memory counts as settled
//! and a rise as at the same slip: wider than a search's dither about a peak (P&O 10 % per
//! period), narrower than a climb.
inline constexpr double kScanSettleRel = 0.2;
//! [s] longest a scan holds its command for the slip to reach it (within kScanSettleRel) before
//! it reads the point anyway; the slip's collapse after a rise lasted 0.1-0.3 s in the battery.
inline constexpr double kScanWaitS = 0.5;

//! The scan down after a rise of the curve (off by default).
struct BestPointScan {
  double rise_rel = 0;    //!< [-] rise over the best of two updates before that starts a scan; <= 0 = off
  double scan_rel = 0.5;  //!< [-] each scan step commands this fraction of the last
  double settle_s = 1.0;  //!< [s] the best point's slip settled this long before a rise counts
  double v_floor = 0.05;  //!< [m/s] lowest slip the scan commands
};

//! The verification of BestPoint's jumps (off by default).
struct BestPointVerify {
  double tol = -1;        //!< [units of mu] |mu^| this much lower at the target undoes the jump; < 0 = off
  bool restarts = false;  //!< verify restarts too, not only go-backs
};

class BestPoint {
 public:
  enum class Action { none, back_to_best, restart, undo, scan };
  using Verify = BestPointVerify;
  using Scan = BestPointScan;
  //! One search update of interval dt [s] at filtered slip v [m/s] and mu^ mu: back_to_best when
  //! the command should go to v_best() (once per episode below the best), restart when the curve
  //! dropped (the memory now holds the present point), undo (verification) when the last jump
  //! found less than the point it left: the command goes back to v_from of that update.
  //! v_from [m/s] is the slip command the search holds at this update without the memory.
  //! scan (Scan): a rise of the curve starts a scan down, one step (Action::scan) per update,
  //! which ends with back_to_best. reach_rel > 0: a go-back whose target lies within reach_rel x
  //! v_best() of v_from is not asked for (none; it counts as the episode's one return), the
  //! search's own steps cover it (P&O's back_min_rel); a scan's return is always asked for.
  Action update(double v, double mu, double dt, double drop_rel, double forget_s, double restart_drop,
                Verify verify = {}, double v_from = 0, Scan scan = {}, double reach_rel = 0) {
    if (drop_rel <= 0) return Action::none;
    const double m = std::abs(mu);
    if (scan.rise_rel > 0) {
      Action a = Action::none;
      if (scan_update(v, m, dt, drop_rel, scan, a)) return a;
    }
    if (pending_) {  // the update after a verified jump
      pending_ = false;
      if (m < mu_from_ - verify.tol) {
        remember(v_from_, mu_from_);  // the best point known on this curve is where the search was
        below_s_ = 0;
        returned_ = false;
        ++undos_;
        return Action::undo;
      }
    }
    const Action a = decide(v, m, dt, drop_rel, forget_s, restart_drop, v_from, reach_rel);
    if (verify.tol >= 0 && (a == Action::back_to_best || (a == Action::restart && verify.restarts))) {
      pending_ = true;
      v_from_ = v_from;
      mu_from_ = m;
    }
    return a;
  }
  //! The slip command an action asks for: the best point's slip, restart_rel of the present
  //! slip v after a restart, or the slip the search left at the last jump (undo).
  double target(Action a, double v, double restart_rel) const {
    return a == Action::back_to_best ? v_ : a == Action::undo ? v_from_ : a == Action::scan ? v_scan_ : restart_rel * v;
  }
  double mu_best() const { return mu_; }    //!< [-] best |mu^| since the last detected change
  double v_best() const { return v_; }      //!< [m/s] slip where it was measured
  bool returned() const { return returned_; }  //!< went back in the present episode below
  int forgets() const { return forgets_; }  //!< detected changes (memory restarted)
  int undos() const { return undos_; }      //!< jumps undone by the verification
  int scans() const { return scans_; }      //!< scans started by a rise
  bool scanning() const { return scanning_; }  //!< a scan is under way

 private:
  // The scan's part of an update (scan.rise_rel > 0): true when it decided the update (action
  // a), false to leave it to the rest of the memory. The settling and the memory of two updates
  // before are tracked here.
  bool scan_update(double v, double m, double dt, double drop_rel, const Scan& scan, Action& a) {
    const Snapshot ref = before_;  // the memory before the previous update
    before_ = last_;
    if (scanning_) {
      last_ = before_ = {};
      // A scan point is read once the slip has reached the command (after a rise the wheel is
      // caught by the higher adhesion and its slip collapses for a few hundred ms).
      waited_s_ += dt;
      const bool arrived = std::abs(v - v_scan_) <= kScanSettleRel * v_scan_;
      if (!arrived && waited_s_ < kScanWaitS - 1e-9) {  // (a sum of dt may fall a hair short)
        a = Action::scan;  // hold the command
        return true;
      }
      waited_s_ = 0;
      if (fresh_) {  // the new curve's memory starts here, where the peak was, and the scan too
        fresh_ = false;
        remember(v, m);
        if (!arrived) {  // the slip never came back: no scan, the search goes on from here
          scanning_ = false;
          end_episode();
          return false;
        }
        v_scan_ = std::max(scan.scan_rel * v_scan_, scan.v_floor);
        a = Action::scan;
        return true;
      }
      if (m >= (1 - drop_rel) * mu_ && v_scan_ > scan.v_floor) {  // no worse: scan on
        if (m >= mu_) remember(v, m);
        v_scan_ = std::max(scan.scan_rel * v_scan_, scan.v_floor);
        a = Action::scan;
        return true;
      }
      if (m >= mu_) remember(v, m);  // at the floor: the floor may be the best
      scanning_ = false;
      end_episode();
      a = Action::back_to_best;
      return true;
    }
    // A rise counts against the memory as it was two updates before: the change of the curve
    // takes a filter time or two to show, and the slip meanwhile swings (the wheel is caught by
    // the higher adhesion), moving the best point. The scan first holds the slip where the peak
    // was until the wheel is back there, then reads the new curve's first point.
    if (ref.settled && m > (1 + scan.rise_rel) * ref.mu && ref.v > scan.v_floor) {
      scanning_ = true;
      fresh_ = true;
      below_s_ = 0;
      returned_ = false;
      pending_ = false;
      ++scans_;
      v_scan_ = ref.v;  // first back to where the peak was, for the new curve's first point
      waited_s_ = 0;
      last_ = before_ = {};
      a = Action::scan;
      return true;
    }
    // Settling: the best point's slip (after this update) against the anchor.
    const double v_after = m >= mu_ ? v : v_;
    if (std::abs(v_after - v_anchor_) > kScanSettleRel * v_anchor_ || v_anchor_ <= 0) {
      v_anchor_ = v_after;
      settled_s_ = 0;
    } else {
      settled_s_ += dt;
    }
    last_ = {std::max(mu_, m), v_anchor_, settled_s_ >= scan.settle_s};
    return false;
  }
  // After a scan: the search takes over from the best point, settling anew.
  void end_episode() {
    below_s_ = 0;
    returned_ = true;
    v_anchor_ = v_;
    settled_s_ = 0;
  }
  Action decide(double v, double m, double dt, double drop_rel, double forget_s, double restart_drop, double v_from,
                double reach_rel) {
    if (m >= mu_ || m >= (1 - drop_rel) * mu_) {
      if (m >= mu_) remember(v, m);
      below_s_ = 0;
      returned_ = false;
      return Action::none;
    }
    below_s_ += dt;
    if (below_s_ >= forget_s) {  // the curve itself dropped: restart the memory here
      const bool large = m < (1 - restart_drop) * mu_;
      remember(v, m);
      last_ = before_ = {};  // the scan's rise is measured on the new curve
      settled_s_ = 0;
      below_s_ = 0;
      returned_ = false;
      ++forgets_;
      return large ? Action::restart : Action::none;
    }
    if (returned_ || below_s_ < 1.5 * dt) return Action::none;  // two updates below
    returned_ = true;  // the episode's one return, made or left to the search
    if (std::abs(v_from - v_) < reach_rel * v_) return Action::none;  // within the search's reach
    return Action::back_to_best;
  }
  void remember(double v, double m) {
    mu_ = m;
    v_ = v;
  }
  double mu_ = 0, v_ = 0, below_s_ = 0;
  bool returned_ = false;
  int forgets_ = 0;
  bool pending_ = false;             // a verified jump was made at the last update
  double v_from_ = 0, mu_from_ = 0;  // the slip command it left, and |mu^| there
  int undos_ = 0;
  // Scan after a rise.
  bool scanning_ = false;
  double v_scan_ = 0;                 // [m/s] the slip the scan commands
  struct Snapshot {
    double mu = 0, v = 0;  // the best |mu^| and the settled slip
    bool settled = false;
  };
  Snapshot last_, before_;            // after the last update, and after the one before
  bool fresh_ = false;                // the next scan point restarts the memory
  double waited_s_ = 0;               // [s] the scan has held its command this long
  double v_anchor_ = 0, settled_s_ = 0;  // the settled best point's slip, and since when [s]
  int scans_ = 0;
};

}  // namespace matbench::control
