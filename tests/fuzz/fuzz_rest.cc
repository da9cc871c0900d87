// The REST handler from raw request bytes: Beast's request parser (with the server's limits),
// then Api::handle exactly as the HTTP session calls it, on an in-memory store and a runner
// whose loop is not started (a POST /runs that passes validation is claimed and queued).
// Deferred work (comparisons, identifications, reports) and exports are not executed.
// State carries over between inputs, as in a server, until a run was accepted or the rig got
// interlocked: then the next input meets a fresh world. Without a loop thread nothing would
// ever end that run or apply that e-stop, so every later start would be refused and every
// reset would wait its full second for the loop (the harness ran at 7-17 inputs/s so).
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>

#include <memory>

#include "db/run_store.h"
#include "server/core/sim_rig.h"
#include "server/http/api.h"

namespace {
namespace bhttp = boost::beast::http;
using namespace matbench;

struct World {
  db::RunStore store{":memory:"};
  runtime::Runner runner{store, [](const plant::RigConfig& c, std::uint64_t seed) -> std::unique_ptr<core::Rig> {
                           return std::make_unique<core::SimRig>(c, seed);
                         }};
  http::Api api{[this] {
    http::ApiContext ctx;
    ctx.store = &store;
    ctx.runner = &runner;
    ctx.openapi = "{}";
    ctx.probe = [](const core::RunConfig& cfg) {
      core::SimRig rig(cfg.rig, cfg.seed);
      core::Run run(cfg, rig, true);
    };
    return ctx;
  }()};
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static World* w = nullptr;
  static int inputs = 0;
  const auto fresh = [] {
    delete w;
    w = new World;
  };
  if (!w || ++inputs % 10000 == 0) fresh();  // now and then, so that stored state stays small
  bhttp::request_parser<bhttp::string_body> parser;
  parser.body_limit(1 << 20);
  parser.header_limit(16 * 1024);
  parser.eager(true);
  boost::beast::error_code ec;
  parser.put(boost::asio::buffer(data, size), ec);
  if (!ec && !parser.is_done()) parser.put_eof(ec);
  if (ec || !parser.is_done()) return 0;
  const auto& req = parser.get();
  http::ApiRequest ar;
  const auto m = req.method_string();
  ar.method = std::string_view(m.data(), m.size());
  ar.target = std::string_view(req.target().data(), req.target().size());
  ar.body = req.body();
  if (!http::Api::is_api_path(ar.target.substr(0, ar.target.find('?')))) return 0;
  http::ApiResponse r = w->api.handle(ar);
  if (r.status < 100 || r.status > 599) __builtin_trap();
  if ((ar.method == "POST" && r.status == 201 && ar.target.starts_with("/api/v1/runs")) || w->runner.interlock().latched)
    fresh();
  return 0;
}
