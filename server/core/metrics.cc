#include "server/core/metrics.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace matbench::core {

// Ripple and utilisation with a mean torque below this [N*m] (a coasting phase) are meaningless.
constexpr double kMinRippleTorque = 0.1;

MetricsRecorder::MetricsRecorder(std::vector<Phase> phases, MetricsConfig cfg)
    : phases_(std::move(phases)), cfg_(cfg) {}

namespace {
//! This thread's spare channel buffers (empty vectors when none), see the class comment.
thread_local std::array<std::vector<double>, 9> t_spare;
}  // namespace

void MetricsRecorder::reserve(std::size_t n) {
  std::vector<double>* mine[] = {&t_, &mu_hat_, &mu_true_, &mu_peak_, &v_peak_, &torque_, &slip_,
                                 &updates_, &probes_};
  for (std::size_t i = 0; i < t_spare.size(); ++i) {
    if (mine[i]->empty() && mine[i]->capacity() < n && t_spare[i].capacity() >= n) {
      mine[i]->swap(t_spare[i]);
      mine[i]->clear();
    }
    mine[i]->reserve(n);
  }
}

MetricsRecorder::~MetricsRecorder() {
  std::vector<double>* mine[] = {&t_, &mu_hat_, &mu_true_, &mu_peak_, &v_peak_, &torque_, &slip_,
                                 &updates_, &probes_};
  for (std::size_t i = 0; i < t_spare.size(); ++i) {
    // Keep the larger buffer as this thread's spare; the other is freed.
    if (mine[i]->capacity() > t_spare[i].capacity()) {
      mine[i]->clear();
      t_spare[i].swap(*mine[i]);
    }
  }
}

void MetricsRecorder::push(const Sample& s, const control::StrategyCounters& search) {
  // Never grow inside the loop: past the reserved capacity samples are counted, not kept.
  if (t_.size() == t_.capacity()) {
    ++dropped_;
    return;
  }
  t_.push_back(s.t);
  mu_hat_.push_back(s.mu_hat);
  mu_true_.push_back(s.mu_true);
  mu_peak_.push_back(s.mu_peak);
  v_peak_.push_back(s.v_peak);
  torque_.push_back(s.torque_est);
  slip_.push_back(s.v_slip);
  updates_.push_back(static_cast<double>(search.updates));
  probes_.push_back(static_cast<double>(search.probe_updates));
}

namespace {

struct Stats {
  double mean = kNaN, min = kNaN, max = kNaN, std = kNaN;
};

Stats stats(const std::vector<double>& x, std::size_t i0, std::size_t i1) {
  Stats s;
  double sum = 0, sum2 = 0, lo = INFINITY, hi = -INFINITY;
  std::size_t n = 0;
  for (std::size_t i = i0; i < i1; ++i) {
    const double v = x[i];
    if (!std::isfinite(v)) continue;
    sum += v;
    sum2 += v * v;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    ++n;
  }
  if (n == 0) return s;
  s.mean = sum / n;
  s.min = lo;
  s.max = hi;
  s.std = std::sqrt(std::max(0.0, sum2 / n - s.mean * s.mean));
  return s;
}

}  // namespace

