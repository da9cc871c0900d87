#pragma once
// `matbench strategies [ID]` (parameter schema) and the hidden `matbench schema --json`.
namespace matbench::cli {
int strategies_main(int argc, char** argv);  //!< argv[0] is "strategies"
int schema_main(int argc, char** argv);      //!< argv[0] is "schema"
}  // namespace matbench::cli
