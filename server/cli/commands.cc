#include "server/cli/commands.h"

#include <iostream>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include "control/strategy.h"
#include "server/cli/analysis_cli.h"
#include "server/cli/can_cli.h"
#include "server/cli/cli.h"
#include "server/cli/prune_cli.h"
#include "server/cli/strategies_cli.h"
#include "server/cli/user_cli.h"
#include "server/core/sequence.h"

#ifdef MATBENCH_HAVE_HTTP
#include "server/http/serve.h"
#endif

namespace matbench::cli {
namespace {

#ifndef MATBENCH_HAVE_HTTP
int no_serve(int, char**) {
  std::cerr << "matbench serve: this build has no HTTP server\n";
  return 1;
}
#endif

//! The options a command's --help lists (its own option table, printed by Boost), in order.
std::vector<std::string> options_of(const Command& c, std::string_view verb) {
  std::vector<std::string> args{std::string(c.name)};
  if (!verb.empty()) args.emplace_back(verb);
  args.emplace_back("--help");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::ostringstream help;
  std::ostringstream ignored;  // a command without --help (schema) complains: not for the script
  auto* old = std::cout.rdbuf(help.rdbuf());
  auto* old_err = std::cerr.rdbuf(ignored.rdbuf());
  c.main(static_cast<int>(args.size()), argv.data());
  std::cout.rdbuf(old);
  std::cerr.rdbuf(old_err);
  std::vector<std::string> out;
  std::set<std::string> seen;
  const std::string text = help.str();
  // Boost's option table ("  --db arg ...", "  -q [ --quiet ] ..."); a hand-written usage (user,
  // token) names its options inline.
  static const std::regex table(R"((^|\n)  (-[a-z] \[ )?(--[a-z][a-z0-9-]*))");
  static const std::regex inline_opt(R"((^|[\s\[|(])(--[a-z][a-z0-9-]*))");
  const bool boost = std::regex_search(text, table);
  const auto& re = boost ? table : inline_opt;
  const int group = boost ? 3 : 2;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator(); ++it)
    if (seen.insert((*it)[group]).second) out.push_back((*it)[group]);
  for (const char* common : {"--help", "--version"})
    if (seen.insert(common).second) out.emplace_back(common);
  return out;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " ") + x;
  return s;
}

}  // namespace

const std::vector<Command>& commands() {
  static const std::vector<Command> table = {
#ifdef MATBENCH_HAVE_HTTP
      {"serve", "host the control loop and the browser console (HTTP/WebSocket, REST)", serve_main, {}},
#else
      {"serve", "host the control loop and the browser console (not in this build)", no_serve, {}},
#endif
      {"run", "run one test sequence on the simulated rig, print its metrics", run_main, {}},
      {"compare", "run every strategy on the same sequence (or compare stored runs), print the comparison",
       compare_main, {}},
      {"sequences", "list the built-in test sequences or print one as JSON", sequences_main, {}},
      {"strategies", "print the strategies and their parameters (unit, default, min, max)", strategies_main, {}},
      {"schema", "", schema_main, {}},  // hidden: docs/reference (scripts/gen-docs)
      {"user", "add, list, remove users of `serve --auth on` (roles viewer, operator, admin)", user_main,
       {"add", "list", "remove", "passwd"}},
      {"token", "add, list, remove tokens for scripts (Authorization: Bearer ...)", token_main,
       {"add", "list", "remove"}},
      {"prune", "delete old runs from the store (never a kept or running one)", prune_main, {}},
      {"keep", "mark a run keep: never pruned", keep_main, {}},
      {"identify", "fit an adhesion curve to a recorded run's phases", identify_main, {}},
      {"replay", "rerun a recorded run in simulation on its identified curves", replay_main, {}},
      {"report", "write a stored run's test report as one self-contained HTML file", report_main, {}},
      {"sweep", "parameter sweeps: plan | run-one | collect | run (local, GNU parallel, Slurm)", sweep_main,
       {"plan", "run-one", "collect", "run"}},
      {"emulate", "run the rig emulator: the simulated rig behind emulated CANopen drives", emulate_main, {}},
      {"can-status", "print a SocketCAN interface's state and bitrate", can_status_main, {}},
      {"completion", "print the bash completion script: source <(matbench completion bash)", completion_main, {}},
  };
  return table;
}

