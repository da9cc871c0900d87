add_executable(core_tests
  slip_controller_test.cc
  sequence_test.cc
  metrics_test.cc
  run_test.cc
  constant_slip_e2e_test.cc
  mat_e2e_test.cc
  integration_accuracy_test.cc
)
target_link_libraries(core_tests PRIVATE matbench::core GTest::gtest_main matbench::warnings)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60)
# Own executable: it replaces the global operator new to count allocations in the period.
add_executable(core_no_alloc_tests no_alloc_period_test.cc)
target_link_libraries(core_no_alloc_tests PRIVATE matbench::core GTest::gtest_main matbench::warnings)
gtest_discover_tests(core_no_alloc_tests DISCOVERY_TIMEOUT 60)
