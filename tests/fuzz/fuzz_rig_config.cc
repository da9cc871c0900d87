// Rig configuration JSON (REST `rig`, `--rig FILE`) and a whole run body through
// run_config_from_json (strategy, params, sequence, seed, flc_rules together).
#include "control/params.h"
#include "server/core/run.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto j = matbench::fuzz::parse_bounded(data, size);
  if (!j) return 0;
  try {
    matbench::plant::RigConfig cfg;
    matbench::core::apply_rig_overrides(cfg, *j);
    cfg.validate();
  } catch (const matbench::ParamError&) {
  } catch (const nlohmann::json::exception&) {
  } catch (const std::exception&) {  // the server answers these with a 400/500, never a crash
  }
  if (j->is_object()) {
    try {
      (void)matbench::core::run_config_from_json(*j);
    } catch (const matbench::ParamError&) {
    } catch (const nlohmann::json::exception&) {
    } catch (const std::exception&) {
    }
  }
  return 0;
}
