#pragma once
// The HTTP side of `matbench serve`: a listener that accepts on its own strand per connection,
// and one session per connection (Beast advanced-server style): explicit header and body
// limits, a read timeout, REST via Api, the WebSocket upgrade of /api/v1/live (Origin checked),
// static files from the web root (no path escape), and blocking work (sample exports streamed
// in chunks, comparisons) on a worker pool instead of the I/O threads.
#include <boost/asio/thread_pool.hpp>

#include <memory>
#include <string>

#include "server/http/api.h"
#include "server/http/beast_fwd.h"
#include "server/http/hub.h"

namespace matbench::http {

struct ServerShared {
  Api* api = nullptr;
  std::shared_ptr<LiveHub> hub;
  db::RunStore* store = nullptr;
  runtime::Runner* runner = nullptr;
  net::thread_pool* workers = nullptr;
  std::string web_root;                  //!< canonical absolute path ("" = no static files)
  std::size_t body_limit = 1 << 20;      //!< [bytes] request body limit
  std::size_t header_limit = 16 * 1024;  //!< [bytes] request header limit
  int read_timeout_s = 30;               //!< [s] per request read
};

//! Origin check of the WebSocket upgrade: absent, or a localhost / same-host origin.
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
  std::shared_ptr<const ServerShared> shared_;
};

}  // namespace matbench::http
