// CANopen core with exact bytes (domain.md section 5): NMT, SYNC, heartbeat timeout, EMCY,
// SDO expedited and segmented in both directions with aborts and timeout, PDO scaling, and the
// CiA 402 state machine.
#include <gtest/gtest.h>

#include <array>
#include <vector>

#include "server/can/canopen.h"
#include "server/can/cia402.h"
#include "server/can/rig_config.h"
#include "control/params.h"

using namespace matbench::can;
using namespace matbench::can::canopen;

namespace {

std::vector<std::uint8_t> bytes(const Frame& f) { return {f.data, f.data + f.len}; }
using B = std::vector<std::uint8_t>;

Frame pop(SdoClient& c) {
  Frame f{};
  EXPECT_TRUE(c.pop_tx(f));
  return f;
}

// A client and a server wired back to back; returns the number of frames exchanged.
int exchange(SdoClient& c, SdoServer& s, TimeNs now) {
  int n = 0;
  Frame req, resp;
  while (c.pop_tx(req)) {
    ++n;
    if (s.on_frame(req, resp)) c.on_frame(resp, now);
  }
  return n;
}

//! "field | message" of the ParamError a rig configuration text raises, or "accepted".
std::string config_error(const char* text) {
  try {
    parse_rig_link_config(nlohmann::json::parse(text));
  } catch (const matbench::ParamError& e) {
    return e.field() + " | " + e.what();
  }
  return std::string("accepted");
}
}  // namespace

TEST(Nmt, CommandsAreTwoBytesOnCobIdZero) {
  const Frame f = nmt_frame(NmtCommand::start, 1);
  EXPECT_EQ(f.can_id, 0x000u);
  EXPECT_EQ(bytes(f), (B{0x01, 0x01}));
  EXPECT_EQ(bytes(nmt_frame(NmtCommand::stop, 2)), (B{0x02, 0x02}));
  EXPECT_EQ(bytes(nmt_frame(NmtCommand::enter_preop, 0)), (B{0x80, 0x00}));
  EXPECT_EQ(bytes(nmt_frame(NmtCommand::reset_node, 3)), (B{0x81, 0x03}));
  EXPECT_EQ(bytes(nmt_frame(NmtCommand::reset_comm, 3)), (B{0x82, 0x03}));
  const Frame hb = heartbeat_frame(2, NmtState::operational);
  EXPECT_EQ(hb.can_id, 0x702u);
  EXPECT_EQ(bytes(hb), (B{0x05}));
}

TEST(Sync, ProducerSendsOnAbsoluteDeadlinesAndCountsSkippedPeriods) {
  SyncProducer p(kMs);
  EXPECT_FALSE(p.poll(0).has_value()) << "not started";
  p.start(10 * kMs);
  auto f = p.poll(10 * kMs);
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->can_id, 0x080u);
  EXPECT_EQ(f->len, 0);
  EXPECT_FALSE(p.poll(10 * kMs + kMs / 2).has_value());
  EXPECT_EQ(p.next_deadline(), 11 * kMs);
  EXPECT_TRUE(p.poll(11 * kMs).has_value());
  EXPECT_TRUE(p.poll(14 * kMs + 1).has_value());  // 12 and 13 missed
  EXPECT_EQ(p.skipped(), 2u);
  EXPECT_EQ(p.next_deadline(), 15 * kMs);
  EXPECT_EQ(p.sent(), 3u);
}

TEST(Heartbeat, ConsumerTimesOutANodeAfterItsTimeoutAndRecoversOnTheNextHeartbeat) {
  HeartbeatConsumer hb;
  hb.watch(1, 100 * kMs, 0);
  hb.watch(2, 50 * kMs, 0);
  EXPECT_TRUE(hb.on_frame(make_frame(0x701, {0x7F}), 10 * kMs));
  EXPECT_EQ(hb.state(1), NmtState::preop);
  EXPECT_TRUE(hb.on_frame(make_frame(0x702, {0x05}), 10 * kMs));
  EXPECT_FALSE(hb.on_frame(make_frame(0x181, {0x05}), 10 * kMs)) << "not a heartbeat";
  EXPECT_EQ(hb.next_deadline(), 60 * kMs + 1);
  EXPECT_EQ(hb.on_time(60 * kMs), 0) << "exactly at the timeout is still alive";
  EXPECT_EQ(hb.on_time(60 * kMs + 1), 1);
  EXPECT_TRUE(hb.timed_out(2));
  EXPECT_FALSE(hb.timed_out(1));
  EXPECT_EQ(hb.on_time(70 * kMs), 0) << "reported once";
  EXPECT_EQ(hb.on_time(110 * kMs + 1), 1);
  EXPECT_TRUE(hb.timed_out(1));
  hb.on_frame(make_frame(0x702, {0x05}), 120 * kMs);
  EXPECT_FALSE(hb.timed_out(2));
  EXPECT_EQ(hb.state(2), NmtState::operational);
}

