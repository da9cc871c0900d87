#include "server/can/unix_bus.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "server/can/fd_io.h"
#include "server/can/socketcan.h"

namespace matbench::can {

namespace {
sockaddr_un unix_addr(const std::string& path) {
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  if (path.empty() || path.size() >= sizeof a.sun_path)
    throw std::runtime_error("unix bus path '" + path + "': must be 1.." + std::to_string(sizeof a.sun_path - 1) +
                             " characters");
  std::memcpy(a.sun_path, path.c_str(), path.size() + 1);
  return a;
}
}  // namespace

SeqpacketTransport::SeqpacketTransport(int fd, std::string name) : fd_(fd), name_(std::move(name)) {
  const int on = 1;
  ::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof on);
}

SeqpacketTransport::~SeqpacketTransport() {
  if (fd_ >= 0) ::close(fd_);
}

SendResult SeqpacketTransport::send(const Frame& f) {
  const SendResult r = send_frame(fd_, f, stats_);
  if (r == SendResult::error && (errno == EPIPE || errno == ECONNRESET || errno == ENOTCONN)) up_ = false;
  return r;
}

bool SeqpacketTransport::receive(Frame& f, std::int64_t& rx_time_ns) {
  for (;;) {
    const ssize_t n = recv_frame(fd_, f, rx_time_ns);
    if (n == 0) {  // orderly shutdown of the other end: the bus is gone
      up_ = false;
      return false;
    }
    if (n < 0) {
      if (errno == ECONNRESET || errno == ENOTCONN) up_ = false;
      else if (errno != EAGAIN && errno != EWOULDBLOCK) ++stats_.errors;
      return false;
    }
    if (n != static_cast<ssize_t>(sizeof f)) {  // not a can_frame: ignore it, as a wire would
      ++stats_.errors;
      continue;
    }
    const bool pass = is_error_frame(f) ? (f.can_id & err_mask_ & CAN_ERR_MASK) != 0
                                        : filters_accept(filters_, f.can_id);
    if (!pass) {
      ++stats_.rx_filtered;
      continue;
    }
    ++stats_.rx;
    return true;
  }
}

void SeqpacketTransport::set_filters(std::span<const can_filter> filters, can_err_mask_t err_mask) {
  filters_.assign(filters.begin(), filters.end());
  err_mask_ = err_mask;
}

std::pair<std::unique_ptr<SeqpacketTransport>, std::unique_ptr<SeqpacketTransport>> socketpair_bus() {
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) < 0) throw sys_error("socketpair(SOCK_SEQPACKET)");
  return {std::make_unique<SeqpacketTransport>(sv[0], "pair0"), std::make_unique<SeqpacketTransport>(sv[1], "pair1")};
}

std::unique_ptr<SeqpacketTransport> connect_unix_bus(const std::string& path) {
  const sockaddr_un a = unix_addr(path);
  const int fd = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0);
  if (fd < 0) throw sys_error("unix bus " + path + ": socket");
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) < 0) {
    const auto e = sys_error("unix bus " + path + ": connect");
    ::close(fd);
    throw e;
  }
  return std::make_unique<SeqpacketTransport>(fd, "unix");
}

UnixBusHub::UnixBusHub(const std::string& path) : path_(path) {
  const sockaddr_un a = unix_addr(path);
  listen_fd_ = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (listen_fd_ < 0) throw sys_error("unix bus " + path + ": socket");
  ::unlink(path.c_str());  // a stale socket of a previous emulator
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) < 0 || ::listen(listen_fd_, 16) < 0) {
    const auto e = sys_error("unix bus " + path + ": bind/listen");
    ::close(listen_fd_);
    throw e;
  }
  if (::pipe2(wake_, O_CLOEXEC) < 0) {
    const auto e = sys_error("unix bus: pipe");
    ::close(listen_fd_);
    throw e;
  }
  thread_ = std::thread([this] { serve(); });
}

