// `matbench sweep plan|run-one|collect|run`: the front-end of server/sweep/ and its executors.
// Nothing here schedules or distributes across machines: `local` runs jobs on threads of this
// process; `parallel` hands jobs.txt to GNU parallel (which spreads it over --sshloginfile
// hosts); `slurm` writes an `sbatch --array` script, one array task per chunk of jobs, and
// submits it with `sbatch --wait`. Every job appends its line to DIR/results.jsonl; progress
// (with an ETA) is the count of those lines, on stderr (server/cli/progress.h).
#include <boost/program_options.hpp>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>
#include <thread>

#include "control/params.h"
#include "server/cli/cli.h"
#include "server/cli/progress.h"
#include "server/sweep/sweep.h"

extern char** environ;

namespace po = boost::program_options;
namespace fs = std::filesystem;
using nlohmann::json;

namespace matbench::cli {
namespace {

constexpr const char* kSweepUsage =
    "Usage: matbench sweep <subcommand> ...\n"
    "  plan SPEC --out DIR        validate SPEC (JSON) and write DIR/jobs/*.json and DIR/jobs.txt\n"
    "  run-one JOB [JOB...]       run job file(s); each appends one line to its DIR/results.jsonl\n"
    "  collect DIR [--db FILE]    merge DIR/results.jsonl into DIR/results.csv (and the SQLite history)\n"
    "  run SPEC --out DIR [--executor local|parallel|slurm] [--db FILE]   plan, run, collect\n"
    "Run 'matbench sweep <subcommand> --help' for its options.\n";

int fail(const std::string& msg) {
  std::cerr << "matbench sweep: " << msg << "\n";
  return 2;
}

bool parse(int argc, char** argv, po::options_description& d, const po::positional_options_description& pos,
           po::variables_map& vm, int& rc) {
  try {
    po::store(po::command_line_parser(argc, argv).options(d).positional(pos).run(), vm);
    if (vm.count("help")) {  // before notify: --help needs none of the required options
      std::cout << d;
      rc = 0;
      return false;
    }
    po::notify(vm);
  } catch (const po::error& e) {
    rc = fail(std::string(argv[0]) + ": " + e.what());
    return false;
  }
  return true;
}

//! The path of this executable, so parallel and Slurm run the very same build.
std::string self_exe() {
  std::error_code ec;
  const auto p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("matbench") : p.string();
}

bool on_path(const std::string& prog) {
  const char* path = std::getenv("PATH");
  std::string s = path ? path : "";
  std::size_t i = 0;
  while (i <= s.size()) {
    const std::size_t k = s.find(':', i);
    const std::string dir = s.substr(i, k == std::string::npos ? std::string::npos : k - i);
    if (!dir.empty() && ::access((fs::path(dir) / prog).c_str(), X_OK) == 0) return true;
    if (k == std::string::npos) break;
    i = k + 1;
  }
  return false;
}

//! Progress (cli::Progress: a line in place on a terminal, periodic lines otherwise) of the
//! results.jsonl lines against the job count, polled while the executor works. With a
//! RunningSweep (`--db`) the sweep's row gets the jobs done and the ETA as well, at most once a
//! second and at least every 5 s (a server on the same database shows them in the browser).
class SweepProgress {
 public:
  SweepProgress(const fs::path& dir, std::size_t jobs, bool show, sweep::RunningSweep* row)
      : dir_(dir), base_(sweep::count_results(dir)), jobs_(jobs), progress_("sweep", "jobs", jobs, !show), row_(row) {
    if (show || row_) thread_ = std::thread([this] { loop(); });
  }
  ~SweepProgress() { stop(); }
  void stop() {
    if (!thread_.joinable()) return;
    done_ = true;
    thread_.join();
    poll();
    progress_.finish();
  }

