// EDS (CiA 306) check: every object the master reads or writes must be in the drive's EDS with
// the right DataType and AccessType, named when not.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <unistd.h>

#include "server/can/eds.h"

using namespace matbench::can;

namespace {

std::string object(const char* section, const char* type, const char* access) {
  return std::string("[") + section + "]\nParameterName=x\nObjectType=0x7\nDataType=" + type +
         "\nAccessType=" + access + "\nPDOMapping=0\n\n";
}

std::string wheel_eds() {
  return "[FileInfo]\nFileName=wheel.eds\n\n[DeviceInfo]\nVendorName=matbench\n\n" + object("1008", "0x0009", "const") +
         object("1017", "0x0006", "rw") + "[1400]\nSubNumber=3\nObjectType=0x9\n\n" + object("1400sub2", "0x0005", "rw") +
         object("1800sub2", "0x0005", "rw") + object("6040", "0x0006", "rww") + object("6041", "0x0006", "ro") +
         object("6060", "0x0002", "rw") + object("6071", "0x0003", "rww") + object("6076", "0x0007", "ro") +
         object("6077", "0x0003", "ro") + object("606C", "0x0004", "ro");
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

TEST(Eds, FileCheckThrowsNamingTheDriveTheFileAndEveryProblem) {
  const std::string path = "/tmp/matbench-eds-test-" + std::to_string(::getpid()) + ".eds";
  {
    std::ofstream f(path);
    f << object("6041", "0x0006", "ro");
  }
  try {
    check_eds_file(path, "vacon-nxp-vl", "roller (node 2)");
    FAIL() << "an EDS without the VL objects passed";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("roller (node 2): EDS '" + path + "': 0x1017:00 producer heartbeat time: missing;", 0), 0u) << m;
    EXPECT_NE(m.find("0x6042:00 vl target velocity (RPDO2): missing"), std::string::npos) << m;
    EXPECT_EQ(m.find("0x6041"), std::string::npos) << "statusword is there";
  }
  std::remove(path.c_str());
  EXPECT_THROW(check_eds_file("/nonexistent/x.eds", "cia402-cst", "wheel (node 1)"), std::runtime_error);
}
