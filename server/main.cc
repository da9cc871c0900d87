// matbench: operator console and control server for the MAT roller rig.
#include <cstring>
#include <iostream>
#include <string>

#include "server/cli/analysis_cli.h"
#include "server/cli/can_cli.h"
#include "server/cli/cli.h"
#include "server/cli/prune_cli.h"
#include "server/cli/strategies_cli.h"
#include "server/cli/user_cli.h"

#ifdef MATBENCH_HAVE_HTTP
#include "server/http/serve.h"
#endif

namespace {
const char* kUsage =
    "Usage: matbench <command> [options]\n"
    "Commands:\n"
    "  serve     host the control loop and the browser console (HTTP/WebSocket, REST)\n"
    "  run       run one test sequence on the simulated rig, print its metrics\n"
    "  compare   run every strategy on the same sequence, print the comparison\n"
    "  sequences list the built-in test sequences or print one as JSON\n"
    "  strategies print the strategies and their parameters (unit, default, min, max)\n"
    "  user      add, list, remove users of `serve --auth on` (roles viewer, operator, admin)\n"
    "  token     add, list, remove tokens for scripts (Authorization: Bearer ...)\n"
    "  prune     delete old runs from the store (never a kept or running one)\n"
    "  keep      mark a run keep: never pruned\n"
    "  identify  fit an adhesion curve to a recorded run's phases\n"
    "  replay    rerun a recorded run in simulation on its identified curves\n"
    "  report    write a stored run's test report as one self-contained HTML file\n"
    "  sweep     parameter sweeps: plan | run-one | collect | run (local, GNU parallel, Slurm)\n"
    "  emulate   run the rig emulator: the simulated rig behind emulated CANopen drives\n"
    "  can-status print a SocketCAN interface's state and bitrate\n"
    "Run 'matbench <command> --help' for a command's options.\n";
}

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "--version") {
    std::cout << "matbench " << MATBENCH_VERSION << "\n";
    return 0;
  }
  // `matbench <command> --version` for every command (scripts check the version they drive).
  static const char* const kCommands[] = {"run", "compare", "strategies", "schema", "sequences", "user", "token", "serve", "prune", "keep"};
  for (const char* c : kCommands)
    if (cmd == c)
      for (int i = 2; i < argc; ++i)
        if (!std::strcmp(argv[i], "--version")) {
          std::cout << "matbench " << MATBENCH_VERSION << "\n";
          return 0;
        }
  if (cmd == "run") return matbench::cli::run_main(argc - 1, argv + 1);
  if (cmd == "compare") return matbench::cli::compare_main(argc - 1, argv + 1);
  if (cmd == "strategies") return matbench::cli::strategies_main(argc - 1, argv + 1);
  if (cmd == "schema") return matbench::cli::schema_main(argc - 1, argv + 1);  // hidden: docs/reference
  if (cmd == "sequences") return matbench::cli::sequences_main(argc - 1, argv + 1);
  if (cmd == "user") return matbench::cli::user_main(argc - 1, argv + 1);
  if (cmd == "token") return matbench::cli::token_main(argc - 1, argv + 1);
  if (cmd == "prune") return matbench::cli::prune_main(argc - 1, argv + 1);
  if (cmd == "keep") return matbench::cli::keep_main(argc - 1, argv + 1);
  if (cmd == "identify") return matbench::cli::identify_main(argc - 1, argv + 1);
  if (cmd == "replay") return matbench::cli::replay_main(argc - 1, argv + 1);
  if (cmd == "report") return matbench::cli::report_main(argc - 1, argv + 1);
  if (cmd == "sweep") return matbench::cli::sweep_main(argc - 1, argv + 1);
  if (cmd == "emulate") return matbench::cli::emulate_main(argc - 1, argv + 1);
  if (cmd == "can-status") return matbench::cli::can_status_main(argc - 1, argv + 1);
#ifdef MATBENCH_HAVE_HTTP
  if (cmd == "serve") return matbench::serve_main(argc - 1, argv + 1);
#else
  if (cmd == "serve") {
    std::cerr << "matbench serve: this build has no HTTP server\n";
    return 1;
  }
#endif
  std::cerr << "matbench: unknown command '" << cmd << "'\n" << kUsage;
  return 2;
}
