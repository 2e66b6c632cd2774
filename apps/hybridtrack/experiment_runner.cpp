// Worker threads over the experiment jobs; see experiment_runner.hpp.
#include "experiment_runner.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

extern char** environ;

namespace hybridtrack::app {
namespace {

/// The last non-empty line of a log (for the error message).
std::string last_line(const std::filesystem::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  return last;
}

/// Runs this executable with `step.args`, output into `step.log`; the exit code or an error.
Result<void> run_step(const std::string& job, const ExperimentStep& step) {
  std::error_code ec;
  std::filesystem::create_directories(step.log.parent_path(), ec);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, step.log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  const std::string exe = std::filesystem::read_symlink("/proc/self/exe", ec).string();
  std::vector<std::string> words{exe};
  words.insert(words.end(), step.args.begin(), step.args.end());
  std::vector<char*> argv;
  argv.reserve(words.size() + 1);
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, exe.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) {
    return fail(ErrorCode::Io,
                fmt::format("job {}: step '{}': cannot start {}: {}", job, step.label, exe, std::strerror(spawned)));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return fail(ErrorCode::Io, fmt::format("job {}: step '{}': waitpid failed", job, step.label));
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return {};
  const std::string how = WIFEXITED(status) ? fmt::format("exited with {}", WEXITSTATUS(status))
                                            : fmt::format("was killed by signal {}", WTERMSIG(status));
  return fail(ErrorCode::Io, fmt::format("job {}: step '{}' {} (log: {}): {}", job, step.label, how, step.log.string(),
                                         last_line(step.log)));
}

}  // namespace

Result<void> run_experiment_jobs(std::vector<ExperimentJob>& jobs, unsigned workers, bool progress) {
  const std::size_t n = jobs.size();
  std::vector<std::vector<std::size_t>> waits(n);
  for (std::size_t j = 0; j < n; ++j) {
    for (const std::string& name : jobs[j].after) {
      std::size_t k = 0;
      while (k < n && jobs[k].name != name) ++k;
      if (k == n)
        return fail(ErrorCode::InvalidArgument, fmt::format("job {}: waits for unknown job '{}'", jobs[j].name, name));
      waits[j].push_back(k);
    }
  }
  std::size_t units = 0;
  for (const ExperimentJob& j : jobs) units += j.steps.size() + (j.finish ? 1 : 0);

  enum class State { Waiting, Running, Done };
  std::vector<State> state(n, State::Waiting);
  std::mutex mutex;
  std::condition_variable changed;
  std::optional<Error> first_error;
  std::size_t units_done = 0;
  std::string current;
  const auto start = std::chrono::steady_clock::now();
  const bool tty = ::isatty(STDERR_FILENO) != 0;

  const auto draw = [&](bool final) {  // with the mutex held
    if (!progress) return;
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::size_t width = 30;
    const std::size_t filled = units ? units_done * width / units : width;
    const std::string line = fmt::format("experiment: [{}{}] {}/{} steps, {:.0f} s  {}", std::string(filled, '#'),
                                         std::string(width - filled, '.'), units_done, units, wall, current);
    if (tty) {
      fmt::print(stderr, "\r{:<110.110}{}", line, final ? "\n" : "");
    } else {
      fmt::print(stderr, "{}\n", line);
    }
    std::fflush(stderr);
  };
  const auto ready = [&](std::size_t j) {
    if (state[j] != State::Waiting) return false;
    for (std::size_t k : waits[j]) {
      if (state[k] != State::Done) return false;
    }
    return true;
  };

  const auto worker = [&] {
    std::unique_lock lock(mutex);
    for (;;) {
      std::size_t pick = n;
      changed.wait(lock, [&] {
        if (first_error) return true;
        bool running = false;
        for (std::size_t j = 0; j < n; ++j) {
          if (state[j] == State::Running) running = true;
          if (ready(j)) {
            pick = j;
            return true;
          }
        }
        return !running;  // all done, or the rest waits in a cycle
      });
      if (first_error || pick == n) {
        changed.notify_all();
        return;
      }
      state[pick] = State::Running;
      ExperimentJob& job = jobs[pick];
      Result<void> result;
      for (const ExperimentStep& step : job.steps) {
        current = job.name + ": " + step.label;
        draw(false);
        lock.unlock();
        result = run_step(job.name, step);
        lock.lock();
        if (!result) break;
        ++units_done;
      }
      if (result && job.finish) {
        current = job.name + ": tables and plots";
        draw(false);
        lock.unlock();
        result = job.finish();
        lock.lock();
        if (result) ++units_done;
      }
      if (!result) {
        if (!first_error) first_error = result.error();
      } else {
        state[pick] = State::Done;
      }
      draw(false);
      changed.notify_all();
    }
  };
  std::vector<std::thread> threads;
  for (unsigned w = 0; w < std::max(1U, workers); ++w) threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  {
    std::lock_guard lock(mutex);
    current = first_error ? "failed" : "done";
    draw(true);
  }
  if (first_error) return std::unexpected(*first_error);
  for (std::size_t j = 0; j < n; ++j) {
    if (state[j] != State::Done) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("job {}: its jobs to wait for never finish (a cycle)", jobs[j].name));
    }
  }
  return {};
}

}  // namespace hybridtrack::app
