#pragma once
// `hybridtrack ARGS` as a background process for end-to-end tests (servers, emulators),
// its stdout and stderr going to a log file the test reads while it runs.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace hybridtrack::testing {

/// `hybridtrack ARGS` running in the background, its output going to a file.
class Background {
 public:
  Background(const std::vector<std::string>& args, const std::string& log) : log_(log) {
    pid_ = ::fork();
    if (pid_ == 0) {
      std::FILE* out = std::freopen(log.c_str(), "w", stdout);
      if (out == nullptr || ::dup2(STDOUT_FILENO, STDERR_FILENO) < 0) ::_exit(127);
      std::vector<char*> argv;
      std::string exe = HYBRIDTRACK_EXE;
      argv.push_back(exe.data());
      std::vector<std::string> copy = args;
      for (std::string& a : copy) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(exe.c_str(), argv.data());
      ::_exit(127);
    }
  }
  ~Background() {
    if (pid_ > 0 && !waited_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  std::string output() const {
    std::ifstream in(log_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  /// The text after `key` up to the end of its line, once the log has it, waiting up to
  /// `timeout`; empty when it does not come (or the process ends first).
  std::string wait_for_line(const std::string& key, std::chrono::seconds timeout = std::chrono::seconds(120)) const {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      const std::string text = output();
      const std::size_t at = text.find(key);
      const std::size_t end = at == std::string::npos ? at : text.find('\n', at);
      if (end != std::string::npos) return text.substr(at + key.size(), end - at - key.size());
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        waited_ = true;
        return {};
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return {};
  }
  /// The port from "OpenIGTLink: serving on HOST:PORT", waiting up to `timeout`; 0 if none.
  int wait_for_port(std::chrono::seconds timeout = std::chrono::seconds(120)) const {
    const auto until = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < until) {
      const std::string text = output();
      const std::string key = "OpenIGTLink: serving on ";
      const std::size_t at = text.find(key);
      const std::size_t end = at == std::string::npos ? at : text.find('\n', at);
      if (end != std::string::npos) {
        const std::size_t colon = text.rfind(':', end);
        if (colon != std::string::npos && colon > at) return std::stoi(text.substr(colon + 1));
      }
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) return 0;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return 0;
  }
  void signal(int sig) const { ::kill(pid_, sig); }
  /// Waits for the exit; the exit code, or -1 when killed by a signal.
  int wait() {
    int status = 0;
    ::waitpid(pid_, &status, 0);
    waited_ = true;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  std::string log_;
  pid_t pid_ = -1;
  mutable bool waited_ = false;
};

}  // namespace hybridtrack::testing
