#pragma once
// SocketCAN transport (CAN_RAW, non-blocking, bound to one interface) and its pure helpers:
// kernel filter semantics, error-frame decoding and receive-timestamp extraction, kept apart so
// they are unit-tested on machines without AF_CAN.
#include <sys/socket.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "server/can/transport.h"

namespace matbench::can {

//! The kernel's CAN_RAW filter rule (af_can.c): a filter matches when
//! (id & mask) == (filter.can_id & mask); CAN_INV_FILTER in filter.can_id inverts it. The
//! EFF and RTR flags take part when they are in the mask, as in the kernel.
bool filter_matches(const can_filter& filter, canid_t id);
//! True when the list is empty or any filter matches (CAN_RAW's default is "receive all").
bool filters_accept(const std::vector<can_filter>& filters, canid_t id);

//! Controller/bus state as decoded from error frames (linux/can/error.h).
enum class BusState { active, warning, passive, bus_off };
const char* bus_state_name(BusState s);

struct ErrorInfo {
  bool bus_off = false;
  bool error_passive = false;   //!< rx or tx error-passive
  bool error_warning = false;   //!< rx or tx warning level
  bool restarted = false;       //!< controller restarted (back to error-active)
  bool tx_timeout = false;
  bool lost_arbitration = false;
  bool protocol_violation = false;
  bool transceiver = false;
  bool no_ack = false;
  bool bus_error = false;
  bool rx_overflow = false;     //!< controller rx buffer overflow
  std::uint8_t tx_errors = 0, rx_errors = 0;  //!< error counters (data[6], data[7])
  std::string text;             //!< e.g. "bus-off", "controller: rx error-passive"
};
//! Decodes a CAN_ERR_FLAG frame (class bits in can_id, details in data[]).
ErrorInfo decode_error_frame(const Frame& f);
//! The bus state an error frame leaves the controller in, from `before`.
BusState next_bus_state(BusState before, const ErrorInfo& e);

//! The SO_TIMESTAMP (struct timeval) or SO_TIMESTAMPNS (struct timespec) control message of a
//! received msghdr, in ns; nullopt when there is none.
std::optional<std::int64_t> extract_timestamp(const msghdr& msg);

class SocketCanTransport final : public Transport {
 public:
  //! Opens and binds a CAN_RAW socket on `iface` (non-blocking, SO_TIMESTAMP, error frames
  //! enabled). Throws std::runtime_error naming the interface and the errno text.
  explicit SocketCanTransport(const std::string& iface);
  ~SocketCanTransport() override;
  SocketCanTransport(const SocketCanTransport&) = delete;
  SocketCanTransport& operator=(const SocketCanTransport&) = delete;

  SendResult send(const Frame& f) override;
  bool receive(Frame& f, std::int64_t& rx_time_ns) override;
  void set_filters(std::span<const can_filter> filters, can_err_mask_t err_mask) override;
  int fd() const override { return fd_; }
  TransportStats stats() const override { return stats_; }
  std::string name() const override { return iface_; }

 private:
  int fd_ = -1;
  std::string iface_;
  TransportStats stats_;
};

}  // namespace matbench::can
