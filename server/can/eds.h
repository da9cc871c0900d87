#pragma once
// EDS (CiA 306 INI, as drive makers ship them) check: before the first SDO the master makes
// sure every object it will read or write exists in the drive's EDS with the right data type
// and access, and that the PDOs it encodes and decodes match the drive's: each object it
// places in a PDO is PDO-mappable there (PDOMapping=1), and the PDO's mapping parameter
// (0x1600.. receive, 0x1A00.. transmit) maps exactly those objects in that order by default.
// Sections are "[6060]" for a variable and "[1800sub2]" for a sub-index, with DataType=0x0005,
// AccessType=ro|wo|rw|rwr|rww|const, PDOMapping=0|1 and DefaultValue=0x60400010.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace matbench::can {

struct EdsObject {
  std::uint16_t data_type = 0;  //!< CiA 301 type code (0x0002 INTEGER8 ... 0x0009 VISIBLE_STRING)
  std::string access;           //!< lower case
  bool pdo_mapping = false;     //!< PDOMapping=1: may be mapped into a PDO
  std::string default_value;    //!< DefaultValue as written ("" when none)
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
//! What the master uses of a drive of `profile` ("cia402-cst", "vacon-nxp-vl"); with
//! `max_motor_speed` (cia402-cst: wheel.max_motor_speed_rpm != 0) also 0x6080 max motor speed,
//! so an EDS without it stops start-up naming it, and one without it still serves with 0; with
//! `speed_band_object` (cia402-cst: wheel.speed_band_object, 0 = off) also its sub 1 / sub 2 min /
//! max motor speed (INTEGER16, written: the master maps them into RPDO1).
std::vector<EdsNeed> eds_needs(const std::string& profile, bool max_motor_speed = false,
                               std::uint16_t speed_band_object = 0);
//! One line per problem ("0x6060:00 modes of operation: missing"); empty when all is there.
std::vector<std::string> check_eds(const std::map<std::uint32_t, EdsObject>& od, const std::vector<EdsNeed>& needs);
//! One object in a PDO: a mapping entry is index << 16 | sub << 8 | bits (CiA 301).
struct PdoEntry {
  std::uint16_t index;
  std::uint8_t sub;
  std::uint8_t bits;
  const char* what;
  std::uint32_t entry() const { return static_cast<std::uint32_t>(index) << 16 | static_cast<std::uint32_t>(sub) << 8 | bits; }
};
//! A PDO as the master encodes (receive PDO of the drive) or decodes (transmit PDO) it.
struct PdoLayout {
  const char* name;         //!< "RPDO1", "TPDO2", ...
  std::uint16_t map_index;  //!< its mapping parameter: 0x1600 + n - 1 (RPDOn), 0x1A00 + n - 1 (TPDOn)
  std::vector<PdoEntry> entries;
};
//! The PDOs of a drive of `profile` (domain.md section 5): cia402-cst RPDO1 [controlword,
//! target torque], TPDO1 [statusword, torque actual, velocity actual]; vacon-nxp-vl RPDO2
//! [controlword, vl target velocity], TPDO2 [statusword, vl velocity actual]. With
//! `speed_band_object` (cia402-cst only) RPDO1 is [controlword, target torque, band min, band max]
//! (8 bytes; docs/can.md "Speed band"). "cia401-do" (the spray valve): RPDO1 [write outputs 1..8].
std::vector<PdoLayout> pdo_layouts(const std::string& profile, std::uint16_t speed_band_object = 0);
//! One line per problem ("0x6071:00 target torque (RPDO1): not PDO-mappable (PDOMapping=0)",
//! "0x1A00:03 TPDO1 mapping entry 3: DefaultValue 0x606C0010, the master decodes 0x606C0020
//! (0x606C:00, 32 bits)"); objects missing from `od` are left to check_eds. With
//! `writes_mapping` (pdo_mapping "write": the master maps the PDOs itself) the DefaultValues do
//! not matter; the COB-ID (0x1400.. / 0x1800.. sub 1), the count and the entries must be
//! writable instead ("0x1400:01 RPDO1 COB-ID: AccessType ro, the master writes it ...").
//! `reads_back` (pdo_mapping "check", "write", "store"; false for "off"): the master reads the
//! COB-IDs back, so a write-only one is a problem; with "off" it reads nothing.
std::vector<std::string> check_pdo_mapping(const std::map<std::uint32_t, EdsObject>& od,
                                           const std::vector<PdoLayout>& pdos, bool writes_mapping = false,
                                           bool reads_back = true);
//! Reads `path` and checks it for `profile` (check_eds and check_pdo_mapping); throws std::runtime_error naming the file and
//! every problem.
void check_eds_file(const std::string& path, const std::string& profile, const std::string& who,
                    bool max_motor_speed = false, std::uint16_t speed_band_object = 0, bool writes_mapping = false,
                    bool reads_back = true);

}  // namespace matbench::can
