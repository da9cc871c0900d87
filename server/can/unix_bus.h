#pragma once
// Local CAN bus over unix SOCK_SEQPACKET sockets, for machines without kernel CAN.
// Each datagram is one 16-byte Linux `struct can_frame` in host byte order. The process that
// creates the bus (UnixBusHub) listens at PATH and forwards every frame a peer sends to every
// other connected peer, like a wire; peers connect (connect_unix_bus). Receive filters and the
// error-frame mask have CAN_RAW's semantics, applied on the receiving side. In-process pairs
// (socketpair_bus) serve the unit tests.
#include <atomic>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "server/can/transport.h"

namespace matbench::can {

//! One end of a SOCK_SEQPACKET link carrying can_frame datagrams.
class SeqpacketTransport final : public Transport {
 public:
  //! Takes ownership of a connected AF_UNIX SOCK_SEQPACKET socket.
  SeqpacketTransport(int fd, std::string name);
  ~SeqpacketTransport() override;
  SeqpacketTransport(const SeqpacketTransport&) = delete;
  SeqpacketTransport& operator=(const SeqpacketTransport&) = delete;

  SendResult send(const Frame& f) override;
  bool receive(Frame& f, std::int64_t& rx_time_ns) override;
  void set_filters(std::span<const can_filter> filters, can_err_mask_t err_mask) override;
  int fd() const override { return fd_; }
  TransportStats stats() const override { return stats_; }
  std::string name() const override { return name_; }
  //! False once the other end has gone (EOF, ECONNRESET, EPIPE).
  bool link_up() const override { return up_; }

 private:
  int fd_ = -1;
  std::string name_;
  std::vector<can_filter> filters_;
  can_err_mask_t err_mask_ = CAN_ERR_MASK;  // error frames delivered by default, like SocketCAN after enabling
  TransportStats stats_;
  bool up_ = true;
};

//! Two connected in-process ends (socketpair): frames sent on one arrive on the other.
std::pair<std::unique_ptr<SeqpacketTransport>, std::unique_ptr<SeqpacketTransport>> socketpair_bus();

//! Connects to the bus a hub created at `path`. Throws std::runtime_error with the errno text.
std::unique_ptr<SeqpacketTransport> connect_unix_bus(const std::string& path);

//! The bus itself: listens at `path` (a stale socket file is replaced), forwards every frame
//! from one peer to all others on its own thread, and gives the creating process its own peer.
class UnixBusHub {
 public:
  explicit UnixBusHub(const std::string& path);
  ~UnixBusHub();
  UnixBusHub(const UnixBusHub&) = delete;
  UnixBusHub& operator=(const UnixBusHub&) = delete;

  //! The creating process's own peer on the bus (call once).
  std::unique_ptr<SeqpacketTransport> local_peer();
  //! Connected peers, the local one included.
  std::size_t peers() const;
  std::uint64_t forwarded() const { return forwarded_; }
  const std::string& path() const { return path_; }

 private:
  void serve();
  std::string path_;
  int listen_fd_ = -1;
  int wake_[2] = {-1, -1};
  mutable std::mutex mu_;
  std::vector<int> peers_;
  std::atomic<std::uint64_t> forwarded_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace matbench::can