TEST(Emcy, DecodesCodeRegisterAndTextOfCommonCodes) {
  const Frame f = make_frame(0x081, {0x10, 0x23, 0x03, 0x01, 0x02, 0x03, 0x04, 0x05});
  const auto e = decode_emcy(f);
  ASSERT_TRUE(e.has_value());
  EXPECT_EQ(e->node, 1);
  EXPECT_EQ(e->code, 0x2310);
  EXPECT_EQ(e->error_register, 0x03);
  EXPECT_EQ(e->vendor[4], 0x05);
  EXPECT_EQ(e->describe(), "0x2310 continuous over-current (register 0x03)");
  EXPECT_STREQ(emcy_text(0x8130), "life guard or heartbeat error");
  EXPECT_STREQ(emcy_text(0x0000), "error reset or no error");
  EXPECT_STREQ(emcy_text(0x4399), "temperature") << "unknown code: its class";
  EXPECT_FALSE(decode_emcy(make_frame(0x080, nullptr, 0)).has_value()) << "SYNC is not an EMCY";
  EXPECT_FALSE(decode_emcy(make_frame(0x082, {1, 2})).has_value()) << "short frame";
  EXPECT_EQ(bytes(emcy_frame(2, 0x3210, 0x05)), (B{0x10, 0x32, 0x05, 0, 0, 0, 0, 0}));
}

TEST(SdoClient, ExpeditedDownloadUsesCommand23_27_2B_2FAndEndsOnResponse60) {
  SdoClient c(1, 100 * kMs);
  const std::array<std::uint8_t, 1> one{0x0A};
  ASSERT_TRUE(c.download(0x6060, 0x00, one, 0));
  Frame f = pop(c);
  EXPECT_EQ(f.can_id, 0x601u);
  EXPECT_EQ(bytes(f), (B{0x2F, 0x60, 0x60, 0x00, 0x0A, 0, 0, 0}));
  EXPECT_FALSE(c.download(0x6060, 0, one, 0)) << "one transfer at a time";
  c.on_frame(make_frame(0x581, {0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0}), kMs);
  EXPECT_EQ(c.status(), SdoStatus::done);

  const std::array<std::uint8_t, 2> two{0x14, 0x00};
  c.download(0x1017, 0, two, 0);
  EXPECT_EQ(bytes(pop(c)), (B{0x2B, 0x17, 0x10, 0x00, 0x14, 0x00, 0, 0}));
  c.on_frame(make_frame(0x581, {0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0}), kMs);
  const std::array<std::uint8_t, 3> three{1, 2, 3};
  c.download(0x2000, 1, three, 0);
  EXPECT_EQ(bytes(pop(c)), (B{0x27, 0x00, 0x20, 0x01, 1, 2, 3, 0}));
  c.on_frame(make_frame(0x581, {0x60, 0x00, 0x20, 0x01, 0, 0, 0, 0}), kMs);
  const std::array<std::uint8_t, 4> four{0x81, 0x01, 0x00, 0x80};
  c.download(0x1800, 1, four, 0);
  EXPECT_EQ(bytes(pop(c)), (B{0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0x80}));
}

TEST(SdoClient, ExpeditedUploadReadsTheSizeFromTheResponseCommand) {
  SdoClient c(1, 100 * kMs);
  ASSERT_TRUE(c.upload(0x6076, 0x00, 0));
  EXPECT_EQ(bytes(pop(c)), (B{0x40, 0x76, 0x60, 0x00, 0, 0, 0, 0}));
  c.on_frame(make_frame(0x581, {0x43, 0x76, 0x60, 0x00, 0xC4, 0x6D, 0x00, 0x00}), kMs);  // 28100 mN*m
  ASSERT_EQ(c.status(), SdoStatus::done);
  EXPECT_EQ(c.data(), (B{0xC4, 0x6D, 0x00, 0x00}));
  c.upload(0x6041, 0, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x4B, 0x41, 0x60, 0x00, 0x37, 0x00, 0xEE, 0xEE}), kMs);
  EXPECT_EQ(c.data(), (B{0x37, 0x00}));
  c.upload(0x6061, 0, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x4F, 0x61, 0x60, 0x00, 0x0A, 0xEE, 0xEE, 0xEE}), kMs);
  EXPECT_EQ(c.data(), (B{0x0A}));
}

