#pragma once
// `matbench identify`, `replay` and `report`: what is done with a recorded run after it ended.
namespace matbench::cli {
int identify_main(int argc, char** argv);  //!< argv[0] is "identify"
int report_main(int argc, char** argv);    //!< argv[0] is "report"
int replay_main(int argc, char** argv);    //!< argv[0] is "replay"
}  // namespace matbench::cli
