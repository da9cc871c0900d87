#include "server/analysis/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "server/core/metrics.h"

namespace matbench::analysis {

using nlohmann::json;

namespace {

std::string esc(const std::string& s) {
  std::string o;
  o.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      case '\'': o += "&#39;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string fmt(double v, const char* f = "%.4g") {
  if (!std::isfinite(v)) return "–";
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string jstr(const json& j, const char* key) {
  if (!j.contains(key)) return "";
  const json& v = j[key];
  return v.is_string() ? v.get<std::string>() : v.is_null() ? "" : v.dump();
}

struct Series {
  std::string label, color;
  std::vector<double> x, y;
  bool dots = false;
};

// One SVG plot with axes, ticks and a legend. Data are decimated to at most ~2000 points per
// series by the caller.
std::string svg_plot(const std::string& title, const std::string& xlabel, const std::string& ylabel,
                     const std::vector<Series>& series, double x_lo = NAN, double x_hi = NAN) {
  constexpr double W = 720, H = 260, L = 60, R = 12, T = 26, B = 38;
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
  for (const auto& s : series)
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      xmin = std::min(xmin, s.x[i]);
      xmax = std::max(xmax, s.x[i]);
      ymin = std::min(ymin, s.y[i]);
      ymax = std::max(ymax, s.y[i]);
    }
  if (std::isfinite(x_lo)) xmin = x_lo;
  if (std::isfinite(x_hi)) xmax = x_hi;
  if (!(xmax > xmin)) xmax = xmin + 1;
  if (!std::isfinite(xmin)) xmin = 0, xmax = 1;
  if (!std::isfinite(ymin)) ymin = 0, ymax = 1;
  if (!(ymax > ymin)) ymax = ymin + 1;
  const double pad = 0.05 * (ymax - ymin);
  ymin -= pad;
  ymax += pad;
  auto px = [&](double x) { return L + (x - xmin) / (xmax - xmin) * (W - L - R); };
  auto py = [&](double y) { return T + (ymax - y) / (ymax - ymin) * (H - T - B); };
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 " << W << " " << H << "\" class=\"plot\" role=\"img\" aria-label=\""
    << esc(title) << "\">";
  o << "<text x=\"" << L << "\" y=\"16\" class=\"t\">" << esc(title) << "</text>";
  o << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << W - L - R << "\" height=\"" << H - T - B
    << "\" fill=\"none\" stroke=\"#999\"/>";
  // Ticks: 5 per axis at "nice" steps.
  auto nice = [](double span) {
    const double raw = span / 5, mag = std::pow(10, std::floor(std::log10(raw)));
    const double r = raw / mag;
    return (r < 1.5 ? 1 : r < 3 ? 2 : r < 7 ? 5 : 10) * mag;
  };
  const double dx = nice(xmax - xmin), dy = nice(ymax - ymin);
  for (double x = std::ceil(xmin / dx) * dx; x <= xmax + 1e-12; x += dx)
    o << "<line x1=\"" << px(x) << "\" x2=\"" << px(x) << "\" y1=\"" << T << "\" y2=\"" << H - B
      << "\" class=\"g\"/><text x=\"" << px(x) << "\" y=\"" << H - B + 14 << "\" class=\"xt\">" << fmt(x, "%g") << "</text>";
  for (double y = std::ceil(ymin / dy) * dy; y <= ymax + 1e-12; y += dy)
    o << "<line x1=\"" << L << "\" x2=\"" << W - R << "\" y1=\"" << py(y) << "\" y2=\"" << py(y)
      << "\" class=\"g\"/><text x=\"" << L - 4 << "\" y=\"" << py(y) + 4 << "\" class=\"yt\">" << fmt(std::abs(y) < 1e-12 ? 0 : y, "%g")
      << "</text>";
  o << "<text x=\"" << (L + W - R) / 2 << "\" y=\"" << H - 6 << "\" class=\"xl\">" << esc(xlabel) << "</text>";
  o << "<text x=\"14\" y=\"" << (T + H - B) / 2 << "\" class=\"yl\" transform=\"rotate(-90 14 " << (T + H - B) / 2
    << ")\">" << esc(ylabel) << "</text>";
  double lx = L + 8;
  for (const auto& s : series) {
    if (s.dots) {
      o << "<g fill=\"" << s.color << "\" fill-opacity=\"0.35\">";
      for (std::size_t i = 0; i < s.x.size(); ++i)
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i]) && s.x[i] >= xmin && s.x[i] <= xmax)
          o << "<circle cx=\"" << fmt(px(s.x[i]), "%.1f") << "\" cy=\"" << fmt(py(s.y[i]), "%.1f") << "\" r=\"1.3\"/>";
      o << "</g>";
    } else {
      o << "<polyline fill=\"none\" stroke=\"" << s.color << "\" stroke-width=\"1.2\" points=\"";
      for (std::size_t i = 0; i < s.x.size(); ++i)
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i]) && s.x[i] >= xmin && s.x[i] <= xmax)
          o << fmt(px(s.x[i]), "%.1f") << "," << fmt(py(s.y[i]), "%.1f") << " ";
      o << "\"/>";
    }
    o << "<rect x=\"" << lx << "\" y=\"" << T + 6 << "\" width=\"10\" height=\"3\" fill=\"" << s.color << "\"/><text x=\""
      << lx + 14 << "\" y=\"" << T + 11 << "\" class=\"lg\">" << esc(s.label) << "</text>";
    lx += 24 + 6.5 * static_cast<double>(s.label.size());
  }
  o << "</svg>\n";
  return o.str();
}