int completion_main(int argc, char** argv) {
  if (argc != 2 || std::string(argv[1]) != "bash") {
    const bool help = argc == 2 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h");
    (help ? std::cout : std::cerr)
        << "Usage: matbench completion bash\n"
           "Prints a bash completion script for matbench, generated from its command table and each\n"
           "command's options. Load it with  source <(matbench completion bash)  or install it:\n"
           "  matbench completion bash > /etc/bash_completion.d/matbench\n";
    return help ? 0 : 2;
  }
  std::vector<std::string> names, strategies, sequences;
  for (const auto& c : commands()) names.emplace_back(c.name);
  for (const auto& s : control::strategies()) strategies.push_back(s.id);
  for (const auto& s : core::builtin_sequence_names()) sequences.emplace_back(s);
  std::ostream& o = std::cout;
  o << "# bash completion for matbench " << MATBENCH_VERSION
    << " (generated by `matbench completion bash` from its command table; do not edit)\n"
       "_matbench() {\n"
       "  local cur=\"${COMP_WORDS[COMP_CWORD]}\" prev=\"${COMP_WORDS[COMP_CWORD-1]}\" opts=\"\"\n"
       "  if [[ $COMP_CWORD -eq 1 ]]; then\n"
       "    COMPREPLY=($(compgen -W \"" << join(names) << " --help --version\" -- \"$cur\")); return\n"
       "  fi\n"
       "  case \"$prev\" in\n"
       "    --strategy) COMPREPLY=($(compgen -W \"" << join(strategies) << "\" -- \"$cur\")); return ;;\n"
       "    --sequence) COMPREPLY=($(compgen -W \"" << join(sequences) << "\" -- \"$cur\") $(compgen -f -- \"$cur\")); return ;;\n"
       "    --db|--csv|--csv-dir|--rig|--rig-config|--flc-rules|--html|--out|--log|--web|--sshloginfile)\n"
       "      COMPREPLY=($(compgen -f -- \"$cur\")); return ;;\n"
       "    --executor) COMPREPLY=($(compgen -W \"local parallel slurm\" -- \"$cur\")); return ;;\n"
       "    --model) COMPREPLY=($(compgen -W \"double_exponential polach table\" -- \"$cur\")); return ;;\n"
       "  esac\n"
       "  case \"${COMP_WORDS[1]}\" in\n";
  for (const auto& c : commands()) {
    o << "    " << c.name << ")\n";
    if (c.verbs.empty()) {
      o << "      opts=\"" << join(options_of(c, "")) << "\" ;;\n";
      continue;
    }
    std::vector<std::string> verbs(c.verbs.begin(), c.verbs.end());
    o << "      if [[ $COMP_CWORD -eq 2 ]]; then COMPREPLY=($(compgen -W \"" << join(verbs)
      << " --help\" -- \"$cur\")); return; fi\n"
         "      case \"${COMP_WORDS[2]}\" in\n";
    for (const auto& v : c.verbs) o << "        " << v << ") opts=\"" << join(options_of(c, v)) << "\" ;;\n";
    o << "      esac ;;\n";
  }
  o << "  esac\n"
       "  if [[ \"$cur\" == -* ]]; then COMPREPLY=($(compgen -W \"$opts\" -- \"$cur\"));\n"
       "  elif [[ \"${COMP_WORDS[1]}\" == strategies ]]; then COMPREPLY=($(compgen -W \"" << join(strategies)
    << "\" -- \"$cur\"));\n"
       "  elif [[ \"${COMP_WORDS[1]}\" == sequences ]]; then COMPREPLY=($(compgen -W \"" << join(sequences)
    << "\" -- \"$cur\") $(compgen -f -- \"$cur\"));\n"
       "  else COMPREPLY=($(compgen -f -- \"$cur\")); fi\n"
       "}\n"
       "complete -F _matbench matbench\n";
  return 0;
}

}  // namespace matbench::cli
