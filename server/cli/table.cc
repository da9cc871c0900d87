#include "server/cli/table.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

namespace matbench::cli {

using nlohmann::json;

const std::vector<TableColumn>& table_columns() {
  static const std::vector<TableColumn> c = {
      {"mu_hat", "-", 1, "%.3f"},        {"mu_true", "-", 1, "%.3f"},      {"mu_peak", "-", 1, "%.3f"},
      {"utilisation", "%", 100, "%.1f"}, {"search_time_s", "s", 1, "%.2f"}, {"ripple_pp", "%", 100, "%.1f"},
      {"ripple_std", "%", 100, "%.2f"},  {"slip_mean", "m/s", 1, "%.3f"},  {"slip_max", "m/s", 1, "%.3f"},
      {"slip_peak", "m/s", 1, "%.3f"},   {"slip_error", "m/s", 1, "%.3f"}, {"tracking", "%", 100, "%.1f"},
      {"recovery_s", "s", 1, "%.2f"},    {"probe_share", "-", 1, "%.2f"},
  };
  return c;
}

namespace {

std::string cell(const json& phase, const TableColumn& c, const std::string& suffix) {
  const std::string key = std::string(c.name) + suffix;
  if (!phase.is_object() || !phase.contains(key) || !phase[key].is_number()) return "-";
  const double v = c.scale * phase[key].get<double>();
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, c.format, v);
  return b;
}

std::string pad(const std::string& s, std::size_t w, bool left) {
  if (s.size() >= w) return s;
  return left ? s + std::string(w - s.size(), ' ') : std::string(w - s.size(), ' ') + s;
}

bool has_spread(const json& cmp) { return cmp.value("seeds", 1) > 1; }

}  // namespace

void print_metrics_table(std::ostream& os, const std::string& first, const std::vector<TableRow>& rows) {
  std::size_t w0 = std::max<std::size_t>(first.size(), 6);
  for (const auto& r : rows) w0 = std::max(w0, std::min<std::size_t>(r.label.size(), 40));
  std::string head = pad(first, w0, true), units = pad("[unit]", w0, true);
  for (const auto& c : table_columns()) {
    const std::size_t w = std::max<std::size_t>(c.name.size(), 7);
    head.push_back(' ');
    head += pad(std::string(c.name), w, false);
    units.push_back(' ');
    units += pad(std::string(c.unit), w, false);
  }
  os << head << "\n" << units << "\n";
  for (const auto& r : rows) {
    std::string line = pad(r.label, w0, true);
    for (const auto& c : table_columns())
    {
      line.push_back(' ');
      line += pad(cell(r.phase, c, r.suffix), std::max<std::size_t>(c.name.size(), 7), false);
    }
    os << line << "\n";
  }
}

void print_comparison(std::ostream& os, const json& cmp) {
  // Phases in the order of the first result that has them (stored runs: the common ones).
  std::vector<std::string> phases;
  if (cmp.contains("phases")) {
    for (const auto& p : cmp["phases"]) phases.push_back(p.get<std::string>());
  } else {
    for (const auto& r : cmp["results"])
      for (const auto& p : r["phases"]) {
        const std::string n = p.value("name", "");
        if (std::find(phases.begin(), phases.end(), n) == phases.end()) phases.push_back(n);
      }
  }
  for (const auto& name : phases) {
    std::vector<TableRow> rows;
    for (const auto& r : cmp["results"]) {
      json ph = nullptr;
      for (const auto& p : r["phases"])
        if (p.value("name", "") == name) ph = p;
      rows.push_back({r.value("label", r.value("strategy", "")), ph, ""});
      if (has_spread(cmp)) rows.push_back({"  +-", ph, "_std"});
    }
    os << "\nphase " << name << "\n";
    print_metrics_table(os, "label", rows);
  }
}

void write_comparison_csv(std::ostream& os, const json& cmp) {
  const bool spread = has_spread(cmp);
  os << "# format: matbench comparison summary CSV\n";
  if (cmp.contains("id")) os << "# comparison_id: " << cmp["id"].dump() << "\n";
  os << "# sequence: " << (cmp["sequence"].is_string() ? cmp["sequence"].get<std::string>() : "(several)") << "\n";
  if (cmp.contains("seeds"))
    os << "# seeds: " << cmp["seeds"].dump() << " from " << cmp.value("seed", json(1)).dump() << "\n";
  os << "# units:";
  for (const auto& c : table_columns())
    os << " " << c.name << "=" << (c.unit == "%" ? std::string_view("-") : c.unit) << ";";
  os << " (utilisation, tracking, ripple_pp, ripple_std: fractions)\n";
  os << "phase,label,strategy";
  for (const auto& c : table_columns()) os << "," << c.name;
  if (spread)
    for (const auto& c : table_columns()) os << "," << c.name << "_std";
  os << "\n";
  const auto num = [](const json& p, const std::string& k) {
    if (!p.contains(k) || !p[k].is_number()) return std::string();
    char b[32];
    std::snprintf(b, sizeof b, "%.9g", p[k].get<double>());
    return std::string(b);
  };
  const auto quote = [](const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char ch : s) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
    return q + "\"";
  };
  for (const auto& r : cmp["results"])
    for (const auto& p : r["phases"]) {
      os << quote(p.value("name", "")) << "," << quote(r.value("label", "")) << "," << r.value("strategy", "");
      for (const auto& c : table_columns()) os << "," << num(p, std::string(c.name));
      if (spread)
        for (const auto& c : table_columns()) os << "," << num(p, std::string(c.name) + "_std");
      os << "\n";
    }
}

}  // namespace matbench::cli
