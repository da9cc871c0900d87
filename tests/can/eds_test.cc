// EDS (CiA 306) check: every object the master reads or writes must be in the drive's EDS with
// the right DataType and AccessType, named when not.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <unistd.h>

#include "server/can/eds.h"

using namespace matbench::can;

namespace {

std::string object(const char* section, const char* type, const char* access, bool mappable = false,
                   const char* default_value = nullptr) {
  return std::string("[") + section + "]\nParameterName=x\nObjectType=0x7\nDataType=" + type +
         "\nAccessType=" + access + (default_value ? std::string("\nDefaultValue=") + default_value : "") +
         "\nPDOMapping=" + (mappable ? "1" : "0") + "\n\n";
}

//! A PDO mapping parameter `index` (e.g. "1600") with these DefaultValue entries.
std::string mapping(const char* index, std::initializer_list<const char*> entries) {
  std::string out = std::string("[") + index + "]\nSubNumber=" + std::to_string(entries.size() + 1) +
                    "\nObjectType=0x9\n\n" + object((std::string(index) + "sub0").c_str(), "0x0005", "rw", false,
                                                     std::to_string(entries.size()).c_str());
  int i = 1;
  for (const char* e : entries)
    out += object((std::string(index) + "sub" + std::to_string(i++)).c_str(), "0x0007", "rw", false, e);
  return out;
}

std::string wheel_eds() {
  return "[FileInfo]\nFileName=wheel.eds\n\n[DeviceInfo]\nVendorName=matbench\n\n" + object("1008", "0x0009", "const") +
         object("1017", "0x0006", "rw") + "[1400]\nSubNumber=3\nObjectType=0x9\n\n" + object("1400sub2", "0x0005", "rw") +
         mapping("1600", {"0x60400010", "0x60710010"}) + object("1800sub2", "0x0005", "rw") +
         mapping("1A00", {"0x60410010", "0x60770010", "0x606C0020"}) + object("6040", "0x0006", "rww", true) +
         object("6041", "0x0006", "ro", true) + object("6060", "0x0002", "rw") + object("6071", "0x0003", "rww", true) +
         object("6076", "0x0007", "ro") + object("6077", "0x0003", "ro", true) + object("606C", "0x0004", "ro", true);
}

void replace_once(std::string& text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  ASSERT_NE(at, std::string::npos) << from;
  text.replace(at, from.size(), to);
}

}  // namespace

TEST(Eds, ParsesVariablesAndSubIndicesCaseInsensitively) {
  const auto od = parse_eds("[6060]\ndatatype=0x0002\nACCESSTYPE=RW\n[1800Sub2]\nDataType=0x5\nAccessType=rw\n");
  ASSERT_EQ(od.count(0x606000u), 1u);
  EXPECT_EQ(od.at(0x606000u).data_type, 0x0002);
  EXPECT_EQ(od.at(0x606000u).access, "rw");
  ASSERT_EQ(od.count(0x180002u), 1u);
  EXPECT_EQ(od.at(0x180002u).data_type, 0x0005);
}

TEST(Eds, ACompleteWheelEdsHasEverythingTheMasterUses) {
  EXPECT_TRUE(check_eds(parse_eds(wheel_eds()), eds_needs("cia402-cst")).empty());
  const auto p = check_pdo_mapping(parse_eds(wheel_eds()), pdo_layouts("cia402-cst"));
  EXPECT_TRUE(p.empty()) << p.front();
}

TEST(Eds, PdoMappingEntriesAreTheObjectsTheMasterEncodesAndDecodes) {
  // CiA 301 entry = index << 16 | sub << 8 | bits: controlword 0x6040:00, 16 bits = 0x60400010.
  const auto w = pdo_layouts("cia402-cst");
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0].map_index, 0x1600);
  EXPECT_EQ(w[0].entries[0].entry(), 0x60400010u);
  EXPECT_EQ(w[1].map_index, 0x1A00);
  EXPECT_EQ(w[1].entries[2].entry(), 0x606C0020u);  // velocity actual, INTEGER32
  const auto r = pdo_layouts("vacon-nxp-vl");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ((r[0].map_index << 16) | r[0].entries[1].entry() >> 16, 0x16016042u);  // RPDO2: vl target
  EXPECT_EQ((r[1].map_index << 16) | r[1].entries[1].entry() >> 16, 0x1A016044u);  // TPDO2: vl actual
}

