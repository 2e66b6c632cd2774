// The multi-world guarantee: shards partition their range, bad ranges and shards are refused
// naming the value, totals have known answers, merges refuse overlaps and mismatched
// settings and give what one run gives, the JSON reads back to the same report, and the
// runner (threads, violations, failures) on two worlds' first seconds.
#include "hybridtrack/experiments/world_guarantee.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "hybridtrack/simdevices/scenario_calibration.hpp"
#include "support/synthetic_worlds_report.hpp"

namespace hybridtrack::experiments {
namespace {

using hybridtrack::testing::synthetic_report;
using ::testing::HasSubstr;

TEST(WorldShards, TheShardsOfARangeCoverItExactlyOnce) {
  for (const WorldRange range : {WorldRange{1000, 1000}, WorldRange{1000, 1003}, WorldRange{1, 999},
                                 WorldRange{995, 1005}, WorldRange{1, 1999}}) {
    for (const std::uint64_t n : {1u, 2u, 3u, 7u, 50u, 2000u}) {
      std::map<std::uint64_t, int> seen;
      for (std::uint64_t i = 1; i <= n; ++i) {
        const std::vector<std::uint64_t> part = shard_worlds(range, Shard{i, n});
        for (std::size_t k = 0; k < part.size(); ++k) {
          ++seen[part[k]];
          EXPECT_EQ((part[k] - range.first) % n, i - 1) << "world " << part[k] << " in shard " << i << "/" << n;
          if (k > 0) {
            EXPECT_LT(part[k - 1], part[k]);
          }
        }
      }
      ASSERT_EQ(seen.size(), range.last - range.first + 1) << range.first << "-" << range.last << " in " << n;
      EXPECT_EQ(seen.begin()->first, range.first);
      EXPECT_EQ(seen.rbegin()->first, range.last);
      for (const auto& [world, times] : seen) EXPECT_EQ(times, 1) << "world " << world << " in " << n << " shards";
    }
  }
  EXPECT_EQ(shard_worlds(WorldRange{1000, 1009}, Shard{3, 4}), (std::vector<std::uint64_t>{1002, 1006}));
}

TEST(WorldShards, GoodRangesAndShardsParse) {
  auto r = parse_world_range("1000-1003");
  ASSERT_TRUE(r.has_value()) << r.error().message;
  EXPECT_EQ(r->first, 1000u);
  EXPECT_EQ(r->last, 1003u);
  r = parse_world_range("1500");
  ASSERT_TRUE(r.has_value()) << r.error().message;
  EXPECT_EQ(r->first, 1500u);
  EXPECT_EQ(r->last, 1500u);
  auto s = parse_shard("2/8");
  ASSERT_TRUE(s.has_value()) << s.error().message;
  EXPECT_EQ(s->index, 2u);
  EXPECT_EQ(s->count, 8u);
}

TEST(WorldShards, BadRangesAndShardsAreRefusedNamingTheValue) {
  const auto range_error = [](const char* text) {
    auto r = parse_world_range(text);
    EXPECT_FALSE(r.has_value()) << text;
    return r ? std::string() : r.error().message;
  };
  EXPECT_THAT(range_error("1003-1000"), HasSubstr("the first world 1003 is after the last 1000"));
  EXPECT_THAT(range_error("0-3"), HasSubstr("world seed 0 is outside"));
  EXPECT_THAT(range_error("1000-2000"), HasSubstr("world seed 2000 is outside"));
  EXPECT_THAT(range_error("1000-"), HasSubstr("'1000-' is not a range"));
  EXPECT_THAT(range_error("a-b"), HasSubstr("'a-b'"));
  EXPECT_THAT(range_error("-5"), HasSubstr("'-5'"));
  const auto shard_error = [](const char* text) {
    auto s = parse_shard(text);
    EXPECT_FALSE(s.has_value()) << text;
    return s ? std::string() : s.error().message;
  };
  EXPECT_THAT(shard_error("3/2"), HasSubstr("shard 3 is not one of 1..2"));
  EXPECT_THAT(shard_error("0/2"), HasSubstr("shard 0 is not one of 1..2"));
  EXPECT_THAT(shard_error("1/0"), HasSubstr("N = 0 shards"));
  EXPECT_THAT(shard_error("2"), HasSubstr("'2' is not a shard i/N"));
  EXPECT_THAT(shard_error("x/4"), HasSubstr("'x/4'"));
}

TEST(WorldShards, SplitsAreNamedTrainBeforeTest) {
  const std::vector<std::uint64_t> mixed{1000, 999}, test{1000, 1001}, none{0};
  EXPECT_EQ(splits_label(world_splits(mixed)), "train+test");
  EXPECT_EQ(splits_label(world_splits(test)), "test");
  EXPECT_EQ(splits_label(world_splits(none)), "");
}

TEST(WorldsTotals, KnownAnswerOfTwoWorlds) {
  // synthetic_world(1000) and (1001) (k = world % 17 = 14, 15). Fused: 9140 and 9150 Ok
  // poses of 10000, 2 and 0 beyond their bound, 0 and 1 beyond 2 mm; the second world is
  // given 20 beyond its bound (0.22 %: beyond the 0.1 % target) and a 4.5 mm pose.
  WorldsReport r = synthetic_report({1000, 1001}, "1000-1001");
  r.worlds[1].modes[1].all.ok_above_bound = 20;
  r.worlds[1].modes[1].all.ok_error_max_mm = 4.5;
  r.worlds[1].modes[1].all.ok_excess_max_mm = 3.0;
  const WorldsTotals t = compute_totals(r);
  ASSERT_EQ(t.worlds, 2u);
  ASSERT_EQ(t.modes.size(), 2u);
  const ModeTotals& fused = t.modes[1];
  EXPECT_EQ(fused.mode, fusion::FusionMode::Fused);
  const SplitTotals& all = fused.tools_together.all;
  EXPECT_EQ(all.served, 20000u);
  EXPECT_EQ(all.ok, 18290u);
  EXPECT_DOUBLE_EQ(all.ok_share, 18290.0 / 20000.0);
  EXPECT_EQ(all.ok_above_bound, 2u + 20u);
  EXPECT_EQ(all.ok_above_claim, 0u + 1u);
  EXPECT_DOUBLE_EQ(all.worst_world_above_bound_share, 20.0 / 9150.0);
  EXPECT_EQ(all.worst_world, 1001u);
  EXPECT_EQ(all.worlds_above_bound_limit, 1u);
  EXPECT_DOUBLE_EQ(all.error_max_mm, 4.5);
  EXPECT_DOUBLE_EQ(all.excess_max_mm, 3.0);
  EXPECT_EQ(fused.worlds_without_claim_breaks, 1u);  // world 1000
  EXPECT_EQ(fused.worlds_within_bound_limit, 1u);    // world 1000: 2 of 9140
  EXPECT_EQ(fused.violation_count, 1u + 2u);         // listed: world % 3
  // The Stylus' visible Ok share: 3620 and 3600 of 4000, both >= 90 %.
  EXPECT_EQ(fused.worlds_target_tool_visible, 2u);
  ASSERT_EQ(fused.tools.size(), 2u);
  EXPECT_EQ(fused.tools[1].name, "Stylus");
  EXPECT_EQ(fused.tools[1].visible.ok, 3620u + 3600u);
  // No occluded pose of the reference: no share, no worst world.
  EXPECT_TRUE(std::isnan(fused.tools[0].occluded.ok_share));
  EXPECT_TRUE(std::isnan(fused.tools[0].occluded.worst_world_above_bound_share));
  // Arbitration: 54 of 8140 and 55 of 8150 beyond their bound (0.7 %); Stylus 3500 of 4000 visible.
  const ModeTotals& arbitration = t.modes[0];
  EXPECT_EQ(arbitration.worlds_within_bound_limit, 0u);
  EXPECT_EQ(arbitration.tools_together.all.worlds_above_bound_limit, 2u);
  EXPECT_EQ(arbitration.tools_together.all.ok_above_bound, 54u + 55u);
  EXPECT_EQ(arbitration.worlds_target_tool_visible, 0u);
}

TEST(WorldsReport, JsonReadsBackToTheSameReport) {
  const WorldsReport r = synthetic_report({999, 1000, 1001}, "999-1001", "2/3");
  const std::string text = worlds_report_json(r);
  auto back = parse_worlds_report_json(text, "r.json");
  ASSERT_TRUE(back.has_value()) << back.error().message;
  EXPECT_EQ(worlds_report_json(*back), text);
  ASSERT_EQ(back->worlds.size(), 3u);
  EXPECT_EQ(back->settings.shard, "2/3");
  EXPECT_EQ(back->worlds[0].split, sim::WorldSplit::Train);
  const ModeFigures& fused = back->worlds[1].modes[1];
  const ModeFigures& original = r.worlds[1].modes[1];
  EXPECT_EQ(fused.all.ok, original.all.ok);
  EXPECT_EQ(fused.all.ok_error_max_mm, original.all.ok_error_max_mm);  // exact: shortest round-trip digits
  EXPECT_EQ(fused.tools[1].visible.ok, original.tools[1].visible.ok);
  EXPECT_TRUE(std::isnan(fused.latency_max_us));
  ASSERT_EQ(fused.violations.size(), original.violations.size());
  const Violation& v = back->worlds[2].modes[1].violations[1];
  const Violation& w = r.worlds[2].modes[1].violations[1];
  EXPECT_EQ(v.tool, w.tool);
  EXPECT_EQ(v.t_s, w.t_s);
  EXPECT_EQ(v.source, w.source);
  EXPECT_EQ(v.flags, w.flags);
  EXPECT_EQ(v.reason, w.reason);
  EXPECT_THAT(v.reason, HasSubstr("occluded, age 0.50 s"));
  EXPECT_TRUE(std::isnan(v.age_s));  // +inf is written as null
  EXPECT_EQ(format_worlds_report(*back), format_worlds_report(r));
  EXPECT_THAT(format_worlds_report(r), HasSubstr("train+test"));
}

TEST(WorldsReport, ReadingNamesTheMissingOrWrongKey) {
  const std::string text = worlds_report_json(synthetic_report({1000}, "1000"));
  auto drop = [&](const std::string& what, const std::string& with) {
    std::string t = text;
    const std::size_t at = t.find(what);
    EXPECT_NE(at, std::string::npos) << what;
    t.replace(at, what.size(), with);
    auto r = parse_worlds_report_json(t, "s.json");
    EXPECT_FALSE(r.has_value()) << what;
    return r ? std::string() : r.error().message;
  };
  EXPECT_THAT(drop("\"violation_count\"", "\"violation_counts\""),
              HasSubstr("s.json: no 'worlds[0].arbitration.violation_count'"));
  EXPECT_THAT(drop("\"duration_s\": 130.0", "\"duration_s\": \"130\""),
              HasSubstr("'settings.duration_s' is not a number"));
  EXPECT_THAT(drop("hybridtrack-guarantee-worlds", "something"), HasSubstr("not a multi-world guarantee report"));
  auto r = parse_worlds_report_json("{", "broken.json");
  ASSERT_FALSE(r.has_value());
  EXPECT_THAT(r.error().message, HasSubstr("broken.json: not JSON"));
}

TEST(WorldsMerge, RefusesOverlappingWorldsAndDifferentSettings) {
  const std::vector<std::string> names{"a.json", "b.json"};
  {
    const std::vector<WorldsReport> parts{synthetic_report({1000, 1001}, "1000-1003"),
                                          synthetic_report({1001, 1002}, "1000-1003")};
    auto m = merge_worlds_reports(parts, names);
    ASSERT_FALSE(m.has_value());
    EXPECT_THAT(m.error().message, HasSubstr("world 1001 is in both a.json and b.json"));
  }
  const auto mismatch = [&](auto change) {
    std::vector<WorldsReport> parts{synthetic_report({1000}, "1000-1001", "1/2"),
                                    synthetic_report({1001}, "1000-1001", "2/2")};
    change(parts[1].settings);
    auto m = merge_worlds_reports(parts, names);
    EXPECT_FALSE(m.has_value());
    return m ? std::string() : m.error().message;
  };
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.duration_s = 600.0; }),
              HasSubstr("b.json: duration_s 600 differs from a.json's 130"));
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.claim_mm = 1.0; }), HasSubstr("claim_mm 1 differs"));
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.bound_margin_mm = 0.5; }), HasSubstr("bound_margin_mm 0.5"));
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.generator_version += 1; }), HasSubstr("generator_version " + std::to_string(sim::kWorldGeneratorVersion + 1) + " differs"));
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.calibration = "file cal.json"; }),
              HasSubstr("calibration 'file cal.json' differs"));
  EXPECT_THAT(mismatch([](WorldsSettings& s) { s.modes = {fusion::FusionMode::Fused}; }), HasSubstr("modes fused"));
  // Another program version only warns.
  std::vector<WorldsReport> parts{synthetic_report({1000}, "1000-1001", "1/2"),
                                  synthetic_report({1001}, "1000-1001", "2/2")};
  parts[1].settings.program_version = "0.2.0";
  std::vector<std::string> warnings;
  auto m = merge_worlds_reports(parts, names, &warnings);
  ASSERT_TRUE(m.has_value()) << m.error().message;
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], HasSubstr("b.json was written by version 0.2.0"));
}

