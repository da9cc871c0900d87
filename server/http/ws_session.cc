#include "server/http/ws_session.h"

#include <chrono>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <algorithm>
#include <array>
#include <cstring>
#include <deque>

namespace matbench::http {

namespace websocket = boost::beast::websocket;

namespace {

constexpr int kSendBufferBytes = 32 * 1024;  // ~0.5 s of live messages at 50 msg/s

//! Stream: beast::tcp_stream (ws://) or ssl_stream over it (wss://).
template <class Stream>
class WsSession : public LiveClient, public std::enable_shared_from_this<WsSession<Stream>> {
  using std::enable_shared_from_this<WsSession<Stream>>::shared_from_this;

 public:
  template <class Next>
  WsSession(Next&& s, std::shared_ptr<LiveHub> hub, LiveFormat format)
      : ws_(std::forward<Next>(s)), hub_(std::move(hub)), id_(hub_->next_session_id()), format_(format) {}
  LiveFormat format() const override { return format_; }
  ~WsSession() override { hub_->leave(id_); }

  void run(Request req, nlohmann::json run) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& res) {
      res.set(bhttp::field::server, "matbench");
    }));
    ws_.read_message_max(64 * 1024);
    // A small kernel send buffer: a stalled client's backlog then sits in its bounded queue,
    // where samples are dropped and counted, instead of seconds of stale plot data piling up
    // in an auto-tuned multi-megabyte socket buffer.
    boost::system::error_code ignored;
    beast::get_lowest_layer(ws_).socket().set_option(net::socket_base::send_buffer_size(kSendBufferBytes),
                                                     ignored);
    hello_ = hub_->hello(id_, run, format_);
    ws_.async_accept(req, beast::bind_front_handler(&WsSession::on_accept, shared_from_this()));
  }

  void send(std::shared_ptr<const std::string> payload, std::uint32_t samples) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), p = std::move(payload), samples]() mutable {
      self->enqueue(std::move(p), samples);
    });
  }

  void close() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (self->closed_ || !self->accepted_) return;
      self->closed_ = true;
      // One write-like operation at a time: a close waits for the write in flight.
      if (self->writing_) self->close_after_write_ = true;
      else self->do_close();
    });
  }

 private:
  struct Item {
    std::shared_ptr<const std::string> payload;
    std::uint32_t samples = 0;  // > 0: droppable samples message
  };

  void do_close() {
    ws_.async_close(websocket::close_code::going_away, [self = shared_from_this()](beast::error_code) {});
  }

  void on_accept(beast::error_code ec) {
    if (ec) return;  // failed handshake: nothing to tell
    accepted_ = true;
    hub_->join(id_, shared_from_this());
    enqueue(std::make_shared<const std::string>(std::move(hello_)), 0);
    do_read();
  }

  void do_read() {
    ws_.async_read(rbuf_, beast::bind_front_handler(&WsSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) {
      hub_->leave(id_);
      return;  // closed, timed out or aborted: quietly
    }
    rbuf_.consume(rbuf_.size());  // clients have nothing to say yet; reads keep pings flowing
    do_read();
  }

  void disconnect_slow() {
    // It cannot take what it is sent: events are never dropped, so the client goes.
    hub_->count_slow_disconnect();
    closed_ = true;
    hub_->leave(id_);
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ignored);
    beast::get_lowest_layer(ws_).socket().close(ignored);
    q_.clear();
  }

  void enqueue(std::shared_ptr<const std::string> p, std::uint32_t samples) {
    if (closed_ || !accepted_) return;
    // A client that never reads: its write has made no progress for stall_timeout_s.
    if (writing_ && std::chrono::steady_clock::now() - write_started_ >
                        std::chrono::seconds(hub_->options().stall_timeout_s))
      return disconnect_slow();
    if (samples > 0) {
      if (queued_samples_ >= hub_->options().max_queued_samples) {
        // Drop the oldest queued samples message that is not being written.
        for (std::size_t i = writing_ ? 1 : 0; i < q_.size(); ++i) {
          if (q_[i].samples > 0) {
            dropped_ += q_[i].samples;
            hub_->count_dropped(q_[i].samples);
            q_.erase(q_.begin() + static_cast<std::ptrdiff_t>(i));
            --queued_samples_;
            break;
          }
        }
        if (queued_samples_ >= hub_->options().max_queued_samples) {
          dropped_ += samples;
          hub_->count_dropped(samples);
          return;
        }
      }
      ++queued_samples_;
    } else {
      if (queued_events_ >= hub_->options().max_queued_events) return disconnect_slow();
      ++queued_events_;
    }
    q_.push_back(Item{std::move(p), samples});
    if (!writing_) do_write();
  }

  void do_write() {
    writing_ = true;
    write_started_ = std::chrono::steady_clock::now();
    const Item& it = q_.front();
    const bool binary = it.samples > 0 && format_ == LiveFormat::binary;
    ws_.binary(binary);
    if (binary) {
      // The shared payload after this session's prefix: magic, then its own dropped count.
      prefix_.assign(kBinaryPrefixBytes, '\0');
      const std::uint32_t magic = kBinaryMagic;
      const auto dropped = static_cast<std::uint32_t>(std::min<std::uint64_t>(dropped_, 0xFFFFFFFFu));
      std::memcpy(prefix_.data(), &magic, 4);
      std::memcpy(prefix_.data() + 4, &dropped, 4);
      std::array<net::const_buffer, 2> bufs{net::buffer(prefix_), net::buffer(*it.payload)};
      ws_.async_write(bufs, beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
    } else if (it.samples > 0) {
      prefix_ = "{\"dropped\":" + std::to_string(dropped_) + ",";
      std::array<net::const_buffer, 2> bufs{net::buffer(prefix_), net::buffer(*it.payload)};
      ws_.async_write(bufs, beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
    } else {
      ws_.async_write(net::buffer(*it.payload),
                      beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
    }
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      closed_ = true;
      hub_->leave(id_);
      q_.clear();
      return;
    }
    if (q_.front().samples > 0) --queued_samples_;
    else --queued_events_;
    q_.pop_front();
    if (close_after_write_) {
      close_after_write_ = false;
      do_close();
      return;
    }
    if (!q_.empty() && !closed_) do_write();
  }

  websocket::stream<Stream> ws_;
  std::shared_ptr<LiveHub> hub_;
  std::uint64_t id_;
  LiveFormat format_;
  beast::flat_buffer rbuf_;
  std::deque<Item> q_;
  std::size_t queued_samples_ = 0, queued_events_ = 0;
  std::uint64_t dropped_ = 0;
  std::string prefix_, hello_;
  bool writing_ = false, closed_ = false, accepted_ = false, close_after_write_ = false;
  std::chrono::steady_clock::time_point write_started_{};
};

}  // namespace

void start_ws_session(tcp::socket&& socket, Request req, std::shared_ptr<LiveHub> hub, nlohmann::json run,
                      LiveFormat format) {
  auto s = std::make_shared<WsSession<beast::tcp_stream>>(std::move(socket), std::move(hub), format);
  s->run(std::move(req), std::move(run));
}

void start_ws_session(boost::asio::ssl::stream<beast::tcp_stream>&& stream, Request req, std::shared_ptr<LiveHub> hub,
                      nlohmann::json run, LiveFormat format) {
  auto s = std::make_shared<WsSession<boost::asio::ssl::stream<beast::tcp_stream>>>(std::move(stream), std::move(hub),
                                                                                     format);
  s->run(std::move(req), std::move(run));
}

}  // namespace matbench::http
