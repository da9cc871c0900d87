#include "server/http/http_server.h"

#include <boost/beast/websocket/rfc6455.hpp>

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <sstream>

#include <chrono>
#include <cstdlib>
#include <filesystem>

#include "db/export.h"
#include "server/http/util.h"
#include "server/http/ws_session.h"

namespace matbench::http {

namespace {

//! Host part of "host[:port]" or "[v6]:port", lower-cased.
std::string host_of(std::string_view hp) {
  std::string h;
  if (!hp.empty() && hp[0] == '[') {
    const std::size_t e = hp.find(']');
    h = std::string(hp.substr(1, e == std::string_view::npos ? std::string_view::npos : e - 1));
  } else {
    h = std::string(hp.substr(0, hp.find(':')));
  }
  for (auto& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return h;
}

void fail(beast::error_code ec, const char* what) {
  // Closed sockets, cancellations and timeouts are normal at this layer: stay quiet.
  if (ec == net::error::operation_aborted || ec == beast::error::timeout ||
      ec == net::error::eof || ec == net::error::connection_reset || ec == net::error::broken_pipe ||
      ec == bhttp::error::end_of_stream)
    return;
  (void)what;
}

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, std::shared_ptr<const ServerShared> sh)
      : stream_(std::move(socket)), sh_(std::move(sh)) {
    over_cap_ = sh_->connections->fetch_add(1) >= sh_->max_connections;
  }
  ~HttpSession() { sh_->connections->fetch_sub(1); }

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

 private:
  void do_read() {
    parser_.emplace();
    parser_->body_limit(sh_->body_limit);
    parser_->header_limit(static_cast<std::uint32_t>(sh_->header_limit));
    // Past the cap a connection gets 2 s to send its request (an E-STOP does it at once), so
    // idle connections cannot hold the slots kept for the stop.
    stream_.expires_after(std::chrono::seconds(over_cap_ ? 2 : sh_->read_timeout_s));
    bhttp::async_read(stream_, buffer_, *parser_,
                      beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == bhttp::error::end_of_stream) return do_close();
    if (ec == bhttp::error::body_limit)
      return send_json(413, error_body("request body exceeds " + std::to_string(sh_->body_limit) + " bytes", "body"), 11, false);
    if (ec == bhttp::error::header_limit)
      return send_json(431, error_body("request headers too large", "headers"), 11, false);
    if (ec) {
      // A parse error (HTTP error category, not a truncated read) gets a 400 before closing.
      if (ec.category() == bhttp::make_error_code(bhttp::error::bad_target).category() &&
          ec != bhttp::error::partial_message)
        return send_json(400, error_body("malformed HTTP request: " + ec.message(), "request"), 11, false);
      return fail(ec, "read");
    }
    handle(parser_->release());
  }

