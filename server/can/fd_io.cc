#include "server/can/fd_io.h"

#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>

#include <cerrno>
#include <cstring>

#include "server/can/socketcan.h"

namespace matbench::can {

std::runtime_error sys_error(const std::string& what) { return std::runtime_error(what + ": " + std::strerror(errno)); }

std::int64_t realtime_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

SendResult send_frame(int fd, const Frame& f, TransportStats& st) {
  const ssize_t n = ::send(fd, &f, sizeof f, MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n == static_cast<ssize_t>(sizeof f)) {
    ++st.tx;
    return SendResult::ok;
  }
  if (n < 0 && (errno == ENOBUFS || errno == EAGAIN || errno == EWOULDBLOCK)) {
    ++st.tx_dropped;  // the queue is full: this set-point is stale by the next period
    return SendResult::dropped;
  }
  ++st.errors;
  return SendResult::error;
}

ssize_t recv_frame(int fd, Frame& f, std::int64_t& rx_time_ns) {
  alignas(cmsghdr) char ctrl[CMSG_SPACE(sizeof(timeval)) + CMSG_SPACE(sizeof(timespec))];
  iovec iov{&f, sizeof f};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = ctrl;
  msg.msg_controllen = sizeof ctrl;
  const ssize_t n = ::recvmsg(fd, &msg, MSG_DONTWAIT);
  if (n == static_cast<ssize_t>(sizeof f)) rx_time_ns = extract_timestamp(msg).value_or(realtime_ns());
  return n;
}

}  // namespace matbench::can
