add_executable(core_tests
  slip_controller_test.cc
  sequence_test.cc
  metrics_test.cc
  run_test.cc
  constant_slip_e2e_test.cc
  mat_e2e_test.cc
  fault_campaign_test.cc
  slip_watchdog_test.cc
  runaway_test.cc
  braking_test.cc
  integration_accuracy_test.cc
)
target_link_libraries(core_tests PRIVATE matbench::core GTest::gtest_main matbench::warnings)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60)

# The seeded random battery (issue 8): the tool that prints the distribution (scripts/battery).
add_executable(battery battery_main.cc ${PROJECT_SOURCE_DIR}/server/cli/progress.cc)  # its progress line
target_link_libraries(battery PRIVATE matbench::core Threads::Threads matbench::warnings)
# The tool's arguments: --dump takes the case name the tables print (or its index); a bad number
# or an unknown case is refused by name, exit 2 (it threw std::invalid_argument).
add_test(NAME battery.tool.DumpTakesTheNameTheTablesPrint COMMAND battery --count 3 --seed 1 --dump battery-1-2)
set_tests_properties(battery.tool.DumpTakesTheNameTheTablesPrint PROPERTIES PASS_REGULAR_EXPRESSION "\"name\": \"battery-1-2\"")
add_test(NAME battery.tool.UnknownCaseIsRefusedByName COMMAND battery --count 3 --seed 1 --dump battery-1-9)
set_tests_properties(battery.tool.UnknownCaseIsRefusedByName PROPERTIES PASS_REGULAR_EXPRESSION "--dump battery-1-9: no such case \\(0..2")
# Every listed run names the sensor-noise seed that `matbench run --seed` needs to repeat it.
add_test(NAME battery.tool.ListedRunsNameTheirRunSeed COMMAND battery --count 2 --seed 3 --strategies sg --worst 1 --violations --quiet)
set_tests_properties(battery.tool.ListedRunsNameTheirRunSeed PROPERTIES PASS_REGULAR_EXPRESSION "battery-3-[01] util [0-9.]+ .* run seed [12]\n")
# --runs: one JSON line per run and phase, with the case, its kind, every metric and the run seed.
add_test(NAME battery.tool.RunsListsEveryPhaseWithItsMetrics COMMAND battery --count 2 --seed 3 --strategies sg --runs --quiet)
set_tests_properties(battery.tool.RunsListsEveryPhaseWithItsMetrics PROPERTIES PASS_REGULAR_EXPRESSION
  "\"case\":\"battery-3-1\",\"family\":\"[a-z_]+\",\"kind\":\"(traction|braking)/(up|down)\".*\"recovery_s\":([0-9.]+|null),.*\"run_seed\":2,.*\"strategy\":\"sg\"")
add_test(NAME battery.tool.RunsDoesNotCombineWithTheSummarysOptions COMMAND battery --count 2 --runs --worst 3)
set_tests_properties(battery.tool.RunsDoesNotCombineWithTheSummarysOptions PROPERTIES PASS_REGULAR_EXPRESSION
  "--runs lists every run; it does not combine with --json, --worst or --violations")
add_test(NAME battery.tool.BadNumberIsRefusedByName COMMAND battery --count abc)
set_tests_properties(battery.tool.BadNumberIsRefusedByName PROPERTIES PASS_REGULAR_EXPRESSION "--count abc: not a number")

# The battery with one seed: the generator's ranges and every MAT strategy's distribution
# (well under 2 minutes on 2 cores; scripts/battery runs all five seeds).
add_executable(battery_tests battery_test.cc)
target_link_libraries(battery_tests PRIVATE matbench::core GTest::gtest_main Threads::Threads matbench::warnings)
gtest_discover_tests(battery_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${TIMEOUT_300S})
# Own executable: it replaces the global operator new to count allocations in the period.
add_executable(core_no_alloc_tests no_alloc_period_test.cc)
target_link_libraries(core_no_alloc_tests PRIVATE matbench::core GTest::gtest_main matbench::warnings)
gtest_discover_tests(core_no_alloc_tests DISCOVERY_TIMEOUT 60)

# Presets and the FLC's probe share end to end (issue 14), and constant slip against train speed.
add_executable(presets_e2e_tests presets_e2e_test.cc)
target_link_libraries(presets_e2e_tests PRIVATE matbench::core GTest::gtest_main matbench::warnings)
gtest_discover_tests(presets_e2e_tests DISCOVERY_TIMEOUT 60)