  void handle(Request req) {
    std::string_view target(req.target().data(), req.target().size());
    std::string_view path, query;
    split_target(target, path, query);
    const unsigned version = req.version();
    const bool keep_alive = req.keep_alive() && !over_cap_;

    // DNS rebinding: a page of attacker.example resolving to 127.0.0.1 sends Host
    // attacker.example; only the names this console is reached by are answered.
    {
      const auto host = req[bhttp::field::host];
      if (!host_allowed(std::string_view(host.data(), host.size()), sh_->allowed_hosts))
        return send_json(421, error_body("host not allowed (matbench serve --allowed-host)", "Host"), version, false);
    }
    if (over_cap_) {
      // At the connection cap, the stop and the health check stay reachable; nothing else.
      const bool estop = req.method() == bhttp::verb::post && path == "/api/v1/estop";
      const bool health = req.method() == bhttp::verb::get && path == "/api/v1/health";
      if (!estop && !health)
        return send_json(503, error_body("too many connections: only POST /api/v1/estop and GET /api/v1/health are served",
                                         "connections"),
                         version, false);
    }

    if (boost::beast::websocket::is_upgrade(req)) {
      if (path != "/api/v1/live")
        return send_json(404, error_body("no WebSocket endpoint here", "path"), version, false);
      const auto origin = req[bhttp::field::origin];
      const auto host = req[bhttp::field::host];
      if (!origin_allowed(std::string_view(origin.data(), origin.size()), std::string_view(host.data(), host.size())))
        return send_json(403, error_body("origin not allowed", "Origin"), version, false);
      const auto key = req[bhttp::field::sec_websocket_key];
      if (!valid_ws_key(std::string_view(key.data(), key.size())))
        return send_json(400, error_body("Sec-WebSocket-Key must be 16 bytes in base64", "Sec-WebSocket-Key"), version,
                         false);
      stream_.expires_never();
      const nlohmann::json st = sh_->runner->status_json();
      start_ws_session(stream_.release_socket(), std::move(req), sh_->hub, st["run"]);
      return;
    }

    if (Api::is_api_path(path)) {
      // Cross-site request forgery: a page on another site must not start, abort or delete runs
      // (the rig has a motor). Browsers send Origin on cross-origin POST/DELETE, so unsafe
      // methods need an allowed Origin (or none: scripts, curl), and a body must be declared
      // application/json, which a plain HTML form or a "simple" fetch cannot send.
      const bool unsafe = req.method() != bhttp::verb::get && req.method() != bhttp::verb::head &&
                          req.method() != bhttp::verb::options;
      if (unsafe) {
        const auto origin = req[bhttp::field::origin];
        const auto host = req[bhttp::field::host];
        if (!origin_allowed(std::string_view(origin.data(), origin.size()),
                            std::string_view(host.data(), host.size())))
          return send_json(403, error_body("origin not allowed", "Origin"), version, keep_alive);
        const auto ct = req[bhttp::field::content_type];
        const std::string_view ctv(ct.data(), ct.size());
        if (!req.body().empty() && !is_json_content_type(ctv))
          return send_json(415, error_body("a request body must be sent as Content-Type: application/json", "Content-Type"),
                           version, keep_alive);
      }
      ApiRequest ar;
      const auto m = req.method_string();
      ar.method = std::string_view(m.data(), m.size());
      ar.target = target;
      ar.body = req.body();
      ApiResponse r = sh_->api->handle(ar);
      if (r.deferred) {
        stream_.expires_never();
        net::post(*sh_->workers, [self = shared_from_this(), fn = std::move(r.deferred), version, keep_alive] {
          ApiResponse out = fn();
          net::post(self->stream_.get_executor(), [self, out = std::move(out), version, keep_alive]() mutable {
            self->send_api(std::move(out), version, keep_alive);
          });
        });
        return;
      }
      if (r.export_job) {
        stream_.expires_never();
        net::post(*sh_->exports, [self = shared_from_this(), job = *r.export_job, version, keep_alive] {
          self->run_export(job, version, keep_alive);
        });
        return;
      }
      return send_api(std::move(r), version, keep_alive);
    }
    serve_static(req, path, version, keep_alive);
  }

  void send_api(ApiResponse r, unsigned version, bool keep_alive) {
    bhttp::response<bhttp::string_body> res{static_cast<bhttp::status>(r.status), version};
    res.set(bhttp::field::server, "matbench");
    res.set(bhttp::field::content_type, r.content_type);
    res.set(bhttp::field::cache_control, "no-store");
    for (auto& [k, v] : r.headers) res.set(k, v);
    res.keep_alive(keep_alive);
    res.body() = std::move(r.body);
    res.prepare_payload();
    send(std::move(res));
  }

  void send_json(int status, std::string body, unsigned version, bool keep_alive) {
    ApiResponse r;
    r.status = status;
    r.body = std::move(body);
    send_api(std::move(r), version, keep_alive);
  }

