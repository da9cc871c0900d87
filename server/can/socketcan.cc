#include "server/can/socketcan.h"

#include <fcntl.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "server/can/fd_io.h"

namespace matbench::can {

bool filter_matches(const can_filter& filter, canid_t id) {
  const bool inverted = (filter.can_id & CAN_INV_FILTER) != 0;
  const canid_t fid = filter.can_id & ~CAN_INV_FILTER;
  const bool match = (id & filter.can_mask) == (fid & filter.can_mask);
  return inverted ? !match : match;
}

bool filters_accept(const std::vector<can_filter>& filters, canid_t id) {
  if (filters.empty()) return true;
  for (const auto& f : filters)
    if (filter_matches(f, id)) return true;
  return false;
}

const char* bus_state_name(BusState s) {
  switch (s) {
    case BusState::active: return "error-active";
    case BusState::warning: return "error-warning";
    case BusState::passive: return "error-passive";
    case BusState::bus_off: return "bus-off";
  }
  return "unknown";
}

ErrorInfo decode_error_frame(const Frame& f) {
  ErrorInfo e;
  if (!is_error_frame(f)) return e;
  const canid_t c = f.can_id & CAN_ERR_MASK;
  std::string text;
  auto add = [&](const char* s) {
    if (!text.empty()) text += ", ";
    text += s;
  };
  if (c & CAN_ERR_TX_TIMEOUT) { e.tx_timeout = true; add("tx timeout"); }
  if (c & CAN_ERR_LOSTARB) { e.lost_arbitration = true; add("lost arbitration"); }
  if (c & CAN_ERR_CRTL) {
    const std::uint8_t d = f.data[1];
    if (d & CAN_ERR_CRTL_RX_OVERFLOW) { e.rx_overflow = true; add("controller: rx overflow"); }
    if (d & CAN_ERR_CRTL_TX_OVERFLOW) add("controller: tx overflow");
    if (d & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) {
      e.error_warning = true;
      add(d & CAN_ERR_CRTL_RX_WARNING ? "controller: rx error-warning" : "controller: tx error-warning");
    }
    if (d & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) {
      e.error_passive = true;
      add(d & CAN_ERR_CRTL_RX_PASSIVE ? "controller: rx error-passive" : "controller: tx error-passive");
    }
    if (d & CAN_ERR_CRTL_ACTIVE) add("controller: back to error-active");
    if (d == 0) add("controller problem");
  }
  if (c & CAN_ERR_PROT) { e.protocol_violation = true; add("protocol violation"); }
  if (c & CAN_ERR_TRX) { e.transceiver = true; add("transceiver"); }
  if (c & CAN_ERR_ACK) { e.no_ack = true; add("no ack"); }
  if (c & CAN_ERR_BUSOFF) { e.bus_off = true; add("bus-off"); }
  if (c & CAN_ERR_BUSERROR) { e.bus_error = true; add("bus error"); }
  if (c & CAN_ERR_RESTARTED) { e.restarted = true; add("controller restarted"); }
  if (c & (CAN_ERR_CRTL | CAN_ERR_CNT)) {
    e.tx_errors = f.data[6];
    e.rx_errors = f.data[7];
  }
  e.text = text.empty() ? "error frame" : text;
  return e;
}

BusState next_bus_state(BusState before, const ErrorInfo& e) {
  if (e.bus_off) return BusState::bus_off;
  if (e.restarted) return BusState::active;
  if (e.error_passive) return BusState::passive;
  if (e.error_warning) return before == BusState::bus_off ? before : BusState::warning;
  return before;
}

std::optional<std::int64_t> extract_timestamp(const msghdr& msg) {
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(const_cast<msghdr*>(&msg), c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SO_TIMESTAMP && c->cmsg_len >= CMSG_LEN(sizeof(timeval))) {
      timeval tv;
      std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
      return static_cast<std::int64_t>(tv.tv_sec) * 1'000'000'000 + static_cast<std::int64_t>(tv.tv_usec) * 1000;
    }
    if (c->cmsg_type == SO_TIMESTAMPNS && c->cmsg_len >= CMSG_LEN(sizeof(timespec))) {
      timespec ts;
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
    }
  }
  return std::nullopt;
}

SocketCanTransport::SocketCanTransport(const std::string& iface) : iface_(iface) {
  if (iface.empty() || iface.size() >= IFNAMSIZ)
    throw std::runtime_error("CAN interface '" + iface + "': name must be 1.." + std::to_string(IFNAMSIZ - 1) + " characters");
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) throw sys_error("CAN interface '" + iface + "': socket(PF_CAN, CAN_RAW)");
  ifreq ifr{};
  std::snprintf(ifr.ifr_name, IFNAMSIZ, "%s", iface.c_str());
  if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) {
    const auto e = sys_error("CAN interface '" + iface + "': SIOCGIFINDEX");
    ::close(fd_);
    throw e;
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  const int on = 1;
  ::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on);
  const can_err_mask_t err = CAN_ERR_MASK;
  ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err, sizeof err);
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    const auto e = sys_error("CAN interface '" + iface + "': bind");
    ::close(fd_);
    throw e;
  }
}

SocketCanTransport::~SocketCanTransport() {
  if (fd_ >= 0) ::close(fd_);
}

SendResult SocketCanTransport::send(const Frame& f) { return send_frame(fd_, f, stats_); }

bool SocketCanTransport::receive(Frame& f, std::int64_t& rx_time_ns) {
  const ssize_t n = recv_frame(fd_, f, rx_time_ns);
  if (n != static_cast<ssize_t>(sizeof f)) {
    if (n >= 0 || (errno != EAGAIN && errno != EWOULDBLOCK)) ++stats_.errors;
    return false;
  }
  ++stats_.rx;
  return true;
}

void SocketCanTransport::set_filters(std::span<const can_filter> filters, can_err_mask_t err_mask) {
  // The kernel filters; an empty list given to CAN_RAW_FILTER would mean "receive nothing",
  // so "no filters" (receive all) is one match-all filter here, as CAN_RAW's default.
  std::vector<can_filter> v(filters.begin(), filters.end());
  if (v.empty()) v.push_back({0, 0});
  ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, v.data(), static_cast<socklen_t>(v.size() * sizeof(can_filter)));
  ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask);
}

}  // namespace matbench::can