TEST(SdoClient, SegmentedDownloadTogglesAndMarksTheLastSegment) {
  SdoClient c(2, 100 * kMs);
  const std::string s = "matbench-rig";  // 12 bytes: segments of 7 and 5
  const std::vector<std::uint8_t> data(s.begin(), s.end());
  ASSERT_TRUE(c.download(0x2001, 0, data, 0));
  EXPECT_EQ(bytes(pop(c)), (B{0x21, 0x01, 0x20, 0x00, 12, 0, 0, 0}));
  c.on_frame(make_frame(0x582, {0x60, 0x01, 0x20, 0x00, 0, 0, 0, 0}), kMs);
  EXPECT_EQ(bytes(pop(c)), (B{0x00, 'm', 'a', 't', 'b', 'e', 'n', 'c'}));
  c.on_frame(make_frame(0x582, {0x20, 0, 0, 0, 0, 0, 0, 0}), kMs);
  // toggle 1, n = 7 - 5 = 2 unused bytes, c = 1: 0x10 | 2 << 1 | 1 = 0x15
  EXPECT_EQ(bytes(pop(c)), (B{0x15, 'h', '-', 'r', 'i', 'g', 0, 0}));
  EXPECT_EQ(c.status(), SdoStatus::busy);
  c.on_frame(make_frame(0x582, {0x30, 0, 0, 0, 0, 0, 0, 0}), kMs);
  EXPECT_EQ(c.status(), SdoStatus::done);
}

TEST(SdoClient, SegmentedUploadCollectsSegmentsUntilTheLast) {
  SdoClient c(1, 100 * kMs);
  c.upload(0x1008, 0, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x41, 0x08, 0x10, 0x00, 10, 0, 0, 0}), kMs);
  EXPECT_EQ(bytes(pop(c)), (B{0x60, 0, 0, 0, 0, 0, 0, 0}));
  c.on_frame(make_frame(0x581, {0x00, 'w', 'h', 'e', 'e', 'l', '-', 'c'}), kMs);
  EXPECT_EQ(bytes(pop(c)), (B{0x70, 0, 0, 0, 0, 0, 0, 0}));
  c.on_frame(make_frame(0x581, {0x19, 's', 't', '1', 0, 0, 0, 0}), kMs);  // toggle 1, 4 unused, last
  ASSERT_EQ(c.status(), SdoStatus::done);
  EXPECT_EQ(std::string(c.data().begin(), c.data().end()), "wheel-cst1");
}

TEST(SdoClient, ServerAbortEndsTheTransferWithTheNamedCode) {
  SdoClient c(1, 100 * kMs);
  c.upload(0x2222, 0, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x80, 0x22, 0x22, 0x00, 0x00, 0x00, 0x02, 0x06}), kMs);
  EXPECT_EQ(c.status(), SdoStatus::aborted_by_server);
  EXPECT_EQ(c.abort_code(), 0x06020000u);
  EXPECT_STREQ(sdo_abort_text(c.abort_code()), "object does not exist in the object dictionary");
  EXPECT_STREQ(sdo_abort_text(0x06090030), "invalid value for parameter (download only)");
  EXPECT_STREQ(sdo_abort_text(0x05040000), "SDO protocol timed out");
}

TEST(SdoClient, ClientAbortsOnAWrongToggleAndOnAnUnexpectedCommand) {
  SdoClient c(1, 100 * kMs);
  c.upload(0x1008, 0, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x41, 0x08, 0x10, 0x00, 10, 0, 0, 0}), kMs);
  pop(c);
  c.on_frame(make_frame(0x581, {0x10, 'x', 0, 0, 0, 0, 0, 0}), kMs);  // toggle 1 where 0 was due
  EXPECT_EQ(c.status(), SdoStatus::aborted_by_client);
  EXPECT_EQ(bytes(pop(c)), (B{0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x03, 0x05}));

  const std::array<std::uint8_t, 1> one{1};
  c.download(0x6060, 0, one, 0);
  pop(c);
  c.on_frame(make_frame(0x581, {0x43, 0x60, 0x60, 0x00, 0, 0, 0, 0}), kMs);  // upload answer to a download
  EXPECT_EQ(c.abort_code(), 0x05040001u);
  EXPECT_EQ(bytes(pop(c)), (B{0x80, 0x60, 0x60, 0x00, 0x01, 0x00, 0x04, 0x05}));
}

