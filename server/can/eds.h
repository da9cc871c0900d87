#pragma once
// EDS (CiA 306 INI, as drive makers ship them) check: before the first SDO the master makes
// sure every object it will read or write exists in the drive's EDS with the right data type
// and access. Sections are "[6060]" for a variable and "[1800sub2]" for a sub-index, with
// DataType=0x0005 and AccessType=ro|wo|rw|rwr|rww|const.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace matbench::can {

struct EdsObject {
  std::uint16_t data_type = 0;  //!< CiA 301 type code (0x0002 INTEGER8 ... 0x0009 VISIBLE_STRING)
  std::string access;           //!< lower case
};
//! Object dictionary of an EDS text: key index << 8 | sub (a variable is sub 0).
std::map<std::uint32_t, EdsObject> parse_eds(const std::string& text);

//! An object the master uses: index, sub, type code, whether it writes (else reads) it.
struct EdsNeed {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint16_t data_type;
  bool write;
  const char* what;
};
//! What the master uses of a drive of `profile` ("cia402-cst", "vacon-nxp-vl").
std::vector<EdsNeed> eds_needs(const std::string& profile);
//! One line per problem ("0x6060:00 modes of operation: missing"); empty when all is there.
std::vector<std::string> check_eds(const std::map<std::uint32_t, EdsObject>& od, const std::vector<EdsNeed>& needs);
//! Reads `path` and checks it for `profile`; throws std::runtime_error naming the file and
//! every problem.
void check_eds_file(const std::string& path, const std::string& profile, const std::string& who);

}  // namespace matbench::can
