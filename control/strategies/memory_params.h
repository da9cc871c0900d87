#pragma once
// Schema rows that several strategies share word for word: the best-point memory's restart and
// scan steps (P&O, SG, FLC; best_point.h) and the learned runaway ceiling (all five;
// runaway_ceiling.h), and the one rule that joins the two (release_ceiling_on_forget). Declared once here, bound to each strategy's Config by member name, so the
// five tables cannot drift apart; what differs per strategy (defaults, their own descriptions)
// stays in that strategy's table.
#include <initializer_list>
#include <vector>

#include "control/params.h"
#include "control/strategies/best_point.h"
#include "control/strategies/runaway_ceiling.h"

namespace matbench::control {

template <class C>
using ParamRows = std::vector<ParamBinding<C>>;

//! The rows of `parts`, in order: a table made of a strategy's own rows and the shared ones.
template <class C>
ParamRows<C> join_rows(std::initializer_list<ParamRows<C>> parts) {
  ParamRows<C> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

//! restart_rel, restart_drop: the memory's restart after a large drop, with the strategy's
//! default for restart_drop [-] (0.3 in SG and FLC).
template <class C>
ParamRows<C> memory_restart_rows(double restart_drop = 0.3) {
  return {{{"restart_rel", "-", 0.5, 0.0, 1.0, kRestartRelDoc}, &C::restart_rel},
          {{"restart_drop", "-", restart_drop, 0.0, 1.0, kRestartDropDoc}, &C::restart_drop}};
}

//! scan_rel, scan_settle_s: the steps of the scan after a rise (scan_rise is the strategy's own).
template <class C>
ParamRows<C> scan_step_rows() {
  return {{{"scan_rel", "-", 0.5, 0.05, 0.95, kScanRelDoc}, &C::scan_rel},
          {{"scan_settle_s", "s", 1.0, 0.0, 10.0, kScanSettleDoc}, &C::scan_settle_s}};
}

//! ceiling_hold_s, ceiling_margin, ceiling_jump_mps, ceiling_jump_rel with the strategy's
//! defaults for the hold [s] and the relative jump [-].
template <class C>
ParamRows<C> ceiling_rows(double hold_s, double jump_rel) {
  return {{{"ceiling_hold_s", "s", hold_s, 0.0, 60.0, kCeilingHoldDoc}, &C::ceiling_hold_s},
          {{"ceiling_margin", "-", 0.1, 0.0, 0.9, kCeilingMarginDoc}, &C::ceiling_margin},
          {{"ceiling_jump_mps", "m/s", 0.05, 0.001, 5.0, kCeilingJumpDoc}, &C::ceiling_jump_mps},
          {{"ceiling_jump_rel", "-", jump_rel, 0.0, 100.0, kCeilingJumpRelDoc}, &C::ceiling_jump_rel}};
}

//! ceiling_drop_release and ceiling_drop_rel, for a strategy with the memory (P&O, SG, FLC).
template <class C>
ParamRows<C> ceiling_drop_rows() {
  return {{{"ceiling_drop_release", "-", 1.0, 0.0, 1.0, kCeilingDropReleaseDoc}, &C::ceiling_drop_release},
          {{"ceiling_drop_rel", "-", 0.3, 0.0, 1.0, kCeilingDropRelDoc}, &C::ceiling_drop_rel}};
}

//! The learned ceiling's release by a drop in steps (ceiling_drop_release, ceiling_drop_rel;
//! runaway_ceiling.h) after a memory update that detected a change (a forget): a level below
//! (1 - ceiling_drop_rel) of the level at the last runaway releases the cap. `forgets_before` is
//! best.forgets() before that update; `level` the strategy's adhesion level (mu^ or torque).
template <class C>
void release_ceiling_on_forget(RunawayCeiling& ceiling, const C& cfg, const BestPoint& best, int forgets_before,
                               double level) {
  if (best.forgets() != forgets_before && cfg.ceiling_drop_release > 0.5 && cfg.ceiling_hold_s > 0)
    ceiling.release_below(level, 1 - cfg.ceiling_drop_rel);
}

//! ceiling_release_rel, for a strategy without the memory (ES, PSO).
template <class C>
ParamRows<C> ceiling_release_rows() {
  return {{{"ceiling_release_rel", "-", 0.7, 0.0, 1.0, kCeilingReleaseRelDoc}, &C::ceiling_release_rel}};
}

}  // namespace matbench::control
