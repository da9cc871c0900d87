#pragma once
// One parameter schema for every tunable number in matbench: name, unit, default, min, max and a
// one-line description. Validation, the REST API (`GET /strategies`), `--set name=value` and the
// UI form all read this table, so a parameter is declared exactly once, next to its struct member.
//
// Header-only and free of I/O so both control/ and plant/ can use it.
#include <cmath>
#include <cstdio>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace matbench {

//! Description of one numeric parameter.
struct ParamSpec {
  std::string_view name;         //!< identifier used by REST, CLI (`--set name=value`) and UI
  std::string_view unit;         //!< SI unit, e.g. "m/s", "N*m", "s", "-" for dimensionless
  double default_value;          //!< value used when the user gives none
  double min;                    //!< inclusive lower limit
  double max;                    //!< inclusive upper limit
  std::string_view description;  //!< one line: what it is and why the default
};

//! A user-input error that names the offending field, its value and the limit it broke.
class ParamError : public std::invalid_argument {
 public:
  ParamError(std::string field, std::string message)
      : std::invalid_argument(message), field_(std::move(field)) {}
  //! The field (parameter or JSON path) that was rejected.
  const std::string& field() const { return field_; }

 private:
  std::string field_;
};

inline std::string format_number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

//! Checks one value against its spec; throws ParamError naming field, value and limit.
inline void check_param(const ParamSpec& s, double v, std::string_view prefix = {}) {
  const std::string field = std::string(prefix) + std::string(s.name);
  if (!std::isfinite(v)) {
    throw ParamError(field, field + " = " + format_number(v) + " is not a finite number");
  }
  if (v < s.min) {
    throw ParamError(field, field + " = " + format_number(v) + " is below the minimum " +
                                format_number(s.min) + " " + std::string(s.unit));
  }
  if (v > s.max) {
    throw ParamError(field, field + " = " + format_number(v) + " is above the maximum " +
                                format_number(s.max) + " " + std::string(s.unit));
  }
}

//! Binds a ParamSpec to a double member of a Config struct, so that the struct and its schema
//! cannot drift apart.
template <class Config>
struct ParamBinding {
  ParamSpec spec;
  double Config::*member;
};

//! A schema of a Config: the list of bindings plus generic set/validate/defaults helpers.
template <class Config>
class ParamTable {
 public:
  explicit ParamTable(std::vector<ParamBinding<Config>> bindings) : b_(std::move(bindings)) {}

  const std::vector<ParamBinding<Config>>& bindings() const { return b_; }

  std::vector<ParamSpec> specs() const {
    std::vector<ParamSpec> out;
    out.reserve(b_.size());
    for (const auto& x : b_) out.push_back(x.spec);
    return out;
  }

  const ParamBinding<Config>* find(std::string_view name) const {
    for (const auto& x : b_)
      if (x.spec.name == name) return &x;
    return nullptr;
  }

  //! A Config with every bound member at its schema default.
  Config defaults() const {
    Config c{};
    for (const auto& x : b_) c.*(x.member) = x.spec.default_value;
    return c;
  }

  //! Sets one parameter by name after checking it; unknown names throw ParamError.
  void set(Config& c, std::string_view name, double v, std::string_view prefix = {}) const {
    const auto* x = find(name);
    if (!x) {
      throw ParamError(std::string(prefix) + std::string(name),
                       "unknown parameter '" + std::string(prefix) + std::string(name) + "'");
    }
    check_param(x->spec, v, prefix);
    c.*(x->member) = v;
  }

  //! Checks every bound member against its limits.
  void validate(const Config& c, std::string_view prefix = {}) const {
    for (const auto& x : b_) check_param(x.spec, c.*(x.member), prefix);
  }

  //! (name, value) of every bound member, in schema order.
  std::vector<std::pair<std::string, double>> values(const Config& c) const {
    std::vector<std::pair<std::string, double>> out;
    for (const auto& x : b_) out.emplace_back(std::string(x.spec.name), c.*(x.member));
    return out;
  }

 private:
  std::vector<ParamBinding<Config>> b_;
};

}  // namespace matbench
