#pragma once
// Learned slip ceiling after a runaway (issue 8; shared by the slip-reference MAT strategies).
// On a sharp low-slip peak (peak at 0.05-0.1 m/s, falling side ~-1 per m/s) the slip loop cannot
// hold the wheel past the peak: the adhesion torque falls faster than the PI's kp raises it, the
// runaway (~2.5 ms time constant) is faster than the encoder window, and each time the search's
// reference crosses the peak the wheel runs to ~0.5 m/s within 20 ms. The PI pulls it back, the
// search climbs again, and the relaxation oscillation (~0.35 s) held the mean mu at ~86 % of the
// peak (P&O, battery-1-56). A gradual search step never makes the measured slip jump far above
// its command, a runaway always does: the slip more than jump_mps (and jump_rel of the command)
// above the last command it tracked. A second runaway at nearly the same command (within
// kCeilingConfirmRel) confirms it: a sharp peak runs away again and again where the search
// crosses it, a drop of the curve runs away once, at the old peak's slip, and a ceiling there
// held the search below the new curve's peak (paper-sim P3 search 0.36 -> 0.81 s for P&O without
// the confirmation). The ceiling is then (1 - margin) of that command (the reference at which
// the runaway started), held for hold_s after the last runaway (an unconfirmed first one is
// forgotten after hold_s too), or until the strategy releases it (the best-point memory
// restarted after a large drop of the curve), so a curve that changed can be explored again.
// On a sharp peak the cap sits just beyond the peak and the search's own perturbation finds the
// peak below it; on a flat curve no runaway happens and nothing changes. A runaway under the ceiling lowers it again. hold_s = 0 is off.
// The command counts as tracked while the slip is not more than half the jump above it (below
// it by any amount: P&O's command leads the slip by the PI error, ~0.04 m/s at a sharp peak): a
// command that jumps down (a go-back of the memory, a restart lower) leaves the last tracked
// command where the wheel still is, so it is no runaway. What is remembered is the lower of the
// command and the slip there: a capped P&O command that leads the slip is still reached by it
// once the PI's integrator has closed the error (battery-1-56 'before': 90.7 % of the peak with
// the command, 93.0 % with the lower of the two; battery phases < 0.97 P&O 101 -> 99).
// Release: hold_s after the last runaway, or a restart of the memory (a large drop of the
// curve); the memory's smaller changes (forgets) do not release it, since every runaway on a
// sharp peak is itself one (releasing there left battery-1-56 at 86 %), unless the level has
// fallen below (1 - ceiling_drop_rel) of the level at the last runaway (ceiling_drop_release: a drop
// in steps, each below a restart's; battery-5-32, an up-change to a peak at 0.46 m/s that read
// as a drop at the capped 0.08 m/s, P&O 70 -> 99.9 %). Plain value type.
#include <algorithm>
#include <cmath>
#include <limits>

