#include "server/http/http_server.h"

#include <boost/asio/ssl.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/rfc6455.hpp>

#include <openssl/err.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdio>
#include <deque>
#include <mutex>
#include <sstream>
#include <type_traits>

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
      ec == bhttp::error::end_of_stream || ec == net::ssl::error::stream_truncated)
    return;
  (void)what;
}

//! Bytes an export thread hands to its session's strand, which writes them with the stall
//! timeout. At most kBytes wait in between, so an export's memory is bounded whatever its size
//! and however slowly the client reads; plain and TLS connections take the same path.
struct ExportPipe {
  static constexpr std::size_t kBytes = 256 * 1024;
  std::mutex m;
  std::condition_variable cv;
  std::deque<std::string> q;  // guarded by m
  std::size_t bytes = 0;      // queued or being written; guarded by m
  bool writing = false;       // a write chain runs on the strand; guarded by m
  bool failed = false;        // a write failed or stalled: the export ends; guarded by m
  bool done = false;          // the export thread has no more; guarded by m
};

//! One connection. Stream is beast::tcp_stream (HTTP) or ssl_stream over it (HTTPS, WSS).
template <class Stream>
class HttpSession : public std::enable_shared_from_this<HttpSession<Stream>> {
  static constexpr bool kTls = !std::is_same_v<Stream, beast::tcp_stream>;