TEST(SdoClient, NoResponseWithinTheTimeoutSendsAbort05040000) {
  SdoClient c(3, 100 * kMs);
  c.upload(0x1000, 0, 0);
  pop(c);
  EXPECT_EQ(c.next_deadline(), 100 * kMs);
  c.on_time(99 * kMs);
  EXPECT_TRUE(c.busy());
  c.on_time(100 * kMs);
  EXPECT_EQ(c.status(), SdoStatus::timed_out);
  EXPECT_EQ(c.abort_code(), 0x05040000u);
  const Frame f = pop(c);
  EXPECT_EQ(f.can_id, 0x603u);
  EXPECT_EQ(bytes(f), (B{0x80, 0x00, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05}));
  EXPECT_EQ(c.next_deadline(), kNever);
}

TEST(SdoServer, AnswersWithTheCiA301AbortCodes) {
  SdoServer s(1);
  s.add({0x6060, 0, 1, true, true, true, 0, 10, 0, ""});   // modes 0..10 accepted
  s.add({0x6041, 0, 2, true, false, false, 0, 0xFFFF, 0x37, ""});
  s.add({0x1800, 1, 4, true, true, false, 0, 0xFFFFFFFF, 0x181, ""});
  Frame out;
  ASSERT_TRUE(s.on_frame(make_frame(0x601, {0x40, 0x00, 0x22, 0x00, 0, 0, 0, 0}), out));
  EXPECT_EQ(out.can_id, 0x581u);
  EXPECT_EQ(bytes(out), (B{0x80, 0x00, 0x22, 0x00, 0x00, 0x00, 0x02, 0x06})) << "no object";
  s.on_frame(make_frame(0x601, {0x40, 0x00, 0x18, 0x07, 0, 0, 0, 0}), out);
  EXPECT_EQ(get_u32(out.data + 4), 0x06090011u) << "no such sub-index";
  s.on_frame(make_frame(0x601, {0x2F, 0x60, 0x60, 0x00, 11, 0, 0, 0}), out);
  EXPECT_EQ(bytes(out), (B{0x80, 0x60, 0x60, 0x00, 0x30, 0x00, 0x09, 0x06})) << "out of range";
  s.on_frame(make_frame(0x601, {0x2B, 0x41, 0x60, 0x00, 0, 0, 0, 0}), out);
  EXPECT_EQ(get_u32(out.data + 4), 0x06010002u) << "read only";
  s.on_frame(make_frame(0x601, {0x2B, 0x60, 0x60, 0x00, 10, 0, 0, 0}), out);
  EXPECT_EQ(get_u32(out.data + 4), 0x06070012u) << "2 bytes into a 1-byte object";
  s.on_frame(make_frame(0x601, {0x2F, 0x60, 0x60, 0x00, 10, 0, 0, 0}), out);
  EXPECT_EQ(bytes(out), (B{0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0}));
  EXPECT_EQ(s.find(0x6060, 0)->value, 10);
  s.on_frame(make_frame(0x601, {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0}), out);
  EXPECT_EQ(bytes(out), (B{0x4B, 0x41, 0x60, 0x00, 0x37, 0x00, 0, 0}));
  EXPECT_FALSE(s.on_frame(make_frame(0x602, {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0}), out)) << "another node's SDO";
}

TEST(SdoServer, ClientAndServerAgreeOnSegmentedTransfersBothWays) {
  SdoServer s(1);
  s.add({0x1008, 0, 0, true, true, false, 0, 0, 0, "matbench emulated wheel drive"});
  SdoClient c(1, 100 * kMs);
  c.upload(0x1008, 0, 0);
  exchange(c, s, kMs);
  ASSERT_EQ(c.status(), SdoStatus::done);
  EXPECT_EQ(std::string(c.data().begin(), c.data().end()), "matbench emulated wheel drive");
  const std::string t = "a name of 22 bytes....";
  c.download(0x1008, 0, std::vector<std::uint8_t>(t.begin(), t.end()), 0);
  EXPECT_EQ(exchange(c, s, kMs), 5);  // initiate + 4 segments (7+7+7+1)
  EXPECT_EQ(c.status(), SdoStatus::done);
  EXPECT_EQ(s.find(0x1008, 0)->text, t);
  // Signed object round trip through an expedited download.
  s.add({0x6071, 0, 2, true, true, true, -1000, 1000, 0, ""});
  const std::array<std::uint8_t, 2> minus{0x18, 0xFC};  // -1000
  c.download(0x6071, 0, minus, 0);
  exchange(c, s, kMs);
  EXPECT_EQ(c.status(), SdoStatus::done);
  EXPECT_EQ(s.find(0x6071, 0)->value, -1000);
  const std::array<std::uint8_t, 2> too_low{0x17, 0xFC};  // -1001
  c.download(0x6071, 0, too_low, 0);
  exchange(c, s, kMs);
  EXPECT_EQ(c.status(), SdoStatus::aborted_by_server);
  EXPECT_EQ(c.abort_code(), 0x06090030u);
}