TEST(WorldsMerge, ShardsMergeIntoTheReportOfTheWholeRange) {
  const WorldRange range{998, 1004};
  const WorldsReport whole = synthetic_report(shard_worlds(range, Shard{}), "998-1004");
  std::vector<WorldsReport> parts;
  std::vector<std::string> names;
  for (std::uint64_t i = 3; i >= 1; --i) {  // in any order
    parts.push_back(synthetic_report(shard_worlds(range, Shard{i, 3}), "998-1004", std::to_string(i) + "/3"));
    names.push_back(std::to_string(i) + ".json");
  }
  std::vector<std::string> warnings;
  auto merged = merge_worlds_reports(parts, names, &warnings);
  ASSERT_TRUE(merged.has_value()) << merged.error().message;
  EXPECT_TRUE(warnings.empty()) << warnings[0];
  EXPECT_EQ(worlds_report_json(*merged), worlds_report_json(whole));
  EXPECT_EQ(format_worlds_report(*merged), format_worlds_report(whole));
  // Two of three shards: merged, with a warning naming what is missing.
  parts.pop_back();
  names.pop_back();
  merged = merge_worlds_reports(parts, names, &warnings);
  ASSERT_TRUE(merged.has_value()) << merged.error().message;
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_THAT(warnings[0], HasSubstr("hold 4 of the 7 worlds of 998-1004: missing 998, 1001, 1004"));
}

