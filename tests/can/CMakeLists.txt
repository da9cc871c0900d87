add_executable(can_tests
  transport_test.cc
  canopen_test.cc
  can_rig_test.cc
)
target_link_libraries(can_tests PRIVATE matbench::can GTest::gtest_main matbench::warnings)
gtest_discover_tests(can_tests DISCOVERY_TIMEOUT 60)
