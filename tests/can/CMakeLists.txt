add_executable(can_tests
  transport_test.cc
  canopen_test.cc
  can_rig_test.cc
  eds_test.cc
  link_watch_test.cc
)
target_link_libraries(can_tests PRIVATE matbench::can GTest::gtest_main matbench::warnings)
gtest_discover_tests(can_tests DISCOVERY_TIMEOUT 60)

# Across processes: `matbench emulate` + `matbench serve --rig can:unix:PATH` / `run --rig can:`.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(MATBENCH_CAN_LINK_TESTS
  Link.test_emulate_and_serve_complete_a_run_started_over_rest_and_status_shows_the_link
  Link.test_killing_the_emulator_mid_run_faults_the_run_within_the_configured_periods_with_samples_kept
  Link.test_each_injected_fault_faults_the_run_naming_node_and_reason
  Link.test_the_live_stream_carries_a_link_event_when_a_node_or_the_bus_changes
  Link.test_headless_run_on_the_can_rig_completes_and_the_traffic_log_parses_with_log2asc
  Link.test_bad_can_options_exit_non_zero_naming_the_problem
  Link.test_a_saved_mapping_given_to_emulate_is_refused_by_check_naming_the_entry_and_repaired_by_write
)
foreach(t ${MATBENCH_CAN_LINK_TESTS})
  add_test(NAME can.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_can_link.py
                   --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(can.${t} PROPERTIES TIMEOUT ${TIMEOUT_120S} LABELS can RUN_SERIAL TRUE)  # realtime across processes: alone
endforeach()
