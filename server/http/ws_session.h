#pragma once
// One WebSocket client of /api/v1/live (after the upgrade), on its own strand. Its outgoing
// queue is bounded: samples messages beyond HubOptions::max_queued_samples replace the oldest
// queued one (the lost samples are counted and reported in the next "dropped"); events are
// never dropped, and a client whose queued events exceed max_queued_events is disconnected.
#include <boost/asio/ssl/stream.hpp>

#include <memory>

#include "server/http/beast_fwd.h"
#include "server/http/hub.h"

namespace matbench::http {

//! Takes over the socket, completes the handshake for `req`, sends the hello, joins the hub.
//! `run` is the hello's "run" value (the active run or null); `format` how its samples messages
//! go (the upgrade's ?format=json|binary, hub.h).
void start_ws_session(tcp::socket&& socket, Request req, std::shared_ptr<LiveHub> hub,
                      nlohmann::json run, LiveFormat format = LiveFormat::json);
//! The same over TLS (WSS): takes over the HTTPS connection's stream.
void start_ws_session(boost::asio::ssl::stream<beast::tcp_stream>&& stream, Request req, std::shared_ptr<LiveHub> hub,
                      nlohmann::json run, LiveFormat format = LiveFormat::json);

}  // namespace matbench::http
