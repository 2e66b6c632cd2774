// End-to-end tests of `hybridtrack bench guarantee --worlds` and `bench guarantee-merge`:
// bad ranges and shards are input errors naming the value, a range over both splits is
// warned about, merges refuse overlapping or mismatched shards, and (WorldsRun, slower: two
// calibrations when not cached and four 130 s world runs, about 15 s in release; not in the
// sanitizer presets' short suite) two shards merge into exactly what one run over the same
// worlds prints and writes.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "cli_runner.hpp"
#include "hybridtrack/experiments/world_guarantee.hpp"
#include "support/synthetic_worlds_report.hpp"

namespace {

using hybridtrack::testing::cache_dir;
using hybridtrack::testing::Cli;
using hybridtrack::testing::CliResult;
using hybridtrack::testing::run;
using ::testing::HasSubstr;

using WorldsCli = Cli;

TEST_F(WorldsCli, BadRangesAndShardsAreInputErrorsNamingTheValue) {
  const auto expect_error = [](const std::string& args, const std::string& says) {
    const CliResult r = run("bench guarantee --quiet " + args);
    EXPECT_EQ(r.exit_code, 1) << args << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr(says)) << args;
  };
  expect_error("--worlds 1003-1000", "--worlds '1003-1000': the first world 1003 is after the last 1000");
  expect_error("--worlds 0-3", "world seed 0 is outside the world ranges (train 1-999, test 1000-1999)");
  expect_error("--worlds 1990-2005", "world seed 2005 is outside");
  expect_error("--worlds 1000..1003", "'1000..1003' is not a range of world seeds");
  expect_error("--worlds 1000-1003 --shard 5/4", "--shard '5/4': shard 5 is not one of 1..4");
  expect_error("--worlds 1000-1003 --shard 0/4", "shard 0 is not one of 1..4");
  expect_error("--worlds 1000-1003 --shard 1/0", "'1/0': N = 0 shards");
  expect_error("--worlds 1000-1003 --shard two/4", "'two/4' is not a shard i/N");
  // A range over both splits is warned about (here before the shard is refused).
  const CliResult mixed = run("bench guarantee --quiet --worlds 998-1001 --shard 9/2");
  EXPECT_EQ(mixed.exit_code, 1) << mixed.output;
  EXPECT_THAT(mixed.output, HasSubstr("warning: --worlds 998-1001 mixes the train (1-999) and test (1000-1999)"));
  // --worlds runs each world with its own noise seed; --shard needs --worlds.
  EXPECT_EQ(run("bench guarantee --worlds 1000-1001 --seeds 3").exit_code, 2);
  EXPECT_EQ(run("bench guarantee --shard 1/2").exit_code, 2);
}

