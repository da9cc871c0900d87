#pragma once
// `matbench run` and `matbench compare`: the headless front-ends of the core.
namespace matbench::cli {
int run_main(int argc, char** argv);      //!< argv[0] is "run"
int compare_main(int argc, char** argv);  //!< argv[0] is "compare"
int sequences_main(int argc, char** argv);  //!< argv[0] is "sequences"
int sweep_main(int argc, char** argv);  //!< argv[0] is "sweep" (server/cli/sweep_cli.cc)
}  // namespace matbench::cli
