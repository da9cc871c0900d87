find_package(GTest REQUIRED)
include(GoogleTest)

# Every test's TIMEOUT is written as TIMEOUT_<N>S: N seconds times this scale. A sanitizer build
# runs 2-5x slower, and `ctest --timeout` does not override a TIMEOUT property, so
# scripts/sanitize configures its build with a larger scale instead.
set(MATBENCH_TEST_TIMEOUT_SCALE 1 CACHE STRING "Multiplies every test's TIMEOUT (integer)")
foreach(s 60 90 120 180 300)
  math(EXPR TIMEOUT_${s}S "${s} * ${MATBENCH_TEST_TIMEOUT_SCALE}")
endforeach()

# Each area has its own suite; an area's folder owns its CMakeLists.txt.
foreach(area core plant strategies db runtime server cli report analysis sweep can docs)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()
