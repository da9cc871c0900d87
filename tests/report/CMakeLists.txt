# Smoke test of the reproduction report generator (scripts/report): one seed, paper-sim only,
# into the build tree; checks that the script runs end to end against the built matbench.
add_test(NAME report_smoke
         COMMAND python3 ${CMAKE_SOURCE_DIR}/scripts/report --quick
                 --out ${CMAKE_BINARY_DIR}/report-smoke --matbench $<TARGET_FILE:matbench>)
set_tests_properties(report_smoke PROPERTIES TIMEOUT 120)
