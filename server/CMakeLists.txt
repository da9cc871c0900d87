# core/: the run (loop + sequence state machine), sequences, metrics, the simulated-rig adapter.
add_library(matbench_core STATIC
  core/sequence.cc
  core/metrics.cc
  core/run.cc
  core/sim_rig.cc
)
target_link_libraries(matbench_core PUBLIC matbench::control matbench::plant nlohmann_json::nlohmann_json
                      PRIVATE matbench::warnings)
add_library(matbench::core ALIAS matbench_core)

add_executable(matbench
  main.cc
  cli/cli.cc
)
target_link_libraries(matbench PRIVATE matbench::core Threads::Threads matbench::warnings)
