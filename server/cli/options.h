#pragma once
// Argument handling every `matbench` subcommand shares: parse (with optional positional
// arguments), --help, the usage error (exit 2), and the ParamError / exception -> exit code
// mapping. One place, so every command answers a bad option the same way.
#include <boost/program_options.hpp>

#include <functional>
#include <optional>
#include <string>

namespace matbench::cli {

//! Prints "matbench CMD: MSG" and, unless the message points to its reference (docs/...),
//! the --help pointer; returns 2 (bad options).
int usage_error(const std::string& msg, const char* cmd);

//! Parses argv into vm (positional names from `pos`, none by default: "run po" is a mistake).
//! Returns an exit code when the command is done (bad options: 2, --help printed: 0), nothing
//! when it should run.
std::optional<int> parse_args(int argc, char** argv, const boost::program_options::options_description& d,
                              boost::program_options::variables_map& vm, const char* cmd,
                              const boost::program_options::positional_options_description& pos = {},
                              const char* help_tail = "");

//! Runs body and maps what escapes it: ParamError -> usage_error (2), anything else ->
//! "matbench CMD: what" (1).
int guarded(const char* cmd, const std::function<int()>& body);

//! A run id as the stores use it: a positive decimal integer that fits in int64.
bool is_run_id(const std::string& s);

}  // namespace matbench::cli
