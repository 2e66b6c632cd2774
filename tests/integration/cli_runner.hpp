#pragma once
// Runs the `hybridtrack` program for end-to-end tests and gives each test a temp folder.
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <sys/wait.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace hybridtrack::testing {

/// One start-up calibration cache for the end-to-end tests (keyed by its inputs, written
/// atomically), so that only the first test that runs a scenario fits it.
inline std::string cache_dir() {
  return (std::filesystem::temp_directory_path() / "hybridtrack-cli-calibration-cache").string();
}

struct CliResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

/// Runs `hybridtrack ARGS` through /bin/sh; `shell_prefix` goes before the program (e.g.
/// "ulimit -f 100; exec ").
inline CliResult run(const std::string& args, const std::string& shell_prefix = "") {
  const std::string cmd = shell_prefix + std::string(HYBRIDTRACK_EXE) + " " + args + " 2>&1";
  CliResult r;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() /
           ("hybridtrack-cli-" + std::string(info->test_suite_name()) + "-" + std::string(info->name()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  void write(const std::string& name, const std::string& text) const { std::ofstream(dir_ / name) << text; }
  std::string read(const std::string& name) const {
    std::ifstream in(dir_ / name);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  nlohmann::json read_json(const std::string& name) const {
    std::ifstream in(dir_ / name);
    return nlohmann::json::parse(in);
  }
  std::filesystem::path dir_;
};

}  // namespace hybridtrack::testing
