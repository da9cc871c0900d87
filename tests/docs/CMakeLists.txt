# Documentation tests: docs/reference/ is what the code's schemas generate (scripts/gen-docs),
# every entry has a unit and a description, and docs/getting-started.md's commands run.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
foreach(t Reference Vocabulary OpenApi Examples GettingStarted)
  add_test(NAME docs.${t} COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/test_docs.py
           --matbench $<TARGET_FILE:matbench> --source ${PROJECT_SOURCE_DIR} ${t})
  set_tests_properties(docs.${t} PROPERTIES TIMEOUT ${TIMEOUT_300S} LABELS docs)
endforeach()
