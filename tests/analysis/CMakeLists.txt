add_executable(analysis_tests
  identify_test.cc
  identify_e2e_test.cc
  fit_points_test.cc
  criteria_test.cc
  replay_test.cc
)
target_link_libraries(analysis_tests PRIVATE matbench::analysis GTest::gtest_main matbench::warnings)
gtest_discover_tests(analysis_tests DISCOVERY_TIMEOUT 60)

# `matbench identify` and the REST endpoints of issue 12, through the real binary.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(MATBENCH_ANALYSIS_E2E
  Identify.test_flc_dry_wet_run_identified_within_0_01_mu_and_0_03_m_per_s_and_stored
  Identify.test_one_phase_as_one_object_and_the_text_form
  Identify.test_a_csv_is_identified_by_phase_index
  Identify.test_replay_on_the_identified_curves_reproduces_steady_mu_within_0_01
  Identify.test_bad_input_gives_a_message_and_a_non_zero_exit
  Verdict.test_passing_and_failing_criteria_in_run_json_the_store_and_the_exit_code
  Api.test_verdicts_record_history_filters_and_notes_edit_over_rest
  Api.test_identify_endpoint_fits_stores_and_get_run_returns_it
  Api.test_identify_errors_name_the_field
  Api.test_html_report_opens_offline_in_chromium_without_errors_and_its_metrics_equal_get_run
)
foreach(t ${MATBENCH_ANALYSIS_E2E})
  add_test(NAME analysis.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_analysis.py
                   --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(analysis.${t} PROPERTIES TIMEOUT ${TIMEOUT_300S} LABELS analysis)
endforeach()
