# libFuzzer harnesses (clang only): configure a separate build with
#   CXX=clang++-16 cmake -B build-fuzz -DMATBENCH_BUILD_FUZZERS=ON ...   (scripts/fuzz does it)
# Each harness feeds raw bytes to one parser of hostile input, under ASan + UBSan; the libraries
# it links are instrumented too (the top-level CMakeLists adds -fsanitize=fuzzer-no-link,...).
set(MATBENCH_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1)
foreach(h rest sequence flc_rules rig_config query can eds)
  add_executable(fuzz_${h} fuzz_${h}.cc)
  target_compile_options(fuzz_${h} PRIVATE ${MATBENCH_FUZZ_FLAGS})
  target_link_options(fuzz_${h} PRIVATE ${MATBENCH_FUZZ_FLAGS})
  target_link_libraries(fuzz_${h} PRIVATE matbench::rest matbench::warnings)
endforeach()
