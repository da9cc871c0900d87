# Smoke test of the reproduction report generator (scripts/report): one seed, paper-sim only,
# into the build tree; checks that the script runs end to end against the built matbench.
add_test(NAME report_smoke
         COMMAND python3 ${CMAKE_SOURCE_DIR}/scripts/report --quick
                 --out ${CMAKE_BINARY_DIR}/report-smoke --matbench $<TARGET_FILE:matbench>)
set_tests_properties(report_smoke PROPERTIES TIMEOUT ${TIMEOUT_120S})

# The report's helpers (search time on raw / smoothed mu_hat, per-seed verdicts) on hand-made data.
add_test(NAME report_units COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_report.py)
set_tests_properties(report_units PROPERTIES TIMEOUT ${TIMEOUT_60S})
