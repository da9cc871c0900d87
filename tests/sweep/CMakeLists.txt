# Sweep suite: spec validation, planning, plan/run-one/collect round trip with the history.
add_executable(sweep_tests sweep_test.cc)
target_link_libraries(sweep_tests PRIVATE matbench::sweep GTest::gtest_main matbench::warnings)
gtest_discover_tests(sweep_tests DISCOVERY_TIMEOUT 60)
# The executors through the real CLI: local, GNU parallel (skipped when not installed) and a real
# single-node Slurm started by the test (skipped with the reason when it cannot start).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME sweep_executors
         COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_sweep_executors.py
                 --matbench $<TARGET_FILE:matbench>)
set_tests_properties(sweep_executors PROPERTIES TIMEOUT ${TIMEOUT_300S} SKIP_RETURN_CODE 77)
# scripts/report --sweep: Pareto filter and the generated tables/plots.
add_test(NAME sweep_report
         COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_report_sweep.py
                 --matbench $<TARGET_FILE:matbench>)
set_tests_properties(sweep_report PROPERTIES TIMEOUT ${TIMEOUT_120S})