TEST(PdoScaling, PerMilleOfRatedTorqueRoundsAndSaturatesAtTheInt16Limits) {
  const Scale torque{28.1 / 1000, -32768, 32767};  // per-mille of 28.1 N*m
  bool sat = true;
  EXPECT_EQ(encode(10.0, torque, &sat), 356);  // 10 / 0.0281 = 355.87
  EXPECT_FALSE(sat);
  EXPECT_EQ(encode(-28.1, torque, &sat), -1000);
  EXPECT_NEAR(decode(356, torque), 10.0036, 1e-9);
  EXPECT_EQ(encode(1e6, torque, &sat), 32767);
  EXPECT_TRUE(sat);
  EXPECT_EQ(encode(-1e6, torque, &sat), -32768);
  EXPECT_TRUE(sat);
  EXPECT_EQ(encode(std::nan(""), torque, &sat), 0);
  EXPECT_TRUE(sat);
  const Scale rated_only{28.1 / 1000, -1000, 1000};  // the master never asks beyond rated
  EXPECT_EQ(encode(30.0, rated_only, &sat), 1000);
  EXPECT_TRUE(sat);
  const Scale vl_rpm{1.0, -32768, 32767};
  EXPECT_EQ(encode(443.08, vl_rpm), 443);
  EXPECT_EQ(encode(32767.4, vl_rpm, &sat), 32767);
  EXPECT_FALSE(sat);
  const Scale vel{0.001, INT32_MIN, INT32_MAX};  // milli-rpm in an INT32
  EXPECT_EQ(encode(-604.8, vel), -604800);
  EXPECT_EQ(encode(3e6, vel, &sat), INT32_MAX);
  EXPECT_TRUE(sat);
}

namespace cia = matbench::can::cia402;

TEST(Cia402, StatuswordDecodesEveryState) {
  EXPECT_EQ(cia::decode_statusword(0x0000), cia::State::not_ready_to_switch_on);
  EXPECT_EQ(cia::decode_statusword(0x0040), cia::State::switch_on_disabled);
  EXPECT_EQ(cia::decode_statusword(0x0250), cia::State::switch_on_disabled) << "other bits ignored";
  EXPECT_EQ(cia::decode_statusword(0x0021), cia::State::ready_to_switch_on);
  EXPECT_EQ(cia::decode_statusword(0x0031), cia::State::ready_to_switch_on);
  EXPECT_EQ(cia::decode_statusword(0x0023), cia::State::switched_on);
  EXPECT_EQ(cia::decode_statusword(0x0027), cia::State::operation_enabled);
  EXPECT_EQ(cia::decode_statusword(0x0237), cia::State::operation_enabled);
  EXPECT_EQ(cia::decode_statusword(0x0007), cia::State::quick_stop_active);
  EXPECT_EQ(cia::decode_statusword(0x000F), cia::State::fault_reaction_active);
  EXPECT_EQ(cia::decode_statusword(0x0008), cia::State::fault);
  EXPECT_EQ(cia::decode_statusword(0x0028), cia::State::fault);
  EXPECT_EQ(cia::decode_statusword(0x0001), cia::State::unknown);
  for (auto s : {cia::State::not_ready_to_switch_on, cia::State::switch_on_disabled, cia::State::ready_to_switch_on,
                 cia::State::switched_on, cia::State::operation_enabled, cia::State::quick_stop_active,
                 cia::State::fault_reaction_active, cia::State::fault})
    EXPECT_EQ(cia::decode_statusword(cia::statusword_for(s)), s) << cia::state_name(s);
}

TEST(Cia402, ControlwordSequenceFromSwitchOnDisabledIs06Then07Then0F) {
  cia::Driver d;
  cia::State drive = cia::State::switch_on_disabled;
  std::uint16_t prev = 0;
  std::vector<std::uint16_t> sent;
  for (int i = 0; i < 5; ++i) {
    const std::uint16_t cw = d.step(cia::statusword_for(drive), cia::Target::enabled);
    sent.push_back(cw);
    drive = cia::next_state(drive, cw, prev);
    prev = cw;
  }
  EXPECT_EQ(sent, (std::vector<std::uint16_t>{0x06, 0x07, 0x0F, 0x0F, 0x0F}));
  EXPECT_EQ(drive, cia::State::operation_enabled);
  // Back to disabled: shutdown 0x06 gives ready to switch on (no torque).
  EXPECT_EQ(d.step(cia::statusword_for(drive), cia::Target::disabled), 0x06);
  EXPECT_EQ(cia::next_state(drive, 0x06, 0x0F), cia::State::ready_to_switch_on);
}

