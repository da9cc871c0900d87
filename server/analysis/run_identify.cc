#include "server/analysis/run_identify.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "server/core/sequence.h"

namespace matbench::analysis {

using nlohmann::json;
using core::kNaN;

std::vector<SlipPoint> phase_points(std::span<const core::Sample> samples, int phase_index, double t_from) {
  std::vector<SlipPoint> pts;
  for (const core::Sample& s : samples) {
    if (s.state != 2.0 || s.phase != phase_index || !(s.slip_active > 0.5) || !(s.t >= t_from)) continue;
    pts.push_back({s.v_slip, s.mu_hat});
  }
  return pts;
}

PointFilter point_filter_of(const json& params, const json& rig) {
  PointFilter pf;
  if (params.is_object() && params.contains("dob_tau_s") && params["dob_tau_s"].is_number())
    pf.observer_tau_s = params["dob_tau_s"].get<double>();
  const json* src = nullptr;
  if (rig.is_object() && rig.contains("speed_window")) src = &rig;
  else if (rig.is_object() && rig.contains("overrides") && rig["overrides"].is_object() &&
           rig["overrides"].contains("speed_window"))
    src = &rig["overrides"];
  if (src && (*src)["speed_window"].is_number())
    pf.speed_window = std::max(1, static_cast<int>(std::lround((*src)["speed_window"].get<double>())));
  return pf;
}

namespace {

bool usable(const core::Sample& s) {
  return std::isfinite(s.t) && std::isfinite(s.torque_est) && std::isfinite(s.v_slip) && std::isfinite(s.mu_hat);
}
bool slip_controlled(const core::Sample& s) { return s.state == 2.0 && s.slip_active > 0.5; }

// [N*m] least-squares k in T_e = k mu_hat over the slip-controlled samples; NaN if none.
double torque_per_mu(std::span<const core::Sample> samples) {
  double tm = 0, mm = 0;
  for (const core::Sample& s : samples)
    if (slip_controlled(s) && usable(s)) {
      tm += s.torque_est * s.mu_hat;
      mm += s.mu_hat * s.mu_hat;
    }
  return mm > 0 ? tm / mm : kNaN;
}

}  // namespace

namespace {

// H = LPF_tau after the N-period mean, applied to T_e, and LPF_tau to v_slip (see PointFilter).
class MatchingFilter {
 public:
  MatchingFilter(const PointFilter& pf, double k)
      : ring_(static_cast<std::size_t>(std::max(1, pf.speed_window)), 0.0), tau_(pf.observer_tau_s), k_(k) {}
  //! Forget the history (a gap): the next sample primes the filters.
  void restart() {
    filled_ = 0;
    sum_ = 0;
  }
  //! The matched pair of usable sample s, whose time follows the previous one's.
  SlipPoint step(const core::Sample& s) {
    if (filled_ == ring_.size()) sum_ -= ring_[head_];  // N-period mean of T_e, as the
    else ++filled_;                                     // encoders' speed estimate averages w
    ring_[head_] = s.torque_est;
    sum_ += s.torque_est;
    head_ = (head_ + 1) % ring_.size();
    const double torque_mean = sum_ / static_cast<double>(filled_);
    if (filled_ == 1) {  // primed, as control/filters.h LowPass
      torque_f_ = torque_mean;
      slip_f_ = s.v_slip;
    } else {
      const double a = 1.0 - std::exp(-(s.t - t_prev_) / tau_);
      torque_f_ += a * (torque_mean - torque_f_);
      slip_f_ += a * (s.v_slip - slip_f_);
    }
    t_prev_ = s.t;
    return {slip_f_, s.mu_hat + (torque_f_ - s.torque_est) / k_};
  }
  bool primed() const { return filled_ > 0; }
  double t_prev() const { return t_prev_; }