std::string table_of(const json& obj) {
  std::ostringstream o;
  o << "<table class=\"kv\">";
  for (const auto& [k, v] : obj.items())
    o << "<tr><th>" << esc(k) << "</th><td>" << esc(v.is_string() ? v.get<std::string>() : v.dump()) << "</td></tr>";
  o << "</table>";
  return o.str();
}

constexpr const char* kCss = R"css(
body{font:14px/1.4 system-ui,sans-serif;margin:24px auto;max-width:980px;color:#222}
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:6px 0}td,th{border:1px solid #ddd;padding:3px 7px;text-align:left}
th{background:#f4f4f4}.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#176f2c;font-weight:600}.fail{color:#b00020;font-weight:600}.not_measured{color:#8a6d00;font-weight:600}
.plot{width:100%;height:auto;margin:6px 0}.plot .t{font-weight:600;font-size:13px}.plot .g{stroke:#eee}
.plot .xt{text-anchor:middle;font-size:10px}.plot .yt{text-anchor:end;font-size:10px}
.plot .xl,.plot .yl{text-anchor:middle;font-size:11px}.plot .lg{font-size:10px}
pre{background:#f7f7f7;padding:8px;overflow:auto;font-size:12px}.warn{color:#8a6d00}
)css";

}  // namespace

std::string html_report(const RunData& run, const json& identifications, const json& events) {
  const db::RunRecord& r = run.record;
  std::ostringstream o;
  const std::string title = "matbench run " + std::to_string(r.id) + ": " + r.strategy + " on " +
                            (r.sequence.is_object() ? r.sequence.value("name", "") : std::string());
  o << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << esc(title)
    << "</title>\n<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'; img-src data:\">\n<style>"
    << kCss << "</style></head><body>\n";
  const std::string verdict = r.verdict.empty() ? "none (no criteria)" : r.verdict;
  o << "<h1>" << esc(title) << "</h1>\n<p>Verdict: <span id=\"verdict\" class=\"" << esc(r.verdict) << "\">" << esc(verdict)
    << "</span> · status <b id=\"status\">" << esc(r.status) << "</b>" << (r.reason.empty() ? "" : " (" + esc(r.reason) + ")")
    << "</p>\n";

  o << "<h2>Test record</h2>";
  std::string tags;
  for (const auto& t : r.tags) tags += (tags.empty() ? "" : ", ") + (t.is_string() ? t.get<std::string>() : t.dump());
  o << table_of({{"run", r.id}, {"specimen", r.specimen}, {"operator", r.operator_name}, {"tags", tags},
                 {"created", r.created_at}, {"ended", r.ended_at}, {"source", r.source}, {"pace", r.pace},
                 {"seed", r.seed}, {"samples", r.sample_count}});
  o << "<p><b>Notes</b></p><pre id=\"notes\">" << esc(r.notes) << "</pre>\n";

  o << "<h2>Configuration</h2><p>Strategy <b>" << esc(r.strategy) << "</b>; parameters:</p>" << table_of(r.params);
  o << "<p>Rig:</p>" << table_of(r.rig.is_object() ? r.rig : json::object());
  o << "<p>Sequence:</p><pre>" << esc(r.sequence.dump(1)) << "</pre>\n";

  // Verdicts and metrics.
  o << "<h2>Verdicts</h2><table id=\"criteria\"><tr><th>phase</th><th>metric</th><th>limit</th><th>value</th><th>verdict</th></tr>";
  bool any_criteria = false;
  for (const auto& p : r.metrics) {
    if (!p.is_object()) continue;
    for (const auto& c : p.value("criteria", json::array())) {
      any_criteria = true;
      std::string lim;
      if (c.contains("min")) lim += "≥ " + fmt(c["min"].get<double>(), "%g");
      if (c.contains("max")) lim += std::string(lim.empty() ? "" : ", ") + "≤ " + fmt(c["max"].get<double>(), "%g");
      const std::string v = jstr(c, "verdict");
      o << "<tr><td>" << esc(jstr(p, "name")) << "</td><td>" << esc(jstr(c, "metric")) << "</td><td>" << lim
        << "</td><td class=\"num\">" << (c["value"].is_number() ? fmt(c["value"].get<double>()) : "–") << "</td><td class=\""
        << esc(v) << "\">" << esc(v) << "</td></tr>";
    }
  }
  if (!any_criteria) o << "<tr><td colspan=\"5\">the sequence has no criteria</td></tr>";
  o << "</table>\n";

  o << "<h2>Metrics per phase</h2><table id=\"metrics\"><tr><th>phase</th>";
  for (const auto& f : core::kMetricFields) o << "<th>" << f.name << "</th>";
  o << "<th>verdict</th></tr>";
  for (const auto& p : r.metrics) {
    if (!p.is_object()) continue;
    const std::string name = jstr(p, "name");
    o << "<tr data-phase=\"" << esc(name) << "\"><th>" << esc(name) << "</th>";
    for (const auto& f : core::kMetricFields) {
      const json& v = p.contains(f.name) ? p[f.name] : json();
      o << "<td class=\"num\" data-phase=\"" << esc(name) << "\" data-metric=\"" << f.name << "\" data-value=\""
        << (v.is_number() ? esc(v.dump()) : "null") << "\">" << (v.is_number() ? fmt(v.get<double>()) : "–") << "</td>";
    }
    const std::string v = jstr(p, "verdict");
    o << "<td class=\"" << esc(v) << "\">" << esc(v.empty() ? "–" : v) << "</td></tr>";
  }
  o << "</table>\n";

  // The paper's four panels, decimated to <= 2000 points.
  const auto& s = run.samples;
  const std::size_t stride = std::max<std::size_t>(1, s.size() / 2000);
  auto series = [&](const std::string& label, const std::string& color, double core::Sample::*m) {
    Series out{label, color, {}, {}, false};
    for (std::size_t i = 0; i < s.size(); i += stride) {
      out.x.push_back(s[i].t);
      out.y.push_back(s[i].*m);
    }
    return out;
  };
  o << "<h2>Time response</h2>\n";
  if (s.empty()) {
    o << "<p>No samples were recorded.</p>";
  } else {
    o << svg_plot("Wheel torque", "t [s]", "T [N·m]",
                  {series("reference T*", "#888", &core::Sample::torque_ref), series("command", "#1f77b4", &core::Sample::torque_cmd),
                   series("estimate", "#d62728", &core::Sample::torque_est)});
    o << svg_plot("Surface speeds", "t [s]", "v [m/s]",
                  {series("wheel", "#1f77b4", &core::Sample::v_wheel), series("roller", "#2ca02c", &core::Sample::v_roller)});
    o << svg_plot("Slip velocity", "t [s]", "v_slip [m/s]",
                  {series("slip", "#1f77b4", &core::Sample::v_slip), series("reference", "#ff7f0e", &core::Sample::v_slip_ref),
                   series("curve peak", "#888", &core::Sample::v_peak)});
    o << svg_plot("Adhesion", "t [s]", "μ [-]",
                  {series("μ̂", "#1f77b4", &core::Sample::mu_hat), series("μ true", "#2ca02c", &core::Sample::mu_true),
                   series("μ peak", "#888", &core::Sample::mu_peak)});
  }

  // mu-slip with the identified curves.
  o << "<h2>μ–slip and identified curves</h2>\n";
  const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"};
  std::vector<Series> ms;
  double vmax = 0.05;
  for (std::size_t i = 0; i < run.phases.size(); ++i) {
    const auto pts = phase_points(s, static_cast<int>(i));
    Series d{run.phases[i].name, colors[i % 6], {}, {}, true};
    const std::size_t st = std::max<std::size_t>(1, pts.size() / 1500);
    for (std::size_t k = 0; k < pts.size(); k += st) {
      d.x.push_back(std::abs(pts[k].v_slip));
      d.y.push_back(pts[k].v_slip < 0 ? -pts[k].mu : pts[k].mu);
      vmax = std::max(vmax, std::abs(pts[k].v_slip));
    }
    if (!d.x.empty()) ms.push_back(std::move(d));
  }
  std::ostringstream idt;
  idt << "<table id=\"identified\"><tr><th>phase</th><th>model</th><th>μ peak</th><th>at v_slip [m/s]</th><th>rms</th><th>slip range [m/s]</th><th>warnings</th></tr>";
  std::size_t ci = 0;
  for (const auto& [phase, id] : identifications.items()) {
    ++ci;
    if (!id.is_object() || !id.contains("model")) continue;
    try {
      const plant::AdhesionCurve c(core::parse_adhesion(id["model"], "model"));
      Series cs{phase + " identified (" + jstr(id["model"], "model") + ")", colors[(ci + 2) % 6], {}, {}, false};
      for (int k = 0; k <= 300; ++k) {
        const double v = vmax * 1.1 * k / 300;
        cs.x.push_back(v);
        cs.y.push_back(c.mu(v));
      }
      ms.push_back(std::move(cs));
    } catch (const std::exception&) {
    }
    std::string warn;
    for (const auto& w : id.value("warnings", json::array())) warn += esc(w.get<std::string>()) + "<br>";
    o << "";
    idt << "<tr><td>" << esc(phase) << "</td><td><code>" << esc(id["model"].dump()) << "</code></td><td class=\"num\">"
        << (id["mu_peak"].is_number() ? fmt(id["mu_peak"].get<double>()) : "–") << "</td><td class=\"num\">"
        << (id["v_peak"].is_number() ? fmt(id["v_peak"].get<double>()) : "–") << "</td><td class=\"num\">"
        << (id["rms"].is_number() ? fmt(id["rms"].get<double>()) : "–") << "</td><td>"
        << esc(id.contains("slip_range") ? id["slip_range"].dump() : "") << "</td><td class=\"warn\">" << warn << "</td></tr>";
  }
  if (identifications.empty())
    idt << "<tr><td colspan=\"7\">not identified yet (matbench identify " << r.id << ")</td></tr>";
  idt << "</table>\n";
  o << svg_plot("μ̂ against |v_slip| (slip-controlled samples)", "|v_slip| [m/s]", "μ [-]", ms, 0.0, vmax * 1.1);
  o << idt.str();

  o << "<h2>Events and alarms</h2><table id=\"events\"><tr><th>t [s]</th><th>type</th><th>data</th><th>at</th></tr>";
  for (const auto& e : events) {
    const std::string type = jstr(e, "type");
    o << "<tr" << (type == "alarm" ? " class=\"fail\"" : "") << "><td class=\"num\">"
      << (e.contains("t") && e["t"].is_number() ? fmt(e["t"].get<double>(), "%.3f") : "–") << "</td><td>" << esc(type)
      << "</td><td><code>" << esc(e.contains("data") ? e["data"].dump() : "") << "</code></td><td>" << esc(jstr(e, "created_at"))
      << "</td></tr>";
  }
  o << "</table>\n<p><small>Generated by matbench report. Self-contained: no scripts, no network.</small></p>\n</body></html>\n";
  return o.str();
}

}  // namespace matbench::analysis
