#pragma once
// The CAN commands: `matbench emulate` (the rig emulator for hardware-in-the-loop tests),
// `matbench can-status` (libsocketcan), and the headless realtime run on a CAN rig behind
// `matbench run --rig can:...`.
#include <functional>
#include <string>

#include "server/core/run.h"

namespace matbench::cli {
int emulate_main(int argc, char** argv);     //!< argv[0] is "emulate"
int can_status_main(int argc, char** argv);  //!< argv[0] is "can-status"
//! True for a --rig value that selects the CAN rig ("can:IFACE", "can:unix:PATH").
inline bool is_can_rig(const std::string& rig) { return rig.rfind("can:", 0) == 0; }
//! Runs cfg on the CAN rig `spec` ("can:..."; rig configuration file or "" for the defaults) at
//! realtime pace; the run's controller geometry comes from the rig configuration. Prints the
//! link fault (node and reason) to stderr. Throws on start-up failure.
core::RunResult run_on_can(core::RunConfig cfg, const std::string& spec, const std::string& rig_config,
                           const std::function<void(const core::Sample&)>& on_sample);
}  // namespace matbench::cli
