add_executable(analysis_tests
  identify_test.cc
  identify_e2e_test.cc
)
target_link_libraries(analysis_tests PRIVATE matbench::analysis GTest::gtest_main matbench::warnings)
gtest_discover_tests(analysis_tests DISCOVERY_TIMEOUT 60)
