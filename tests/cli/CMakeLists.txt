# `matbench run` / `compare` as scripts see them (Python 3 stdlib).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
foreach(t Run Compare CompareTables Completion Db)
  add_test(NAME cli.${t} COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.py
           --matbench $<TARGET_FILE:matbench> ${t})
  set_tests_properties(cli.${t} PROPERTIES TIMEOUT ${TIMEOUT_300S} LABELS cli)
endforeach()
