#pragma once
// CANopen (CiA 301) building blocks, I/O-free after lely-core's style: each object is fed the
// frames received and the current time, and hands back frames to send and its next deadline.
// NMT commands, SYNC producer, heartbeat consumer, EMCY decoding, SDO client and server
// (expedited and segmented, both directions, abort codes named), PDO scaling with saturation.
// COB-IDs and byte layouts: domain.md section 5.
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "server/can/frame.h"

namespace matbench::can::canopen {

// ---- NMT -------------------------------------------------------------------------------------
enum class NmtCommand : std::uint8_t { start = 0x01, stop = 0x02, enter_preop = 0x80, reset_node = 0x81,
                                       reset_comm = 0x82 };
//! NMT state as a heartbeat reports it.
enum class NmtState : std::uint8_t { boot = 0x00, stopped = 0x04, operational = 0x05, preop = 0x7F,
                                     unknown = 0xFF };
const char* nmt_state_name(NmtState s);
//! [cs, node] on COB-ID 0; node 0 addresses every node.
Frame nmt_frame(NmtCommand cs, std::uint8_t node);
//! Heartbeat of a producer: 0x700+n [state].
Frame heartbeat_frame(std::uint8_t node, NmtState s);

// ---- SYNC ------------------------------------------------------------------------------------
//! A SYNC frame (COB-ID 0x080, no data).
Frame sync_frame();
//! Produces a SYNC every period on absolute deadlines (a late call sends one SYNC and skips
//! the missed ones, counting them).
class SyncProducer {
 public:
  explicit SyncProducer(TimeNs period_ns) : period_(period_ns) {}
  //! Starts at `now` (the first SYNC is due at once).
  void start(TimeNs now) { next_ = now; running_ = true; }
  void stop() { running_ = false; }
  //! A SYNC to send when one is due at `now`.
  std::optional<Frame> poll(TimeNs now);
  TimeNs next_deadline() const { return running_ ? next_ : kNever; }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t skipped() const { return skipped_; }

 private:
  TimeNs period_;
  TimeNs next_ = 0;
  bool running_ = false;
  std::uint64_t sent_ = 0, skipped_ = 0;
};

// ---- Heartbeat consumer ----------------------------------------------------------------------
//! Watches the heartbeats of up to 127 nodes; a node whose heartbeat is older than its timeout
//! is timed out (sticky until its next heartbeat).
class HeartbeatConsumer {
 public:
  //! Watch `node` with `timeout_ns` (0 = not watched), counting from `now`.
  void watch(std::uint8_t node, TimeNs timeout_ns, TimeNs now);
  //! Consumes 0x701..0x77F frames; false for any other frame.
  bool on_frame(const Frame& f, TimeNs now);
  //! Updates the timeouts; returns the number of nodes that timed out at this call.
  int on_time(TimeNs now);
  NmtState state(std::uint8_t node) const { return nodes_[node & 0x7F].state; }
  bool timed_out(std::uint8_t node) const { return nodes_[node & 0x7F].timed_out; }
  //! [ns] time of the last heartbeat of `node` (or of watch()).
  TimeNs last_seen(std::uint8_t node) const { return nodes_[node & 0x7F].last; }
  TimeNs next_deadline() const;