TEST(Eds, UnmappableObjectsAndADifferentDefaultMappingAreNamed) {
  std::string text = wheel_eds();
  replace_once(text, object("6071", "0x0003", "rww", true), object("6071", "0x0003", "rww", false));
  replace_once(text, "DefaultValue=0x606C0020", "DefaultValue=0x606C0010");  // velocity as 16 bits
  replace_once(text, "[1600sub0]\nParameterName=x\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=2",
               "[1600sub0]\nParameterName=x\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=3");
  const auto p = check_pdo_mapping(parse_eds(text), pdo_layouts("cia402-cst"));
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0], "0x6071:00 target torque (RPDO1): not PDO-mappable (PDOMapping=0), the master maps it into RPDO1");
  EXPECT_EQ(p[1], "0x1600:00 RPDO1 mapping count: DefaultValue 3, the master uses 2 entries (0x60400010, 0x60710010)");
  EXPECT_EQ(p[2], "0x1A00:03 TPDO1 mapping entry 3: DefaultValue 0x606C0010, the master decodes 0x606C0020 "
                  "(0x606C:00, 32 bits)");
}

TEST(Eds, AMissingMappingParameterOrEntryIsNamedAndDecimalDefaultsAreRead) {
  std::string text = wheel_eds();
  replace_once(text, mapping("1A00", {"0x60410010", "0x60770010", "0x606C0020"}), "");
  // 1618935824 = 0x607F0010 (decimal, as some tools write it): not the target torque.
  replace_once(text, "DefaultValue=0x60710010", "DefaultValue=1618935824");
  const auto p = check_pdo_mapping(parse_eds(text), pdo_layouts("cia402-cst"));
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], "0x1600:02 RPDO1 mapping entry 2: DefaultValue 1618935824, the master encodes 0x60710010 "
                  "(0x6071:00, 16 bits)");
  EXPECT_EQ(p[1], "0x1A00 TPDO1 mapping: missing (the master decodes 0x60410010, 0x60770010, 0x606C0020)");
  replace_once(text, "DefaultValue=1618935824", "DefaultValue=1618018320");  // = 0x60710010
  EXPECT_EQ(check_pdo_mapping(parse_eds(text), pdo_layouts("cia402-cst")).size(), 1u);
}

TEST(Eds, TheFileCheckIncludesThePdoMapping) {
  const std::string path = "/tmp/matbench-eds-pdo-" + std::to_string(::getpid()) + ".eds";
  std::string text = wheel_eds();
  {
    std::ofstream f(path);
    f << text;
  }
  EXPECT_NO_THROW(check_eds_file(path, "cia402-cst", "wheel (node 1)"));
  replace_once(text, object("6077", "0x0003", "ro", true), object("6077", "0x0003", "ro", false));
  {
    std::ofstream f(path);
    f << text;
  }
  try {
    check_eds_file(path, "cia402-cst", "wheel (node 1)");
    FAIL() << "an unmappable torque actual passed";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), ("wheel (node 1): EDS '" + path +
                            "': 0x6077:00 torque actual (TPDO1): not PDO-mappable (PDOMapping=0), the master maps "
                            "it into TPDO1").c_str());
  }
  std::remove(path.c_str());
}

TEST(Eds, MissingObjectsWrongTypesAndAccessAreNamed) {
  std::string text = wheel_eds();
  replace_once(text, "[6060]", "[6061]");  // modes of operation gone
  replace_once(text, object("6076", "0x0007", "ro"), object("6076", "0x0006", "ro"));  // rated torque as UNSIGNED16
  replace_once(text, object("1017", "0x0006", "rw"), object("1017", "0x0006", "ro"));
  const auto p = check_eds(parse_eds(text), eds_needs("cia402-cst"));
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0], "0x1017:00 producer heartbeat time: AccessType ro, the master writes it");
  EXPECT_EQ(p[1], "0x6060:00 modes of operation: missing");
  EXPECT_EQ(p[2], "0x6076:00 motor rated torque: DataType 0x0006, the master uses 0x0007 UNSIGNED32");
}

