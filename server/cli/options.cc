#include "server/cli/options.h"

#include <iostream>

#include "control/params.h"

namespace po = boost::program_options;

namespace matbench::cli {

int usage_error(const std::string& msg, const char* cmd) {
  std::cerr << "matbench " << cmd << ": " << msg << "\n";
  if (msg.find("(see docs/") == std::string::npos) std::cerr << "(see 'matbench " << cmd << " --help')\n";
  return 2;
}

std::optional<int> parse_args(int argc, char** argv, const po::options_description& d, po::variables_map& vm,
                              const char* cmd, const po::positional_options_description& pos,
                              const char* help_tail) {
  try {
    po::store(po::command_line_parser(argc, argv).options(d).positional(pos).run(), vm);
    po::notify(vm);
  } catch (const po::error& e) {
    return usage_error(e.what(), cmd);
  }
  if (vm.count("help")) {
    std::cout << d << help_tail;
    return 0;
  }
  return std::nullopt;
}

int guarded(const char* cmd, const std::function<int()>& body) {
  try {
    return body();
  } catch (const ParamError& e) {
    return usage_error(e.what(), cmd);
  } catch (const std::exception& e) {
    std::cerr << "matbench " << cmd << ": " << e.what() << "\n";
    return 1;
  }
}

bool is_run_id(const std::string& s) {
  return !s.empty() && s.size() < 19 && s.find_first_not_of("0123456789") == std::string::npos;
}

}  // namespace matbench::cli
