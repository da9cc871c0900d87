# Plant suite: adhesion models and the simulated rig (hand-derived values, stated tolerances).
add_executable(plant_tests
  adhesion_test.cc
  rig_test.cc
  drivetrain_test.cc
  no_alloc_test.cc
)
target_link_libraries(plant_tests PRIVATE matbench::plant GTest::gtest_main matbench::warnings)
gtest_discover_tests(plant_tests)
