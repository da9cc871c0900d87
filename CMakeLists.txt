cmake_minimum_required(VERSION 3.25)
project(matbench VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MATBENCH_BUILD_TESTS "Build the GoogleTest suites" ON)
option(MATBENCH_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
option(MATBENCH_BUILD_FUZZERS "Build the libFuzzer harnesses (clang only; see scripts/fuzz)" OFF)

# Warnings and language level, applied through one interface target.
add_library(matbench_warnings INTERFACE)
target_compile_features(matbench_warnings INTERFACE cxx_std_20)
target_compile_options(matbench_warnings INTERFACE -Wall -Wextra -Wpedantic
                       $<$<CXX_COMPILER_ID:GNU>:-Wshadow=local> -Wno-missing-field-initializers)
add_library(matbench::warnings ALIAS matbench_warnings)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(Threads REQUIRED)

# The repository root is the include root: headers are included as "plant/rig.h" etc.
add_library(matbench_include INTERFACE)
target_include_directories(matbench_include INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
add_library(matbench::include ALIAS matbench_include)

# The fuzz build instruments every library the harnesses link, not only the harness files:
# libFuzzer's coverage feedback must see the parsers' branches, and ASan/UBSan their bodies.
if(MATBENCH_BUILD_FUZZERS)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(control)
add_subdirectory(plant)
add_subdirectory(server)
add_subdirectory(db)

if(MATBENCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MATBENCH_BUILD_BENCHMARKS)
  add_subdirectory(tests/bench)
endif()
if(MATBENCH_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