 private:
  void poll() {
    const std::size_t now = sweep::count_results(dir_);
    const std::size_t done = now > base_ ? now - base_ : 0;
    progress_.update(done);
    if (row_) note(std::min(done, jobs_));
  }
  void note(std::size_t done) {
    const auto t = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(t - written_at_).count();
    if (!(done != written_ && since >= 1.0) && since < 5.0) return;
    std::optional<double> eta;
    if (done > 0)
      eta = std::chrono::duration<double>(t - start_).count() / static_cast<double>(done) *
            static_cast<double>(jobs_ - done);
    try {
      row_->progress(static_cast<int>(done), eta);
    } catch (const std::exception& e) {  // the sweep goes on; collect writes the row at the end
      std::cerr << "matbench sweep: progress in the database: " << e.what() << "\n";
    }
    written_ = done;
    written_at_ = t;
  }
  void loop() {
    while (!done_) {
      poll();
      for (int i = 0; i < 2 && !done_; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  fs::path dir_;
  std::size_t base_, jobs_;
  Progress progress_;
  sweep::RunningSweep* row_;
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point written_at_ = start_;
  std::size_t written_ = 0;
  std::atomic<bool> done_{false};
  std::thread thread_;
};

//! Set by SIGINT / SIGTERM during `sweep run`: stop handing out work, then collect what is done.
std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

//! Runs argv as a child process and waits; returns its exit status (127: could not start).
//! On an interrupt, on_interrupt_child(pid) runs once (e.g. to cancel the engine's work) and
//! the wait goes on until the child has ended. `out` (optional) receives the child's stdout.
int spawn_wait(const std::vector<std::string>& args, const std::function<void(pid_t)>& on_interrupt_child = {},
               std::string* out = nullptr) {
  std::vector<char*> av;
  for (const auto& a : args) av.push_back(const_cast<char*>(a.c_str()));
  av.push_back(nullptr);
  int fds[2] = {-1, -1};
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (out && ::pipe2(fds, O_CLOEXEC) == 0) {
    posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
  }
  pid_t pid = 0;
  const int err = posix_spawnp(&pid, av[0], &fa, nullptr, av.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (fds[1] >= 0) ::close(fds[1]);
  if (err != 0) {
    if (fds[0] >= 0) ::close(fds[0]);
    return 127;
  }
  if (fds[0] >= 0) ::fcntl(fds[0], F_SETFL, O_NONBLOCK);
  bool told = false;
  int st = 0;
  for (;;) {
    if (fds[0] >= 0) {
      char buf[256];
      ssize_t n;
      while ((n = ::read(fds[0], buf, sizeof buf)) > 0) out->append(buf, static_cast<std::size_t>(n));
    }
    const pid_t r = waitpid(pid, &st, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) break;
    if (g_interrupted && !told) {
      told = true;
      if (on_interrupt_child) on_interrupt_child(pid);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (fds[0] >= 0) {
    char buf[256];
    ssize_t n;
    while ((n = ::read(fds[0], buf, sizeof buf)) > 0) out->append(buf, static_cast<std::size_t>(n));
    ::close(fds[0]);
  }
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
}

int run_local(const fs::path& dir, const std::vector<sweep::Job>& jobs, unsigned threads) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = std::min<unsigned>(threads, static_cast<unsigned>(std::max<std::size_t>(1, jobs.size())));
  std::atomic<std::size_t> next{0};
  std::atomic<int> errors{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < jobs.size() && !g_interrupted; i = next++) {
      try {
        sweep::append_result(dir, sweep::run_job(jobs[i]));
      } catch (const std::exception& e) {
        ++errors;
        std::cerr << "matbench sweep: job " << jobs[i].id << ": " << e.what() << "\n";
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  return errors ? 1 : 0;
}

int run_parallel(const fs::path& dir, unsigned jobs_n, const std::string& sshloginfile, long per_process) {
  if (!on_path("parallel"))
    return fail("--executor parallel: GNU parallel is not installed (apt-get install parallel)");
  std::vector<std::string> a = {"parallel", "--will-cite", "--halt", "never"};
  if (jobs_n) a.insert(a.end(), {"-j", std::to_string(jobs_n)});
  if (!sshloginfile.empty()) a.insert(a.end(), {"--sshloginfile", sshloginfile});
  // parallel does the scheduling (and the remote spreading); -n passes that many job files to
  // one matbench process, which spreads the process start-up (~35 ms here) over them.
  if (per_process > 1) a.insert(a.end(), {"-n", std::to_string(per_process)});
  a.insert(a.end(), {self_exe(), "sweep", "run-one", "--quiet", "{}", "::::", (fs::absolute(dir) / "jobs.txt").string()});
  // On an interrupt: SIGTERM makes GNU parallel start no new job and wait for the running ones.
  const int rc = spawn_wait(a, [](pid_t pid) { ::kill(pid, SIGTERM); });
  if (rc == 127) return fail("--executor parallel: could not start GNU parallel");
  return rc == 0 ? 0 : 1;
}

int run_slurm(const fs::path& dir, std::size_t njobs, const po::variables_map& vm) {
  if (!on_path("sbatch")) return fail("--executor slurm: sbatch is not on PATH (Slurm client not installed)");
  const long chunk = vm["chunk-size"].as<long>();
  if (chunk < 1) return fail("--chunk-size = " + std::to_string(chunk) + " must be >= 1");
  const std::size_t tasks = (njobs + static_cast<std::size_t>(chunk) - 1) / static_cast<std::size_t>(chunk);
  const fs::path abs = fs::absolute(dir);
  fs::create_directories(abs / "slurm");
  const fs::path script = abs / "slurm" / "sweep.sbatch";
  {
    std::ofstream f(script);
    f << "#!/bin/sh\n"
      << "#SBATCH --job-name=matbench-sweep\n"
      << "#SBATCH --array=0-" << (tasks ? tasks - 1 : 0) << "\n"
      << "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
      << "#SBATCH --output=" << (abs / "slurm" / "task-%a.out").string() << "\n";
    if (vm.count("partition")) f << "#SBATCH --partition=" << vm["partition"].as<std::string>() << "\n";
    if (vm.count("time-limit")) f << "#SBATCH --time=" << vm["time-limit"].as<std::string>() << "\n";
    f << "# One array task per chunk of " << chunk << " jobs: lines [i*chunk+1, (i+1)*chunk] of jobs.txt.\n"
      << "first=$((SLURM_ARRAY_TASK_ID * " << chunk << " + 1))\n"
      << "last=$((first + " << chunk << " - 1))\n"
      << "exec sed -n \"${first},${last}p\" '" << (abs / "jobs.txt").string() << "' | xargs '" << self_exe()
      << "' sweep run-one --quiet\n";
    if (!f) return fail("cannot write " + script.string());
  }
  // sbatch --wait returns when every array task has ended; the engine does the scheduling.
  // --parsable prints the job id at submission: an interrupt cancels the array with scancel.
  std::string out;
  const int rc = spawn_wait(
      {"sbatch", "--wait", "--parsable", script.string()},
      [&out](pid_t) {
        const std::string id = out.substr(0, out.find_first_of(";\n"));
        if (!id.empty()) spawn_wait({"scancel", id});
      },
      &out);
  if (rc == 127) return fail("--executor slurm: could not start sbatch");
  return rc == 0 ? 0 : 1;
}

int plan_cmd(int argc, char** argv) {
  po::options_description d("Usage: matbench sweep plan SPEC --out DIR\nOptions");
  d.add_options()("help,h", "show this help")("spec", po::value<std::string>()->required(), "SPEC: sweep spec (JSON file)")(
      "out", po::value<std::string>()->required(), "DIR: where the job files go");
  po::positional_options_description pos;
  pos.add("spec", 1);
  po::variables_map vm;
  int rc = 0;
  if (!parse(argc, argv, d, pos, vm, rc)) return rc;
  try {
    const std::string file = vm["spec"].as<std::string>();
    const auto spec = sweep::load_spec(file);
    std::ifstream f(file);
    const auto jobs = sweep::write_plan(json::parse(f), spec, vm["out"].as<std::string>());
    std::cout << jobs.size() << " jobs written to " << vm["out"].as<std::string>() << "/jobs\n";
  } catch (const ParamError& e) {
    return fail(std::string("spec: ") + e.what());
  }
  return 0;
}

int run_one_cmd(int argc, char** argv) {
  po::options_description d("Usage: matbench sweep run-one JOB [JOB...]\nOptions");
  d.add_options()("help,h", "show this help")("job", po::value<std::vector<std::string>>()->required(), "JOB file(s)")(
      "quiet,q", po::bool_switch(), "print nothing");
  po::positional_options_description pos;
  pos.add("job", -1);
  po::variables_map vm;
  int rc = 0;
  if (!parse(argc, argv, d, pos, vm, rc)) return rc;
  for (const auto& path : vm["job"].as<std::vector<std::string>>()) {
    try {
      std::ifstream f(path);
      if (!f) return fail("run-one: cannot read job '" + path + "'");
      json j;
      try {
        j = json::parse(f);
      } catch (const json::parse_error& e) {
        return fail("run-one: job '" + path + "': " + e.what());
      }
      const sweep::Job job = sweep::job_from_json(j);
      // DIR/jobs/NNNNNN.json -> DIR
      const fs::path dir = fs::absolute(path).parent_path().parent_path();
      const json line = sweep::run_job(job);
      sweep::append_result(dir, line);
      if (!vm["quiet"].as<bool>()) std::cout << line.dump() << "\n";
    } catch (const ParamError& e) {
      return fail("run-one: '" + path + "': " + e.what());
    } catch (const std::exception& e) {
      return fail("run-one: '" + path + "': " + e.what());
    }
  }
  return 0;
}

void print_summary(const sweep::CollectSummary& s, const fs::path& dir) {
  std::cout << "sweep " << dir.string() << ": " << s.results << "/" << s.jobs << " jobs have results";
  if (s.missing) std::cout << ", " << s.missing << " missing";
  if (s.not_completed) std::cout << ", " << s.not_completed << " not completed";
  std::cout << "; " << (dir / "results.csv").string();
  if (s.sweep_id) std::cout << "; stored as sweep " << s.sweep_id;
  std::cout << "\n";
}

int collect_cmd(int argc, char** argv) {
  po::options_description d("Usage: matbench sweep collect DIR [--db FILE]\nOptions");
  d.add_options()("help,h", "show this help")("dir", po::value<std::string>()->required(), "DIR: sweep directory")(
      "db", po::value<std::string>(), "FILE: also store the sweep and its runs in this SQLite history");
  po::positional_options_description pos;
  pos.add("dir", 1);
  po::variables_map vm;
  int rc = 0;
  if (!parse(argc, argv, d, pos, vm, rc)) return rc;
  try {
    const fs::path dir = vm["dir"].as<std::string>();
    const auto s = sweep::collect(dir, vm.count("db") ? vm["db"].as<std::string>() : "");
    print_summary(s, dir);
    return s.missing ? 1 : 0;
  } catch (const ParamError& e) {
    return fail(std::string("collect: ") + e.what());
  } catch (const std::exception& e) {
    return fail(std::string("collect: ") + e.what());
  }
}

int run_cmd(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench sweep run SPEC --out DIR [--executor local|parallel|slurm] [--db FILE]\n"
      "Plans, runs every job through the executor, then collects.\nOptions");
  d.add_options()("help,h", "show this help")("spec", po::value<std::string>()->required(), "SPEC: sweep spec (JSON file)")(
      "out", po::value<std::string>()->required(), "DIR: sweep directory")(
      "executor", po::value<std::string>()->default_value("local"),
      "local (threads, all cores) | parallel (GNU parallel) | slurm (sbatch --array)")(
      "db", po::value<std::string>(), "FILE: store the sweep and its runs in this SQLite history")(
      "jobs,j", po::value<unsigned>()->default_value(0), "local/parallel: concurrent jobs (0 = one per core)")(
      "sshloginfile", po::value<std::string>(), "parallel: spread jobs over these hosts (GNU parallel's file; "
                                                 "the sweep directory and matbench must be at the same paths there)")(
      "partition", po::value<std::string>(), "slurm: partition")(
      "time-limit", po::value<std::string>(), "slurm: time limit per array task (sbatch --time, e.g. 00:10:00)")(
      "chunk-size", po::value<long>()->default_value(50),
      "slurm: jobs per array task; parallel: job files per matbench process (default there: 1)")(
      "quiet,q", po::bool_switch(), "no progress on stderr");
  po::positional_options_description pos;
  pos.add("spec", 1);
  po::variables_map vm;
  int rc = 0;
  if (!parse(argc, argv, d, pos, vm, rc)) return rc;
  const std::string ex = vm["executor"].as<std::string>();
  if (ex != "local" && ex != "parallel" && ex != "slurm")
    return fail("run: --executor = '" + ex + "' must be local, parallel or slurm");
  if (vm["chunk-size"].as<long>() < 1)
    return fail("run: --chunk-size = " + std::to_string(vm["chunk-size"].as<long>()) + " must be >= 1");
  try {
    const std::string file = vm["spec"].as<std::string>();
    const auto spec = sweep::load_spec(file);
    std::ifstream f(file);
    const fs::path dir = vm["out"].as<std::string>();
    // A fresh run: results of an earlier sweep in the same directory would be merged otherwise.
    fs::remove(dir / "results.jsonl");
    const auto jobs = sweep::write_plan(json::parse(f), spec, dir);
    const auto t0 = std::chrono::steady_clock::now();
    int status = 0;
    struct sigaction sa {};
    sa.sa_handler = on_interrupt;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGINT, &sa, nullptr);
    ::sigaction(SIGTERM, &sa, nullptr);
    // With --db the sweep is in the history from its start (status running), not only once collected.
    std::unique_ptr<sweep::RunningSweep> row;
    if (vm.count("db")) row = std::make_unique<sweep::RunningSweep>(dir, vm["db"].as<std::string>(), static_cast<int>(jobs.size()));
    {
      SweepProgress progress(dir, jobs.size(), !vm["quiet"].as<bool>(), row.get());
      if (ex == "local")
        status = run_local(dir, jobs, vm["jobs"].as<unsigned>());
      else if (ex == "parallel")
        status = run_parallel(dir, vm["jobs"].as<unsigned>(),
                              vm.count("sshloginfile") ? vm["sshloginfile"].as<std::string>() : "",
                              vm["chunk-size"].defaulted() ? 1 : vm["chunk-size"].as<long>());
      else
        status = run_slurm(dir, jobs.size(), vm);
      progress.stop();
    }
    if (status == 2) return 2;
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const auto s = sweep::collect(dir, vm.count("db") ? vm["db"].as<std::string>() : "", row ? row->id() : 0, g_interrupted);
    if (row) row->collected();
    print_summary(s, dir);
    std::cout << "executor " << ex << ": " << jobs.size() << " jobs in " << wall << " s wall\n";
    if (g_interrupted) {
      std::cerr << "matbench sweep: interrupted; " << s.missing << " jobs have no result ("
                << "'matbench sweep run-one' them from jobs.txt, then 'matbench sweep collect')\n";
      return 130;
    }
    return status != 0 || s.missing ? 1 : 0;
  } catch (const ParamError& e) {
    return fail(std::string("spec: ") + e.what());
  } catch (const std::exception& e) {
    return fail(std::string("run: ") + e.what());
  }
}

}  // namespace

int sweep_main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::cout << kSweepUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string sub = argv[1];
  if (sub == "plan") return plan_cmd(argc - 1, argv + 1);
  if (sub == "run-one") return run_one_cmd(argc - 1, argv + 1);
  if (sub == "collect") return collect_cmd(argc - 1, argv + 1);
  if (sub == "run") return run_cmd(argc - 1, argv + 1);
  std::cerr << "matbench sweep: unknown subcommand '" << sub << "'\n" << kSweepUsage;
  return 2;
}

}  // namespace matbench::cli
