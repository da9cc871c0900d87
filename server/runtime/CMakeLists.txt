# runtime/: the control-loop runner of `matbench serve` (real-time and fast paces, timing
# histogram, bounded sample/event rings, publisher thread). No HTTP here.
add_library(matbench_runtime STATIC
  latency_histogram.cc
  realtime.cc
  runner.cc
)
target_link_libraries(matbench_runtime
  PUBLIC matbench::core matbench::db matbench::include nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE matbench::warnings)
add_library(matbench::runtime ALIAS matbench_runtime)
