// FLC rule base JSON (REST `flc_rules`, `--flc-rules FILE`).
#include "control/params.h"
#include "control/strategies/flc_json.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto j = matbench::fuzz::parse_bounded(data, size);
  if (!j) return 0;
  try {
    const auto rb = matbench::control::parse_flc_rules(*j);
    (void)matbench::control::to_json(rb).dump();
  } catch (const matbench::ParamError&) {
  } catch (const nlohmann::json::exception&) {
  } catch (const std::exception&) {  // the server answers these with a 400/500, never a crash
  }
  return 0;
}
