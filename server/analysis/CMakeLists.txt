# analysis/: what is computed from a recorded run after it ended: adhesion-curve identification.
# Ceres Solver (Debian libceres-dev) for the robust bounded least squares: see docs/analysis.md.
find_package(Ceres REQUIRED)

add_library(matbench_analysis STATIC
  identify.cc
  run_identify.cc
  test_record.cc
  report.cc
  replay.cc
)
target_link_libraries(matbench_analysis PUBLIC matbench::plant matbench::core matbench::db matbench::include
                      PRIVATE Ceres::ceres Eigen3::Eigen matbench::warnings)
add_library(matbench::analysis ALIAS matbench_analysis)
