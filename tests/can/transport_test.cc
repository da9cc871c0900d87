// CAN transports: the local unix bus (socketpair and the listening hub), and SocketCAN's
// non-socket logic (kernel filter rule, error-frame decoding, timestamp extraction). The
// vcan0 test runs only where the kernel has AF_CAN.
#include <gtest/gtest.h>

#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include "server/can/socketcan.h"
#include "server/can/unix_bus.h"

using namespace matbench::can;

namespace {

bool receive_within(Transport& t, Frame& f, int ms = 2000) {
  std::int64_t ts = 0;
  for (int i = 0; i < ms; ++i) {
    if (t.receive(f, ts)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return false;
}

std::string temp_socket_path(const char* tag) {
  return "/tmp/matbench-can-test-" + std::string(tag) + "-" + std::to_string(::getpid());
}

}  // namespace

TEST(CanFrame, CandumpTextHasThreeHexDigitsForStandardIdsAndUppercaseData) {
  EXPECT_EQ(to_candump(make_frame(0x181, {0x27, 0x00, 0xE8, 0x03})), "181#2700E803");
  EXPECT_EQ(to_candump(make_frame(0x080, nullptr, 0)), "080#");
  Frame eff = make_frame(0x1234567 | CAN_EFF_FLAG, {0x01});
  EXPECT_EQ(to_candump(eff), "01234567#01");
  Frame rtr = make_frame(0x701 | CAN_RTR_FLAG, nullptr, 0);
  EXPECT_EQ(to_candump(rtr), "701#R");
  Frame err = make_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(to_candump(err), "20000040#0000000000000000");
}

TEST(UnixBus, SocketpairCarriesOneStructCanFramePerDatagramBothWays) {
  auto [a, b] = socketpair_bus();
  const Frame f = make_frame(0x201, {0x0F, 0x00, 0x64, 0x00});
  ASSERT_EQ(a->send(f), SendResult::ok);
  Frame g;
  ASSERT_TRUE(receive_within(*b, g));
  EXPECT_EQ(g.can_id, 0x201u);
  EXPECT_EQ(g.len, 4);
  EXPECT_EQ(std::memcmp(g.data, f.data, 4), 0);
  ASSERT_EQ(b->send(make_frame(0x181, {1})), SendResult::ok);
  ASSERT_TRUE(receive_within(*a, g));
  EXPECT_EQ(g.can_id, 0x181u);
  EXPECT_EQ(a->stats().tx, 1u);
  EXPECT_EQ(a->stats().rx, 1u);
  // A datagram that is not 16 bytes is no frame: ignored and counted.
  const char junk[5] = {1, 2, 3, 4, 5};
  ASSERT_EQ(::send(a->fd(), junk, sizeof junk, 0), 5);
  std::int64_t ts;
  EXPECT_FALSE(b->receive(g, ts));
  EXPECT_EQ(b->stats().errors, 1u);
}

TEST(UnixBus, ReceiveFiltersAndErrorMaskFollowCanRawSemantics) {
  auto [a, b] = socketpair_bus();
  const can_filter only_tpdo1_of_node1[] = {{0x181, CAN_SFF_MASK}};
  b->set_filters(only_tpdo1_of_node1, CAN_ERR_BUSOFF);
  a->send(make_frame(0x182, {1}));  // filtered out
  a->send(make_frame(0x181, {2}));
  a->send(make_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0, 0, 0}));  // class not in mask
  a->send(make_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0}));
  Frame g;
  ASSERT_TRUE(receive_within(*b, g));
  EXPECT_EQ(g.can_id, 0x181u);
  EXPECT_EQ(g.data[0], 2);
  ASSERT_TRUE(receive_within(*b, g));
  EXPECT_TRUE(is_error_frame(g));
  EXPECT_TRUE(decode_error_frame(g).bus_off);
  std::int64_t ts;
  EXPECT_FALSE(b->receive(g, ts));
  EXPECT_EQ(b->stats().rx_filtered, 2u);
}

