# sweep/: `matbench sweep` spec, plan, job runner, results and collect (the executors that hand
# jobs to threads, GNU parallel or Slurm live in server/cli/sweep_cli.cc).
add_library(matbench_sweep STATIC sweep.cc)
target_link_libraries(matbench_sweep PUBLIC matbench::core matbench::db nlohmann_json::nlohmann_json
                      PRIVATE matbench::warnings)
add_library(matbench::sweep ALIAS matbench_sweep)