 private:
  std::vector<double> ring_;
  std::size_t filled_ = 0, head_ = 0;
  double sum_ = 0, torque_f_ = 0, slip_f_ = 0, t_prev_ = 0;
  double tau_, k_;
};

}  // namespace

std::vector<SlipPoint> fit_points(std::span<const core::Sample> samples, int phase_index, double t_from,
                                  const PointFilter& pf) {
  const double k = torque_per_mu(samples);
  if (!(pf.observer_tau_s > 0) || !(k > 0) || !std::isfinite(k)) return phase_points(samples, phase_index, t_from);
  MatchingFilter filter(pf, k);
  std::vector<SlipPoint> pts;
  for (const core::Sample& s : samples) {
    if (!usable(s) || (filter.primed() && !(s.t > filter.t_prev()))) filter.restart();  // a gap ends the history
    if (!usable(s)) continue;
    const SlipPoint p = filter.step(s);
    if (s.phase == phase_index && slip_controlled(s) && s.t >= t_from) pts.push_back(p);
  }
  return pts;
}

namespace {
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json estimate_json(const ParamEstimate& e) {
  return {{"value", num(e.value)}, {"std_error", num(e.std_error)}, {"lo", num(e.lo)}, {"hi", num(e.hi)}};
}
}  // namespace

json to_json(const IdentifyResult& r, const std::string& phase) {
  json conf = {{"level", 0.95}};
  for (const auto& p : r.params) conf[p.name] = estimate_json(p);
  conf["mu_peak"] = estimate_json(r.mu_peak_ci);
  conf["v_peak"] = estimate_json(r.v_peak_ci);
  return {{"phase", phase},
          {"model", core::adhesion_to_json(r.model)},
          {"mu_peak", num(r.mu_peak)},
          {"v_peak", num(r.v_peak)},
          {"rms", num(r.rms)},
          {"slip_range", json::array({num(r.slip_lo), num(r.slip_hi)})},
          {"points", r.points},
          {"confidence", conf},
          {"warnings", r.warnings}};
}

json PhaseIdentification::to_json() const {
  if (!result) return {{"phase", phase}, {"error", error}};
  json j = analysis::to_json(*result, phase);
  j["t_from"] = t_from > -1e299 ? json(t_from) : json(nullptr);
  if (!note.empty()) j["note"] = note;
  return j;
}

double stationary_from(std::span<const core::Sample> samples, int phase_index, double band) {
  std::vector<double> t, m;
  for (const core::Sample& s : samples)
    if (s.state == 2.0 && s.phase == phase_index && std::isfinite(s.mu_hat) && std::isfinite(s.t)) {
      t.push_back(s.t);
      m.push_back(s.mu_hat);
    }
  if (t.size() < 2) return kNaN;
  const double t0 = t.front(), t1 = t.back();
  const double w0 = t1 - std::min(5.0, 0.5 * (t1 - t0));
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < t.size(); ++i)
    if (t[i] >= w0) {
      sum += m[i];
      ++n;
    }
  const double steady = sum / static_cast<double>(n);
  std::vector<double> pre(m.size() + 1, 0.0);
  for (std::size_t i = 0; i < m.size(); ++i) pre[i + 1] = pre[i] + m[i];
  // Walk back from the end: the last 1 s window outside the band ends where stationarity starts.
  std::size_t lo = t.size();
  for (std::size_t i = t.size(); i-- > 0;) {
    if (t[i] < t0 + 1.0) break;
    while (lo > 0 && t[lo - 1] > t[i] - 1.0) --lo;
    const double mean = (pre[i + 1] - pre[lo]) / static_cast<double>(i + 1 - lo);
    if (std::abs(mean - steady) > band * std::abs(steady)) return i + 1 < t.size() ? t[i + 1] : kNaN;
  }
  return t0;
}

std::vector<PhaseWindow> phase_windows(const json& sequence, std::span<const core::Sample> samples) {
  std::vector<PhaseWindow> out;
  if (!sequence.is_object() || !sequence.contains("steps")) return out;
  const core::Sequence seq = core::parse_sequence(sequence);
  const auto phases = seq.phases();
  for (std::size_t i = 0; i < phases.size(); ++i) {
    const auto& ph = phases[i];
    PhaseWindow w{ph.name, -1e300, ""};
    bool spray = false;
    for (const auto& st : seq.steps)
      if (st.at_s >= ph.start_s && st.at_s < ph.end_s && std::holds_alternative<core::Spray>(st.action)) spray = true;
    if (spray) {
      const double from = stationary_from(samples, static_cast<int>(i));
      if (std::isfinite(from)) {
        w.t_from = from;
        w.note = "the contact wets in this phase: samples from t = " + format_number(from) +
                 " s on, when the 1 s mean of mu_hat stays within 0.5 % of its steady value";
      } else {
        w.note = "the contact wets in this phase and mu_hat never became stationary: all samples used";
      }
    }
    out.push_back(std::move(w));
  }
  return out;
}