/// A quick calibration of a world: its first 40 s (the free-hand sweep starts at 3 s), each
/// world once per test program, in a folder of this process and world.
Result<WorldCalibration> quick_calibration(const sim::Scene& scene, const std::string& scenario) {
  static std::mutex lock;
  static std::map<std::string, WorldCalibration> done;
  {
    const std::scoped_lock guard(lock);
    if (auto it = done.find(scenario); it != done.end()) return it->second;
  }
  simdevices::ScenarioCalibrationOptions o;
  o.calibrate_until_s = 40.0;
  o.run_dir = std::filesystem::temp_directory_path() /
              ("hybridtrack-quick-calibration-" + std::to_string(static_cast<long>(::getpid())) + "-" +
               scenario.substr(scenario.find(':') + 1));
  auto c = simdevices::calibrate_scenario(scene, o);
  std::filesystem::remove_all(o.run_dir);
  if (!c) return std::unexpected(c.error());
  WorldCalibration out{std::move(c->calibration), "quick: 40 s", ""};
  const std::scoped_lock guard(lock);
  done.emplace(scenario, out);
  return out;
}

TEST(WorldsRunner, ThreadsGiveWhatOneThreadGivesAndEveryViolationIsCounted) {
  WorldsOptions o;
  o.worlds = {1000, 1001};
  o.settings.range = "1000-1001";
  o.settings.duration_s = 4.0;
  // A bound margin below zero makes every Ok pose break its bound: the count must be the Ok
  // count, and the list the worst `max_violations` of them.
  o.settings.bound_margin_mm = -100.0;
  o.settings.max_violations = 5;
  o.calibrate = quick_calibration;
  std::vector<std::pair<std::size_t, std::size_t>> progress;
  o.progress = [&](std::size_t done, std::size_t total) { progress.emplace_back(done, total); };
  o.jobs = 2;
  auto two = run_worlds(o);
  ASSERT_TRUE(two.has_value()) << two.error().message;
  EXPECT_EQ(progress, (std::vector<std::pair<std::size_t, std::size_t>>{{1, 2}, {2, 2}}));
  o.jobs = 1;
  o.progress = nullptr;
  auto one = run_worlds(o);
  ASSERT_TRUE(one.has_value()) << one.error().message;
  EXPECT_EQ(format_worlds_report(*two), format_worlds_report(*one));
  ASSERT_EQ(two->worlds.size(), 2u);
  for (const WorldEntry& w : two->worlds) {
    EXPECT_EQ(w.noise_seed, w.world + 1);
    EXPECT_EQ(w.duration_s, 4.0);
    ASSERT_EQ(w.modes.size(), 2u);
    for (const ModeFigures& m : w.modes) {
      ASSERT_GT(m.all.ok, 5u) << w.world;
      EXPECT_EQ(m.violation_count, m.all.ok) << w.world;
      EXPECT_EQ(m.all.ok_above_bound, m.all.ok);
      EXPECT_EQ(m.visible.ok + m.occluded.ok, m.all.ok);
      EXPECT_EQ(m.visible.served + m.occluded.served, m.all.served);
      ASSERT_EQ(m.violations.size(), 5u);
      EXPECT_EQ(m.violations[0].error_mm, m.all.ok_error_max_mm);
      for (std::size_t i = 0; i < m.violations.size(); ++i) {
        const Violation& v = m.violations[i];
        EXPECT_EQ(v.mode, m.mode);
        EXPECT_EQ(v.seed, w.noise_seed);
        EXPECT_TRUE(v.beyond_bound);
        EXPECT_EQ(v.beyond_claim, v.error_mm > 2.0);
        EXPECT_THAT(v.reason, HasSubstr("its bound"));
        if (i > 0) {
          EXPECT_GE(m.violations[i - 1].error_mm, v.error_mm);
        }
      }
    }
  }
}