 private:
  struct Node {
    TimeNs timeout = 0, last = 0;
    NmtState state = NmtState::unknown;
    bool timed_out = false;
  };
  Node nodes_[128];
};

// ---- EMCY ------------------------------------------------------------------------------------
struct Emcy {
  std::uint8_t node = 0;
  std::uint16_t code = 0;      //!< CiA 301 error code (0x0000 = error reset / no error)
  std::uint8_t error_register = 0;
  std::uint8_t vendor[5] = {};
  //! "0x2310 continuous over-current (register 0x03)"
  std::string describe() const;
};
//! Decodes 0x081..0x0FF with 8 data bytes; nullopt for anything else (SYNC, short frames).
std::optional<Emcy> decode_emcy(const Frame& f);
Frame emcy_frame(std::uint8_t node, std::uint16_t code, std::uint8_t error_register);
//! Text for the common CiA 301 / CiA 402 error codes ("generic error" by class otherwise).
const char* emcy_text(std::uint16_t code);

// ---- SDO -------------------------------------------------------------------------------------
//! CiA 301 0x1010 store parameters signature "save" (little-endian UNSIGNED32).
inline constexpr std::uint32_t kStoreSignature = 0x65766173;
namespace abort {
inline constexpr std::uint32_t toggle = 0x05030000;
inline constexpr std::uint32_t timeout = 0x05040000;
inline constexpr std::uint32_t bad_command = 0x05040001;
inline constexpr std::uint32_t unsupported_access = 0x06010000;
inline constexpr std::uint32_t write_only = 0x06010001;
inline constexpr std::uint32_t read_only = 0x06010002;
inline constexpr std::uint32_t no_object = 0x06020000;
inline constexpr std::uint32_t not_mappable = 0x06040041;
inline constexpr std::uint32_t type_mismatch = 0x06070010;
inline constexpr std::uint32_t too_long = 0x06070012;
inline constexpr std::uint32_t too_short = 0x06070013;
inline constexpr std::uint32_t no_subindex = 0x06090011;
inline constexpr std::uint32_t out_of_range = 0x06090030;
inline constexpr std::uint32_t too_high = 0x06090031;
inline constexpr std::uint32_t too_low = 0x06090032;
inline constexpr std::uint32_t general = 0x08000000;
inline constexpr std::uint32_t device_state = 0x08000022;
}  // namespace abort
//! "object does not exist in the object dictionary" etc.; "unknown abort code" otherwise.
const char* sdo_abort_text(std::uint32_t code);
//! [0x80, index, sub, code] on 0x600+n (client) or 0x580+n (server).
Frame sdo_abort_frame(std::uint32_t cob_id, std::uint16_t index, std::uint8_t sub, std::uint32_t code);

enum class SdoStatus { idle, busy, done, aborted_by_server, aborted_by_client, timed_out };
const char* sdo_status_name(SdoStatus s);

//! SDO client for one server node: one transfer at a time, expedited when the data fit in 4
//! bytes, segmented otherwise; a response that does not fit the protocol aborts the transfer
//! (0x05040001, or 0x05030000 for a toggle error); no response within the timeout sends
//! abort 0x05040000 and ends the transfer timed_out.
class SdoClient {
 public:
  SdoClient(std::uint8_t node, TimeNs timeout_ns) : node_(node), timeout_(timeout_ns) {}
  //! Starts a download (write) of `data` to index:sub. False when a transfer is in progress.
  bool download(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data, TimeNs now);
  //! Starts an upload (read) of index:sub.
  bool upload(std::uint16_t index, std::uint8_t sub, TimeNs now);
  //! Consumes 0x580+node frames; false for any other frame.
  bool on_frame(const Frame& f, TimeNs now);
  void on_time(TimeNs now);
  //! The next frame to send, if any.
  bool pop_tx(Frame& out);
  SdoStatus status() const { return status_; }
  bool busy() const { return status_ == SdoStatus::busy; }
  std::uint32_t abort_code() const { return abort_; }
  //! Uploaded bytes (after an upload ended done).
  const std::vector<std::uint8_t>& data() const { return data_; }
  std::uint16_t index() const { return index_; }
  std::uint8_t subindex() const { return sub_; }
  TimeNs next_deadline() const { return status_ == SdoStatus::busy ? deadline_ : kNever; }
  std::uint8_t node() const { return node_; }

 private:
  enum class Phase { none, dl_initiate, dl_segment, ul_initiate, ul_segment };
  void send(const Frame& f, TimeNs now);
  void fail(SdoStatus s, std::uint32_t code, bool send_abort);
  void send_next_download_segment(TimeNs now);
  std::uint8_t node_;
  TimeNs timeout_;
  Phase phase_ = Phase::none;
  SdoStatus status_ = SdoStatus::idle;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  std::vector<std::uint8_t> data_;
  std::size_t pos_ = 0;
  std::uint32_t expected_size_ = 0;
  bool toggle_ = false;
  std::uint32_t abort_ = 0;
  TimeNs deadline_ = kNever;
  std::vector<Frame> tx_;
};

//! Object dictionary entry as an SDO server sees it.
struct OdEntry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t size = 0;          //!< bytes: 1, 2, 4 (integers); 0 = variable (strings)
  bool readable = true, writable = false;
  bool is_signed = false;
  std::int64_t min = INT64_MIN, max = INT64_MAX;  //!< accepted value range on write
  std::int64_t value = 0;         //!< integer value
  std::string text;               //!< value of a string object (size 0)
};

//! SDO server of an emulated node over a table of OdEntry: expedited and segmented, with the
//! abort codes of CiA 301 for unknown objects (0x06020000), unknown sub-indices (0x06090011),
//! read-only / write-only objects, wrong lengths and values out of range (0x06090030).
class SdoServer {
 public:
  explicit SdoServer(std::uint8_t node) : node_(node) {}
  OdEntry& add(const OdEntry& e);
  OdEntry* find(std::uint16_t index, std::uint8_t sub);
  //! Handles a 0x600+node request; true when `out` holds the answer to send (false for other
  //! frames and for a client abort, which needs none).
  bool on_frame(const Frame& f, Frame& out);
  //! Called after a successful write of an entry (the node applies it).
  std::function<void(OdEntry&)> on_write;
  //! Called before a write of `value` that fits the entry's size and range: 0 accepts it, any
  //! other value refuses it with that abort code (the node's own rules, e.g. PDO mapping).
  std::function<std::uint32_t(const OdEntry&, std::int64_t value)> validate;

 private:
  std::uint8_t node_;
  std::vector<OdEntry> od_;
  // segmented transfer in progress
  OdEntry* seg_ = nullptr;
  bool seg_upload_ = false, toggle_ = false;
  std::vector<std::uint8_t> buf_;
  std::size_t pos_ = 0;
};

// ---- PDO scaling ------------------------------------------------------------------------------
//! Engineering value <-> raw PDO integer: raw = round(value / unit), clamped to [min_raw, max_raw].
struct Scale {
  double unit = 1;  //!< engineering units per count (e.g. 28.1e-3 N*m per per-mille of 28.1 N*m)
  std::int64_t min_raw = INT16_MIN, max_raw = INT16_MAX;
};
//! Saturates at the limits (and sets *saturated); a non-finite value gives 0 and *saturated.
std::int64_t encode(double value, const Scale& s, bool* saturated = nullptr);
double decode(std::int64_t raw, const Scale& s);

}  // namespace matbench::can::canopen
