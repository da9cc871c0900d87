#include "server/http/serve.h"

#include <sys/resource.h>

#include "db/auth_store.h"

#include <algorithm>
#include <cmath>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>

#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <thread>

#include "db/run_store.h"
#include "server/core/run.h"
#include "server/can/can_service.h"
#include "server/can/link_watch.h"
#include "server/core/sim_rig.h"
#include "server/http/api.h"
#include "server/http/http_server.h"
#include "server/http/hub.h"
#include "server/runtime/runner.h"

#ifndef MATBENCH_DEFAULT_WEB_DIR
#define MATBENCH_DEFAULT_WEB_DIR "web"
#endif

namespace matbench::http {

extern const char* const kOpenApiJson;  // openapi_data.cc, generated from openapi.json

namespace {

constexpr const char* kVersion = "0.1.0";

constexpr const char* kUsage =
    "usage: matbench serve [--bind ADDR] [--port N] [--db FILE] [--rig sim|can:IFACE|can:unix:PATH]\n"
    "                      [--rig-config FILE] [--web DIR] [--tls-cert FILE --tls-key FILE] [--help]\n"
    "  --bind ADDR  address to listen on (default 127.0.0.1; 0.0.0.0 exposes the rig to the network)\n"
    "  --port N     TCP port, 0 picks a free one (default 8080)\n"
    "  --db FILE    SQLite run store, created with its directory (default var/matbench.db)\n"
    "  --rig KIND   rig behind the control loop: sim (default) or the CAN drive links,\n"
    "               can:IFACE (SocketCAN) | can:unix:PATH (local bus of 'matbench emulate'); realtime pace only\n"
    "  --rig-config FILE  CAN rig configuration JSON (node ids, scaling, timeouts; default: the bench)\n"
    "  --web DIR    static files of the web UI (default: the source tree's web/)\n"
    "  --auth on|off  users, roles and tokens (matbench user|token ...); default: off when bound to\n"
    "               loopback, on otherwise. off is refused on any other address; on needs a user.\n"
    "  --session-idle-min M  a browser session ends after M minutes unused (default 30)\n"
    "  --tls-cert FILE  PEM certificate (chain) of the console: the port then speaks HTTPS and WSS only,\n"
    "               and session cookies are Secure (default: plain HTTP)\n"
    "  --tls-key FILE   its PEM private key (unencrypted); both or neither\n"
    "Limits (quotas; a request over one is refused naming the limit):\n"
    "  --max-run-s S        longest sequence a REST run may have [s] (default 3600)\n"
    "  --max-compare-s S    strategies x seeds x duration of one comparison [s] (default 20000)\n"
    "  --max-comparisons N  comparisons queued or running at once (default 2)\n"
    "  --max-identify N     identifications (curve fits, up to 18 s each) queued or running at once (default 2)\n"
    "  --max-reports N      HTML run reports (GET /runs/{id}/report) built at once (default 2)\n"
    "  --max-db-mb MB       the run store may not grow past this [MB] (default 20000)\n"
    "  --max-connections N  HTTP/WebSocket connections; past it only E-STOP and /health are served (default 256)\n"
    "  --min-free-mb MB     disk space a run must leave free beyond its estimated size [MB] (default 64)\n"
    "  --ws-stall-s S       a live client that takes nothing this long is disconnected [s] (default 10)\n"
    "Real-time loop (realtime pace):\n"
    "  --spin-us US         wake this early before each deadline and spin to it [us] (default 200, 0 off, max 500)\n"
    "  --no-pin             do not pin the loop to the last CPU (default: pinned, every other thread off it)\n"
    "  --allowed-host NAME  a Host name the console is reached by, besides localhost, 127.0.0.1, ::1 and\n"
    "                       the --bind address (repeatable; DNS-rebinding defence)\n"
    "Prints \"listening on http://ADDR:PORT\" (https:// under TLS) when ready; SIGINT/SIGTERM stop it cleanly.\n";

struct Options {
  std::string bind = "127.0.0.1";
  int port = 8080;
  std::string db = "var/matbench.db";
  std::string rig = "sim";
  std::string rig_config;
  std::optional<std::string> web;
  Quotas quotas;
  int max_connections = 256;
  int ws_stall_s = 10;
  std::vector<std::string> allowed_hosts;
  std::optional<bool> auth;
  int session_idle_min = 30;
  std::string tls_cert, tls_key;
  runtime::RealtimeConfig realtime;
};

//! A number option within [lo, hi], or an error naming it.
std::optional<double> number_arg(const std::string& name, const std::string& v, double lo, double hi,
                                 std::string& err) {
  try {
    std::size_t n = 0;
    const double x = std::stod(v, &n);
    if (n == v.size() && std::isfinite(x) && x >= lo && x <= hi) return x;
  } catch (const std::exception&) {
  }
  err = name + " " + v + " is not a number in [" + format_number(lo) + ", " + format_number(hi) + "]";
  return std::nullopt;
}

int bad_args(const std::string& msg) {
  std::cerr << "matbench serve: " << msg << "\n" << kUsage;
  return 2;
}

}  // namespace

int serve(int argc, char** argv);
int serve(int argc, char** argv) {
  Options o;
  int i = 1;
  if (i < argc && std::string(argv[i]) == "serve") ++i;
  for (; i < argc; ++i) {
    std::string a = argv[i];
    std::optional<std::string> inline_val;
    if (a.rfind("--", 0) == 0) {
      const std::size_t eq = a.find('=');
      if (eq != std::string::npos) {
        inline_val = a.substr(eq + 1);
        a = a.substr(0, eq);
      }
    }
    if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      return 0;
    }
    const auto value = [&]() -> std::optional<std::string> {
      if (inline_val) return inline_val;
      if (i + 1 < argc) return std::string(argv[++i]);
      return std::nullopt;
    };
    if (a == "--tls-cert" || a == "--tls-key") {
      auto v = value();
      if (!v || v->empty()) return bad_args(a + " needs a file");
      (a == "--tls-cert" ? o.tls_cert : o.tls_key) = *v;
    } else if (a == "--bind" || a == "--port" || a == "--db" || a == "--rig" || a == "--rig-config" || a == "--web") {
      auto v = value();
      if (!v || v->empty()) return bad_args(a + " needs a value");
      if (a == "--bind") {
        boost::system::error_code ec;
        net::ip::make_address(*v, ec);
        if (ec) return bad_args("--bind " + *v + " is not an IP address");
        o.bind = *v;
      } else if (a == "--port") {
        try {
          std::size_t n = 0;
          const long p = std::stol(*v, &n);
          if (n != v->size() || p < 0 || p > 65535) throw std::out_of_range("port");
          o.port = static_cast<int>(p);
        } catch (const std::exception&) {
          return bad_args("--port " + *v + " is not a port number in [0, 65535]");
        }
      } else if (a == "--db") {
        o.db = *v;
      } else if (a == "--rig") {
        if (*v != "sim" && v->rfind("can:", 0) != 0)
          return bad_args("--rig " + *v + " is not supported (this build has: sim, can:IFACE, can:unix:PATH)");
        o.rig = *v;
      } else if (a == "--rig-config") {
        o.rig_config = *v;
      } else {
        if (!std::filesystem::is_directory(*v)) return bad_args("--web " + *v + " is not a directory");
        o.web = *v;
      }
    } else if (a == "--auth") {
      auto v = value();
      if (!v || (*v != "on" && *v != "off")) return bad_args("--auth must be on or off");
      o.auth = *v == "on";
    } else if (a == "--session-idle-min") {
      auto v = value();
      std::string err;
      auto x = v ? number_arg(a, *v, 1, 10080, err) : std::nullopt;
      if (!x) return bad_args(v ? err : a + " needs a value");
      o.session_idle_min = static_cast<int>(*x);
    } else if (a == "--spin-us") {
      auto v = value();
      std::string err;
      auto x = v ? number_arg(a, *v, runtime::kSpinUsSpec.min, runtime::kSpinUsSpec.max, err) : std::nullopt;
      if (!x) return bad_args(v ? err : a + " needs a value");
      o.realtime.spin_us = *x;
    } else if (a == "--no-pin") {
      o.realtime.pin_cpu = false;
    } else if (a == "--allowed-host") {
      auto v = value();
      if (!v || v->empty()) return bad_args(a + " needs a value");
      std::string h = *v;
      for (auto& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      o.allowed_hosts.push_back(h);
    } else if (a == "--max-run-s" || a == "--max-compare-s" || a == "--max-comparisons" || a == "--max-identify" || a == "--max-reports" || a == "--max-db-mb" ||
               a == "--max-connections" || a == "--min-free-mb" || a == "--ws-stall-s") {
      auto v = value();
      if (!v || v->empty()) return bad_args(a + " needs a value");
      std::string err;
      std::optional<double> x;
      if (a == "--max-run-s") x = number_arg(a, *v, 1, 1e6, err), o.quotas.max_run_s = x.value_or(0);
      else if (a == "--max-compare-s") x = number_arg(a, *v, 1, 1e8, err), o.quotas.max_compare_s = x.value_or(0);
      else if (a == "--max-comparisons") x = number_arg(a, *v, 1, 64, err), o.quotas.max_comparisons = static_cast<int>(x.value_or(0));
      else if (a == "--max-identify") x = number_arg(a, *v, 1, 64, err), o.quotas.max_identify = static_cast<int>(x.value_or(0));
      else if (a == "--max-reports") x = number_arg(a, *v, 1, 64, err), o.quotas.max_reports = static_cast<int>(x.value_or(0));
      else if (a == "--max-db-mb") x = number_arg(a, *v, 1, 1e9, err), o.quotas.max_db_mb = x.value_or(0);
      else if (a == "--min-free-mb") x = number_arg(a, *v, 0, 1e6, err), o.quotas.free_margin_mb = x.value_or(0);
      else if (a == "--ws-stall-s") x = number_arg(a, *v, 1, 3600, err), o.ws_stall_s = static_cast<int>(x.value_or(0));
      else x = number_arg(a, *v, 8, 100000, err), o.max_connections = static_cast<int>(x.value_or(0));
      if (!x) return bad_args(err);
    } else {
      return bad_args("unknown option '" + std::string(argv[i]) + "'");
    }
  }

  if (o.tls_cert.empty() != o.tls_key.empty())
    return bad_args(o.tls_cert.empty() ? "--tls-key needs --tls-cert" : "--tls-cert needs --tls-key");
  // TLS first: a bad certificate or key is reported before anything is opened.
  std::shared_ptr<net::ssl::context> tls;
  if (!o.tls_cert.empty()) {
    try {
      tls = make_tls_context(o.tls_cert, o.tls_key);
    } catch (const std::exception& e) {
      std::cerr << "matbench serve: " << e.what() << "\n";
      return 2;
    }
  }

  namespace fs = std::filesystem;
  std::string web_root;
  {
    std::error_code ec;
    const std::string w = o.web ? *o.web : std::string(MATBENCH_DEFAULT_WEB_DIR);
    if (fs::is_directory(w, ec)) web_root = fs::canonical(w, ec).string();
  }

  if (o.db != ":memory:") {
    std::error_code ec;
    const fs::path parent = fs::path(o.db).parent_path();
    if (!parent.empty()) fs::create_directories(parent, ec);
    if (ec) {
      std::cerr << "matbench serve: cannot create " << parent << ": " << ec.message() << "\n";
      return 1;
    }
  }
  std::unique_ptr<db::RunStore> store;
  try {
    store = std::make_unique<db::RunStore>(o.db);
  } catch (const std::exception& e) {
    std::cerr << "matbench serve: cannot open the run store " << o.db << ": " << e.what() << "\n";
    return 1;
  }
  // Authentication: off only where nobody but this machine can connect.
  const bool loopback_bind = net::ip::make_address(o.bind).is_loopback();
  const bool auth_on = o.auth.value_or(!loopback_bind);
  if (!auth_on && !loopback_bind) {
    std::cerr << "matbench serve: --auth off is allowed only when bound to loopback (--bind " << o.bind
              << " exposes the rig to the network)\n";
    return 2;
  }
  std::unique_ptr<db::AuthStore> auth;
  if (auth_on) {
    try {
      auth = std::make_unique<db::AuthStore>(o.db);
    } catch (const std::exception& e) {
      std::cerr << "matbench serve: cannot open the user store " << o.db << ": " << e.what() << "\n";
      return 1;
    }
    if (auth->user_count() == 0 && auth->tokens().empty()) {
      std::cerr << "matbench serve: authentication is on but there is no user: add one with\n"
                   "  matbench user add NAME --role admin --db "
                << o.db << "\n";
      return 2;
    }
  }
  for (auto id : store->recovered())
    std::cerr << "matbench serve: run " << id << " was interrupted (marked interrupted)\n";

  std::shared_ptr<can::CanRigService> can_rig;
  if (o.rig != "sim") {
    try {
      can_rig = std::make_shared<can::CanRigService>(o.rig, o.rig_config);
    } catch (const std::exception& e) {
      std::cerr << "matbench serve: --rig " << o.rig << ": " << e.what() << "\n";
      return 1;
    }
  }
  runtime::RunnerOptions ropts;
  ropts.realtime = o.realtime;
  ropts.rig_kind = can_rig ? "can" : o.rig;
  if (can_rig) {
    ropts.link_status = [can_rig] { return can_rig->link_status(); };
    ropts.prepare_run = [can_rig](core::RunConfig& cfg, std::int64_t id) { can_rig->prepare(cfg, id); };
    // Each run's CAN traffic beside the run store (GET /runs/{id}/can.log).
    const fs::path logs = o.db == ":memory:" ? fs::temp_directory_path() / ("matbench-can-" + std::to_string(::getpid()))
                                             : fs::path(o.db).parent_path() / "can-logs";
    can_rig->set_log_dir(logs.string());
  } else {
    ropts.link_status = [] { return can::sim_link_status(); };
  }
  runtime::Runner runner(
      *store,
      [can_rig](const plant::RigConfig& cfg, std::uint64_t seed) -> std::unique_ptr<core::Rig> {
        if (can_rig) return can_rig->make();
        return std::make_unique<core::SimRig>(cfg, seed);
      },
      ropts);
  HubOptions hub_opts;
  hub_opts.stall_timeout_s = o.ws_stall_s;
  auto hub = std::make_shared<LiveHub>(hub_opts, kVersion);
  runner.set_listener(hub.get());
  // The live `link` event: the CAN link's state, published when it changes.
  std::optional<can::LinkWatch> link_watch;
  if (can_rig)
    link_watch.emplace([can_rig] { return can_rig->link_status(); },
                       [hub](const nlohmann::json& ev) { hub->publish_event(ev); });

  ApiContext ctx;
  ctx.store = store.get();
  ctx.runner = &runner;
  ctx.version = kVersion;
  ctx.openapi = kOpenApiJson;
  ctx.live_status = [hub] { return hub->status(); };
  if (can_rig) ctx.can_log_file = [can_rig](std::int64_t id) { return can_rig->traffic_log_file(id); };
  // Everything is validated before anything moves: a throwaway Run on a throwaway rig.
  ctx.db_path = o.db;
  ctx.auth = auth.get();
  ctx.session_idle_s = o.session_idle_min * 60;
  ctx.secure_cookies = tls != nullptr;
  ctx.publish = [hub](const nlohmann::json& ev) { hub->publish_event(ev); };
  ctx.quotas = o.quotas;
  ctx.probe = [can_rig](const core::RunConfig& cfg) {
    if (can_rig) return can_rig->probe(cfg);
    core::SimRig rig(cfg.rig, cfg.seed);
    core::Run run(cfg, rig, /*validate_only=*/true);
  };
  Api api(std::move(ctx));

  net::thread_pool workers(2);  // comparisons
  net::thread_pool exports(4);  // sample exports: each bounded by its stall timeout
  net::io_context ioc(2);
  auto shared = std::make_shared<ServerShared>();
  shared->api = &api;
  shared->hub = hub;
  shared->store = store.get();
  shared->runner = &runner;
  shared->workers = &workers;
  shared->exports = &exports;
  {
    // The cap stays well inside the descriptor limit, so that the server never runs out of
    // descriptors (the store, the log, the E-STOP connections) however many clients come.
    rlimit rl{};
    int cap = o.max_connections;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) {
      const int room = static_cast<int>(rl.rlim_cur) - 48;
      cap = std::max(4, std::min(cap, room * 3 / 4));
      shared->max_over_cap = std::max(2, std::min(32, room / 4));
    }
    shared->max_connections = cap;
  }
  for (const auto& h : o.allowed_hosts) shared->allowed_hosts.push_back(h);
  if (o.bind != "0.0.0.0" && o.bind != "::") shared->allowed_hosts.push_back(o.bind);
  shared->web_root = web_root;
  shared->tls = tls;