  void serve_static(const Request& req, std::string_view path, unsigned version, bool keep_alive) {
    if (req.method() != bhttp::verb::get && req.method() != bhttp::verb::head)
      return send_json(405, error_body("method not allowed", "method"), version, keep_alive);
    auto rel = static_relative_path(path);
    if (!rel) return send_json(400, error_body("invalid path", "path"), version, keep_alive);
    if (sh_->web_root.empty()) return send_json(404, error_body("not found", "path"), version, keep_alive);
    namespace fs = std::filesystem;
    std::error_code fec;
    fs::path full = fs::path(sh_->web_root) / *rel;
    if (fs::is_directory(full, fec)) full /= "index.html";
    // Symlinks must not lead out of the web root either.
    const fs::path canon = fs::weakly_canonical(full, fec);
    const std::string cs = canon.string();
    if (fec || cs.compare(0, sh_->web_root.size() + 1, sh_->web_root + "/") != 0)
      return send_json(404, error_body("not found", "path"), version, keep_alive);
    beast::error_code ec;
    bhttp::file_body::value_type body;
    body.open(cs.c_str(), beast::file_mode::scan, ec);
    if (ec) return send_json(404, error_body("not found", "path"), version, keep_alive);
    const auto size = body.size();
    const std::string_view mime = mime_type(cs);
    if (req.method() == bhttp::verb::head) {
      bhttp::response<bhttp::empty_body> res{bhttp::status::ok, version};
      res.set(bhttp::field::server, "matbench");
      res.set(bhttp::field::content_type, mime);
      res.content_length(size);
      res.keep_alive(keep_alive);
      return send(std::move(res));
    }
    bhttp::response<bhttp::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                          std::make_tuple(bhttp::status::ok, version)};
    res.set(bhttp::field::server, "matbench");
    res.set(bhttp::field::content_type, mime);
    res.content_length(size);
    res.keep_alive(keep_alive);
    send(std::move(res));
  }

  //! Export thread: the session has no operation pending, so the socket is ours to write.
  //! Every write waits at most export_stall_s for the client to take data (poll, not a
  //! blocking send: a client that stops reading ends its own export, nobody else's).
  //! CSV and JSON go out in chunks as the store streams the rows; .mat is written to a
  //! temporary file first and sent with its length.
  void run_export(const ExportJob& job, unsigned version, bool keep_alive) {
    const int fd = stream_.socket().native_handle();
    const int stall_ms = sh_->export_stall_s * 1000;
    beast::error_code ec;
    const auto put = [&](std::string_view data) {
      if (!ec && !send_all(fd, data, stall_ms)) ec = net::error::timed_out;
      return !ec;
    };
    const std::string base = "run-" + std::to_string(job.id);
    if (job.format == "mat") {
      std::string tmpl = (std::filesystem::temp_directory_path() / "matbench-export-XXXXXX").string();
      const int tfd = mkstemp(tmpl.data());
      if (tfd < 0) return finish_export_error("cannot create a temporary file", version, keep_alive);
      ::close(tfd);
      try {
        db::export_mat(*sh_->store, job.id, job.range, tmpl);
      } catch (const std::exception& e) {
        ::unlink(tmpl.c_str());
        return finish_export_error(std::string("export failed: ") + e.what(), version, keep_alive);
      }
      FILE* f = std::fopen(tmpl.c_str(), "rb");
      ::unlink(tmpl.c_str());  // the open file keeps the data until sent
      if (!f) return finish_export_error("cannot read the exported file", version, keep_alive);
      std::fseek(f, 0, SEEK_END);
      const long size = std::ftell(f);
      std::fseek(f, 0, SEEK_SET);
      bhttp::response<bhttp::empty_body> res{bhttp::status::ok, version};
      res.set(bhttp::field::server, "matbench");
      res.set(bhttp::field::content_type, "application/x-matlab-data");
      res.set(bhttp::field::content_disposition, "attachment; filename=\"" + base + ".mat\"");
      res.content_length(static_cast<std::uint64_t>(size));
      res.keep_alive(keep_alive);
      std::ostringstream head;
      head << res.base();
      put(head.str());
      std::vector<char> chunk(1 << 16);
      std::size_t n;
      while (!ec && (n = std::fread(chunk.data(), 1, chunk.size(), f)) > 0) put(std::string_view(chunk.data(), n));
      std::fclose(f);
    } else {
      const bool csv = job.format == "csv";
      bhttp::response<bhttp::empty_body> res{bhttp::status::ok, version};
      res.set(bhttp::field::server, "matbench");
      res.set(bhttp::field::content_type, csv ? "text/csv; charset=utf-8" : "application/json");
      res.set(bhttp::field::content_disposition,
              "attachment; filename=\"" + base + (csv ? ".csv\"" : ".json\""));
      res.set(bhttp::field::cache_control, "no-store");
      res.set(bhttp::field::transfer_encoding, "chunked");
      res.keep_alive(keep_alive);
      std::ostringstream head;
      head << res.base();
      put(head.str());
      std::string buf;
      buf.reserve(1 << 16);
      const auto flush = [&] {
        if (!buf.empty()) {
          char size_line[24];
          std::snprintf(size_line, sizeof size_line, "%zx\r\n", buf.size());
          buf.insert(0, size_line);
          buf += "\r\n";
          put(buf);
        }
        buf.clear();
        return !ec;
      };
      const db::Sink sink = [&](std::string_view chunk) {
        buf.append(chunk);
        return buf.size() < (1 << 16) - 4096 ? true : flush();
      };
      bool ok = !ec;
      if (ok) {
        try {
          if (csv) db::export_csv(*sh_->store, job.id, job.range, sink);
          else db::export_json(*sh_->store, job.id, job.range, sink);
        } catch (const std::exception&) {
          ok = false;  // headers are out: the truncated chunked body tells the client
        }
      }
      if (ok && flush()) put("0\r\n\r\n");
      if (!ok) ec = net::error::connection_aborted;
    }
    net::post(stream_.get_executor(), [self = shared_from_this(), ec, keep_alive] {
      if (ec) {
        beast::error_code ignored;
        self->stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
        self->stream_.socket().close(ignored);
        return;
      }
      if (!keep_alive) return self->do_close();
      self->do_read();
    });
  }