UnixBusHub::~UnixBusHub() {
  stop_ = true;
  const char b = 1;
  [[maybe_unused]] auto r = ::write(wake_[1], &b, 1);
  if (thread_.joinable()) thread_.join();
  for (int fd : peers_) ::close(fd);
  ::close(listen_fd_);
  ::close(wake_[0]);
  ::close(wake_[1]);
  ::unlink(path_.c_str());
}

std::unique_ptr<SeqpacketTransport> UnixBusHub::local_peer() {
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) < 0) throw sys_error("socketpair(SOCK_SEQPACKET)");
  {
    std::lock_guard lk(mu_);
    peers_.push_back(sv[1]);
  }
  const char b = 1;
  [[maybe_unused]] auto r = ::write(wake_[1], &b, 1);
  return std::make_unique<SeqpacketTransport>(sv[0], "unix");
}

std::size_t UnixBusHub::peers() const {
  std::lock_guard lk(mu_);
  return peers_.size();
}

void UnixBusHub::serve() {
  std::vector<pollfd> pfds;
  while (!stop_) {
    pfds.clear();
    pfds.push_back({wake_[0], POLLIN, 0});
    pfds.push_back({listen_fd_, POLLIN, 0});
    {
      std::lock_guard lk(mu_);
      for (int fd : peers_) pfds.push_back({fd, POLLIN, 0});
    }
    if (::poll(pfds.data(), pfds.size(), 200) < 0) {
      if (errno == EINTR) continue;
      return;
    }
    if (pfds[0].revents & POLLIN) {
      char buf[64];
      [[maybe_unused]] auto r = ::read(wake_[0], buf, sizeof buf);
    }
    if (pfds[1].revents & POLLIN) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (fd >= 0) {
        std::lock_guard lk(mu_);
        peers_.push_back(fd);
      }
    }
    std::vector<int> gone;
    for (std::size_t i = 2; i < pfds.size(); ++i) {
      if (!(pfds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      for (;;) {
        Frame f;
        const ssize_t n = ::recv(pfds[i].fd, &f, sizeof f, MSG_DONTWAIT);
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
          gone.push_back(pfds[i].fd);
          break;
        }
        if (n < 0) break;
        if (n != static_cast<ssize_t>(sizeof f)) continue;
        // Like a wire: every other peer gets it; a peer whose queue is full loses the frame.
        std::lock_guard lk(mu_);
        for (int fd : peers_)
          if (fd != pfds[i].fd) ::send(fd, &f, sizeof f, MSG_DONTWAIT | MSG_NOSIGNAL);
        ++forwarded_;
      }
    }
    if (!gone.empty()) {
      std::lock_guard lk(mu_);
      for (int fd : gone) {
        peers_.erase(std::remove(peers_.begin(), peers_.end(), fd), peers_.end());
        ::close(fd);
      }
    }
  }
}

std::unique_ptr<Transport> open_transport(const std::string& spec) {
  if (spec.rfind("unix:", 0) == 0) return connect_unix_bus(spec.substr(5));
  return std::make_unique<SocketCanTransport>(spec);
}

std::string to_candump(const Frame& f) {
  char buf[64];
  int n;
  if (is_eff(f))
    n = std::snprintf(buf, sizeof buf, "%08X#", frame_id(f) | (is_error_frame(f) ? CAN_ERR_FLAG : 0));
  else if (is_error_frame(f))
    n = std::snprintf(buf, sizeof buf, "%08X#", f.can_id & (CAN_ERR_FLAG | CAN_ERR_MASK));
  else
    n = std::snprintf(buf, sizeof buf, "%03X#", frame_id(f));
  std::string s(buf, static_cast<std::size_t>(n));
  if (is_rtr(f)) return s + "R";
  const int len = f.len > 8 ? 8 : f.len;
  for (int i = 0; i < len; ++i) {
    std::snprintf(buf, sizeof buf, "%02X", f.data[i]);
    s += buf;
  }
  return s;
}

}  // namespace matbench::can
