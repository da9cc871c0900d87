#pragma once
// `matbench prune` and `matbench keep`: retention of the run store (issue 9).
namespace matbench::cli {
int prune_main(int argc, char** argv);  //!< argv[0] is "prune"
int keep_main(int argc, char** argv);   //!< argv[0] is "keep"
}  // namespace matbench::cli
