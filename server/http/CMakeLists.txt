# http/: `matbench serve`: Beast HTTP + WebSocket server, REST router, live hub, static files,
# OpenAPI document. The REST router (api.cc) and the hub (hub.cc) do not include Beast, so that
# most edits recompile fast.
find_package(Boost 1.81 REQUIRED)
find_package(OpenSSL REQUIRED)  # HTTPS/WSS (serve --tls-cert/--tls-key), Beast's ssl_stream

# The OpenAPI document is embedded at build time (re-run when openapi.json changes).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json MATBENCH_OPENAPI_JSON)
configure_file(openapi_data.cc.in ${CMAKE_CURRENT_BINARY_DIR}/openapi_data.cc @ONLY)

# The REST layer (router, access control, live hub, OpenAPI): no Beast, no sockets. The fuzz
# harnesses link only this, so the fuzz build never compiles the Beast sessions.
add_library(matbench_rest STATIC
  access.cc
  api.cc
  api_analysis.cc
  api_sweeps.cc
  hub.cc
  util.cc
  ${CMAKE_CURRENT_BINARY_DIR}/openapi_data.cc
)
target_link_libraries(matbench_rest
  PUBLIC matbench::runtime matbench::can matbench::core matbench::db matbench::analysis matbench::include Boost::headers
         nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE matbench::warnings)
add_library(matbench::rest ALIAS matbench_rest)

# The server: Beast HTTP/WebSocket sessions (plain and TLS), static files, `matbench serve`.
add_library(matbench_http STATIC
  http_server.cc
  serve.cc
  ws_session.cc
)
target_compile_definitions(matbench_http PRIVATE BOOST_ASIO_NO_DEPRECATED)
# Only serve.cc needs the checkout's web/ folder: a define on the one file keeps every other
# object the same in every checkout (ccache shares them between worktrees).
set_source_files_properties(serve.cc PROPERTIES COMPILE_DEFINITIONS MATBENCH_DEFAULT_WEB_DIR="${PROJECT_SOURCE_DIR}/web")
target_link_libraries(matbench_http
  PUBLIC matbench::rest OpenSSL::SSL OpenSSL::Crypto
  PRIVATE matbench::warnings)
add_library(matbench::http ALIAS matbench_http)