TEST(WorldsRunner, AWorldThatCannotBeCalibratedIsRefusedAndTheOthersRun) {
  WorldsOptions o;
  o.worlds = {1000, 1001};
  o.settings.range = "1000-1001";
  o.settings.duration_s = 4.0;
  o.jobs = 2;
  o.calibrate = [](const sim::Scene& scene, const std::string& scenario) -> Result<WorldCalibration> {
    if (scenario == "world:1001") return fail(ErrorCode::NotFound, "no calibration for " + scenario);
    return quick_calibration(scene, scenario);
  };
  auto r = run_worlds(o);
  ASSERT_TRUE(r.has_value()) << r.error().message;
  ASSERT_EQ(r->worlds.size(), 2u);
  EXPECT_TRUE(r->worlds[0].refused.empty());
  EXPECT_EQ(r->worlds[0].modes.size(), 2u);
  EXPECT_THAT(r->worlds[1].refused, HasSubstr("no calibration for world:1001"));
  EXPECT_TRUE(r->worlds[1].modes.empty());
  // Counted apart: the totals and targets are over the world that ran.
  const WorldsTotals t = compute_totals(*r);
  EXPECT_EQ(t.worlds, 1u);
  EXPECT_EQ(t.refused, std::vector<std::uint64_t>{1001});
  ASSERT_EQ(t.modes.size(), 2u);
  EXPECT_EQ(t.modes[0].tools_together.all.served, r->worlds[0].modes[0].all.served);
  const std::string text = format_worlds_report(*r);
  EXPECT_THAT(text, HasSubstr("1001   test  | refused: no calibration for world:1001"));
  EXPECT_THAT(text, HasSubstr("refused (no calibration could be made, not run): 1 world: 1001"));
  EXPECT_THAT(text, HasSubstr("worlds meeting each target (of 1)"));
  // It reads back refused.
  auto back = parse_worlds_report_json(worlds_report_json(*r), "r.json");
  ASSERT_TRUE(back.has_value()) << back.error().message;
  EXPECT_EQ(back->worlds[1].refused, r->worlds[1].refused);
  EXPECT_EQ(format_worlds_report(*back), text);

  o.calibrate = nullptr;
  r = run_worlds(o);
  ASSERT_FALSE(r.has_value());
  EXPECT_THAT(r.error().message, HasSubstr("no calibrator"));
}

}  // namespace
}  // namespace hybridtrack::experiments
