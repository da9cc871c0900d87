#pragma once
// One control-period record: what the loop publishes to the recorder, the live stream and
// `--csv`. Every channel is a double so the recorder, exporters and the WebSocket frame layout
// can treat a sample as a flat row; kChannels names each column with its unit, once.
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <charconv>
#include <cstdint>
#include <vector>

namespace matbench::core {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Sample {
  double t = 0;            //!< [s] time since the sequence started (running state)
  double state = 0;        //!< [-] RunState as a number (see run_state_name)
  double phase = -1;       //!< [-] index of the metrics phase in force, -1 for none
  double torque_ref = 0;   //!< [N*m] operator torque reference T*_eW (after its ramp)
  double torque_cmd = 0;   //!< [N*m] torque command sent to the wheel drive T''_eW
  double torque_est = 0;   //!< [N*m] drive's torque estimate T^_eW
  double v_wheel = 0;      //!< [m/s] measured wheel surface speed
  double v_roller = 0;     //!< [m/s] measured roller surface speed
  double v_slip_ref = 0;   //!< [m/s] slip-velocity command v*_slip
  double v_slip = 0;       //!< [m/s] measured slip velocity
  double mu_hat = 0;       //!< [-] adhesion estimate (eq. 12 with the eq. 14 observer)
  double mu_true = kNaN;   //!< [-] true adhesion (simulated rig only, NaN otherwise)
  double mu_peak = kNaN;   //!< [-] peak of the curve in force (simulated rig only)
  double v_peak = kNaN;    //!< [m/s] slip at that peak (simulated rig only)
  double wetness = kNaN;   //!< [-] contact wetness 0..1 (simulated rig only)
  double slip_active = 0;  //!< [-] 1 while the slip controller is engaged
};

//! Names of the `state` channel's codes (index = code), as REST reports run states.
inline constexpr std::array<const char*, 7> kRunStateNames{"idle",      "arming",  "running", "stopping",
                                                           "completed", "aborted", "faulted"};

struct Channel {
  std::string_view name;
  std::string_view unit;
  double Sample::*member;
  std::string_view description;
};

inline constexpr std::array<Channel, 16> kChannels{{
    {"t", "s", &Sample::t, "time since the sequence started"},
    {"state", "-", &Sample::state, "run state code: index into kRunStateNames (2 running, 4 completed)"},
    {"phase", "-", &Sample::phase, "index of the sequence's metrics phase in force, -1 none"},
    {"torque_ref", "N*m", &Sample::torque_ref, "operator torque reference T*_eW"},
    {"torque_cmd", "N*m", &Sample::torque_cmd, "torque command to the wheel drive T''_eW"},
    {"torque_est", "N*m", &Sample::torque_est, "drive torque estimate T^_eW"},
    {"v_wheel", "m/s", &Sample::v_wheel, "wheel surface speed"},
    {"v_roller", "m/s", &Sample::v_roller, "roller surface speed"},
    {"v_slip_ref", "m/s", &Sample::v_slip_ref, "slip velocity command"},
    {"v_slip", "m/s", &Sample::v_slip, "slip velocity"},
    {"mu_hat", "-", &Sample::mu_hat, "estimated adhesion coefficient"},
    {"mu_true", "-", &Sample::mu_true, "true adhesion coefficient (simulation)"},
    {"mu_peak", "-", &Sample::mu_peak, "peak adhesion of the curve in force (simulation)"},
    {"v_peak", "m/s", &Sample::v_peak, "slip at the curve's peak (simulation)"},
    {"wetness", "-", &Sample::wetness, "contact wetness (simulation)"},
    {"slip_active", "-", &Sample::slip_active, "slip controller engaged"},
}};

inline constexpr std::size_t kChannelCount = kChannels.size();

//! CSV header line: channel names, comma separated, '\n' terminated.
inline std::string csv_header() {
  std::string h;
  for (std::size_t i = 0; i < kChannelCount; ++i) {
    if (i) h += ',';
    h += kChannels[i].name;
  }
  h += '\n';
  return h;
}

//! What a CSV export says about itself in its `#` comment block.
struct CsvMeta {
  std::string run_id;              //!< "" when the run is not stored
  std::string strategy, sequence, status;
  std::uint64_t seed = 1;
  std::string params;              //!< JSON object text of the effective parameters
  std::vector<std::string> phases; //!< metrics phase names, index = `phase` code
};

//! The `#` comment block that precedes the header: every line starts with "# " and holds
//! "key: value", so pandas (`comment='#'`) and MATLAB (`readtable(..., 'CommentStyle', '#')`)
//! skip it and a script can parse it. Keys: format, run_id, strategy, sequence, seed, status,
//! params, phases, states, units (the last three as "code=name" / "channel=unit" lists).
inline std::string csv_metadata(const CsvMeta& m) {
  std::string o = "# format: matbench samples CSV v1; '#' lines are metadata, then one header row, one row per 1 ms "
                  "sample (docs/data.md)\n";
  if (!m.run_id.empty()) o += "# run_id: " + m.run_id + "\n";
  o += "# strategy: " + m.strategy + "\n# sequence: " + m.sequence + "\n# seed: " + std::to_string(m.seed) + "\n";
  if (!m.status.empty()) o += "# status: " + m.status + "\n";
  if (!m.params.empty()) o += "# params: " + m.params + "\n";
  o += "# phases: -1=none";
  for (std::size_t i = 0; i < m.phases.size(); ++i) o += "; " + std::to_string(i) + "=" + m.phases[i];
  o += "\n# states: ";
  for (std::size_t i = 0; i < kRunStateNames.size(); ++i) o += (i ? "; " : "") + std::to_string(i) + "=" + kRunStateNames[i];
  o += "\n# units: ";
  for (std::size_t i = 0; i < kChannelCount; ++i)
    o += (i ? "; " : "") + std::string(kChannels[i].name) + "=" + std::string(kChannels[i].unit);
  o += "\n";
  return o;
}

//! Appends one sample as a CSV line ('.' decimal, %.9g, empty field for NaN: what MATLAB's
//! readtable and pandas read as missing).
inline void append_csv_row(std::string& out, const Sample& s) {
  char buf[32];
  for (std::size_t i = 0; i < kChannelCount; ++i) {
    if (i) out += ',';
    const double v = s.*(kChannels[i].member);
    if (std::isfinite(v)) {
      // to_chars: same text as printf("%.9g") without the locale machinery (5x faster).
      const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 9);
      out.append(buf, static_cast<std::size_t>(r.ptr - buf));
    }
  }
  out += '\n';
}

}  // namespace matbench::core