// 0x6080 max motor speed is needed only when the master writes it (wheel.max_motor_speed_rpm != 0):
// a drive whose EDS lacks it then stops start-up naming it; with 0 the same EDS serves.
TEST(Eds, MaxMotorSpeedIsNeededOnlyWhenTheMasterWritesIt) {
  const auto od = parse_eds(wheel_eds());  // no 0x6080
  EXPECT_TRUE(check_eds(od, eds_needs("cia402-cst", false)).empty());
  const auto p = check_eds(od, eds_needs("cia402-cst", true));
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0], "0x6080:00 max motor speed (wheel.max_motor_speed_rpm; 0 = not written): missing");
  EXPECT_TRUE(check_eds(parse_eds(wheel_eds() + object("6080", "0x0007", "rw")), eds_needs("cia402-cst", true)).empty());
  const auto ro = check_eds(parse_eds(wheel_eds() + object("6080", "0x0007", "ro")), eds_needs("cia402-cst", true));
  ASSERT_EQ(ro.size(), 1u);
  EXPECT_EQ(ro[0], "0x6080:00 max motor speed (wheel.max_motor_speed_rpm; 0 = not written): AccessType ro, the master writes it");
  EXPECT_EQ(eds_needs("vacon-nxp-vl", true).size(), eds_needs("vacon-nxp-vl", false).size()) << "the wheel only";

  const std::string path = "/tmp/matbench-eds-6080-" + std::to_string(::getpid()) + ".eds";
  {
    std::ofstream f(path);
    f << wheel_eds();
  }
  EXPECT_NO_THROW(check_eds_file(path, "cia402-cst", "wheel (node 1)", false));
  try {
    check_eds_file(path, "cia402-cst", "wheel (node 1)", true);
    FAIL() << "an EDS without 0x6080 passed although the master writes it";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "wheel (node 1): EDS '" + path +
                                         "': 0x6080:00 max motor speed (wheel.max_motor_speed_rpm; 0 = not written): missing");
  }
  std::remove(path.c_str());
}

TEST(Eds, FileCheckThrowsNamingTheDriveTheFileAndEveryProblem) {
  const std::string path = "/tmp/matbench-eds-test-" + std::to_string(::getpid()) + ".eds";
  {
    std::ofstream f(path);
    f << object("6041", "0x0006", "ro", true);
  }
  try {
    check_eds_file(path, "vacon-nxp-vl", "roller (node 2)");
    FAIL() << "an EDS without the VL objects passed";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("roller (node 2): EDS '" + path + "': 0x1017:00 producer heartbeat time: missing;", 0), 0u) << m;
    EXPECT_NE(m.find("0x6042:00 vl target velocity (RPDO2): missing"), std::string::npos) << m;
    EXPECT_EQ(m.find("0x6041:00 statusword (TPDO2)"), std::string::npos) << "statusword is there, mappable";
    EXPECT_NE(m.find("0x1A01 TPDO2 mapping: missing (the master decodes 0x60410010, 0x60440010)"), std::string::npos) << m;
  }
  std::remove(path.c_str());
  EXPECT_THROW(check_eds_file("/nonexistent/x.eds", "cia402-cst", "wheel (node 1)"), std::runtime_error);
}

