// `hybridtrack experiment all --quick`: every experiment's JSON has its documented keys, the
// paper's method lands in the paper's ranges in our world (wide enough for seeds, tight
// enough to catch a broken world), and our methods are no worse beside it. Reads the output
// the `experiment_suite` CTest fixture writes.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>

namespace {

std::filesystem::path out_dir() {
  const char* dir = std::getenv("HYBRIDTRACK_EXPERIMENT_DIR");
  return dir == nullptr ? std::filesystem::path() : std::filesystem::path(dir);
}

nlohmann::json load(const std::string& name) {
  std::ifstream in(out_dir() / (name + ".json"));
  if (!in) return nullptr;
  return nlohmann::json::parse(in, nullptr, false);
}

#define LOAD_OR_SKIP(var, name)                                                                    \
  if (out_dir().empty()) GTEST_SKIP() << "run under CTest (the experiment_suite fixture writes it)"; \
  const nlohmann::json var = load(name);                                                           \
  ASSERT_TRUE((var).is_object()) << "no or bad " << (name) << ".json in " << out_dir()

double num(const nlohmann::json& j, const std::string& key) {
  EXPECT_TRUE(j.contains(key) && j[key].is_number()) << key << " in " << j.dump();
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : std::nan("");
}

const std::array<std::string, 5> kMethods{"uncorrected", "nearest", "trilinear", "poly", "rbf"};
const std::array<std::string, 2> kSets{"on_grid", "held_out"};
const std::array<std::string, 4> kThresholds{"0.5", "1.0", "1.5", "2.0"};

TEST(Experiment, Table1HasEveryMethodAndTestSetWithItsKeys) {
  LOAD_OR_SKIP(t, "table1");
  for (const std::string& m : kMethods) {
    for (const std::string& s : kSets) {
      ASSERT_TRUE(t.contains(m) && t[m].contains(s)) << m << "/" << s;
      for (const char* k : {"euclidean_mean_mm", "euclidean_sd_mm", "dx_mean_mm", "dy_mean_mm", "dz_mean_mm",
                            "orientation_mean_deg"}) {
        const double v = num(t[m][s], k);
        EXPECT_GE(v, 0.0) << m << "/" << s << "/" << k;
      }
    }
  }
}

TEST(Experiment, Table1UncorrectedIsThePapersAndEveryModelCorrectsIt) {
  LOAD_OR_SKIP(t, "table1");
  // The paper: 3.9 +- 0.9 mm uncorrected on its grid.
  const double raw = num(t["uncorrected"]["on_grid"], "euclidean_mean_mm");
  EXPECT_GT(raw, 3.0);
  EXPECT_LT(raw, 5.0);
  for (const std::string& s : kSets) {
    const double before = num(t["uncorrected"][s], "euclidean_mean_mm");
    for (const std::string m : {"nearest", "trilinear", "poly", "rbf"}) {
      EXPECT_LT(num(t[m][s], "euclidean_mean_mm"), 0.6 * before) << m << "/" << s;
      EXPECT_LT(num(t[m][s], "orientation_mean_deg"), num(t["uncorrected"][s], "orientation_mean_deg")) << m << "/" << s;
    }
  }
  // Off the grid the paper's LUT leaves a step error that the smooth models do not.
  const double lut = num(t["nearest"]["held_out"], "euclidean_mean_mm");
  EXPECT_GT(lut, 0.4);
  EXPECT_LT(lut, 1.5);
  for (const std::string m : {"poly", "rbf"}) EXPECT_LT(num(t[m]["held_out"], "euclidean_mean_mm"), 0.5 * lut) << m;
  EXPECT_TRUE(t["best_method"] == "trilinear" || t["best_method"] == "poly" || t["best_method"] == "rbf");
}

TEST(Experiment, Table2HasBothDetectorsAtEveryThreshold) {
  LOAD_OR_SKIP(t, "table2");
  for (const std::string d : {"paper", "combined"}) {
    for (const std::string& th : kThresholds) {
      ASSERT_TRUE(t.contains(d) && t[d].contains(th)) << d << "/" << th;
      for (const char* k : {"detection_rate", "false_alarm_rate"}) {
        const double v = num(t[d][th], k);
        EXPECT_GE(v, 0.0);
        EXPECT_LE(v, 1.0);
      }
    }
  }
}

TEST(Experiment, Table2PaperCheckIsInThePapersRangeAndCombinedDetectsMoreAtItsFalseAlarms) {
  LOAD_OR_SKIP(t, "table2");
  // The paper: 67 % at 1.0 mm, 39 % at 1.5, 28 % at 2.0; falling with the threshold.
  const double at1 = num(t["paper"]["1.0"], "detection_rate");
  EXPECT_GT(at1, 0.5);
  EXPECT_LT(at1, 0.9);
  for (std::size_t i = 1; i < kThresholds.size(); ++i) {
    EXPECT_LE(num(t["paper"][kThresholds[i]], "detection_rate"), num(t["paper"][kThresholds[i - 1]], "detection_rate"));
    EXPECT_LE(num(t["paper"][kThresholds[i]], "false_alarm_rate"),
              num(t["paper"][kThresholds[i - 1]], "false_alarm_rate"));
  }
  // The combination's thresholds were chosen on another run (another noise seed), so on this
  // one its false alarms match the paper's check's only within sampling: a fifth more and half
  // a percentage point.
  EXPECT_NE(num(t["setup"], "seed"), num(t["setup"], "tuning_seed"));
  for (const std::string& th : kThresholds) {
    const double paper_fa = num(t["paper"][th], "false_alarm_rate");
    EXPECT_LE(num(t["combined"][th], "false_alarm_rate"), 1.2 * paper_fa + 0.005) << th;
    EXPECT_GE(num(t["combined"][th], "tuning_false_alarm_rate"), 0.0) << th;
    EXPECT_GE(num(t["combined"][th], "detection_rate"), num(t["paper"][th], "detection_rate")) << th;
  }
}

TEST(Experiment, Table3DistancesHaveTheirKeysAndCorrectionTightensThem) {
  LOAD_OR_SKIP(t, "table3");
  for (const std::string s : {"uncorrected", "corrected"}) {
    ASSERT_TRUE(t.contains(s)) << s;
    const double mean = num(t[s], "mean_mm"), lo = num(t[s], "min_mm"), hi = num(t[s], "max_mm");
    EXPECT_GE(num(t[s], "sd_mm"), 0.0);
    EXPECT_LE(lo, mean);
    EXPECT_LE(mean, hi);
    EXPECT_GT(mean, 99.0) << s;  // the paper's plate: 102.7 (uncorrected) and 103.1 (corrected) mm
    EXPECT_LT(mean, 106.0) << s;
  }
  EXPECT_LT(num(t["corrected"], "sd_mm"), num(t["uncorrected"], "sd_mm"));
  const double truth = num(t["true_distance"], "mean_mm");
  EXPECT_LT(std::abs(num(t["corrected_by_method"]["poly"], "mean_mm") - truth), 0.2);
}

TEST(Experiment, Figure5And6HaveTheirBinsAndFig5ErrorFallsWithDistance) {
  LOAD_OR_SKIP(f5, "fig5");
  LOAD_OR_SKIP(f6, "fig6");
  ASSERT_GE(f5["bins"].size(), 3u);
  ASSERT_GE(f6["bins"].size(), 1u);
  for (const auto& b : f5["bins"]) {
    EXPECT_EQ(num(b, "to_mm") - num(b, "from_mm"), 50.0);
    EXPECT_GT(num(b, "n"), 0.0);
  }
  EXPECT_GT(num(f5["bins"][0], "error_mean_mm"), num(f5["bins"][f5["bins"].size() - 1], "error_mean_mm"));
  EXPECT_GT(num(f5["bins"][0], "delta_mean_mm"), num(f5["bins"][f5["bins"].size() - 1], "delta_mean_mm"));
  double share = 0.0;
  for (const auto& b : f6["bins"]) share += num(b, "share");
  EXPECT_NEAR(share, 1.0, 1e-6);
}

TEST(Experiment, GuaranteeFusedBeatsArbitrationAndKeepsTheClaim) {
  LOAD_OR_SKIP(g, "guarantee");
  ASSERT_TRUE(g.contains("fused") && g.contains("arbitration"));
  EXPECT_EQ(num(g["fused"], "ok_above_2mm"), 0.0);
  EXPECT_GT(num(g["fused"], "ok_share"), num(g["arbitration"], "ok_share"));
  EXPECT_LT(num(g["fused"], "ok_error_mean_mm"), num(g["arbitration"], "ok_error_mean_mm"));
}

TEST(Experiment, TheReportLinksEveryExperimentAndEveryPlotIsWritten) {
  if (out_dir().empty()) GTEST_SKIP() << "run under CTest";
  std::ifstream in(out_dir() / "REPORT.md");
  ASSERT_TRUE(in);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string report = ss.str();
  for (const std::string n : {"table1", "table2", "table3", "fig5", "fig6", "guarantee"}) {
    EXPECT_NE(report.find("(" + n + ".json)"), std::string::npos) << n;
  }
  EXPECT_NE(report.find("--seed 1"), std::string::npos);
  EXPECT_NE(report.find("hybridtrack 0."), std::string::npos);
  for (const std::string p : {"field", "roc", "fig5", "fig6", "strip"}) {
    for (const std::string ext : {".png", ".svg"}) {
      const auto f = out_dir() / (p + ext);
      ASSERT_TRUE(std::filesystem::exists(f)) << f;
      EXPECT_GT(std::filesystem::file_size(f), 1000u) << f;
    }
    EXPECT_NE(report.find(p + ".png"), std::string::npos) << p;
  }
  std::ifstream png(out_dir() / "roc.png", std::ios::binary);
  char magic[4] = {};
  png.read(magic, 4);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");
}

int run(const std::string& args, std::string& output) {
  const std::string cmd = std::string(HYBRIDTRACK_EXE) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  output.clear();
  while (std::fgets(buf.data(), buf.size(), p) != nullptr) output += buf.data();
  const int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(ExperimentCli, RefusesAnUnknownExperimentAndAQuotedFolderNamingThem) {
  std::string out;
  EXPECT_EQ(run("experiment table9 --out /tmp/x", out), 2);
  EXPECT_NE(out.find("table9"), std::string::npos) << out;
  const auto dir = std::filesystem::temp_directory_path() / "hybridtrack-exp-'quoted";
  EXPECT_EQ(run("experiment table1 --out \"" + dir.string() + "\"", out), 2);
  EXPECT_NE(out.find("quote"), std::string::npos) << out;
}

TEST(ExperimentCli, TheSameSeedGivesTheSameNumbers) {
  LOAD_OR_SKIP(t, "table3");
  const auto dir = std::filesystem::temp_directory_path() / "hybridtrack-experiment-again";
  std::string out;
  ASSERT_EQ(run("experiment table3 --quiet --seed 1 --out " + dir.string(), out), 0) << out;
  std::ifstream in(dir / "table3.json");
  ASSERT_TRUE(in);
  EXPECT_EQ(nlohmann::json::parse(in), t);
  std::filesystem::remove_all(dir);
}

}  // namespace