  //! Writes all of `data` to a non-blocking socket, waiting at most `stall_ms` each time the
  //! client takes nothing. False on an error or a stall.
  static bool send_all(int fd, std::string_view data, int stall_ms) {
    while (!data.empty()) {
      const ssize_t n = ::send(fd, data.data(), data.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n > 0) {
        data.remove_prefix(static_cast<std::size_t>(n));
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        pollfd p{fd, POLLOUT, 0};
        const int r = ::poll(&p, 1, stall_ms);
        if (r > 0 && !(p.revents & (POLLERR | POLLHUP | POLLNVAL))) continue;
        if (r < 0 && errno == EINTR) continue;
        return false;  // stalled or broken
      }
      return false;
    }
    return true;
  }

  void finish_export_error(std::string msg, unsigned version, bool keep_alive) {
    net::post(stream_.get_executor(), [self = shared_from_this(), msg = std::move(msg), version, keep_alive] {
      self->send_json(500, error_body(msg, "server"), version, keep_alive);
    });
  }

  template <class Body>
  void send(bhttp::response<Body>&& msg) {
    auto sp = std::make_shared<bhttp::response<Body>>(std::move(msg));
    res_ = sp;
    const bool close = sp->need_eof();
    stream_.expires_after(std::chrono::seconds(sh_->read_timeout_s));
    bhttp::async_write(stream_, *sp,
                       [self = shared_from_this(), close](beast::error_code ec, std::size_t) {
                         self->res_.reset();
                         if (ec) return fail(ec, "write");
                         if (close) return self->do_close();
                         self->do_read();
                       });
  }

  void do_close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  std::shared_ptr<const ServerShared> sh_;
  std::shared_ptr<void> res_;
  bool over_cap_ = false;
};

}  // namespace