TEST_F(WorldsCli, MergeRefusesOverlapsAndMismatchedSettingsAndPrintsTheWhole) {
  using hybridtrack::experiments::worlds_report_json;
  using hybridtrack::testing::synthetic_report;
  write("a.json", worlds_report_json(synthetic_report({1000, 1002}, "1000-1003", "1/2")));
  write("b.json", worlds_report_json(synthetic_report({1001, 1003}, "1000-1003", "2/2")));
  write("c.json", worlds_report_json(synthetic_report({1002}, "1000-1003", "1/2")));
  auto long_run = synthetic_report({1003}, "1003");
  long_run.settings.duration_s = 600.0;
  write("d.json", worlds_report_json(long_run));
  write("whole.json", worlds_report_json(synthetic_report({1000, 1001, 1002, 1003}, "1000-1003")));

  CliResult r = run("bench guarantee-merge " + path("a.json") + " " + path("c.json"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("world 1002 is in both " + path("a.json") + " and " + path("c.json")));
  r = run("bench guarantee-merge " + path("a.json") + " " + path("d.json"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr(path("d.json") + ": duration_s 600 differs from " + path("a.json") + "'s 130"));
  write("bad.json", "{\"format\": \"hybridtrack-guarantee-worlds\", \"version\": 1}");
  r = run("bench guarantee-merge " + path("a.json") + " " + path("bad.json"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr(path("bad.json") + ": no 'settings'"));

  r = run("bench guarantee-merge " + path("b.json") + " " + path("a.json") + " --out " + path("m.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string table =
      hybridtrack::experiments::format_worlds_report(synthetic_report({1000, 1001, 1002, 1003}, "1000-1003"));
  EXPECT_EQ(r.output.substr(0, table.size()), table);
  EXPECT_THAT(r.output, HasSubstr("guarantee over 4 worlds (test: 1000-1003)"));
  nlohmann::json merged = read_json("m.json"), whole = read_json("whole.json");
  whole["wall_s"] = merged["wall_s"];  // a merge sums its parts' wall times
  EXPECT_EQ(merged, whole);
}

/// `j` without what differs from run to run: wall times, engine costs, where the
/// calibration came from (fitted the first time, cached after).
nlohmann::json without_timing(nlohmann::json j) {
  j.erase("wall_s");
  for (auto& w : j["worlds"]) {
    w.erase("wall_s");
    w.erase("calibration");
    for (const char* mode : {"arbitration", "fused"}) {
      for (const char* key : {"cost_per_sample_ns", "latency_p50_us", "latency_p99_us", "latency_max_us"}) {
        w[mode].erase(key);
      }
    }
  }
  return j;
}

using WorldsRun = Cli;

TEST_F(WorldsRun, TwoShardsMergeIntoWhatOneRunOverTheSameWorldsGives) {
  // Every run below reads the calibrations from the cache: a freshly fitted calibration and
  // its cached copy differ in their last bits, and so would the figures.
  const std::string cache = " --quiet --cache-dir " + cache_dir();
  const CliResult warm = run("bench guarantee --worlds 1000-1001 --duration 1 --jobs 2" + cache);
  ASSERT_EQ(warm.exit_code, 0) << warm.output;
  const std::string common = "bench guarantee --worlds 1000-1001 --duration 130" + cache;
  const CliResult whole = run(common + " --jobs 2 --out " + path("whole.json"));
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  const CliResult first = run(common + " --shard 1/2 --out " + path("s1.json"));
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const CliResult second = run(common + " --shard 2/2 --jobs 1 --out " + path("s2.json"));
  ASSERT_EQ(second.exit_code, 0) << second.output;
  EXPECT_THAT(first.output, HasSubstr("guarantee over 1 world (test: 1000; shard 1/2), 130 s each"));
  const CliResult merged =
      run("bench guarantee-merge " + path("s2.json") + " " + path("s1.json") + " --out " + path("merged.json"));
  ASSERT_EQ(merged.exit_code, 0) << merged.output;

  // The same table, up to the wall-time line.
  const auto table = [](const std::string& out) { return out.substr(0, out.rfind("  (")); };
  EXPECT_EQ(table(merged.output), table(whole.output));
  EXPECT_THAT(whole.output, HasSubstr("guarantee over 2 worlds (test: 1000-1001), 130 s each"));
  EXPECT_THAT(whole.output, HasSubstr("worlds meeting each target (of 2)"));
  const nlohmann::json w = read_json("whole.json"), m = read_json("merged.json");
  EXPECT_EQ(without_timing(m), without_timing(w));
  ASSERT_EQ(w["worlds"].size(), 2u);
  EXPECT_EQ(w["settings"]["splits"], nlohmann::json::array({"test"}));
  for (const auto& world : w["worlds"]) {
    EXPECT_EQ(world["noise_seed"], world["world"].get<int>() + 1);
    EXPECT_EQ(world["split"], "test");
    for (const char* mode : {"arbitration", "fused"}) {
      const auto& f = world[mode];
      EXPECT_EQ(f["visible"]["served"].get<int>() + f["occluded"]["served"].get<int>(), f["served"].get<int>());
      EXPECT_LE(f["violations"].size(), 50u);
      EXPECT_GE(f["violation_count"].get<int>(), static_cast<int>(f["violations"].size()));
    }
  }

  // A shard twice overlaps itself.
  const CliResult twice = run("bench guarantee-merge " + path("s1.json") + " " + path("s1.json"));
  EXPECT_EQ(twice.exit_code, 1) << twice.output;
  EXPECT_THAT(twice.output, HasSubstr("world 1000 is in both"));
}

}  // namespace