std::vector<PhaseIdentification> identify_phases(std::span<const core::Sample> samples,
                                                 const std::vector<PhaseWindow>& phases,
                                                 const std::string& only, const IdentifyConfig& cfg,
                                                 const PointFilter& pf) {
  cfg.validate();
  std::vector<int> which;
  if (only.empty()) {
    for (int i = 0; i < static_cast<int>(phases.size()); ++i) which.push_back(i);
  } else {
    for (int i = 0; i < static_cast<int>(phases.size()); ++i)
      if (phases[static_cast<std::size_t>(i)].name == only || std::to_string(i) == only) which.push_back(i);
    if (which.empty()) {
      std::string list;
      for (const auto& n : phases) list += (list.empty() ? "" : ", ") + n.name;
      throw ParamError("phase", "phase = '" + only + "' is not a phase of this run (" +
                                    (list.empty() ? std::string("it has none") : list) + ")");
    }
    which.resize(1);
  }
  std::vector<PhaseIdentification> out;
  for (int i : which) {
    PhaseIdentification p;
    const PhaseWindow& w = phases[static_cast<std::size_t>(i)];
    p.phase = w.name;
    p.index = i;
    p.t_from = w.t_from;
    p.note = w.note;
    const auto pts = fit_points(samples, i, w.t_from, pf);
    try {
      p.result = identify(pts, cfg);
    } catch (const IdentifyError& e) {
      p.error = std::string("phase ") + p.phase + ": " + e.what();
    }
    out.push_back(std::move(p));
  }
  return out;
}

RunData load_run(const db::RunStore& store, std::int64_t id) {
  RunData d;
  auto r = store.get_run(id);
  if (!r) throw db::RunNotFound(id);
  d.record = std::move(*r);
  d.samples.reserve(static_cast<std::size_t>(std::max<std::int64_t>(0, d.record.sample_count)));
  store.for_each_sample(id, {}, [&](const core::Sample& s) {
    d.samples.push_back(s);
    return true;
  });
  d.phases = phase_windows(d.record.sequence, d.samples);
  d.filter = point_filter_of(d.record.params, d.record.rig);
  return d;
}

std::vector<core::Sample> read_csv_samples(std::istream& in, json* params) {
  std::string line;
  // The export's '#' metadata block (docs/data.md) comes before the header row.
  bool got = false;
  if (params) *params = nullptr;
  while ((got = static_cast<bool>(std::getline(in, line))) && !line.empty() && line[0] == '#') {
    static constexpr std::string_view kParams = "# params: ";
    if (params && line.starts_with(kParams)) {
      json j = json::parse(line.substr(kParams.size()), nullptr, false);
      if (j.is_object()) *params = std::move(j);
    }
  }
  if (!got) throw ParamError("csv", "csv: the file is empty (expected a header row)");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::vector<double core::Sample::*> cols;
  {
    std::stringstream ss(line);
    for (std::string name; std::getline(ss, name, ',');) {
      double core::Sample::*m = nullptr;
      for (const auto& c : core::kChannels)
        if (c.name == name) m = c.member;
      cols.push_back(m);
    }
  }
  for (const char* need : {"t", "state", "phase", "v_slip", "mu_hat", "slip_active"}) {
    bool found = false;
    for (const auto& c : core::kChannels)
      if (c.name == need) found = found || std::find(cols.begin(), cols.end(), c.member) != cols.end();
    if (!found) throw ParamError("csv", std::string("csv: the header has no '") + need + "' column");
  }
  std::vector<core::Sample> out;
  std::size_t lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    core::Sample s;
    for (const auto& c : core::kChannels) s.*(c.member) = core::kNaN;
    std::size_t pos = 0;
    for (std::size_t k = 0; k < cols.size(); ++k) {
      const std::size_t end = std::min(line.find(',', pos), line.size());
      if (cols[k] && end > pos) {
        const std::string f = line.substr(pos, end - pos);
        char* stop = nullptr;
        const double v = std::strtod(f.c_str(), &stop);
        if (stop != f.c_str() + f.size())
          throw ParamError("csv", "csv: line " + std::to_string(lineno) + ": '" + f + "' is not a number");
        s.*(cols[k]) = v;
      }
      pos = end + 1;
      if (end == line.size() && k + 1 < cols.size()) break;
    }
    out.push_back(s);
  }
  return out;
}

std::vector<PhaseWindow> csv_phases(std::span<const core::Sample> samples, double t_from) {
  int max_phase = -1;
  for (const auto& s : samples)
    if (std::isfinite(s.phase)) max_phase = std::max(max_phase, static_cast<int>(s.phase));
  std::vector<PhaseWindow> out;
  for (int i = 0; i <= max_phase; ++i) out.push_back({std::to_string(i), t_from, ""});
  return out;
}

json identify_stored_run(db::RunStore& store, std::int64_t id, const std::string& only, const IdentifyConfig& cfg,
                         bool* all_ok) {
  const RunData d = load_run(store, id);
  const auto res = identify_phases(d.samples, d.phases, only, cfg, d.filter);
  json arr = json::array();
  bool ok = true;
  for (const auto& p : res) {
    const json j = p.to_json();
    if (p.result) store.put_identification(id, p.phase, j);
    ok = ok && p.result.has_value();
    arr.push_back(j);
  }
  if (all_ok) *all_ok = ok;
  return only.empty() ? arr : arr.at(0);
}

}  // namespace matbench::analysis