TEST(Cia402, ModeBitsAreAddedOnlyInOperation) {
  cia::Driver vl(0x70);  // VL ramp-function-generator bits
  EXPECT_EQ(vl.step(0x40, cia::Target::enabled), 0x06);
  EXPECT_EQ(vl.step(0x31, cia::Target::enabled), 0x07);
  EXPECT_EQ(vl.step(0x33, cia::Target::enabled), 0x7F);
  EXPECT_EQ(vl.step(0x37, cia::Target::enabled), 0x7F);
}

TEST(Cia402, FaultResetIsOneRisingEdgeOfBit7OnlyWhenRequested) {
  cia::Driver d;
  EXPECT_EQ(d.step(0x08, cia::Target::enabled), 0x00) << "a fault is not reset without a request";
  EXPECT_EQ(d.step(0x08, cia::Target::enabled), 0x00);
  d.request_fault_reset();
  EXPECT_EQ(d.step(0x08, cia::Target::enabled), 0x80) << "rising edge: previous controlword had bit 7 clear";
  EXPECT_EQ(cia::next_state(cia::State::fault, 0x80, 0x00), cia::State::switch_on_disabled);
  EXPECT_EQ(cia::next_state(cia::State::fault, 0x80, 0x80), cia::State::fault) << "a held bit 7 is no edge";
  // Drive still reports fault (the reset did not take): the driver drops bit 7 to make a new edge.
  EXPECT_EQ(d.step(0x08, cia::Target::enabled), 0x00);
  EXPECT_EQ(d.step(0x08, cia::Target::enabled), 0x80);
  EXPECT_EQ(d.step(0x40, cia::Target::enabled), 0x06) << "out of fault: on to enabled";
}

TEST(Cia402, QuickStopFromOperationEnabledAndOutOfQuickStopActive) {
  cia::Driver d;
  EXPECT_EQ(d.step(0x37, cia::Target::quick_stop), 0x02);
  EXPECT_EQ(cia::next_state(cia::State::operation_enabled, 0x02, 0x0F), cia::State::quick_stop_active);
  EXPECT_EQ(d.step(0x17, cia::Target::quick_stop), 0x02) << "held while stopping";
  EXPECT_EQ(d.step(0x17, cia::Target::disabled), 0x00) << "then disable voltage";
  EXPECT_EQ(cia::next_state(cia::State::quick_stop_active, 0x00, 0x02), cia::State::switch_on_disabled);
  EXPECT_EQ(d.step(0x17, cia::Target::enabled), 0x00) << "re-enabling goes through switch on disabled";
}

TEST(RigLinkConfig, DefaultsAreTheBenchAndErrorsNameTheField) {
  const RigLinkConfig c = parse_rig_link_config(nlohmann::json::object());
  EXPECT_EQ(c.wheel.node, 1);
  EXPECT_EQ(c.roller.node, 2);
  EXPECT_EQ(c.spray_node, 3);
  EXPECT_EQ(c.wheel.profile, "cia402-cst");
  EXPECT_EQ(c.roller.profile, "vacon-nxp-vl");
  EXPECT_DOUBLE_EQ(c.wheel.rated_torque_Nm, 28.1);
  EXPECT_EQ(config_error(R"({"wheel":{"node":128}})"), "wheel.node | wheel.node = 128 is above the maximum 127");
  EXPECT_EQ(config_error(R"({"roller":{"profile":"cia402-cst"}})"),
            "roller.profile | roller.profile = 'cia402-cst': this drive supports only 'vacon-nxp-vl'");
  EXPECT_EQ(config_error(R"({"feedback_timeout_periods":0})"),
            "feedback_timeout_periods | feedback_timeout_periods = 0 is below the minimum 1");
  EXPECT_EQ(config_error(R"({"spray":{"node":1}})"), "roller.node | node ids must differ: wheel 1, roller 2, spray 1");
  EXPECT_EQ(config_error(R"({"wheel":{"nod":1}})"), "wheel.nod | wheel.nod is not a known key");
  EXPECT_EQ(config_error(R"({"wheel":{"gear_ratio":"x"}})"), "wheel.gear_ratio | wheel.gear_ratio must be a number, got \"x\"");
  const auto back = parse_rig_link_config(to_json(c));
  EXPECT_EQ(back.roller.node, 2);
}

