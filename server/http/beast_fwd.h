#pragma once
// The Beast/Asio types the HTTP layer shares.
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

namespace matbench::http {
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
namespace net = boost::asio;
using tcp = boost::asio::ip::tcp;
using Request = bhttp::request<bhttp::string_body>;
}  // namespace matbench::http
