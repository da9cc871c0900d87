#pragma once
// One CAN 2.0 frame as Linux SocketCAN carries it (`struct can_frame`, 16 bytes, host byte
// order: can_id with the EFF/RTR/ERR flags, len, 3 pad bytes, data[8]), the CANopen COB-IDs of
// domain.md section 5 and small helpers. Pure code: no I/O.
#include <linux/can.h>
#include <linux/can/error.h>

#include <cstdint>
#include <cstring>
#include <string>

namespace matbench::can {

using Frame = ::can_frame;
static_assert(sizeof(Frame) == 16, "a unix-bus datagram is one 16-byte struct can_frame");

//! Monotonic time [ns] as the I/O-free layers take it (the caller owns the clock).
using TimeNs = std::int64_t;
inline constexpr TimeNs kMs = 1'000'000;
inline constexpr TimeNs kNever = INT64_MAX;

//! A data frame with an 11-bit id and up to 8 bytes.
inline Frame make_frame(std::uint32_t id, const std::uint8_t* data, std::uint8_t len) {
  Frame f;
  std::memset(&f, 0, sizeof f);
  f.can_id = id;
  f.len = len > 8 ? 8 : len;
  if (data && f.len) std::memcpy(f.data, data, f.len);
  return f;
}
inline Frame make_frame(std::uint32_t id, std::initializer_list<std::uint8_t> bytes) {
  std::uint8_t b[8] = {};
  std::uint8_t n = 0;
  for (auto v : bytes)
    if (n < 8) b[n++] = v;
  return make_frame(id, b, n);
}

inline bool is_error_frame(const Frame& f) { return (f.can_id & CAN_ERR_FLAG) != 0; }
inline bool is_rtr(const Frame& f) { return (f.can_id & CAN_RTR_FLAG) != 0; }
inline bool is_eff(const Frame& f) { return (f.can_id & CAN_EFF_FLAG) != 0; }
//! The identifier without flags (11 or 29 bits).
inline std::uint32_t frame_id(const Frame& f) {
  return f.can_id & (is_eff(f) ? CAN_EFF_MASK : CAN_SFF_MASK);
}

// Little-endian field access (CANopen is little endian on the wire, whatever the host).
inline std::uint16_t get_u16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
inline std::int16_t get_i16(const std::uint8_t* p) { return static_cast<std::int16_t>(get_u16(p)); }
inline std::uint32_t get_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
inline std::int32_t get_i32(const std::uint8_t* p) { return static_cast<std::int32_t>(get_u32(p)); }
inline void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

//! CANopen COB-IDs (CiA 301 predefined connection set), n = node id 1..127.
namespace cob {
inline constexpr std::uint32_t kNmt = 0x000;
inline constexpr std::uint32_t kSync = 0x080;
inline constexpr std::uint32_t emcy(unsigned n) { return 0x080 + n; }
inline constexpr std::uint32_t tpdo(unsigned i, unsigned n) { return 0x180 + 0x100 * (i - 1) + n; }  // i = 1..4
inline constexpr std::uint32_t rpdo(unsigned i, unsigned n) { return 0x200 + 0x100 * (i - 1) + n; }  // i = 1..4
inline constexpr std::uint32_t sdo_tx(unsigned n) { return 0x580 + n; }  // server -> client (response)
inline constexpr std::uint32_t sdo_rx(unsigned n) { return 0x600 + n; }  // client -> server (request)
inline constexpr std::uint32_t heartbeat(unsigned n) { return 0x700 + n; }
}  // namespace cob

//! Bits a CAN 2.0A data frame of n data bytes occupies on the wire, interframe space included:
//! 47 + 8n (SOF, 11-bit id, RTR, IDE, r0, DLC, data, CRC + delimiter, ACK, EOF, IFS), plus with
//! `worst_stuffing` one stuff bit per 4 of the 34 + 8n stuffable bits.
inline int frame_bits(const Frame& f, bool worst_stuffing) {
  const int n = f.len > 8 ? 8 : f.len;
  const int bits = 47 + 8 * n;
  return worst_stuffing ? bits + (34 + 8 * n - 1) / 4 : bits;
}

//! `candump -L` text of a frame: "ID#DATA" (3 hex digits for 11-bit ids, 8 for 29-bit,
//! "R" for remote frames), as canplayer reads it.
std::string to_candump(const Frame& f);

}  // namespace matbench::can