// wheel.max_motor_speed_rpm: 0x6080 in rpm of the motor, default 120 rad/s = 1145.9 -> 1146,
// 0 = not written, an integer in [0, 100000]; the wheel only (the roller is speed-controlled).
TEST(RigLinkConfig, MaxMotorSpeedIsAnIntegerRpmOfTheWheelPrintedBack) {
  const RigLinkConfig c = parse_rig_link_config(nlohmann::json::object());
  EXPECT_EQ(c.wheel.max_motor_speed_rpm, 1146u);
  EXPECT_EQ(c.roller.max_motor_speed_rpm, 0u);
  EXPECT_EQ(to_json(c)["wheel"]["max_motor_speed_rpm"], 1146);
  EXPECT_FALSE(to_json(c)["roller"].contains("max_motor_speed_rpm"));
  EXPECT_EQ(parse_rig_link_config(nlohmann::json::parse(R"({"wheel":{"max_motor_speed_rpm":0}})")).wheel.max_motor_speed_rpm, 0u);
  const auto set = parse_rig_link_config(nlohmann::json::parse(R"({"wheel":{"max_motor_speed_rpm":900}})"));
  EXPECT_EQ(set.wheel.max_motor_speed_rpm, 900u);
  EXPECT_EQ(parse_rig_link_config(to_json(set)).wheel.max_motor_speed_rpm, 900u) << "round trip";
  EXPECT_EQ(config_error(R"({"wheel":{"max_motor_speed_rpm":-1}})"),
            "wheel.max_motor_speed_rpm | wheel.max_motor_speed_rpm = -1 is below the minimum 0");
  EXPECT_EQ(config_error(R"({"wheel":{"max_motor_speed_rpm":1146.5}})"),
            "wheel.max_motor_speed_rpm | wheel.max_motor_speed_rpm = 1146.5 must be an integer");
  EXPECT_EQ(config_error(R"({"wheel":{"max_motor_speed_rpm":100001}})"),
            "wheel.max_motor_speed_rpm | wheel.max_motor_speed_rpm = 100001 is above the maximum 100000");
  EXPECT_EQ(config_error(R"({"wheel":{"max_motor_speed_rpm":5e9}})"),
            "wheel.max_motor_speed_rpm | wheel.max_motor_speed_rpm = 5e+09 is above the maximum 100000")
      << "beyond UNSIGNED32";
  EXPECT_EQ(config_error(R"({"wheel":{"max_motor_speed_rpm":"1146"}})"),
            "wheel.max_motor_speed_rpm | wheel.max_motor_speed_rpm must be a number, got \"1146\"");
  EXPECT_EQ(config_error(R"({"roller":{"max_motor_speed_rpm":1000}})"),
            "roller.max_motor_speed_rpm | roller.max_motor_speed_rpm is not a known key");
}