TEST(UnixBus, ReceiveTimestampComesFromTheSocketAndIsRecent) {
  auto [a, b] = socketpair_bus();
  timeval before{};
  ::gettimeofday(&before, nullptr);
  a->send(make_frame(0x080, nullptr, 0));
  Frame g;
  std::int64_t ts = 0;
  for (int i = 0; i < 1000 && !b->receive(g, ts); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const std::int64_t before_ns = static_cast<std::int64_t>(before.tv_sec) * 1'000'000'000 + before.tv_usec * 1000;
  EXPECT_GE(ts, before_ns - 1000);               // SO_TIMESTAMP has microsecond resolution
  EXPECT_LT(ts, before_ns + 5'000'000'000LL);    // and is not some other clock
}

TEST(UnixBus, SendOnAFullQueueDropsTheFrameAndCountsItInsteadOfBlocking) {
  auto [a, b] = socketpair_bus();
  int ok = 0, dropped = 0;
  for (int i = 0; i < 100000 && dropped == 0; ++i) {
    const auto r = a->send(make_frame(0x201, {static_cast<std::uint8_t>(i)}));
    ok += r == SendResult::ok;
    dropped += r == SendResult::dropped;
  }
  EXPECT_GT(ok, 0);
  EXPECT_EQ(dropped, 1);
  EXPECT_EQ(a->stats().tx_dropped, 1u);
  EXPECT_TRUE(a->link_up());
}

TEST(UnixBus, PeerSeesTheLinkGoWhenTheOtherEndCloses) {
  auto [a, b] = socketpair_bus();
  b.reset();
  Frame g;
  std::int64_t ts;
  EXPECT_FALSE(a->receive(g, ts));
  EXPECT_FALSE(a->link_up());
  EXPECT_EQ(a->send(make_frame(0x80, nullptr, 0)), SendResult::error);
}

TEST(UnixBus, HubForwardsEveryFrameToEveryOtherPeerLikeAWire) {
  const std::string path = temp_socket_path("hub");
  UnixBusHub hub(path);
  auto local = hub.local_peer();
  auto p1 = connect_unix_bus(path);
  auto p2 = connect_unix_bus(path);
  for (int i = 0; i < 2000 && hub.peers() < 3; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(hub.peers(), 3u);
  p1->send(make_frame(0x181, {0xAA}));
  Frame g;
  ASSERT_TRUE(receive_within(*local, g));
  EXPECT_EQ(g.can_id, 0x181u);
  ASSERT_TRUE(receive_within(*p2, g));
  EXPECT_EQ(g.data[0], 0xAA);
  std::int64_t ts;
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_FALSE(p1->receive(g, ts)) << "the sender does not hear its own frame";
  local->send(make_frame(0x080, nullptr, 0));
  ASSERT_TRUE(receive_within(*p1, g));
  EXPECT_EQ(g.can_id, 0x080u);
  ASSERT_TRUE(receive_within(*p2, g));
  EXPECT_EQ(g.can_id, 0x080u);
  EXPECT_EQ(hub.forwarded(), 2u);
}

TEST(UnixBus, PeersSeeTheLinkGoWhenTheHubCloses) {
  const std::string path = temp_socket_path("gone");
  auto hub = std::make_unique<UnixBusHub>(path);
  auto p1 = connect_unix_bus(path);
  for (int i = 0; i < 2000 && hub->peers() < 1; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  hub.reset();
  Frame g;
  std::int64_t ts;
  EXPECT_FALSE(p1->receive(g, ts));
  EXPECT_FALSE(p1->link_up());
  EXPECT_THROW(connect_unix_bus(path), std::runtime_error);
}

TEST(SocketCanLogic, FilterMatchesAsTheKernelDoesIncludingInversionAndFlags) {
  const can_filter exact{0x181, CAN_SFF_MASK};
  EXPECT_TRUE(filter_matches(exact, 0x181));
  EXPECT_FALSE(filter_matches(exact, 0x182));
  const can_filter all_tpdo1{0x180, 0x780};  // 0x180..0x1FF
  EXPECT_TRUE(filter_matches(all_tpdo1, 0x1FF));
  EXPECT_TRUE(filter_matches(all_tpdo1, 0x181));
  EXPECT_FALSE(filter_matches(all_tpdo1, 0x201));
  const can_filter not_sync{0x080 | CAN_INV_FILTER, CAN_SFF_MASK};
  EXPECT_FALSE(filter_matches(not_sync, 0x080));
  EXPECT_TRUE(filter_matches(not_sync, 0x081));
  // With CAN_EFF_FLAG in the mask, an 11-bit filter does not take a 29-bit frame of the same id.
  const can_filter sff_only{0x123, CAN_SFF_MASK | CAN_EFF_FLAG};
  EXPECT_TRUE(filter_matches(sff_only, 0x123));
  EXPECT_FALSE(filter_matches(sff_only, 0x123 | CAN_EFF_FLAG));
  EXPECT_TRUE(filters_accept({}, 0x7FF)) << "no filters: receive all, CAN_RAW's default";
  EXPECT_TRUE(filters_accept({exact, all_tpdo1}, 0x1C0));
  EXPECT_FALSE(filters_accept({exact, all_tpdo1}, 0x701));
}

TEST(SocketCanLogic, ErrorFramesDecodeToBusStates) {
  const Frame busoff = make_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, {0, 0, 0, 0, 0, 0, 0, 0});
  auto e = decode_error_frame(busoff);
  EXPECT_TRUE(e.bus_off);
  EXPECT_EQ(e.text, "bus-off");
  EXPECT_EQ(next_bus_state(BusState::active, e), BusState::bus_off);

  const Frame passive = make_frame(CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_CNT,
                                   {0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 130, 12});
  e = decode_error_frame(passive);
  EXPECT_TRUE(e.error_passive);
  EXPECT_FALSE(e.bus_off);
  EXPECT_EQ(e.tx_errors, 130);
  EXPECT_EQ(e.rx_errors, 12);
  EXPECT_EQ(e.text, "controller: tx error-passive");
  EXPECT_EQ(next_bus_state(BusState::active, e), BusState::passive);

  const Frame warn = make_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, {0, CAN_ERR_CRTL_RX_WARNING, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(next_bus_state(BusState::active, decode_error_frame(warn)), BusState::warning);
  EXPECT_EQ(next_bus_state(BusState::bus_off, decode_error_frame(warn)), BusState::bus_off);

  const Frame restarted = make_frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, {0, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(next_bus_state(BusState::bus_off, decode_error_frame(restarted)), BusState::active);

  const Frame several = make_frame(CAN_ERR_FLAG | CAN_ERR_ACK | CAN_ERR_PROT | CAN_ERR_LOSTARB, {0, 0, 0, 0, 0, 0, 0, 0});
  e = decode_error_frame(several);
  EXPECT_TRUE(e.no_ack && e.protocol_violation && e.lost_arbitration);
  EXPECT_EQ(e.text, "lost arbitration, protocol violation, no ack");
  EXPECT_FALSE(decode_error_frame(make_frame(0x181, {1})).bus_off) << "a data frame is no error";
}

TEST(SocketCanLogic, TimestampIsTakenFromSoTimestampOrSoTimestampnsControlMessages) {
  alignas(cmsghdr) char buf[CMSG_SPACE(sizeof(timeval))];
  msghdr msg{};
  msg.msg_control = buf;
  msg.msg_controllen = sizeof buf;
  cmsghdr* c = CMSG_FIRSTHDR(&msg);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SO_TIMESTAMP;
  c->cmsg_len = CMSG_LEN(sizeof(timeval));
  const timeval tv{1700000000, 123456};
  std::memcpy(CMSG_DATA(c), &tv, sizeof tv);
  EXPECT_EQ(extract_timestamp(msg).value(), 1700000000'123456000LL);

  alignas(cmsghdr) char buf2[CMSG_SPACE(sizeof(timespec))];
  msg.msg_control = buf2;
  msg.msg_controllen = sizeof buf2;
  c = CMSG_FIRSTHDR(&msg);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SO_TIMESTAMPNS;
  c->cmsg_len = CMSG_LEN(sizeof(timespec));
  const timespec ts{1700000000, 987654321};
  std::memcpy(CMSG_DATA(c), &ts, sizeof ts);
  EXPECT_EQ(extract_timestamp(msg).value(), 1700000000'987654321LL);

  msghdr none{};
  EXPECT_FALSE(extract_timestamp(none).has_value());
}

TEST(SocketCan, Vcan0CarriesFramesWhereTheKernelHasAfCan) {
  const int probe = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (probe < 0) GTEST_SKIP() << "no AF_CAN in this kernel: socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: " << std::strerror(errno);
  ::close(probe);
  std::unique_ptr<SocketCanTransport> a, b;
  try {
    a = std::make_unique<SocketCanTransport>("vcan0");
    b = std::make_unique<SocketCanTransport>("vcan0");
  } catch (const std::exception& e) {
    GTEST_SKIP() << "vcan0 not available: " << e.what();
  }
  const can_filter f[] = {{0x181, CAN_SFF_MASK}};
  b->set_filters(f, CAN_ERR_MASK);
  a->send(make_frame(0x182, {1}));
  a->send(make_frame(0x181, {2}));
  Frame g;
  ASSERT_TRUE(receive_within(*b, g));
  EXPECT_EQ(g.can_id, 0x181u);
  EXPECT_EQ(g.data[0], 2);
}

TEST(SocketCan, OpeningAnInterfaceThatDoesNotExistNamesItAndTheErrno) {
  try {
    SocketCanTransport t("nocan9");
    FAIL() << "opened a CAN interface that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nocan9"), std::string::npos) << e.what();
  }
}
