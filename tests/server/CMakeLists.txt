# Integration tests of `matbench serve`: they start the real binary on a free port with a
# temporary database and drive it over real HTTP and WebSocket (Python 3 stdlib client), and
# re-read .mat exports with matio (mat_check). One CTest entry per test case, each bounded.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MATIO_CHECK REQUIRED IMPORTED_TARGET matio)

add_executable(mat_check mat_check.cc)
target_link_libraries(mat_check PRIVATE PkgConfig::MATIO_CHECK matbench::warnings)

set(MATBENCH_SERVER_TESTS
  ServeArgs.test_unknown_option_and_bad_values_exit_non_zero_with_a_message
  Api.test_health_status_strategies_sequences_and_openapi_describe_every_path
  Api.test_fast_paper_dry_wet_run_completes_with_the_metrics_of_matbench_run
  Api.test_history_is_newest_first_with_filters_pagination_and_total
  Api.test_exports_in_csv_json_and_mat_read_back
  Api.test_every_4xx_names_the_field
  Api.test_second_run_while_one_holds_the_rig_is_409_and_delete_rules
  Api.test_websocket_client_gets_hello_samples_and_run_end_completed
  Api.test_a_slow_websocket_client_loses_samples_and_is_told_but_gets_every_event
  Api.test_abort_ramps_the_torque_down_then_ends_aborted
  Api.test_estop_cuts_torque_within_one_period_and_is_idempotent_without_a_run
  Api.test_comparison_is_stored_and_equals_matbench_compare
  Api.test_comparisons_of_labelled_parameter_sets_and_of_stored_runs_list_and_delete
  Api.test_presets_are_listed_taken_by_runs_and_comparisons_and_bad_ones_name_the_field
  Api.test_origin_rejected_with_403_unless_it_is_the_consoles_own
  Api.test_cross_site_requests_cannot_start_abort_or_delete_runs
  Api.test_path_escape_is_rejected_raw_and_encoded
  Crash.test_kill9_during_realtime_run_then_restart_marks_it_interrupted_with_samples
)
foreach(t ${MATBENCH_SERVER_TESTS})
  add_test(NAME server.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_server.py
                   --matbench $<TARGET_FILE:matbench> --mat-check $<TARGET_FILE:mat_check> ${t})
  set_tests_properties(server.${t} PROPERTIES TIMEOUT ${TIMEOUT_90S} LABELS server)
endforeach()

# Regressions of the reliability/security audit (issue 9): one CTest entry per finding.
set(MATBENCH_SAFETY_TESTS
  test_deeply_nested_bodies_are_refused_and_a_running_run_keeps_its_controller
  test_estop_latches_an_interlock_that_only_reset_clears
  test_estop_racing_a_start_never_lets_the_run_drive
  test_full_disk_faults_the_run_and_its_end_is_stored_when_space_returns
  test_a_complete_fast_run_reports_no_lost_samples
  test_stalled_export_clients_block_nobody_and_are_dropped
  test_at_the_connection_cap_estop_and_health_answer_and_the_accept_loop_does_not_spin
  test_rebinding_foreign_ports_and_look_alike_content_types_are_refused
  test_quotas_refuse_oversized_requests_and_nothing_stays_locked
  test_a_comparison_that_stores_its_runs_is_refused_when_the_store_cannot_hold_them
  test_websocket_bad_keys_are_refused_and_non_reading_clients_are_disconnected
  test_record_of_an_estopped_run_is_in_order_with_the_torque_decay_after_it
)
foreach(t ${MATBENCH_SAFETY_TESTS})
  add_test(NAME server.Safety.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_safety.py
                   --matbench $<TARGET_FILE:matbench> Safety.${t})
  set_tests_properties(server.Safety.${t} PROPERTIES TIMEOUT ${TIMEOUT_120S} LABELS server)
endforeach()

# Access control (issue 9 items 2-4): users, roles, tokens, command authority, audit log.
# TLS (item 5) and retention (item 6: prune, keep) with the identification bound.
foreach(t Auth.test_serve_refuses_auth_off_off_loopback_and_auth_on_without_users
          Auth.test_a_login_flood_never_delays_an_estop_and_names_are_not_told_by_timing
          Auth.test_roles_sessions_tokens_command_authority_and_the_audit_log
          Tls.test_bad_certificate_or_key_files_refuse_to_start_with_the_reason
          Tls.test_https_and_wss_share_the_port_cookies_are_secure_and_exports_stream
          Retention.test_prune_deletes_old_runs_but_never_kept_tagged_or_running_ones
          Retention.test_clearing_keep_needs_an_admin_and_identifications_and_reports_are_bounded)
  add_test(NAME server.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_safety.py
                   --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(server.${t} PROPERTIES TIMEOUT ${TIMEOUT_120S} LABELS server)
endforeach()

# REST the console's run page and sweep page use (issues 11, 12): the HTML report, the stored
# sweeps, the shared body parser of the identify/notes endpoints.
foreach(t Report.test_report_is_self_contained_html_whose_metrics_equal_get_run_and_matbench_report
          Report.test_report_errors_name_the_field
          Report.test_identify_and_notes_bodies_go_through_the_shared_parser
          Sweeps.test_the_stored_sweep_is_listed_and_each_job_links_its_run_and_metrics
          Sweeps.test_sweep_errors_name_the_field_and_paging_is_bounded
          RunningSweep.test_a_running_sweep_is_listed_with_a_growing_done_count_and_an_eta_then_done)
  add_test(NAME server.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_rest_analysis.py
                   --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(server.${t} PROPERTIES TIMEOUT ${TIMEOUT_180S} LABELS server)
endforeach()

# The live stream's binary Float32 samples frames against the JSON ones of the same run (issue 11).
foreach(t LiveBinary.test_binary_frames_carry_the_json_frames_values_as_float32_and_events_stay_json
          LiveBinary.test_an_unknown_format_is_refused_naming_the_field)
  add_test(NAME server.${t}
           COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_live_binary.py
                   --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(server.${t} PROPERTIES TIMEOUT ${TIMEOUT_90S} LABELS server)
endforeach()