// wheel.speed_band_object (here 0x2080): the master writes sub 1 / sub 2 (INTEGER16 rpm) through
// RPDO1, so they must exist, be writable and PDO-mappable, and the drive's RPDO1 mapping must be
// [controlword, target torque, band min, band max] by default; with the band off the default
// EDS serves unchanged.
TEST(Eds, TheSpeedBandObjectsAreNeededMappedOnlyWhenTheBandIsOn) {
  const auto od = parse_eds(wheel_eds());  // no 0x2080
  EXPECT_EQ(eds_needs("cia402-cst", false, 0).size(), eds_needs("cia402-cst").size());
  EXPECT_TRUE(check_pdo_mapping(od, pdo_layouts("cia402-cst", 0)).empty());
  const auto p = check_eds(od, eds_needs("cia402-cst", false, 0x2080));
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], "0x2080:01 speed band min motor speed (RPDO1; wheel.speed_band_object): missing");
  EXPECT_EQ(p[1], "0x2080:02 speed band max motor speed (RPDO1; wheel.speed_band_object): missing");
  const auto m = check_pdo_mapping(od, pdo_layouts("cia402-cst", 0x2080));
  ASSERT_EQ(m.size(), 3u) << m.front();
  EXPECT_EQ(m[0], "0x1600:00 RPDO1 mapping count: DefaultValue 2, the master uses 4 entries (0x60400010, 0x60710010, "
                  "0x20800110, 0x20800210)");
  EXPECT_EQ(m[1], "0x1600:03 RPDO1 mapping entry 3: missing, the master encodes 0x20800110 (0x2080:01, 16 bits)");
  EXPECT_EQ(eds_needs("vacon-nxp-vl", false, 0x2080).size(), eds_needs("vacon-nxp-vl").size()) << "the wheel only";
  EXPECT_EQ(pdo_layouts("vacon-nxp-vl", 0x2080)[0].entries.size(), 2u);

  // A drive whose EDS maps the band: everything checks; an unmappable sub 2 is named.
  std::string text = wheel_eds();
  replace_once(text, mapping("1600", {"0x60400010", "0x60710010"}),
               mapping("1600", {"0x60400010", "0x60710010", "0x20800110", "0x20800210"}));
  text += object("2080sub1", "0x0003", "rww", true) + object("2080sub2", "0x0003", "rww", true);
  EXPECT_TRUE(check_eds(parse_eds(text), eds_needs("cia402-cst", true, 0x2080)).size() == 1u) << "0x6080 only";
  EXPECT_TRUE(check_eds(parse_eds(text), eds_needs("cia402-cst", false, 0x2080)).empty());
  EXPECT_TRUE(check_pdo_mapping(parse_eds(text), pdo_layouts("cia402-cst", 0x2080)).empty());
  replace_once(text, object("2080sub2", "0x0003", "rww", true), object("2080sub2", "0x0003", "rww", false));
  const auto u = check_pdo_mapping(parse_eds(text), pdo_layouts("cia402-cst", 0x2080));
  ASSERT_EQ(u.size(), 1u);
  EXPECT_EQ(u[0], "0x2080:02 speed band max motor speed (RPDO1): not PDO-mappable (PDOMapping=0), the master maps it "
                  "into RPDO1");

  // Through the file check start-up runs: the default wheel EDS with the band on names the objects.
  const std::string path = "/tmp/matbench-eds-band-" + std::to_string(::getpid()) + ".eds";
  {
    std::ofstream f(path);
    f << wheel_eds();
  }
  EXPECT_NO_THROW(check_eds_file(path, "cia402-cst", "wheel (node 1)", false, 0));
  try {
    check_eds_file(path, "cia402-cst", "wheel (node 1)", false, 0x2080);
    FAIL() << "an EDS without the speed band objects passed with the band on";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("wheel (node 1): EDS '" + path +
                            "': 0x2080:01 speed band min motor speed (RPDO1; wheel.speed_band_object): missing; ",
                        0),
              0u)
        << msg;
    EXPECT_NE(msg.find("0x1600:00 RPDO1 mapping count: DefaultValue 2, the master uses 4 entries"), std::string::npos) << msg;
  }
  std::remove(path.c_str());
}

