// EDS text (CiA 306 INI, as drive makers ship them and operators point --rig-config at): the
// parser and both checks the master runs before its first SDO, for both drive profiles. A
// check must give lines of text, never crash, whatever the file holds.
#include <string>

#include "server/can/eds.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const auto od = matbench::can::parse_eds(text);
  for (const char* profile : {"cia402-cst", "vacon-nxp-vl"}) {
    (void)matbench::can::check_eds(od, matbench::can::eds_needs(profile));
    (void)matbench::can::check_pdo_mapping(od, matbench::can::pdo_layouts(profile));
  }
  return 0;
}