std::vector<PhaseMetrics> MetricsRecorder::compute(double activation_t) const {
  std::vector<PhaseMetrics> out;
  for (const auto& ph : phases_) {
    PhaseMetrics m;
    m.name = ph.name;
    m.t_start = ph.start_s;
    m.t_end = ph.end_s;
    const auto lb = [&](double t) {
      return static_cast<std::size_t>(std::lower_bound(t_.begin(), t_.end(), t) - t_.begin());
    };
    // A run that ended early (faulted, aborted) has phases that were cut short or never began:
    // metrics cover what was recorded, t_end is where the data ends, and a phase that never
    // began has no t_end.
    if (t_.empty() || ph.start_s > t_.back()) {
      m.t_end = kNaN;
      out.push_back(m);
      continue;
    }
    const double end = std::min(ph.end_s, t_.back() + 1e-9);
    m.t_end = std::min(ph.end_s, t_.back());
    const std::size_t p0 = lb(ph.start_s), p1 = lb(end);
    if (p1 <= p0) {
      out.push_back(m);
      continue;
    }
    const double len = end - ph.start_s;
    const double window = std::min(cfg_.steady_window_s, 0.5 * len);
    const std::size_t w0 = lb(end - window);
    const Stats mh = stats(mu_hat_, w0, p1), mt = stats(mu_true_, w0, p1), mp = stats(mu_peak_, w0, p1);
    const Stats vp = stats(v_peak_, w0, p1), tq = stats(torque_, w0, p1), sl = stats(slip_, w0, p1);
    m.mu_hat = mh.mean;
    m.mu_true = mt.mean;
    m.mu_peak = mp.mean;
    const bool loaded = std::isfinite(tq.mean) && std::abs(tq.mean) > kMinRippleTorque;
    // Utilisation and ripple describe a wheel under traction; while coasting they are noise.
    m.utilisation = (loaded && std::isfinite(mt.mean) && mp.mean > 0) ? std::abs(mt.mean) / mp.mean : kNaN;
    if (loaded) {
      m.ripple_pp = (tq.max - tq.min) / std::abs(tq.mean);
      m.ripple_std = tq.std / std::abs(tq.mean);
    }
    m.slip_mean = sl.mean;
    m.slip_max = sl.max;
    m.slip_peak = std::isfinite(tq.mean) && tq.mean < 0 ? -vp.mean : vp.mean;
    m.slip_error = sl.mean - m.slip_peak;
    // Share of the strategy's search updates in the steady window that were its fallback probe
    // (cumulative tallies: the difference across the window).
    const std::size_t before_w = w0 > 0 ? w0 - 1 : w0;
    const double n_upd = updates_[p1 - 1] - updates_[before_w];
    if (n_upd > 0) m.probe_share = (probes_[p1 - 1] - probes_[before_w]) / n_upd;

    // Tracking: the whole phase, transients included.
    if (loaded) {
      double num = 0, den = 0;
      for (std::size_t i = p0; i < p1; ++i) {
        if (!std::isfinite(mu_true_[i]) || !std::isfinite(mu_peak_[i])) continue;
        const double h = i + 1 < t_.size() ? t_[i + 1] - t_[i] : (i > 0 ? t_[i] - t_[i - 1] : 0.0);
        num += std::abs(mu_true_[i]) * h;
        den += mu_peak_[i] * h;
      }
      if (den > 0) m.tracking = num / den;
    }

    // Recovery after an instant change: the curve's peak jumps across the phase start (the
    // sample at the start still carries the old curve: the step applies after the read).
    const std::size_t before = p0 > 0 ? p0 - 1 : p0, after = std::min(p0 + 3, p1 - 1);
    const double jump = std::abs(mu_peak_[after] - mu_peak_[before]);
    if (std::isfinite(jump) && jump > cfg_.settle_band * std::max(mu_peak_[after], mu_peak_[before])) {
      // Last sample whose moving mean of |mu_true| is outside the band; recovered just after it.
      double sum = 0;
      std::size_t head = p0, n = 0;
      double last_out = kNaN;
      bool out_at_end = true;
      for (std::size_t i = p0; i < p1; ++i) {
        if (std::isfinite(mu_true_[i])) {
          sum += std::abs(mu_true_[i]);
          ++n;
        }
        while (head < i && t_[head] <= t_[i] - cfg_.smooth_s) {
          if (std::isfinite(mu_true_[head])) {
            sum -= std::abs(mu_true_[head]);
            --n;
          }
          ++head;
        }
        const bool in = n > 0 && std::isfinite(mu_peak_[i]) &&
                        std::abs(sum / n - mu_peak_[i]) <= cfg_.settle_band * mu_peak_[i];
        if (!in) last_out = t_[i];
        out_at_end = !in;
      }
      if (!std::isfinite(last_out))
        m.recovery_s = 0;
      else if (!out_at_end)
        m.recovery_s = last_out + (t_[p0 + 1 < p1 ? p0 + 1 : p0] - t_[p0]) - ph.start_s;
    }

    // Peak-search time on the moving mean of mu_hat.
    const double t_from = std::isfinite(activation_t) ? std::max(ph.start_s, activation_t) : ph.start_s;
    const double steady = mh.mean;
    if (std::isfinite(steady) && std::abs(steady) > 1e-9 && t_from < end) {
      const std::size_t s0 = lb(t_from);
      const double band = cfg_.settle_band * std::abs(steady);
      double sum = 0;
      std::size_t head = s0, n = 0;
      double inside_since = kNaN;
      for (std::size_t i = s0; i < p1; ++i) {
        // moving mean over (t_i - smooth_s, t_i]
        if (std::isfinite(mu_hat_[i])) {
          sum += mu_hat_[i];
          ++n;
        }
        while (head < i && t_[head] <= t_[i] - cfg_.smooth_s) {
          if (std::isfinite(mu_hat_[head])) {
            sum -= mu_hat_[head];
            --n;
          }
          ++head;
        }
        const bool in = n > 0 && std::abs(sum / n - steady) <= band;
        if (in && !std::isfinite(inside_since)) inside_since = t_[i];
        if (!in) inside_since = kNaN;
        if (std::isfinite(inside_since) && t_[i] - inside_since >= cfg_.settle_hold_s) {
          m.search_time_s = inside_since - t_from;
          break;
        }
      }
    }
    out.push_back(m);
  }
  return out;
}

namespace {
nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
double from(const nlohmann::json& j, const char* k) {
  return j.contains(k) && j[k].is_number() ? j[k].get<double>() : kNaN;
}
}  // namespace

nlohmann::json to_json(const PhaseMetrics& m) {
  nlohmann::json j = {{"name", m.name}};
  for (const auto& f : kMetricFields) j[f.name] = num(m.*(f.member));
  return j;
}

PhaseMetrics phase_metrics_from_json(const nlohmann::json& j) {
  PhaseMetrics m;
  m.name = j.value("name", "");
  for (const auto& f : kMetricFields) m.*(f.member) = from(j, f.name);
  return m;
}

}  // namespace matbench::core