namespace matbench::control {

inline constexpr const char* kCeilingHoldDoc =
    "learned ceiling (runaway_ceiling.h): after a runaway (the measured slip jumping far above "
    "the command, past a sharp peak) the slip command is capped at (1 - ceiling_margin) of "
    "where it started (once a second runaway there confirms it), for this long after "
    "the last runaway or until the best-point memory restarts after a large drop; 0 = off, and "
    "off with the memory (drop_rel = 0, the paper preset)";
inline constexpr const char* kCeilingMarginDoc =
    "learned ceiling: the cap is this fraction below where the runaway started (the lower of the "
    "slip command and the slip there; the loop runs away a little past the peak)";
inline constexpr const char* kCeilingJumpDoc =
    "learned ceiling: a runaway is the measured slip this far above where it last tracked the "
    "command (a sharp peak's runaway reaches ~0.5 m/s; a tracking slip is at most a few mm/s "
    "above its command)";
inline constexpr const char* kCeilingJumpRelDoc =
    "learned ceiling: ... and at least this fraction of that command above it (the wide "
    "plateaus' slip wanders more in absolute terms)";

inline constexpr const char* kCeilingDropReleaseDoc =
    "learned ceiling, with the best-point memory: 1 = a detected change of the curve (a forget of "
    "the memory) with the level below (1 - ceiling_drop_rel) of the level at the last runaway "
    "releases the cap, as a restart does, for a drop that came in steps each smaller than a "
    "restart's (an up-change to a peak at more slip reads as a drop at the capped slip); 0 = only "
    "a restart or the hold releases it";
inline constexpr const char* kCeilingDropRelDoc =
    "learned ceiling, ceiling_drop_release: the drop below the level at the last runaway that "
    "releases the cap at a forget; 0.3, the restart's drop in SG and FLC (P&O restarts at 0.35, "
    "but its ceiling releases at 0.3: battery-5-32 held at 0.78 of the peak otherwise)";
inline constexpr const char* kCeilingReleaseRelDoc =
    "learned ceiling, for a strategy without the best-point memory (whose restart releases it): "
    "the cap is released when the strategy's adhesion level falls below this share of its value "
    "at the last runaway (a drop of the curve runs the wheel away at the old peak's slip, which "
    "would otherwise confirm a cap below the new peak); 0 = never released by a drop";

//! A second runaway within this fraction of the first one's command confirms the ceiling: a
//! sharp peak runs away again and again at the same command, a drop of the curve once.
inline constexpr double kCeilingConfirmRel = 0.25;

struct RunawayCeiling {
  //! One control period. v_slip [m/s] measured, v_cmd [m/s] the search's slip command (NaN: no
  //! command known, the ceiling only ages). Returns the cap [m/s] (+inf while none).
  double step(double v_slip, double v_cmd, double dt, double hold_s, double margin, double jump_mps,
              double jump_rel) {
    if (hold_s <= 0) return cap_;
    if (std::isfinite(cap_) || std::isfinite(candidate_)) {
      held_s_ += dt;
      if (held_s_ >= hold_s) release();
    }
    if (!std::isfinite(v_slip) || !std::isfinite(v_cmd)) return cap_;
    const double jump = jump_mps;
    if (v_slip - v_cmd <= 0.5 * jump) {
      tracked_ = std::min(v_cmd, std::max(v_slip, 0.0));
    } else if (std::isfinite(tracked_) && tracked_ > 0 &&
               v_slip > tracked_ + std::max(jump, jump_rel * tracked_)) {
      ++runaways_;
      const bool same_point =
          std::isfinite(candidate_) && std::abs(tracked_ - candidate_) <= kCeilingConfirmRel * candidate_;
      const bool confirmed = std::isfinite(cap_) || same_point;
      if (confirmed) {
        cap_ = std::min(cap_, (1 - margin) * std::min(tracked_, finite_or_inf(candidate_)));
        candidate_ = std::numeric_limits<double>::quiet_NaN();
      } else {
        candidate_ = tracked_;
      }
      held_s_ = 0;
      tracked_ = std::numeric_limits<double>::quiet_NaN();  // one runaway, one step down
    }
    return cap_;
  }
  void release() {
    cap_ = std::numeric_limits<double>::infinity();
    candidate_ = std::numeric_limits<double>::quiet_NaN();
    held_s_ = 0;
  }
  //! The strategy's adhesion level (|torque| or |mu^|, as its memory reads it) this period: kept
  //! as the level of a runaway when step() has just counted one.
  void track_level(double level) {
    if (runaways_ == level_runaways_) return;
    level_runaways_ = runaways_;
    level_ = std::abs(level);
  }
  //! A level below rel x the level at the last runaway releases the ceiling: true if so. ES and
  //! PSO test it every period (a drop of the curve); P&O, SG and FLC at a forget of their memory
  //! (a drop that came in steps, each smaller than a restart's).
  bool release_below(double level, double rel) {
    if (runaways_ == 0 || !(std::abs(level) < rel * level_)) return false;
    release();
    return true;
  }
  //! Inactive (slip control not engaged): no command is tracked; the cap keeps aging.
  void untrack() { tracked_ = std::numeric_limits<double>::quiet_NaN(); }
  double cap() const { return cap_; }
  int runaways() const { return runaways_; }

 private:
  double cap_ = std::numeric_limits<double>::infinity();
  static double finite_or_inf(double x) { return std::isfinite(x) ? x : std::numeric_limits<double>::infinity(); }
  double candidate_ = std::numeric_limits<double>::quiet_NaN();  // first runaway's command, unconfirmed
  double held_s_ = 0;
  double tracked_ = std::numeric_limits<double>::quiet_NaN();
  int runaways_ = 0;
  double level_ = 0;        // adhesion level at the last runaway (track_level)
  int level_runaways_ = 0;  // runaways_ when it was taken
};

}  // namespace matbench::control
