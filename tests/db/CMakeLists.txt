add_executable(db_tests
  run_store_test.cc
  recorder_test.cc
  export_test.cc
  buckets_test.cc
  record_store_test.cc
)
target_link_libraries(db_tests PRIVATE matbench::db GTest::gtest_main PkgConfig::MATIO
                      matbench::warnings)
gtest_discover_tests(db_tests)
