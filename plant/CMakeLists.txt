# Simulated roller rig: motors, inertias, adhesion models, wetting, sensors. Pure code, no I/O.
add_library(matbench_plant STATIC
  adhesion.cc
  rig.cc
)
target_link_libraries(matbench_plant PUBLIC matbench::params Eigen3::Eigen PRIVATE matbench::warnings)
add_library(matbench::plant ALIAS matbench_plant)