  std::shared_ptr<Listener> listener;
  try {
    const tcp::endpoint ep(net::ip::make_address(o.bind), static_cast<unsigned short>(o.port));
    listener = std::make_shared<Listener>(ioc, ep, shared);
  } catch (const std::exception& e) {
    std::cerr << "matbench serve: cannot listen on " << o.bind << ":" << o.port << ": " << e.what() << "\n";
    return 1;
  }
  // Signals first, so that none can end the process between the runner's start and here.
  net::signal_set signals(ioc, SIGINT, SIGTERM);
  net::steady_timer grace(ioc);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (ec) return;
    runner.begin_shutdown();  // the rig goes safe now, not after the 300 ms grace for the clients
    listener->stop();
    hub->close_all();
    // Let the WebSocket close frames and in-flight responses go out, then stop.
    grace.expires_after(std::chrono::milliseconds(300));
    grace.async_wait([&](const boost::system::error_code&) { ioc.stop(); });
  });
  runner.start();
  listener->run();
  const std::string host = o.bind.find(':') != std::string::npos ? "[" + o.bind + "]" : o.bind;
  std::cout << "listening on " << (tls ? "https://" : "http://") << host << ":" << listener->port() << std::endl;

  std::thread second([&] { ioc.run(); });
  ioc.run();
  second.join();
  runner.shutdown();
  workers.stop();
  exports.stop();
  workers.join();
  exports.join();
  std::cerr << "matbench serve: stopped\n";
  return 0;
}

}  // namespace matbench::http

namespace matbench {
int serve_main(int argc, char** argv) { return http::serve(argc, argv); }
}  // namespace matbench
