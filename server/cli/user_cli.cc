// matbench user add NAME --role viewer|operator|admin [--db FILE]   (password from stdin or a prompt)
// matbench user list|remove NAME|passwd NAME [--db FILE]
// matbench token add NAME --role ... [--db FILE]   (the token is printed once)
// matbench token list|remove NAME [--db FILE]
#include "server/cli/user_cli.h"

#include <termios.h>
#include <unistd.h>

#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "db/auth_store.h"

namespace matbench::cli {

namespace {

struct Args {
  std::string verb, name, role, db = "var/matbench.db";
  bool help = false;
};

std::optional<Args> parse(int argc, char** argv, const char* usage, std::string& err) {
  Args a;
  std::vector<std::string> pos;
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    if (s == "--help" || s == "-h") {
      a.help = true;
    } else if (s == "--role" || s == "--db") {
      if (i + 1 >= argc) {
        err = s + " needs a value";
        return std::nullopt;
      }
      (s == "--role" ? a.role : a.db) = argv[++i];
    } else if (s.rfind("--", 0) == 0) {
      err = "unknown option '" + s + "'";
      return std::nullopt;
    } else {
      pos.push_back(s);
    }
  }
  if (a.help) return a;
  if (pos.empty()) {
    err = std::string("a verb is needed\n") + usage;
    return std::nullopt;
  }
  a.verb = pos[0];
  if (pos.size() > 1) a.name = pos[1];
  if (pos.size() > 2) {
    err = "unexpected argument '" + pos[2] + "'";
    return std::nullopt;
  }
  return a;
}

//! From a terminal: asked twice without echo. Otherwise: the first line of stdin.
std::optional<std::string> read_password(std::string& err) {
  if (!isatty(STDIN_FILENO)) {
    std::string line;
    if (!std::getline(std::cin, line)) {
      err = "no password on standard input";
      return std::nullopt;
    }
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return line;
  }
  termios old{};
  tcgetattr(STDIN_FILENO, &old);
  termios quiet = old;
  quiet.c_lflag &= ~static_cast<tcflag_t>(ECHO);
  std::string a, b;
  std::cerr << "password: " << std::flush;
  tcsetattr(STDIN_FILENO, TCSANOW, &quiet);
  std::getline(std::cin, a);
  std::cerr << "\nagain: " << std::flush;
  std::getline(std::cin, b);
  tcsetattr(STDIN_FILENO, TCSANOW, &old);
  std::cerr << "\n";
  if (a != b) {
    err = "the two passwords differ";
    return std::nullopt;
  }
  return a;
}

int fail(const char* cmd, const std::string& msg, int code = 2) {
  std::cerr << "matbench " << cmd << ": " << msg << "\n";
  return code;
}

const char* kUserUsage =
    "usage: matbench user add NAME --role viewer|operator|admin [--db FILE]\n"
    "       matbench user list [--db FILE]\n"
    "       matbench user remove NAME [--db FILE]\n"
    "       matbench user passwd NAME [--db FILE]\n"
    "The password is read from standard input (one line) or asked twice at a terminal; at least\n"
    "8 characters. Stored as an argon2id hash in the run store (default var/matbench.db).\n"
    "Roles: viewer reads and watches; operator runs, aborts, resets; admin also deletes runs and\n"
    "reads the audit log. E-STOP is accepted from every user and always from loopback.\n";

const char* kTokenUsage =
    "usage: matbench token add NAME --role viewer|operator|admin [--db FILE]\n"
    "       matbench token list [--db FILE]\n"
    "       matbench token remove NAME [--db FILE]\n"
    "A token is printed once when it is made (send it as 'Authorization: Bearer TOKEN'); only its\n"
    "argon2id hash is stored.\n";

}  // namespace

int user_main(int argc, char** argv) {
  std::string err;
  auto a = parse(argc, argv, kUserUsage, err);
  if (!a) return fail("user", err);
  if (a->help) {
    std::cout << kUserUsage;
    return 0;
  }
  try {
    db::AuthStore store(a->db);
    if (a->verb == "list") {
      for (const auto& u : store.users()) std::cout << u.name << "\t" << u.role << "\t" << u.created_at << "\n";
      return 0;
    }
    if (a->name.empty()) return fail("user", a->verb + " needs a user NAME\n" + kUserUsage);
    if (a->verb == "add") {
      if (a->role.empty()) return fail("user", "add needs --role viewer|operator|admin");
      auto pw = read_password(err);
      if (!pw) return fail("user", err);
      store.add_user(a->name, a->role, *pw);
      std::cerr << "user " << a->name << " (" << a->role << ") added\n";
      return 0;
    }
    if (a->verb == "passwd") {
      auto pw = read_password(err);
      if (!pw) return fail("user", err);
      store.set_password(a->name, *pw);
      std::cerr << "password of " << a->name << " changed\n";
      return 0;
    }
    if (a->verb == "remove") {
      if (!store.remove_user(a->name)) return fail("user", "no user '" + a->name + "'", 1);
      std::cerr << "user " << a->name << " removed\n";
      return 0;
    }
    return fail("user", "unknown verb '" + a->verb + "' (known: add, list, remove, passwd)");
  } catch (const std::invalid_argument& e) {
    return fail("user", e.what());
  } catch (const std::exception& e) {
    return fail("user", e.what(), 1);
  }
}

int token_main(int argc, char** argv) {
  std::string err;
  auto a = parse(argc, argv, kTokenUsage, err);
  if (!a) return fail("token", err);
  if (a->help) {
    std::cout << kTokenUsage;
    return 0;
  }
  try {
    db::AuthStore store(a->db);
    if (a->verb == "list") {
      for (const auto& t : store.tokens()) std::cout << t.name << "\t" << t.role << "\t" << t.created_at << "\n";
      return 0;
    }
    if (a->name.empty()) return fail("token", a->verb + " needs a token NAME\n" + kTokenUsage);
    if (a->verb == "add") {
      if (a->role.empty()) return fail("token", "add needs --role viewer|operator|admin");
      std::cout << store.add_token(a->name, a->role) << "\n";
      std::cerr << "token " << a->name << " (" << a->role << "): shown once, keep it safe\n";
      return 0;
    }
    if (a->verb == "remove") {
      if (!store.remove_token(a->name)) return fail("token", "no token '" + a->name + "'", 1);
      return 0;
    }
    return fail("token", "unknown verb '" + a->verb + "' (known: add, list, remove)");
  } catch (const std::invalid_argument& e) {
    return fail("token", e.what());
  } catch (const std::exception& e) {
    return fail("token", e.what(), 1);
  }
}

}  // namespace matbench::cli
