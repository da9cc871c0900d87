#pragma once
// The command table of `matbench`: name, one-line summary, entry point and sub-verbs. main()
// dispatches from it, prints its usage from it, answers `--version` for every entry, and
// `matbench completion bash` generates the bash completion from it and each command's options.
#include <string_view>
#include <vector>

namespace matbench::cli {

struct Command {
  std::string_view name;
  std::string_view summary;               //!< "" = hidden (not in the usage, still completed)
  int (*main)(int argc, char** argv);     //!< argv[0] is the command name
  std::vector<std::string_view> verbs;    //!< sub-commands ("sweep plan"), if any
};

//! Every command, in usage order.
const std::vector<Command>& commands();

//! `matbench completion bash`: prints the completion script (argv[0] is "completion").
int completion_main(int argc, char** argv);

}  // namespace matbench::cli
