// matbench: operator console and control server for the MAT roller rig.
#include <algorithm>
#include <cstring>
#include <iostream>
#include <string>

#include "server/cli/commands.h"

int main(int argc, char** argv) {
  using matbench::cli::commands;
  const auto usage = [](std::ostream& os) {
    os << "Usage: matbench <command> [options]\nCommands:\n";
    for (const auto& c : commands())
      if (!c.summary.empty()) {
        std::string name(c.name);
        name.resize(std::max<std::size_t>(name.size() + 1, 11), ' ');
        os << "  " << name << c.summary << "\n";
      }
    os << "Run 'matbench <command> --help' for a command's options; 'matbench --version' for the version.\n";
  };
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    usage(std::cout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "--version") {
    std::cout << "matbench " << MATBENCH_VERSION << "\n";
    return 0;
  }
  for (const auto& c : commands()) {
    if (cmd != c.name) continue;
    // `matbench <command> --version` for every command (scripts check the version they drive).
    for (int i = 2; i < argc; ++i)
      if (!std::strcmp(argv[i], "--version")) {
        std::cout << "matbench " << MATBENCH_VERSION << "\n";
        return 0;
      }
    return c.main(argc - 1, argv + 1);
  }
  std::cerr << "matbench: unknown command '" << cmd << "'\n";
  usage(std::cerr);
  return 2;
}
