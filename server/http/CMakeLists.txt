# http/: `matbench serve`: Beast HTTP + WebSocket server, REST router, live hub, static files,
# OpenAPI document. The REST router (api.cc) and the hub (hub.cc) do not include Beast, so that
# most edits recompile fast.
find_package(Boost 1.81 REQUIRED)
find_package(OpenSSL REQUIRED)  # HTTPS/WSS (serve --tls-cert/--tls-key), Beast's ssl_stream

# The OpenAPI document is embedded at build time (re-run when openapi.json changes).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json MATBENCH_OPENAPI_JSON)
configure_file(openapi_data.cc.in ${CMAKE_CURRENT_BINARY_DIR}/openapi_data.cc @ONLY)

add_library(matbench_http STATIC
  access.cc
  api.cc
  api_analysis.cc
  api_sweeps.cc
  hub.cc
  http_server.cc
  serve.cc
  util.cc
  ws_session.cc
  ${CMAKE_CURRENT_BINARY_DIR}/openapi_data.cc
)
target_compile_definitions(matbench_http PRIVATE
  MATBENCH_DEFAULT_WEB_DIR="${PROJECT_SOURCE_DIR}/web"
  BOOST_ASIO_NO_DEPRECATED)
target_link_libraries(matbench_http
  PUBLIC matbench::runtime matbench::can matbench::core matbench::db matbench::analysis matbench::include Boost::headers
         nlohmann_json::nlohmann_json Threads::Threads OpenSSL::SSL OpenSSL::Crypto
  PRIVATE matbench::warnings)
add_library(matbench::http ALIAS matbench_http)