 public:
  HttpSession(tcp::socket&& socket, std::shared_ptr<const ServerShared> sh)
      : stream_(make_stream(std::move(socket), *sh)), sh_(std::move(sh)) {
    over_cap_ = sh_->connections->fetch_add(1) >= sh_->max_connections;
  }
  ~HttpSession() { sh_->connections->fetch_sub(1); }

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::start, this->shared_from_this()));
  }

 private:
  static Stream make_stream(tcp::socket&& socket, const ServerShared& sh) {
    if constexpr (kTls) return Stream(std::move(socket), *sh.tls);
    else return Stream(std::move(socket));
  }
  beast::tcp_stream& lowest() { return beast::get_lowest_layer(stream_); }
  std::shared_ptr<HttpSession> self() { return this->shared_from_this(); }

  void start() {
    if constexpr (kTls) {
      // The handshake gets the same time as a request (2 s past the cap).
      lowest().expires_after(std::chrono::seconds(over_cap_ ? 2 : sh_->read_timeout_s));
      stream_.async_handshake(net::ssl::stream_base::server,
                              beast::bind_front_handler(&HttpSession::on_handshake, self()));
    } else {
      do_read();
    }
  }

  void on_handshake(beast::error_code ec) {
    if (ec) return;  // plain HTTP on the TLS port, a bad client hello, a timeout: nothing to answer in
    do_read();
  }

  void do_read() {
    parser_.emplace();
    parser_->body_limit(sh_->body_limit);
    parser_->header_limit(static_cast<std::uint32_t>(sh_->header_limit));
    // Past the cap a connection gets 2 s to send its request (an E-STOP does it at once), so
    // idle connections cannot hold the slots kept for the stop.
    lowest().expires_after(std::chrono::seconds(over_cap_ ? 2 : sh_->read_timeout_s));
    bhttp::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, self()));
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

    if (boost::beast::websocket::is_upgrade(req)) return upgrade(std::move(req), path, version);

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
      const auto authz = req[bhttp::field::authorization];
      const auto cookie = req[bhttp::field::cookie];
      ar.authorization = std::string_view(authz.data(), authz.size());
      ar.cookie = std::string_view(cookie.data(), cookie.size());
      {
        beast::error_code rec;
        const auto ep = lowest().socket().remote_endpoint(rec);
        if (!rec) {
          ar.source = ep.address().to_string();
          ar.loopback = ep.address().is_loopback() ||
                        (ep.address().is_v6() && ep.address().to_v6().is_v4_mapped() &&
                         net::ip::make_address_v4(net::ip::v4_mapped, ep.address().to_v6()).is_loopback());
        } else {
          ar.loopback = false;
        }
      }
      ApiResponse r = sh_->api->handle(ar);
      if (r.deferred) {
        lowest().expires_never();
        net::post(*sh_->workers, [self = self(), fn = std::move(r.deferred), version, keep_alive] {
          ApiResponse out = fn();
          net::post(self->stream_.get_executor(), [self, out = std::move(out), version, keep_alive]() mutable {
            self->send_api(std::move(out), version, keep_alive);
          });
        });
        return;
      }
      if (r.export_job) {
        lowest().expires_never();
        pipe_ = std::make_shared<ExportPipe>();
        export_keep_alive_ = keep_alive;
        net::post(*sh_->exports, [self = self(), job = *r.export_job, version] { self->run_export(job, version); });
        return;
      }
      return send_api(std::move(r), version, keep_alive);
    }
    serve_static(req, path, version, keep_alive);
  }

  //! The WebSocket upgrade of /api/v1/live: checks, then the connection is the live session's.
  void upgrade(Request req, std::string_view path, unsigned version) {
    if (path != "/api/v1/live") return send_json(404, error_body("no WebSocket endpoint here", "path"), version, false);
    // ?format=json (default) | binary: how this client's samples messages go (hub.h).
    LiveFormat format = LiveFormat::json;
    {
      std::string_view p, q;
      split_target(std::string_view(req.target().data(), req.target().size()), p, q);
      const auto params = parse_query(q);
      if (!params) return send_json(400, error_body("malformed query string", "query"), version, false);
      if (const auto it = params->find("format"); it != params->end()) {
        if (it->second == "binary") format = LiveFormat::binary;
        else if (it->second != "json")
          return send_json(400, error_body("format " + it->second + " is not one of json, binary", "format"), version,
                           false);
      }
    }
    const auto origin = req[bhttp::field::origin];
    const auto host = req[bhttp::field::host];
    if (!origin_allowed(std::string_view(origin.data(), origin.size()), std::string_view(host.data(), host.size())))
      return send_json(403, error_body("origin not allowed", "Origin"), version, false);
    if (sh_->api->auth_enabled()) {
      const auto authz = req[bhttp::field::authorization];
      const auto cookie = req[bhttp::field::cookie];
      if (!sh_->api->identify(std::string_view(authz.data(), authz.size()), std::string_view(cookie.data(), cookie.size()))
               .authenticated())
        return send_json(401, error_body("the live stream needs a login or a token", "Authorization"), version, false);
    }
    const auto key = req[bhttp::field::sec_websocket_key];
    if (!valid_ws_key(std::string_view(key.data(), key.size())))
      return send_json(400, error_body("Sec-WebSocket-Key must be 16 bytes in base64", "Sec-WebSocket-Key"), version,
                       false);
    lowest().expires_never();  // the WebSocket stream keeps its own timeouts
    const nlohmann::json st = sh_->runner->status_json();
    if constexpr (kTls) start_ws_session(std::move(stream_), std::move(req), sh_->hub, st["run"], format);
    else start_ws_session(stream_.release_socket(), std::move(req), sh_->hub, st["run"], format);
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

  //! Export thread: produces the response bytes into the pipe, which the strand writes; a
  //! client that takes nothing for export_stall_s ends its own export, nobody else's.
  //! CSV, JSON and a CAN traffic log go out in chunks as they are read; .mat is written to a
  //! temporary file first and sent with its length.
  void run_export(const ExportJob& job, unsigned version) {
    bool ok = true;
    const auto put = [&](std::string_view data) { return ok = ok && pipe_put(data); };
    const std::string base = "run-" + std::to_string(job.id);
    const auto head = [&](std::string_view type, const std::string& filename, std::optional<std::uint64_t> length) {
      bhttp::response<bhttp::empty_body> res{bhttp::status::ok, version};
      res.set(bhttp::field::server, "matbench");
      res.set(bhttp::field::content_type, type);
      if (!filename.empty()) res.set(bhttp::field::content_disposition, "attachment; filename=\"" + filename + "\"");
      res.set(bhttp::field::cache_control, "no-store");
      if (length) res.content_length(*length);
      else res.set(bhttp::field::transfer_encoding, "chunked");
      res.keep_alive(export_keep_alive_);
      std::ostringstream os;
      os << res.base();
      return put(os.str());
    };
    // Chunked transfer coding: one chunk per ~64 KB of rows.
    std::string buf;
    const auto flush = [&] {
      if (!buf.empty()) {
        char size_line[24];
        std::snprintf(size_line, sizeof size_line, "%zx\r\n", buf.size());
        buf.insert(0, size_line);
        buf += "\r\n";
        put(buf);
      }
      buf.clear();
      return ok;
    };
    const db::Sink sink = [&](std::string_view chunk) {
      buf.append(chunk);
      return buf.size() < (1 << 16) - 4096 ? true : flush();
    };
    if (job.format == "mat") {
      std::string tmpl = (std::filesystem::temp_directory_path() / "matbench-export-XXXXXX").string();
      const int tfd = mkstemp(tmpl.data());
      if (tfd < 0) return finish_export_error(500, "cannot create a temporary file", version);
      ::close(tfd);
      try {
        db::export_mat(*sh_->store, job.id, job.range, tmpl);
      } catch (const std::exception& e) {
        ::unlink(tmpl.c_str());
        return finish_export_error(500, std::string("export failed: ") + e.what(), version);
      }
      FILE* f = std::fopen(tmpl.c_str(), "rb");
      ::unlink(tmpl.c_str());  // the open file keeps the data until sent
      if (!f) return finish_export_error(500, "cannot read the exported file", version);
      std::fseek(f, 0, SEEK_END);
      const long size = std::ftell(f);
      std::fseek(f, 0, SEEK_SET);
      head("application/x-matlab-data", base + ".mat", static_cast<std::uint64_t>(size));
      std::vector<char> chunk(1 << 16);
      std::size_t n;
      while (ok && (n = std::fread(chunk.data(), 1, chunk.size(), f)) > 0) put(std::string_view(chunk.data(), n));
      std::fclose(f);
    } else if (job.format == "file") {
      // A text file beside the store (a CAN traffic log), possibly still growing: sent as it is read.
      FILE* f = std::fopen(job.file.c_str(), "rb");
      if (!f) return finish_export_error(404, "no CAN traffic log for run " + std::to_string(job.id), version);
      head(job.content_type, "", std::nullopt);
      std::vector<char> chunk(1 << 16);
      std::size_t n;
      while (ok && (n = std::fread(chunk.data(), 1, chunk.size(), f)) > 0) sink(std::string_view(chunk.data(), n));
      std::fclose(f);
      if (flush()) put("0\r\n\r\n");
    } else {
      const bool csv = job.format == "csv";
      head(csv ? "text/csv; charset=utf-8" : "application/json", base + (csv ? ".csv" : ".json"), std::nullopt);
      if (ok) {
        try {
          if (csv) db::export_csv(*sh_->store, job.id, job.range, sink);
          else db::export_json(*sh_->store, job.id, job.range, sink);
        } catch (const std::exception&) {
          ok = false;  // headers are out: the truncated chunked body tells the client
        }
      }
      if (ok && flush()) put("0\r\n\r\n");
    }
    pipe_finish(ok);
  }

  //! Export thread: queues `data`, waiting while the pipe is full. False once the export has
  //! failed (the client broke off or stalled).
  bool pipe_put(std::string_view data) {
    ExportPipe& p = *pipe_;
    std::unique_lock lk(p.m);
    // The write in flight ends within the stall timeout (the stream's expiry), which frees room
    // or fails the pipe; twice that is the second line of defence.
    const auto stall = std::chrono::seconds(2 * sh_->export_stall_s);
    if (!p.cv.wait_for(lk, stall, [&] { return p.failed || p.bytes < ExportPipe::kBytes; })) p.failed = true;
    if (p.failed) return false;
    p.bytes += data.size();
    p.q.emplace_back(data);
    kick(lk);
    return true;
  }

  void pipe_finish(bool ok) {
    std::unique_lock lk(pipe_->m);
    if (!ok) pipe_->failed = true;
    pipe_->done = true;
    kick(lk);
  }

  //! Starts the strand's write chain unless it runs. `lk` holds the pipe's mutex.
  void kick(std::unique_lock<std::mutex>& lk) {
    if (pipe_->writing) return;
    pipe_->writing = true;
    lk.unlock();
    net::post(stream_.get_executor(), [self = self()] { self->pipe_write(); });
  }

  //! Strand: writes the next queued piece; at the end of the export reads the next request.
  void pipe_write() {
    ExportPipe& p = *pipe_;
    std::unique_lock lk(p.m);
    if (p.failed) {
      p.q.clear();
      p.bytes = 0;
    }
    if (p.q.empty()) {
      p.writing = false;
      const bool done = p.done, failed = p.failed;
      lk.unlock();
      p.cv.notify_all();
      if (done) export_done(failed);
      return;
    }
    out_ = std::move(p.q.front());
    p.q.pop_front();
    lk.unlock();
    lowest().expires_after(std::chrono::seconds(sh_->export_stall_s));
    net::async_write(stream_, net::buffer(out_), [self = self()](beast::error_code ec, std::size_t) {
      {
        std::lock_guard g(self->pipe_->m);
        self->pipe_->bytes -= std::min(self->pipe_->bytes, self->out_.size());
        if (ec) self->pipe_->failed = true;
      }
      self->pipe_->cv.notify_all();
      self->pipe_write();
    });
  }

  void export_done(bool failed) {
    out_.clear();
    out_.shrink_to_fit();
    if (failed) {
      beast::error_code ignored;
      lowest().socket().shutdown(tcp::socket::shutdown_both, ignored);
      lowest().socket().close(ignored);
      return;
    }
    if (!export_keep_alive_) return do_close();
    do_read();
  }

  void finish_export_error(int status, std::string msg, unsigned version) {
    net::post(stream_.get_executor(), [self = self(), status, msg = std::move(msg), version] {
      self->send_json(status, error_body(msg, status == 404 ? "id" : "server"), version, self->export_keep_alive_);
    });
  }

  template <class Body>
  void send(bhttp::response<Body>&& msg) {
    auto sp = std::make_shared<bhttp::response<Body>>(std::move(msg));
    res_ = sp;
    const bool close = sp->need_eof();
    lowest().expires_after(std::chrono::seconds(sh_->read_timeout_s));
    bhttp::async_write(stream_, *sp, [self = self(), close](beast::error_code ec, std::size_t) {
      self->res_.reset();
      if (ec) return fail(ec, "write");
      if (close) return self->do_close();
      self->do_read();
    });
  }

  void do_close() {
    if constexpr (kTls) {
      // close_notify, then the peer's; bounded like any other operation.
      lowest().expires_after(std::chrono::seconds(5));
      stream_.async_shutdown([self = self()](beast::error_code) {
        beast::error_code ignored;
        self->lowest().socket().close(ignored);
      });
    } else {
      beast::error_code ec;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    }
  }

  Stream stream_;
  beast::flat_buffer buffer_;
  std::optional<bhttp::request_parser<bhttp::string_body>> parser_;
  std::shared_ptr<const ServerShared> sh_;
  std::shared_ptr<void> res_;
  std::shared_ptr<ExportPipe> pipe_;
  std::string out_;  // the export piece being written
  bool export_keep_alive_ = true;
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

std::shared_ptr<net::ssl::context> make_tls_context(const std::string& cert_file, const std::string& key_file) {
  namespace fs = std::filesystem;
  for (const auto& [flag, file] : {std::pair<std::string, std::string>{"--tls-cert", cert_file}, {"--tls-key", key_file}}) {
    std::error_code fec;
    if (!fs::is_regular_file(file, fec)) throw std::runtime_error(flag + " " + file + ": no such file");
  }
  namespace ssl = net::ssl;
  auto ctx = std::make_shared<ssl::context>(ssl::context::tls_server);
  // TLS 1.2 and newer only.
  ctx->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                   ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 | ssl::context::single_dh_use);
  // An encrypted key would make OpenSSL prompt on the terminal of a server: refuse it instead.
  ctx->set_password_callback([](std::size_t, ssl::context::password_purpose) { return std::string(); });
  beast::error_code ec;
  ctx->use_certificate_chain_file(cert_file, ec);
  if (ec) throw std::runtime_error("--tls-cert " + cert_file + " is not a PEM certificate (" + ec.message() + ")");
  ctx->use_private_key_file(key_file, ssl::context::pem, ec);
  if (ec && ec.message().find("mismatch") != std::string::npos)  // OpenSSL checks it on loading
    throw std::runtime_error("--tls-key " + key_file + " does not match the certificate " + cert_file);
  if (ec)
    throw std::runtime_error("--tls-key " + key_file + " is not an unencrypted PEM private key of that certificate (" +
                             ec.message() + ")");
  if (SSL_CTX_check_private_key(ctx->native_handle()) != 1)
    throw std::runtime_error("--tls-key " + key_file + " does not match the certificate " + cert_file);
  return ctx;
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
    if (shared_->tls) std::make_shared<HttpSession<boost::asio::ssl::stream<beast::tcp_stream>>>(std::move(socket), shared_)->run();
    else std::make_shared<HttpSession<beast::tcp_stream>>(std::move(socket), shared_)->run();
  }
  if (acceptor_.is_open()) do_accept();
}

}  // namespace matbench::http
