# Slip controller, MAT strategies, estimators, filters: pure code, no I/O.
add_library(matbench_params INTERFACE)
target_link_libraries(matbench_params INTERFACE matbench::include matbench::warnings)
add_library(matbench::params ALIAS matbench_params)

add_library(matbench_control STATIC
  disturbance_observer.cc
  slip_controller.cc
  strategy_registry.cc
  strategies/constant.cc
  strategies/po.cc
  strategies/sg.cc
  strategies/flc.cc
  strategies/pso.cc
  strategies/es.cc
)
target_link_libraries(matbench_control PUBLIC matbench::params Eigen3::Eigen PRIVATE matbench::warnings)
add_library(matbench::control ALIAS matbench_control)

# FLC rule bases and slip-speed tables as JSON: separate so that matbench_control links only Eigen.
add_library(matbench_control_json STATIC strategies/flc_json.cc strategies/constant_json.cc)
target_link_libraries(matbench_control_json PUBLIC matbench::control nlohmann_json::nlohmann_json
                      PRIVATE matbench::warnings)
add_library(matbench::control_json ALIAS matbench_control_json)
