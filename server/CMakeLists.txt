# core/: the run (loop + sequence state machine), sequences, metrics, the simulated-rig adapter.
add_library(matbench_core STATIC
  core/sequence.cc
  core/metrics.cc
  core/run.cc
  core/sim_rig.cc
  core/compare.cc
  core/run_config.cc
  core/battery.cc
  core/criteria.cc
)
target_link_libraries(matbench_core PUBLIC matbench::control matbench::control_json matbench::plant nlohmann_json::nlohmann_json
                      PRIVATE matbench::warnings)
add_library(matbench::core ALIAS matbench_core)

find_package(Boost 1.81...<1.82 REQUIRED CONFIG COMPONENTS program_options)

# runtime/ (real-time loop runner) and http/ (Beast HTTP/WebSocket, REST) build the console server.
foreach(sub analysis runtime http sweep can)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${sub}/CMakeLists.txt)
    add_subdirectory(${sub})
  endif()
endforeach()

find_library(SOCKETCAN_LIBRARY socketcan REQUIRED)  # matbench can-status (libsocketcan-dev)
add_executable(matbench
  main.cc
  cli/cli.cc
  cli/options.cc
  cli/commands.cc
  cli/progress.cc
  cli/table.cc
  cli/user_cli.cc
  cli/analysis_cli.cc
  cli/sweep_cli.cc
  cli/can_cli.cc
  cli/strategies_cli.cc
  cli/prune_cli.cc
)
target_compile_definitions(matbench PRIVATE MATBENCH_VERSION="${PROJECT_VERSION}")
target_link_libraries(matbench PRIVATE matbench::core matbench::db matbench::analysis matbench::sweep Boost::program_options Threads::Threads matbench::warnings)
target_link_libraries(matbench PRIVATE matbench::can matbench::runtime ${SOCKETCAN_LIBRARY})
if(TARGET matbench_http)
  target_compile_definitions(matbench PRIVATE MATBENCH_HAVE_HTTP=1)
  target_link_libraries(matbench PRIVATE matbench::http)
endif()
