# Performance benchmarks (not tests): ratios measured inside one run, reported in the README.
find_package(benchmark REQUIRED)
add_executable(core_bench core_bench.cc)
target_link_libraries(core_bench PRIVATE matbench::core benchmark::benchmark matbench::warnings)
