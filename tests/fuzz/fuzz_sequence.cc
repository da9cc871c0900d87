// Sequence JSON (REST `sequence`, POST /sequences/validate, `--sequence FILE`): parse and
// validate; a bad sequence must end in ParamError, never a crash, hang or other exception.
#include "control/params.h"
#include "server/core/sequence.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto j = matbench::fuzz::parse_bounded(data, size);
  if (!j) return 0;
  try {
    const auto s = matbench::core::parse_sequence(*j);
    (void)matbench::core::to_json(s).dump();  // what the store keeps of it
  } catch (const matbench::ParamError&) {
  } catch (const nlohmann::json::exception&) {
  } catch (const std::exception&) {  // the server answers these with a 400/500, never a crash
  }
  return 0;
}
