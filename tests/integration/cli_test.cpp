// End-to-end tests of the `hybridtrack` program: exit codes, messages and JSON output.
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"

namespace {

using hybridtrack::testing::Cli;
using hybridtrack::testing::CliResult;
using hybridtrack::testing::run;

std::filesystem::path realdata() { return std::filesystem::path(HYBRIDTRACK_REALDATA_DIR); }

TEST_F(Cli, NoSubcommandIsAUsageError) {
  const CliResult r = run("");
  EXPECT_EQ(r.exit_code, 2);
}

TEST_F(Cli, VersionPrints) {
  const CliResult r = run("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("hybridtrack 0."), std::string::npos);
}

TEST_F(Cli, RegisterKnownTransformWritesDocumentedJson) {
  // fixed = R_z(90 deg) * moving + (10, 20, 30)
  write("pairs.csv",
        "moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z,comment\n"
        "0,0,0,10,20,30,a\n100,0,0,10,120,30,b\n0,100,0,-90,20,30,c\n0,0,100,10,20,130,d\n");
  const CliResult r = run("register --pairs " + path("pairs.csv") + " --out " + path("reg.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("FRE (RMS):            0.0000 mm"), std::string::npos) << r.output;
  const nlohmann::json j = read_json("reg.json");
  const std::vector<double> T = j.at("T_fixed_moving").get<std::vector<double>>();
  const std::vector<double> expected{0, -1, 0, 10, 1, 0, 0, 20, 0, 0, 1, 30, 0, 0, 0, 1};
  ASSERT_EQ(T.size(), 16u);
  for (std::size_t i = 0; i < 16; ++i) EXPECT_NEAR(T[i], expected[i], 1e-9) << i;
  EXPECT_LT(j.at("fre_rms_mm").get<double>(), 1e-9);
  EXPECT_LT(j.at("max_residual_mm").get<double>(), 1e-9);
  EXPECT_EQ(j.at("residuals_mm").size(), 4u);
  EXPECT_TRUE(j.at("rejected").empty());
  EXPECT_TRUE(j.at("usable").get<bool>());
}

TEST_F(Cli, RegisterRobustReportsRejectedPairs) {
  std::string csv = "moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z\n";
  for (int i = 0; i < 12; ++i) {
    const double x = 10.0 * (i % 3), y = 15.0 * (i % 4), z = 7.0 * i;
    const double dz = i == 4 ? 25.0 : 0.0;  // one gross outlier
    csv += std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(z) + "," + std::to_string(x + 5) + "," +
           std::to_string(y) + "," + std::to_string(z + dz) + "\n";
  }
  write("pairs.csv", csv);
  const CliResult r = run("register --robust --pairs " + path("pairs.csv") + " --out " + path("reg.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = read_json("reg.json");
  EXPECT_EQ(j.at("rejected").get<std::vector<int>>(), std::vector<int>{4});
  EXPECT_LT(j.at("fre_rms_mm").get<double>(), 1e-6);
  EXPECT_NEAR(j.at("residuals_mm").at(4).get<double>(), 25.0, 1e-6);
}

TEST_F(Cli, RegisterBadInputNamesTheValueAndFails) {
  write("bad.csv", "moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z\n1,2,3,4,5,6\n1,2,zz,4,5,6\n");
  const CliResult bad = run("register --pairs " + path("bad.csv"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("line 3, column 'moving_z': 'zz' is not a finite number"), std::string::npos) << bad.output;

  write("collinear.csv", "moving_x,moving_y,moving_z,fixed_x,fixed_y,fixed_z\n0,0,0,0,0,0\n1,1,1,1,1,1\n2,2,2,2,2,2\n");
  const CliResult col = run("register --pairs " + path("collinear.csv"));
  EXPECT_EQ(col.exit_code, 1);
  EXPECT_NE(col.output.find("collinear: singular values"), std::string::npos) << col.output;

  const CliResult missing = run("register --pairs " + path("nope.csv"));
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("nope.csv"), std::string::npos);

  const CliResult usage = run("register");
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_NE(usage.output.find("--pairs"), std::string::npos);

  const CliResult threshold = run("register --robust --threshold -1 --pairs " + path("bad.csv"));
  EXPECT_EQ(threshold.exit_code, 2);
  EXPECT_NE(threshold.output.find("-1 must be >= 0"), std::string::npos) << threshold.output;
}

TEST_F(Cli, PivotOnSyntheticCsvKnownAnswer) {
  // Tip (0, 0, 100) in the tool frame, pivot (1, 2, 3): t = pivot - R tip.
  std::string csv = "tx,ty,tz,qw,qx,qy,qz\n";
  const double angles[][2] = {{0.4, 0.0}, {-0.4, 0.0}, {0.0, 0.4}, {0.0, -0.4}, {0.3, 0.3}, {-0.3, 0.2}};
  for (const auto& a : angles) {
    const Eigen::Quaterniond q = Eigen::AngleAxisd(a[0], Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(a[1], Eigen::Vector3d::UnitY());
    const Eigen::Vector3d t = Eigen::Vector3d(1, 2, 3) - q * Eigen::Vector3d(0, 0, 100);
    char line[256];
    std::snprintf(line, sizeof line, "%.12f,%.12f,%.12f,%.12f,%.12f,%.12f,%.12f\n", t.x(), t.y(), t.z(), q.w(), q.x(),
                  q.y(), q.z());
    csv += line;
  }
  write("poses.csv", csv);
  const CliResult r = run("pivot --no-robust --poses " + path("poses.csv") + " --out " + path("pivot.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = read_json("pivot.json");
  const auto tip = j.at("tip_in_tool").get<std::vector<double>>();
  const auto pivot = j.at("pivot_in_tracker").get<std::vector<double>>();
  EXPECT_NEAR(tip[2], 100.0, 1e-6);
  EXPECT_NEAR(pivot[0], 1.0, 1e-6);
  EXPECT_NEAR(pivot[1], 2.0, 1e-6);
  EXPECT_NEAR(pivot[2], 3.0, 1e-6);
  EXPECT_LT(j.at("rms_mm").get<double>(), 1e-6);
  EXPECT_EQ(j.at("rejected_count").get<int>(), 0);

  // With --tool the measured tip goes into the tool file, the rest of it kept.
  write("stylus.toml", "format = \"hybridtrack-tool\"\nversion = 1\nname = \"Stylus\"\n[optical]\nchannel = 2\n");
  const CliResult t = run("pivot --no-robust --poses " + path("poses.csv") + " --tool " + path("stylus.toml"));
  ASSERT_EQ(t.exit_code, 0) << t.output;
  EXPECT_NE(t.output.find("(tip written)"), std::string::npos) << t.output;
  const std::string tool = read("stylus.toml");
  EXPECT_NE(tool.find("[tip]\nposition_mm = ["), std::string::npos) << tool;
  EXPECT_NE(tool.find("provenance = \"pivot "), std::string::npos) << tool;
  EXPECT_NE(tool.find("[optical]\nchannel = 2"), std::string::npos) << tool;
}

TEST_F(Cli, PivotWithTooLittleRotationSaysSo) {
  std::string csv = "tx,ty,tz,qw,qx,qy,qz\n";
  for (int i = 0; i < 10; ++i) csv += "1,2," + std::to_string(3 + i * 1e-3) + ",1,0,0,0\n";
  write("still.csv", csv);
  const CliResult r = run("pivot --poses " + path("still.csv"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("too little rotation"), std::string::npos) << r.output;
}

// Real recordings: a Polaris-class stylus pivoted about a fixed point, with outliers.
TEST_F(Cli, PivotOnRealBardRecording) {
  const auto dir = realdata() / "bard_pivot/PivotCalibration";
  if (!std::filesystem::is_directory(dir)) GTEST_SKIP() << "real data not present: " << dir;
  const CliResult robust = run("pivot --poses " + dir.string() + " --out " + path("robust.json"));
  ASSERT_EQ(robust.exit_code, 0) << robust.output;
  const CliResult plain = run("pivot --no-robust --poses " + dir.string() + " --out " + path("plain.json"));
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const nlohmann::json jr = read_json("robust.json");
  const nlohmann::json jp = read_json("plain.json");
  EXPECT_EQ(jr.at("pose_count").get<int>(), 1151);
  // Plain least squares is a known answer: scikit-surgerybard's regression test on the same
  // files gives tip (-14.476, 395.143, -7.558), pivot (-805.285, -85.448, ...) and a
  // per-coordinate residual RMS of 1.838 mm, i.e. a 3-D RMS of 1.838 * sqrt(3).
  const auto tip = jp.at("tip_in_tool").get<std::vector<double>>();
  const auto pivot = jp.at("pivot_in_tracker").get<std::vector<double>>();
  EXPECT_NEAR(tip[0], -14.476, 5e-4);
  EXPECT_NEAR(tip[1], 395.143, 5e-4);
  EXPECT_NEAR(tip[2], -7.558, 5e-4);
  EXPECT_NEAR(pivot[0], -805.285, 5e-4);
  EXPECT_NEAR(pivot[1], -85.448, 5e-4);
  EXPECT_NEAR(jp.at("rms_mm").get<double>() / std::sqrt(3.0), 1.838, 5e-4);
  // Robust mode drops the outliers: fewer than a quarter, a lower RMS, a tip within 2 mm.
  EXPECT_GT(jr.at("rejected_count").get<int>(), 0);
  EXPECT_LT(jr.at("rejected_count").get<int>(), 1151 / 4);
  EXPECT_LT(jr.at("rms_mm").get<double>(), 0.8 * jp.at("rms_mm").get<double>());
  const auto robust_tip = jr.at("tip_in_tool").get<std::vector<double>>();
  EXPECT_LT(std::hypot(robust_tip[0] - tip[0], robust_tip[1] - tip[1], robust_tip[2] - tip[2]), 2.0);
  EXPECT_TRUE(jr.at("usable").get<bool>());
}

// A real recording that is not a pivot (a stylus touching eight landmarks) must not give a
// usable pivot calibration.
TEST_F(Cli, PivotOnARealNonPivotRecordingIsNotUsable) {
  const auto file = realdata() / "pluslibdata/TestImages/EightLandmarkPointsTrackedForPhantomRegistration.igs.mha";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << "real data not present: " << file;
  const CliResult r = run("pivot --poses " + file.string() + " --transform StylusToTracker --out " + path("p.json"));
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_NE(r.output.find("did not stay in one place"), std::string::npos) << r.output;
  const nlohmann::json j = read_json("p.json");
  EXPECT_FALSE(j.at("usable").get<bool>());
  EXPECT_EQ(j.at("transform").get<std::string>(), "StylusToTracker");
  const CliResult ambiguous = run("pivot --poses " + file.string());
  EXPECT_EQ(ambiguous.exit_code, 1);
  EXPECT_NE(ambiguous.output.find("ReferenceToTracker, StylusToTracker"), std::string::npos) << ambiguous.output;
}

TEST_F(Cli, NumericOptionsAreValidatedWithShortMessages) {
  write("p.csv", "tx,ty,tz,qw,qx,qy,qz\n0,0,0,1,0,0,0\n");
  const CliResult zero = run("pivot --poses " + path("p.csv") + " --max-condition 0");
  EXPECT_EQ(zero.exit_code, 2);
  EXPECT_NE(zero.output.find("0 must be > 0"), std::string::npos) << zero.output;
  const CliResult word = run("pivot --poses " + path("p.csv") + " --max-rms abc");
  EXPECT_EQ(word.exit_code, 2);
  EXPECT_NE(word.output.find("'abc' is not a finite number"), std::string::npos) << word.output;
}

// Real recordings: a 5-DOF NDI Aurora sensor pivoted (IGSTK test data, columns
// tx ty tz qx qy qz qw). Rotation about the sensor axis is not observed, so only the
// overall fit is checked: a sub-2 mm residual, a usable report, and robust mode
// agreeing with plain least squares on the tip to within 1 mm.
TEST_F(Cli, PivotOnRealIgstkAuroraRecording) {
  const auto file = realdata() / "igstk/igstkPivotCalibrationAlgorithmTest_validDataSet.txt";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << "real data not present: " << file;
  std::ifstream in(file);
  std::string csv = "tx,ty,tz,qx,qy,qz,qw\n", line;
  std::size_t rows = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    for (char& c : line)
      if (c == ' ') c = ',';
    csv += line + "\n";
    ++rows;
  }
  ASSERT_EQ(rows, 600u);
  write("aurora.csv", csv);
  const CliResult robust = run("pivot --poses " + path("aurora.csv") + " --out " + path("robust.json"));
  ASSERT_EQ(robust.exit_code, 0) << robust.output;
  const CliResult plain = run("pivot --no-robust --poses " + path("aurora.csv") + " --out " + path("plain.json"));
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const nlohmann::json jr = read_json("robust.json");
  const nlohmann::json jp = read_json("plain.json");
  EXPECT_LT(jr.at("rms_mm").get<double>(), 1.5);
  EXPECT_LT(jr.at("rms_mm").get<double>(), jp.at("rms_mm").get<double>());
  const auto a = jr.at("tip_in_tool").get<std::vector<double>>();
  const auto b = jp.at("tip_in_tool").get<std::vector<double>>();
  EXPECT_LT(std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]), 1.0);
  EXPECT_LT(jr.at("condition_number").get<double>(), 50.0);
}

TEST_F(Cli, SimulateWritesReproducibleDocumentedFiles) {
  const CliResult a = run("simulate --scenario or-case --duration 3 --quiet --out " + path("a"));
  ASSERT_EQ(a.exit_code, 0) << a.output;
  const CliResult b = run("simulate --scenario or-case --duration 3 --quiet --out " + path("b"));
  ASSERT_EQ(b.exit_code, 0) << b.output;
  const CliResult c = run("simulate --scenario or-case --duration 3 --quiet --seed 7 --out " + path("c"));
  ASSERT_EQ(c.exit_code, 0) << c.output;
  const auto slurp = [](const std::filesystem::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  for (const char* file : {"em.csv", "optical.csv", "frames.csv", "events.csv"}) {
    EXPECT_EQ(slurp(dir_ / "a" / file), slurp(dir_ / "b" / file)) << file;
  }
  EXPECT_NE(slurp(dir_ / "a" / "em.csv"), slurp(dir_ / "c" / "em.csv"));
  const std::string em = slurp(dir_ / "a" / "em.csv");
  EXPECT_EQ(em.substr(0, em.find('\n')),
            "t,device_t,host_t,sensor,x,y,z,qw,qx,qy,qz,status,error_mm,field_residual,"
            "true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,s00,s01,s02,s10,s11,s12,s20,s21,s22");
  const nlohmann::json j = read_json("a/summary.json");
  EXPECT_EQ(j.at("scenario").get<std::string>(), "or-case");
  EXPECT_EQ(j.at("em").at("cycles").get<int>(), 3 * 144);
  EXPECT_NEAR(j.at("optical").at("rate_hz").get<double>(), 50.0, 1e-9);  // 16 + 4 LEDs at 1 ms
}

TEST_F(Cli, SimulateBadInputNamesTheProblem) {
  const CliResult unknown = run("simulate --scenario nowhere --out " + path("x"));
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_NE(unknown.output.find("or-case, paper-lab"), std::string::npos) << unknown.output;
  write("bad.toml", "name = \"bad\"\nseed = 1\nduration_s = -3\n");
  const CliResult bad = run("simulate --scenario " + path("bad.toml") + " --out " + path("x"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("duration_s"), std::string::npos) << bad.output;
  const CliResult duration = run("simulate --scenario or-case --duration 0 --out " + path("x"));
  EXPECT_EQ(duration.exit_code, 2);
}

}  // namespace

namespace {

/// A device CSV of one sensor following a random (non-periodic) path: straight moves between
/// waypoints one second apart at random places; its times shifted by `shift_s`.
std::string wandering_device_csv(std::uint32_t channel, double rate_hz, double shift_s, double noise_mm) {
  unsigned path_state = 11;
  const auto uniform = [](unsigned& st) {
    st = st * 1103515245u + 12345u;
    return static_cast<double>(st >> 8 & 0xffff) / 65535.0 - 0.5;
  };
  std::vector<Eigen::Vector3d> waypoints;
  for (int k = 0; k <= 61; ++k) {
    const double x = 150 * uniform(path_state), y = 150 * uniform(path_state), z = 80 * uniform(path_state);
    waypoints.emplace_back(x, y, z);
  }
  unsigned noise_state = 7 + channel;
  std::string csv = "t,sensor,status,x,y,z,qw,qx,qy,qz,quality\n";
  for (int i = 0; i < static_cast<int>(60.0 * rate_hz); ++i) {
    const double t = i / rate_hz;
    const auto k = static_cast<std::size_t>(t);
    const Eigen::Vector3d p = waypoints[k] + (t - static_cast<double>(k)) * (waypoints[k + 1] - waypoints[k]);
    char line[200];
    std::snprintf(line, sizeof line, "%.6f,%u,OK,%.4f,%.4f,%.4f,1,0,0,0,\n", t + shift_s, channel,
                  p.x() + noise_mm * uniform(noise_state), p.y() + noise_mm * uniform(noise_state),
                  p.z() + noise_mm * uniform(noise_state));
    csv += line;
  }
  return csv;
}

}  // namespace

TEST_F(Cli, AlignClocksFindsTheOffsetOfTwoFilesThatShareNoClock) {
  write("optical.csv", wandering_device_csv(1, 20.0, 0.0, 0.2));
  write("em.csv", wandering_device_csv(2, 40.0, 17.3, 0.5));
  write("tool.toml",
        "format = \"hybridtrack-tool\"\nversion = 1\nname = \"Probe\"\n[optical]\nchannel = 1\n[[sensors]]\nname = "
        "\"tip\"\nchannel = 2\n");
  write("replay.toml",
        "[devices.optical]\ndriver = \"replay\"\nfile = \"optical.csv\"\nfile_format = \"device-csv\"\n"
        "[devices.em]\ndriver = \"replay\"\nfile = \"em.csv\"\nfile_format = \"device-csv\"\n"
        "[tools]\nfiles = [\"tool.toml\"]\n");
  const CliResult r = run("align-clocks --config " + path("replay.toml") + " --out " + path("aligned.toml"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("the EM file runs 17.30"), std::string::npos) << r.output;
  const std::string aligned = read("aligned.toml");
  const std::size_t at = aligned.find("time_offset_s = ");
  ASSERT_NE(at, std::string::npos) << aligned;
  EXPECT_NEAR(std::stod(aligned.substr(at + 16)), -17.3, 0.01) << aligned;
  // The written configuration replays on one clock: it still parses, with absolute paths.
  EXPECT_NE(aligned.find(path("em.csv")), std::string::npos) << aligned;
  // A device that is not replayed from a device file is refused.
  write("live.toml", "[devices.em]\ndriver = \"fob\"\nport = \"/dev/null\"\n[tools]\nfiles = [\"tool.toml\"]\n");
  EXPECT_EQ(run("align-clocks --config " + path("live.toml")).exit_code, 1);
}
