#pragma once
// The socket plumbing both CAN transports share (SocketCAN's CAN_RAW and the local unix bus):
// one frame in or out of a non-blocking socket, the receive timestamp, errno as an exception.
#include <sys/types.h>

#include <cstdint>
#include <stdexcept>
#include <string>

#include "server/can/transport.h"

namespace matbench::can {

//! `what`: strerror(errno), for a failed setup call.
std::runtime_error sys_error(const std::string& what);
//! [ns] CLOCK_REALTIME now.
std::int64_t realtime_ns();
//! One frame to a non-blocking socket, counted in `st`: ok (tx), dropped (the queue is full:
//! ENOBUFS/EAGAIN, tx_dropped) or error (errors; errno tells why).
SendResult send_frame(int fd, const Frame& f, TransportStats& st);
//! One datagram from `fd` without waiting, into `f`: its size (sizeof(Frame) for a frame), 0 at
//! an orderly shutdown of a stream peer, -1 with errno (EAGAIN: nothing waits). `rx_time_ns`:
//! the socket's receive timestamp (SO_TIMESTAMP/SO_TIMESTAMPNS) or now.
ssize_t recv_frame(int fd, Frame& f, std::int64_t& rx_time_ns);

}  // namespace matbench::can
