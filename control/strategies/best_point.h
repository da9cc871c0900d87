#pragma once
// Best-point memory shared by the slip-reference MAT strategies SG and FLC (issue 8, change
// detection): the best (slip, |mu^|) seen since the last detected change. When |mu^| falls below
// (1 - drop_rel) of the best, the strategy is told once to go back to the best point's slip (a
// sharp peak crossed in one step, or a drop of the curve: the search restarts where the peak
// was instead of walking down the falling side or to v_min). When |mu^| stays below for forget_s,
// the curve itself has dropped: the memory restarts from the present point and the strategy is
// told to restart its search at restart_rel of the present slip (on the flat far side of the new
// curve the slope is too small to find its peak; the rising side shows it). A rise needs no
// detection: a better point replaces the best at once. A return needs two consecutive updates
// below (one noisy sample of a low-adhesion torque must not move the command), a restart a drop of
// at least restart_drop (a large, sudden change: a gradual one, such as wetting, is followed by the
// search itself). drop_rel = 0 is off. Plain value type.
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

class BestPoint {
 public:
  enum class Action { none, back_to_best, restart };
  //! One search update of interval dt [s] at filtered slip v [m/s] and mu^ mu: back_to_best when
  //! the command should go to v_best() (once per episode below the best), restart when the curve
  //! dropped (the memory now holds the present point).
  Action update(double v, double mu, double dt, double drop_rel, double forget_s, double restart_drop) {
    if (drop_rel <= 0) return Action::none;
    const double m = std::abs(mu);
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
      below_s_ = 0;
      returned_ = false;
      ++forgets_;
      return large ? Action::restart : Action::none;
    }
    if (returned_ || below_s_ < 1.5 * dt) return Action::none;  // two updates below
    returned_ = true;
    return Action::back_to_best;
  }
  //! The slip command an action asks for: the best point's slip, or restart_rel of the present
  //! slip v after a restart.
  double target(Action a, double v, double restart_rel) const {
    return a == Action::back_to_best ? v_ : restart_rel * v;
  }
  double mu_best() const { return mu_; }    //!< [-] best |mu^| since the last detected change
  double v_best() const { return v_; }      //!< [m/s] slip where it was measured
  bool returned() const { return returned_; }  //!< went back in the present episode below
  int forgets() const { return forgets_; }  //!< detected changes (memory restarted)

 private:
  void remember(double v, double m) {
    mu_ = m;
    v_ = v;
  }
  double mu_ = 0, v_ = 0, below_s_ = 0;
  bool returned_ = false;
  int forgets_ = 0;
};

}  // namespace matbench::control