// wheel.speed_band_object: off ("", the default: domain.md section 5's RPDO1) or the
// manufacturer-specific index (0x2000..0x5FFF) whose sub 1 / sub 2 carry the band in RPDO1;
// printed back as "0x2080"; the wheel only.
TEST(RigLinkConfig, SpeedBandObjectIsAManufacturerSpecificIndexOrOffPrintedBack) {
  const RigLinkConfig c = parse_rig_link_config(nlohmann::json::object());
  EXPECT_EQ(c.wheel.speed_band_object, 0u);
  EXPECT_EQ(to_json(c)["wheel"]["speed_band_object"], "");
  EXPECT_FALSE(to_json(c)["roller"].contains("speed_band_object"));
  EXPECT_EQ(parse_rig_link_config(to_json(c)).wheel.speed_band_object, 0u) << "round trip, off";
  const auto on = parse_rig_link_config(nlohmann::json::parse(R"({"wheel":{"speed_band_object":"0x2080"}})"));
  EXPECT_EQ(on.wheel.speed_band_object, 0x2080u);
  EXPECT_EQ(to_json(on)["wheel"]["speed_band_object"], "0x2080");
  EXPECT_EQ(parse_rig_link_config(to_json(on)).wheel.speed_band_object, 0x2080u) << "round trip";
  EXPECT_EQ(parse_rig_link_config(nlohmann::json::parse(R"({"wheel":{"speed_band_object":"0x5fff"}})")).wheel.speed_band_object,
            0x5FFFu);
  const std::string hint = " (sub 1 min, sub 2 max motor speed, INTEGER16 rpm), or \"\" for none";
  EXPECT_EQ(config_error(R"({"wheel":{"speed_band_object":"0x6080"}})"),
            "wheel.speed_band_object | wheel.speed_band_object = '0x6080' must be a manufacturer-specific index "
            "0x2000..0x5FFF" + hint);
  EXPECT_EQ(config_error(R"({"wheel":{"speed_band_object":"0x1FFF"}})"),
            "wheel.speed_band_object | wheel.speed_band_object = '0x1FFF' must be a manufacturer-specific index "
            "0x2000..0x5FFF" + hint);
  EXPECT_EQ(config_error(R"({"wheel":{"speed_band_object":"2080"}})"),
            "wheel.speed_band_object | wheel.speed_band_object = '2080' must be an object index of 4 hex digits such "
            "as \"0x2080\"" + hint);
  EXPECT_EQ(config_error(R"({"wheel":{"speed_band_object":"0x20g0"}})"),
            "wheel.speed_band_object | wheel.speed_band_object = '0x20g0' must be an object index of 4 hex digits such "
            "as \"0x2080\"" + hint);
  EXPECT_EQ(config_error(R"({"wheel":{"speed_band_object":8320}})"),
            "wheel.speed_band_object | wheel.speed_band_object must be a string naming an object index such as "
            "\"0x2080\"" + hint + ", got 8320");
  EXPECT_EQ(config_error(R"({"roller":{"speed_band_object":"0x2080"}})"),
            "roller.speed_band_object | roller.speed_band_object is not a known key");
}

// pdo_mapping per node: "check" (the default: read the mappings back), "write" (write them in
// the CiA 301 sequence, then check) or "off"; printed back; anything else refused naming field,
// value and the allowed values.
TEST(RigLinkConfig, PdoMappingIsCheckWriteOrOffPerNodePrintedBack) {
  const RigLinkConfig c = parse_rig_link_config(nlohmann::json::object());
  EXPECT_EQ(c.wheel.pdo_mapping, PdoMapping::check);
  EXPECT_EQ(c.roller.pdo_mapping, PdoMapping::check);
  EXPECT_EQ(c.spray_pdo_mapping, PdoMapping::check);
  EXPECT_EQ(to_json(c)["wheel"]["pdo_mapping"], "check");
  EXPECT_EQ(to_json(c)["spray"]["pdo_mapping"], "check");
  const auto w = parse_rig_link_config(nlohmann::json::parse(
      R"({"wheel":{"pdo_mapping":"write"},"roller":{"pdo_mapping":"off"},"spray":{"pdo_mapping":"write"}})"));
  EXPECT_EQ(w.wheel.pdo_mapping, PdoMapping::write);
  EXPECT_EQ(w.roller.pdo_mapping, PdoMapping::off);
  EXPECT_EQ(w.spray_pdo_mapping, PdoMapping::write);
  const auto back = parse_rig_link_config(to_json(w));
  EXPECT_EQ(back.wheel.pdo_mapping, PdoMapping::write) << "round trip";
  EXPECT_EQ(back.roller.pdo_mapping, PdoMapping::off);
  EXPECT_EQ(back.spray_pdo_mapping, PdoMapping::write);
  const auto st = parse_rig_link_config(nlohmann::json::parse(R"({"wheel":{"pdo_mapping":"store"}})"));
  EXPECT_EQ(st.wheel.pdo_mapping, PdoMapping::store);
  EXPECT_EQ(to_json(st)["wheel"]["pdo_mapping"], "store");
  EXPECT_EQ(parse_rig_link_config(to_json(st)).wheel.pdo_mapping, PdoMapping::store) << "round trip";
  const std::string allowed = "must be one of 'check' (read the PDO mappings back and compare), 'write' (write them, "
                              "then check), 'store' (write them, store them in the drive (0x1010:01 save all), then "
                              "check) or 'off' (neither)";
  EXPECT_EQ(config_error(R"({"wheel":{"pdo_mapping":"rewrite"}})"),
            "wheel.pdo_mapping | wheel.pdo_mapping = 'rewrite' " + allowed);
  EXPECT_EQ(config_error(R"({"spray":{"pdo_mapping":""}})"), "spray.pdo_mapping | spray.pdo_mapping = '' " + allowed);
  EXPECT_EQ(config_error(R"({"roller":{"pdo_mapping":true}})"),
            "roller.pdo_mapping | roller.pdo_mapping " + allowed + ", got true");
}
