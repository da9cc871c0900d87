#pragma once
// The CAN channel as the rig and the emulator see it: one small interface, non-blocking.
// Implementations: SocketCAN (socketcan.h, CAN_RAW on a kernel interface) and the local bus
// over a unix SOCK_SEQPACKET socket (unix_bus.h) for machines without kernel CAN.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "server/can/frame.h"

namespace matbench::can {

enum class SendResult { ok, dropped, error };

struct TransportStats {
  std::uint64_t tx = 0;          //!< frames sent
  std::uint64_t rx = 0;          //!< frames received (after filters)
  std::uint64_t tx_dropped = 0;  //!< frames dropped on send (ENOBUFS / EAGAIN: never queued)
  std::uint64_t rx_filtered = 0; //!< frames the receive filters discarded (software filters)
  std::uint64_t errors = 0;      //!< send/receive errors other than a full queue
};

class Transport {
 public:
  virtual ~Transport() = default;
  //! Non-blocking send. A full queue drops this frame and counts it (a stale set-point must
  //! never wait behind newer ones): returns dropped.
  virtual SendResult send(const Frame& f) = 0;
  //! Non-blocking receive of one frame; false when none is waiting. `rx_time_ns` is the
  //! receive timestamp (CLOCK_REALTIME ns, from the socket where it gives one).
  virtual bool receive(Frame& f, std::int64_t& rx_time_ns) = 0;
  //! Kernel-style receive filters (a frame passes when any filter matches, or when the list is
  //! empty) and the error-frame class mask (0 = no error frames delivered).
  virtual void set_filters(std::span<const can_filter> filters, can_err_mask_t err_mask) = 0;
  //! A file descriptor that becomes readable when a frame waits (for poll()).
  virtual int fd() const = 0;
  virtual TransportStats stats() const = 0;
  //! Interface name for logs ("can0", "unix").
  virtual std::string name() const = 0;
  //! False once the link itself is gone (the unix bus closed); a kernel interface stays up
  //! and reports trouble by error frames.
  virtual bool link_up() const { return true; }
};

//! Opens "unix:PATH" (connects to a local bus) or "IFACE" (SocketCAN). Throws
//! std::runtime_error naming the spec and the errno text.
std::unique_ptr<Transport> open_transport(const std::string& spec);

}  // namespace matbench::can
