# db/: SQLite run store (schema + migrations, samples, events, comparisons), the batching
# recorder, and the CSV / JSON / MATLAB exporters.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET GLOBAL matio)
pkg_check_modules(ARGON2 REQUIRED IMPORTED_TARGET GLOBAL libargon2)

add_library(matbench_db STATIC
  sqlite.cc
  migrations.cc
  run_store.cc
  retention.cc
  recorder.cc
  export.cc
  auth_store.cc
  buckets.cc
)
target_compile_features(matbench_db PUBLIC cxx_std_20)
# db/ needs only server/core/sample.h (header-only). It links matbench::core when that target
# exists (the full tree); the db-only build (and a tree where core does not build yet) uses the
# include root and nlohmann_json directly.
if(TARGET matbench::core)
  target_link_libraries(matbench_db PUBLIC matbench::core)
  target_sources(matbench_db PRIVATE comparison_recorder.cc)  # stores a comparison's runs
else()
  target_link_libraries(matbench_db PUBLIC matbench::include nlohmann_json::nlohmann_json)
endif()
target_link_libraries(matbench_db
  PUBLIC SQLite::SQLite3 Threads::Threads
  PRIVATE PkgConfig::MATIO PkgConfig::ARGON2 matbench::warnings)
add_library(matbench::db ALIAS matbench_db)
