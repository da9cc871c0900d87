# Unit tests of the MAT strategies (control/strategies/), hand-derived values and seeded NaN checks.
add_executable(strategies_tests
  best_point_test.cc
  runaway_ceiling_test.cc
  flc_test.cc
  constant_test.cc
  pso_test.cc
  sg_test.cc
  po_test.cc
  es_test.cc
  config_test.cc
  random_inputs_test.cc
)
target_link_libraries(strategies_tests PRIVATE matbench::control matbench::control_json GTest::gtest_main
                      matbench::warnings)
target_compile_definitions(strategies_tests PRIVATE
  MATBENCH_FLC_DEFAULT_JSON="${CMAKE_CURRENT_SOURCE_DIR}/../../control/strategies/flc_default.json")
gtest_discover_tests(strategies_tests)
