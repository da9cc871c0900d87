add_executable(runtime_tests runtime_test.cc)
target_link_libraries(runtime_tests PRIVATE matbench::runtime GTest::gtest_main matbench::warnings)
gtest_discover_tests(runtime_tests)
