// End-to-end tests of `hybridtrack run` (the live hybrid tracker on the simulated or-case)
// and `hybridtrack bench guarantee`. They share one calibration cache, so only the first
// start-up fits a calibration.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "cli_runner.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/recording.hpp"

namespace {

using hybridtrack::testing::Cli;
using hybridtrack::testing::CliResult;
using hybridtrack::testing::cache_dir;
using hybridtrack::testing::run;

class RunCli : public Cli {
 protected:
  /// A configuration that uses the shared cache and serves on a free port (tests run in
  /// parallel), plus `extra` TOML.
  std::string config(const std::string& extra = "") const {
    write("run.toml", "[calibration]\ncache_dir = \"" + cache_dir() + "\"\n" + extra + "\n[server]\nport = 0\n");
    return path("run.toml");
  }
};

TEST_F(RunCli, RunsTheDefaultForADurationAndWritesItsOutputs) {
  const CliResult r = run("run --config " + config() + " --duration 5 --speed 0 --view none --summary-json " +
                          path("summary.json") + " --poses-csv " + path("poses.csv"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("or-case"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("done after"), std::string::npos) << r.output;
  const nlohmann::json s = nlohmann::json::parse(read("summary.json"));
  EXPECT_EQ(s["mode"], "fused");
  EXPECT_FALSE(s["interrupted"].get<bool>());
  ASSERT_TRUE(s["tools"].contains("Stylus")) << s.dump();
  ASSERT_TRUE(s["tools"].contains("Reference")) << s.dump();
  for (const char* tool : {"Stylus", "Reference"}) {
    const auto& t = s["tools"][tool];
    // 5 s at 144 + 50 frames per second: one pose per frame.
    EXPECT_GT(t["served"].get<int>(), 900) << tool;
    EXPECT_GT(t["ok_share"].get<double>(), 0.5) << tool;
    EXPECT_EQ(t["ok_above_limit"].get<int>(), 0) << tool << ": an Ok pose above the 2 mm limit";
  }
  // One CSV row per served pose, each with a status and a bound.
  std::istringstream csv(read("poses.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("t,tool,source,status,", 0), 0u) << line;
  int rows = 0, ok = 0;
  while (std::getline(csv, line)) {
    ++rows;
    if (line.find(",OK,") != std::string::npos) ++ok;
  }
  EXPECT_EQ(rows, s["tools"]["Stylus"]["served"].get<int>() + s["tools"]["Reference"]["served"].get<int>());
  EXPECT_GT(ok, rows / 2);
}

TEST_F(RunCli, ArbitrationModeRunsTheBaseline) {
  const CliResult r = run("run --config " + config("[fusion]\nmode = \"arbitration\"\n") +
                          " --duration 3 --speed 0 --view none --summary-json " + path("s.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(read("s.json"))["mode"], "arbitration");
}

TEST_F(RunCli, ConfigErrorsNameTheKeyAndLine) {
  const CliResult r = run("run --config " + config("[fusion]\nerror_limit = 2.0\n") + " --duration 1 --view none");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("line 4"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("fusion.error_limit"), std::string::npos) << r.output;
}

TEST_F(RunCli, AnUnknownReferenceToolIsRefused) {
  const CliResult r =
      run("run --config " + config("[fusion]\nreference = \"Patient\"\n") + " --duration 1 --speed 0 --view none");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("'Patient'"), std::string::npos) << r.output;
}

TEST_F(RunCli, BadCommandLineValuesAreUsageErrors) {
  EXPECT_EQ(run("run --mode kalman").exit_code, 2);
  EXPECT_EQ(run("run --duration -1").exit_code, 2);
  EXPECT_EQ(run("run --view fancy").exit_code, 2);
  EXPECT_EQ(run("run --config " + path("missing.toml")).exit_code, 2);
}

TEST_F(RunCli, ServesPosesRelativeToAPatientReference) {
  const CliResult r = run("run --config " + config("[fusion]\nreference = \"Reference\"\n") +
                          " --duration 3 --speed 0 --view none --summary-json " + path("s.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // or-case's small 4-LED reference is seen with about 0.5 deg of orientation noise, which
  // becomes about 1.6 mm at the stylus 200 mm away: relative poses are served, but their bounds
  // say they are not within the 2 mm limit, and none is Ok above it.
  const nlohmann::json s = nlohmann::json::parse(read("s.json"));
  EXPECT_GT(s["tools"]["Stylus"]["served"].get<int>(), 500);
  EXPECT_EQ(s["tools"]["Stylus"]["ok_above_limit"].get<int>(), 0);
  EXPECT_EQ(s["tools"]["Stylus"]["ok_above_bound"].get<int>(), 0);
}

TEST_F(RunCli, BenchGuaranteeWritesBothModes) {
  const CliResult r = run("bench guarantee --seeds 2 --duration 100 --quiet --cache-dir " + cache_dir() + " --out " +
                          path("g.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json g = nlohmann::json::parse(read("g.json"));
  for (const char* mode : {"arbitration", "fused"}) {
    ASSERT_TRUE(g.contains(mode)) << g.dump();
    for (const char* key : {"served", "ok_share", "ok_error_mean_mm", "ok_error_p95_mm", "ok_error_p99_mm",
                            "ok_error_max_mm", "ok_above_2mm", "tools", "cost_per_sample_ns", "latency_p50_us"}) {
      EXPECT_TRUE(g[mode].contains(key)) << mode << " lacks " << key;
    }
  }
  EXPECT_EQ(g["fused"]["served"], g["arbitration"]["served"]);
  EXPECT_EQ(g["fused"]["ok_above_2mm"].get<int>(), 0) << g["fused"].dump();
  // Two occlusions in the first 100 s: only the fused mode bridges them (most of them: the
  // bound carries the allowance the calibration measured on its held-out occlusions).
  EXPECT_GT(g["fused"]["ok_share"].get<double>(), g["arbitration"]["ok_share"].get<double>());
  EXPECT_GT(g["fused"]["occluded"]["ok_share"].get<double>(), 0.6);
}

TEST_F(RunCli, ADiskThatFillsMidRunIsReportedAtOnceTrackingGoesOnAndTheFileLoads) {
  // The file size limit stands in for a full disk: writes past 3 MB (sh counts 512-byte
  // blocks) fail with EFBIG, as they would with ENOSPC; about 8 MB would be written. The
  // start-up calibration is cached first: its own run writes larger files than that.
  const CliResult warm = run("run --config " + config() + " --duration 0.1 --speed 0 --view none --no-server");
  ASSERT_EQ(warm.exit_code, 0) << warm.output;
  const CliResult r = run("run --config " + config() + " --duration 20 --speed 4 --view none --record " +
                              path("rec.igs.mha") + " --summary-json " + path("s.json"),
                          "trap '' XFSZ; ulimit -f 6000; exec ");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  // Logged at once ("[error] ..."), and again at the end with how much is missing.
  EXPECT_THAT(r.output, ::testing::HasSubstr("[error] output.record: " + path("rec.igs.mha") + ": cannot write frames"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("error: output.record: "));
  EXPECT_THAT(r.output, ::testing::HasSubstr("are not in the file; the first failure"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("File too large; tracking goes on"));
  // Navigation did not stop: the whole run was served (3880 pose sets; fewer when a sanitizer
  // build cannot keep the pace and the pipeline drops), as well as without a recording: the
  // Stylus is Ok 90.3 % of these 20 s with --speed 0 and without a recording (the moving
  // Stylus carries the clock's share of its bound), 86.0 % under TSan in CI.
  const nlohmann::json s = nlohmann::json::parse(read("s.json"));
  EXPECT_NEAR(s["simulated_s"].get<double>(), 20.0, 0.1);
  for (const char* tool : {"Stylus", "Reference"}) {
    EXPECT_GT(s["tools"][tool]["served"].get<int>(), 1900) << tool;
    EXPECT_GT(s["tools"][tool]["ok_share"].get<double>(), 0.8) << tool;
    EXPECT_EQ(s["tools"][tool]["ok_above_limit"].get<int>(), 0) << tool;
  }
  // The summary says how much of the recording is in the file, and the file holds exactly that.
  const auto written = s["record"]["frames"].get<std::size_t>();
  const auto unwritten = s["record"]["unwritten"].get<std::size_t>();
  EXPECT_GT(written, 0u);
  EXPECT_GT(unwritten, 0u);
  EXPECT_THAT(r.output, ::testing::HasSubstr(std::to_string(unwritten) + " more are not in the file (writes failed)"));
  auto file = hybridtrack::io::read_sequence_file(path("rec.igs.mha"));
  ASSERT_TRUE(file) << file.error().message;
  EXPECT_EQ(file->frames.size(), written);
  auto recording = hybridtrack::io::read_recording(path("rec.igs.mha"));
  ASSERT_TRUE(recording) << recording.error().message;
  EXPECT_TRUE(recording->truncation.empty()) << recording->truncation;
}

}  // namespace