bool origin_allowed(std::string_view origin, std::string_view host_header) {
  if (origin.empty()) return true;  // not a browser (curl, scripts): no ambient credentials
  const std::size_t sep = origin.find("://");
  if (sep == std::string_view::npos) return false;  // includes "null"
  const std::string_view scheme = origin.substr(0, sep);
  if (scheme != "http" && scheme != "https") return false;
  std::string_view hp = origin.substr(sep + 3);
  if (hp.find('/') != std::string_view::npos) return false;  // an Origin has no path
  // Exactly the console's own origin: host and port as the request's Host names them.
  const auto lower = [](std::string_view v) {
    std::string o(v);
    for (auto& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return o;
  };
  const auto with_port = [&](std::string_view h) {
    std::string o = lower(h);
    const bool v6 = !o.empty() && o[0] == '[';
    const std::size_t colon = o.rfind(':');
    const bool has_port = colon != std::string::npos && (!v6 || colon > o.find(']'));
    if (!has_port) o += scheme == "https" ? ":443" : ":80";
    return o;
  };
  return !host_header.empty() && with_port(hp) == with_port(host_header);
}

bool host_allowed(std::string_view host_header, const std::vector<std::string>& allowed) {
  if (host_header.empty()) return true;  // HTTP/1.0 clients send none; nothing to rebind
  const std::string h = host_of(host_header);
  for (const auto& a : allowed)
    if (a == "*" || a == h) return true;
  return false;
}

bool is_json_content_type(std::string_view ct) {
  ct = ct.substr(0, ct.find(';'));
  while (!ct.empty() && (ct.back() == ' ' || ct.back() == '\t')) ct.remove_suffix(1);
  while (!ct.empty() && (ct.front() == ' ' || ct.front() == '\t')) ct.remove_prefix(1);
  if (ct.size() != 16) return false;
  for (std::size_t i = 0; i < ct.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(ct[i])) != "application/json"[i]) return false;
  return true;
}

bool valid_ws_key(std::string_view key) {
  if (key.size() != 24 || key.substr(22) != "==") return false;
  for (std::size_t i = 0; i < 22; ++i) {
    const char c = key[i];
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '+' && c != '/') return false;
  }
  // The 22nd character carries only 2 bits of the 16th byte: the rest must be zero.
  const char last = key[21];
  return std::string_view("AQgw").find(last) != std::string_view::npos;
}

Listener::Listener(net::io_context& ioc, const tcp::endpoint& ep, std::shared_ptr<const ServerShared> shared)
    : ioc_(ioc), acceptor_(net::make_strand(ioc)), backoff_(acceptor_.get_executor()), shared_(std::move(shared)) {
  acceptor_.open(ep.protocol());
  acceptor_.set_option(net::socket_base::reuse_address(true));
  acceptor_.bind(ep);
  acceptor_.listen(net::socket_base::max_listen_connections);
}

unsigned short Listener::port() const { return acceptor_.local_endpoint().port(); }

void Listener::run() { do_accept(); }

void Listener::stop() {
  net::post(acceptor_.get_executor(), [self = shared_from_this()] {
    beast::error_code ec;
    self->acceptor_.close(ec);
  });
}

void Listener::do_accept() {
  acceptor_.async_accept(net::make_strand(ioc_),
                         beast::bind_front_handler(&Listener::on_accept, shared_from_this()));
}

void Listener::on_accept(beast::error_code ec, tcp::socket socket) {
  if (ec == net::error::operation_aborted) return;  // stopped
  if (ec) {
    // Out of descriptors or memory (EMFILE, ENFILE, ENOBUFS, ENOMEM): the pending connection
    // stays in the backlog, so accepting again at once would spin. Back off, then retry.
    if (!acceptor_.is_open()) return;
    backoff_.expires_after(std::chrono::milliseconds(50));
    backoff_.async_wait([self = shared_from_this()](beast::error_code wec) {
      if (!wec && self->acceptor_.is_open()) self->do_accept();
    });
    return;
  }
  if (shared_->connections->load() >= shared_->max_connections + shared_->max_over_cap) {
    beast::error_code ignored;  // far past the cap: no descriptor is kept for it
    socket.close(ignored);
  } else {
    beast::error_code ignored;
    socket.set_option(tcp::no_delay(true), ignored);
    std::make_shared<HttpSession>(std::move(socket), shared_)->run();
  }
  if (acceptor_.is_open()) do_accept();
}

}  // namespace matbench::http