// With pdo_mapping "write" the master maps the PDOs itself, so the EDS's default mapping does
// not matter (the band on over an EDS whose RPDO1 defaults to 2 entries passes); the COB-IDs
// (0x1400:01, 0x1800:01), the counts and the entries it writes must be writable instead, and the
// counts and entries readable too (it reads them back).
TEST(Eds, WithPdoMappingWriteTheDefaultsDoNotMatterButTheMappingMustBeWritable) {
  std::string text = wheel_eds() + object("2080sub1", "0x0003", "rww", true) + object("2080sub2", "0x0003", "rww", true);
  const auto layouts = pdo_layouts("cia402-cst", 0x2080);
  const auto checked = check_pdo_mapping(parse_eds(text), layouts);
  ASSERT_FALSE(checked.empty());
  EXPECT_EQ(checked[0].rfind("0x1600:00 RPDO1 mapping count: DefaultValue 2, the master uses 4 entries", 0), 0u);
  const auto w = check_pdo_mapping(parse_eds(text), layouts, true);
  ASSERT_EQ(w.size(), 4u);
  EXPECT_EQ(w[0], "0x1400:01 RPDO1 COB-ID: missing, the master writes it (pdo_mapping \"write\")");
  EXPECT_EQ(w[1], "0x1600:03 RPDO1 mapping entry 3: missing, the master writes it and reads it back (pdo_mapping \"write\")");
  EXPECT_EQ(w[2], "0x1600:04 RPDO1 mapping entry 4: missing, the master writes it and reads it back (pdo_mapping \"write\")");
  EXPECT_EQ(w[3], "0x1800:01 TPDO1 COB-ID: missing, the master writes it (pdo_mapping \"write\")");
  text += object("1400sub1", "0x0007", "rw", false, "0x201") + object("1800sub1", "0x0007", "ro", false, "0x181") +
          object("1600sub3", "0x0007", "rw", false, "0") + object("1600sub4", "0x0007", "rw", false, "0");
  const auto w2 = check_pdo_mapping(parse_eds(text), layouts, true);
  ASSERT_EQ(w2.size(), 1u);
  EXPECT_EQ(w2[0], "0x1800:01 TPDO1 COB-ID: AccessType ro, the master writes it (pdo_mapping \"write\")");
  replace_once(text, object("1800sub1", "0x0007", "ro", false, "0x181"), object("1800sub1", "0x0007", "wo", false, "0x181"));
  // The COB-ID is read before it is written (bit 30 kept) and read back: write-only will not do,
  // with "write" nor with "check".
  const auto wo = check_pdo_mapping(parse_eds(text), layouts, true);
  ASSERT_EQ(wo.size(), 1u);
  EXPECT_EQ(wo[0], "0x1800:01 TPDO1 COB-ID: AccessType wo, the master reads it before and after writing it (pdo_mapping "
                   "\"write\")");
  const auto wo_check = check_pdo_mapping(parse_eds(text), layouts, false);
  EXPECT_NE(std::find(wo_check.begin(), wo_check.end(), "0x1800:01 TPDO1 COB-ID: AccessType wo, the master reads it back"),
            wo_check.end());
  // With "off" the master reads nothing back: a write-only COB-ID is no problem there.
  const auto wo_off = check_pdo_mapping(parse_eds(text), layouts, false, false);
  EXPECT_EQ(std::find(wo_off.begin(), wo_off.end(), "0x1800:01 TPDO1 COB-ID: AccessType wo, the master reads it back"),
            wo_off.end());
  EXPECT_EQ(wo_off.size() + 1, wo_check.size());
  replace_once(text, object("1800sub1", "0x0007", "wo", false, "0x181"), object("1800sub1", "0x0007", "rw", false, "0x181"));
  EXPECT_TRUE(check_pdo_mapping(parse_eds(text), layouts, true).empty());
  // An entry the master reads back after writing it cannot be write-only.
  replace_once(text, object("1600sub4", "0x0007", "rw", false, "0"), object("1600sub4", "0x0007", "wo", false, "0"));
  const auto w3 = check_pdo_mapping(parse_eds(text), layouts, true);
  ASSERT_EQ(w3.size(), 1u);
  EXPECT_EQ(w3[0], "0x1600:04 RPDO1 mapping entry 4: AccessType wo, the master writes it and reads it back (pdo_mapping \"write\")");
}
