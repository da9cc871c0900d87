#pragma once
// `matbench user ...` and `matbench token ...`: the accounts of `matbench serve --auth on`.
namespace matbench::cli {
int user_main(int argc, char** argv);   //!< argv[0] is "user"
int token_main(int argc, char** argv);  //!< argv[0] is "token"
}  // namespace matbench::cli
