#pragma once
// The HTTP side of `matbench serve`: a listener that accepts on its own strand per connection,
// and one session per connection (Beast advanced-server style): explicit header and body
// limits, a read timeout, REST via Api, the WebSocket upgrade of /api/v1/live (Origin checked),
// static files from the web root (no path escape), and blocking work (sample exports streamed
// in chunks, comparisons) on a worker pool instead of the I/O threads. With a TLS context
// every connection of the port is HTTPS (and the live stream WSS): Beast's ssl_stream over
// OpenSSL; plain HTTP otherwise.
#include <boost/asio/thread_pool.hpp>

#include <boost/asio/steady_timer.hpp>

#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include "server/http/api.h"
#include "server/http/beast_fwd.h"
#include "server/http/hub.h"

namespace boost::asio::ssl {
class context;
}

namespace matbench::http {

struct ServerShared {
  Api* api = nullptr;
  std::shared_ptr<LiveHub> hub;
  db::RunStore* store = nullptr;
  runtime::Runner* runner = nullptr;
  net::thread_pool* workers = nullptr;   //!< comparisons
  net::thread_pool* exports = nullptr;   //!< sample exports (their own pool: a stalled client
                                         //!< cannot hold up comparisons, nor for long another export)
  std::string web_root;                  //!< canonical absolute path ("" = no static files)
  std::size_t body_limit = 1 << 20;      //!< [bytes] request body limit
  std::size_t header_limit = 16 * 1024;  //!< [bytes] request header limit
  int read_timeout_s = 30;               //!< [s] per request read
  int export_stall_s = 10;               //!< [s] an export whose client takes nothing this long ends
  int max_connections = 256;             //!< past it, a connection is served E-STOP and /health only
  int max_over_cap = 32;                 //!< connections beyond the cap kept for that; more are closed
  //! Host header names (lower case, without port) the server answers to: DNS rebinding defence.
  std::vector<std::string> allowed_hosts{"localhost", "127.0.0.1", "::1"};
  std::shared_ptr<std::atomic<int>> connections = std::make_shared<std::atomic<int>>(0);
  //! Certificate and key of the console (matbench serve --tls-cert/--tls-key); nullptr = plain HTTP.
  std::shared_ptr<boost::asio::ssl::context> tls;
};

//! A TLS server context from PEM files; throws std::runtime_error naming the file and
//! OpenSSL's reason (missing file, not a certificate, key that does not match it).
std::shared_ptr<boost::asio::ssl::context> make_tls_context(const std::string& cert_file,
                                                            const std::string& key_file);

//! The Host header's name (without port, lower case) is in `allowed`.
bool host_allowed(std::string_view host_header, const std::vector<std::string>& allowed);
//! Content-Type is exactly application/json (parameters such as charset allowed).
bool is_json_content_type(std::string_view content_type);
//! A Sec-WebSocket-Key is 16 bytes in base64 (RFC 6455 4.1): 24 characters ending "==".
bool valid_ws_key(std::string_view key);

//! Origin check of writes and of the WebSocket upgrade: absent (not a browser), or exactly the
//! console's own origin: scheme://host:port equal to the request's Host (same origin).
bool origin_allowed(std::string_view origin, std::string_view host_header);

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  //! Binds and listens (throws boost::system::system_error on failure).
  Listener(net::io_context& ioc, const tcp::endpoint& ep, std::shared_ptr<const ServerShared> shared);
  void run();
  void stop();
  unsigned short port() const;

 private:
  void do_accept();
  void on_accept(beast::error_code ec, tcp::socket socket);
  net::io_context& ioc_;
  tcp::acceptor acceptor_;
  net::steady_timer backoff_;
  std::shared_ptr<const ServerShared> shared_;
};

}  // namespace matbench::http
