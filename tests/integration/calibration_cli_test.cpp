// End-to-end tests of the calibration commands: calibrate -> correct -> evaluate on a
// known synthetic distortion, damaged calibration files, and hand-eye with outliers.
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"

namespace {

using hybridtrack::testing::Cli;
using hybridtrack::testing::CliResult;
using hybridtrack::testing::run;
using ::testing::HasSubstr;

/// The true EM-to-optical transform of the synthetic set-up.
Eigen::Isometry3d true_T_opt_em() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(-0.3, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(150.0, -40.0, -900.0);
  return T;
}

/// Smooth static distortion (EM frame, mm): the true position is the measured one plus this.
Eigen::Vector3d true_offset(const Eigen::Vector3d& p) {
  return {2.0 * std::sin(p.x() / 90.0) + 0.01 * p.y(), 1.5 * std::cos(p.y() / 110.0) - 1.0,
          0.8 * std::sin((p.z() + 300.0) / 70.0) + 0.005 * p.x()};
}

/// Orientation distortion (rad, rotation vector): measured = exp(-r) * true.
Eigen::Vector3d true_rotation_error(const Eigen::Vector3d& p) {
  return {0.02 * std::sin(p.x() / 100.0), 0.015 * std::cos(p.y() / 120.0), 0.01 + 0.0001 * (p.z() + 300.0)};
}

Eigen::Quaterniond exp_q(const Eigen::Vector3d& r) {
  const double a = r.norm();
  return a < 1e-15 ? Eigen::Quaterniond::Identity() : Eigen::Quaterniond(Eigen::AngleAxisd(a, r / a));
}

/// One pairs row: measured EM position p (and orientation), reference in the optical frame.
std::string pair_row(const Eigen::Vector3d& p_meas, const Eigen::Quaterniond& q_true_em) {
  const Eigen::Isometry3d T = true_T_opt_em();
  const Eigen::Vector3d p_opt = T * (p_meas + true_offset(p_meas));
  const Eigen::Quaterniond q_meas = exp_q(-true_rotation_error(p_meas)) * q_true_em;
  const Eigen::Quaterniond q_opt = Eigen::Quaterniond(T.linear()) * q_true_em;
  return fmt::format("{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f},{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f}\n",
                     p_meas.x(), p_meas.y(), p_meas.z(), q_meas.w(), q_meas.x(), q_meas.y(), q_meas.z(), p_opt.x(),
                     p_opt.y(), p_opt.z(), q_opt.w(), q_opt.x(), q_opt.y(), q_opt.z());
}

constexpr const char* kPairsHeader =
    "em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz\n";

/// The paper's grid: 5 x 5 x 5 nodes, 50 mm, in the EM frame, placed within +-1 mm.
std::string grid_pairs() {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> jitter(-1.0, 1.0);
  std::string out = kPairsHeader;
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 5; ++i) {
        const Eigen::Vector3d p(-100.0 + 50.0 * i + jitter(rng), -100.0 + 50.0 * j + jitter(rng),
                                -400.0 + 50.0 * k + jitter(rng));
        out += pair_row(p, Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * i - 0.2 * j, Eigen::Vector3d::UnitY())));
      }
  return out;
}

/// Off-grid test points strictly inside the grid volume.
std::string test_pairs(int n) {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-90.0, 90.0);
  std::string out = kPairsHeader;
  for (int s = 0; s < n; ++s) {
    const Eigen::Vector3d p(u(rng), u(rng), -300.0 + u(rng));
    out += pair_row(p, Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * s, Eigen::Vector3d::UnitX())));
  }
  return out;
}

class CalibrationCli : public Cli {
 protected:
  /// Calibrates the grid pairs with `method`, expecting success.
  void calibrate(const std::string& method, const std::string& extra = "") {
    write("grid.csv", grid_pairs());
    const CliResult r = run(fmt::format("calibrate --pairs {} --method {} --out {} --em-device sim:test {}",
                                        path("grid.csv"), method, path(method + ".json"), extra));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("5-fold CV"));
  }
  nlohmann::json evaluate(const std::string& method) {
    write("test.csv", test_pairs(150));
    const CliResult r = run(fmt::format("evaluate --calibration {} --pairs {} --out {}", path(method + ".json"),
                                        path("test.csv"), path(method + ".eval.json")));
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return read_json(method + ".eval.json");
  }
};

TEST_F(CalibrationCli, CalibrationFileIsSelfDescribingAndChecksummed) {
  calibrate("trilinear");
  const nlohmann::json j = read_json("trilinear.json");
  EXPECT_EQ(j.at("format"), "hybridtrack-calibration");
  EXPECT_EQ(j.at("version"), 2);
  EXPECT_EQ(j.at("method"), "trilinear");
  EXPECT_EQ(j.at("em_device"), "sim:test");
  EXPECT_EQ(j.at("units").at("length"), "mm");
  EXPECT_TRUE(j.at("frames").contains("T_opt_em"));
  EXPECT_THAT(j.at("checksum").get<std::string>(), ::testing::MatchesRegex("crc32:[0-9a-f]{8}"));
  EXPECT_EQ(j.at("T_opt_em").size(), 16u);
  EXPECT_EQ(j.at("fit").at("samples"), 125);
  EXPECT_EQ(j.at("model").at("grid").at("delta_mm").size(), 125u);
  EXPECT_TRUE(j.at("model").at("corrects_orientation").get<bool>());
  EXPECT_GT(j.at("fit").at("cv_rms_mm").get<double>(), 0.0);
  EXPECT_FALSE(j.at("created_utc").get<std::string>().empty());
}

TEST_F(CalibrationCli, EveryModelBeatsUncorrectedAndTheSmoothOnesBeatTheTable) {
  std::map<std::string, double> corrected_mm, corrected_deg;
  double uncorrected_mm = 0.0, uncorrected_deg = 0.0;
  for (const std::string method : {"nearest", "trilinear", "poly", "rbf"}) {
    calibrate(method);
    const nlohmann::json e = evaluate(method);
    EXPECT_EQ(e.at("inside"), 150) << method;
    EXPECT_EQ(e.at("out_of_volume"), 0) << method;
    EXPECT_TRUE(e.at("orientation_corrected").get<bool>()) << method;
    corrected_mm[method] = e.at("corrected").at("euclidean_mean_mm").get<double>();
    corrected_deg[method] = e.at("corrected").at("orientation_mean_deg").get<double>();
    uncorrected_mm = e.at("uncorrected").at("euclidean_mean_mm").get<double>();
    uncorrected_deg = e.at("uncorrected").at("orientation_mean_deg").get<double>();
  }
  EXPECT_GT(uncorrected_mm, 0.8);  // what the registration (eq. 1) cannot absorb
  EXPECT_GT(uncorrected_deg, 0.5);
  for (const auto& [method, mm] : corrected_mm) {
    EXPECT_LT(mm, 0.6 * uncorrected_mm) << method;
    EXPECT_LT(corrected_deg[method], 0.5 * uncorrected_deg) << method;
  }
  EXPECT_LT(corrected_mm["trilinear"], 0.5 * corrected_mm["nearest"]);
  EXPECT_LT(corrected_mm["poly"], 0.5 * corrected_mm["nearest"]);
  EXPECT_LT(corrected_mm["poly"], 0.15);  // smooth field, no noise: only the polynomial's bias is left
}

TEST_F(CalibrationCli, CorrectWritesOpticalFramePositionsWithStatus) {
  calibrate("poly", "--degree 5");
  const Eigen::Vector3d inside(10.0, -20.0, -310.0);
  const Eigen::Vector3d outside(10.0, -20.0, -600.0);
  write("em.csv", fmt::format("t,em_x,em_y,em_z\n0.5,{},{},{}\n1.0,{},{},{}\n", inside.x(), inside.y(), inside.z(),
                              outside.x(), outside.y(), outside.z()));
  const CliResult r = run(fmt::format("correct --calibration {} --in {} --out {}", path("poly.json"), path("em.csv"),
                                      path("out.csv")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("OUT_OF_VOLUME: 1"));
  const std::string out = read("out.csv");
  EXPECT_THAT(out, HasSubstr("t,x,y,z,status,corrected\n"));
  // Row 1 is corrected to the truth; row 2 is outside, passed uncorrected and flagged.
  double t = 0, x = 0, y = 0, z = 0;
  char status[32] = {};
  int corrected = -1;
  const std::size_t second_line = out.find('\n') + 1;
  ASSERT_EQ(std::sscanf(out.c_str() + second_line, "%lf,%lf,%lf,%lf,%31[^,],%d", &t, &x, &y, &z, status, &corrected),
            6);
  const Eigen::Vector3d truth = true_T_opt_em() * (inside + true_offset(inside));
  EXPECT_LT((Eigen::Vector3d(x, y, z) - truth).norm(), 0.1);
  EXPECT_STREQ(status, "OK");
  EXPECT_EQ(corrected, 1);
  EXPECT_THAT(out, HasSubstr("OUT_OF_VOLUME,0\n"));
}

TEST_F(CalibrationCli, DropPolicyLeavesOutOfVolumeRowsWithoutAPosition) {
  calibrate("trilinear", "--out-of-volume drop");
  write("em.csv", "t,em_x,em_y,em_z\n2.0,0,0,-900\n");
  const CliResult r = run(fmt::format("correct --calibration {} --in {} --out {}", path("trilinear.json"),
                                      path("em.csv"), path("out.csv")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read("out.csv"), "t,x,y,z,status,corrected\n2.000000,,,,OUT_OF_VOLUME,0\n");
}

TEST_F(CalibrationCli, DamagedCalibrationFilesAreRefusedWithTheReason) {
  calibrate("nearest");
  const std::string good = read("nearest.json");
  write("em.csv", "t,em_x,em_y,em_z\n0,0,0,-300\n");
  const auto correct_with = [&](const std::string& text) {
    write("bad.json", text);
    return run(fmt::format("correct --calibration {} --in {} --out {}", path("bad.json"), path("em.csv"),
                           path("out.csv")));
  };
  CliResult r = correct_with(good.substr(0, good.size() / 2));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("not valid JSON"));

  std::string edited = good;
  const std::size_t at = edited.find("\"volume_margin_mm\": 5");
  ASSERT_NE(at, std::string::npos);
  edited.replace(at, 21, "\"volume_margin_mm\": 9");
  r = correct_with(edited);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("checksum"));

  r = run(fmt::format("correct --calibration {} --in {} --out {} --expect-em-device aurora-1234",
                      path("nearest.json"), path("em.csv"), path("out.csv")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("is for EM device 'sim:test', not 'aurora-1234'"));

  r = run(fmt::format("correct --calibration {} --in {} --out {}", path("missing.json"), path("em.csv"),
                      path("out.csv")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("missing.json"));
  EXPECT_FALSE(std::filesystem::exists(path("out.csv")));  // nothing written uncorrected
}

TEST_F(CalibrationCli, BadCalibrateInputNamesTheProblem) {
  write("grid.csv", grid_pairs());
  CliResult r = run(fmt::format("calibrate --pairs {} --method spline --out {}", path("grid.csv"), path("c.json")));
  EXPECT_EQ(r.exit_code, 2);
  write("short.csv", "em_x,em_y,opt_x,opt_y,opt_z\n1,2,3,4,5\n");
  r = run(fmt::format("calibrate --pairs {} --method poly --out {}", path("short.csv"), path("c.json")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("em_z"));
  r = run(fmt::format("calibrate --pairs {} --method poly --sensor stylus --out {}", path("grid.csv"), path("c.json")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("sensor"));
  r = run(fmt::format("calibrate --pairs {} --method trilinear --grid-spacing 20 --out {}", path("grid.csv"),
                      path("c.json")));
  EXPECT_EQ(r.exit_code, 1);  // the nodes do not sit on a 20 mm lattice
  EXPECT_THAT(r.output, HasSubstr("grid node"));
  EXPECT_FALSE(std::filesystem::exists(path("c.json")));
}

/// Pose pairs of an EM sensor fixed to a marker: B_i = Y^-1 A_i X (+ noise), rows `outliers` corrupted.
std::string hand_eye_rows(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y, const std::vector<int>& outliers) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.2);
  std::uniform_real_distribution<double> angle(-0.6, 0.6);
  std::string out = "em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz\n";
  for (int i = 0; i < 30; ++i) {
    Eigen::Isometry3d A = Eigen::Isometry3d::Identity();
    A.linear() = (Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitZ()))
                     .toRotationMatrix();
    A.translation() = Eigen::Vector3d(50.0 * angle(rng), 50.0 * angle(rng), -1200.0 + 50.0 * angle(rng));
    Eigen::Isometry3d B = Y.inverse() * A * X;
    B.translation() += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (std::find(outliers.begin(), outliers.end(), i) != outliers.end()) {
      B.translation() += Eigen::Vector3d(40.0, -30.0, 20.0);
      B.linear() = B.linear() * Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    }
    const Eigen::Quaterniond qb(B.linear()), qa(A.linear());
    out += fmt::format("{:.5f},{:.5f},{:.5f},{:.9f},{:.9f},{:.9f},{:.9f},{:.5f},{:.5f},{:.5f},{:.9f},{:.9f},{:.9f},{:.9f}\n",
                       B.translation().x(), B.translation().y(), B.translation().z(), qb.w(), qb.x(), qb.y(), qb.z(),
                       A.translation().x(), A.translation().y(), A.translation().z(), qa.w(), qa.x(), qa.y(), qa.z());
  }
  return out;
}

TEST_F(Cli, HandEyeRecoversKnownTransformsAndRejectsOutliers) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  X.translation() = Eigen::Vector3d(-20.0, 5.0, -5.0);
  const Eigen::Isometry3d Y = true_T_opt_em();
  write("he.csv", hand_eye_rows(X, Y, {4, 11, 23}));
  const CliResult r = run(fmt::format("handeye --pairs {} --out {}", path("he.csv"), path("he.json")));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = read_json("he.json");
  EXPECT_EQ(j.at("rejected"), nlohmann::json::array({4, 11, 23}));
  EXPECT_EQ(j.at("rejected_lines"), nlohmann::json::array({6, 13, 25}));  // header is line 1
  const std::vector<double> x = j.at("T_marker_sensor").get<std::vector<double>>();
  const std::vector<double> y = j.at("T_opt_em").get<std::vector<double>>();
  ASSERT_EQ(x.size(), 16u);
  for (int r0 = 0; r0 < 3; ++r0) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(x[static_cast<std::size_t>(4 * r0 + c)], X.linear()(r0, c), 0.01);
      EXPECT_NEAR(y[static_cast<std::size_t>(4 * r0 + c)], Y.linear()(r0, c), 0.01);
    }
    EXPECT_NEAR(x[static_cast<std::size_t>(4 * r0 + 3)], X.translation()(r0), 0.5);
    EXPECT_NEAR(y[static_cast<std::size_t>(4 * r0 + 3)], Y.translation()(r0), 2.0);
  }
  EXPECT_LT(j.at("position_residual_median_mm").get<double>(), 0.6);
  EXPECT_LT(j.at("position_residual_max_mm").get<double>(), 1.5);
  EXPECT_TRUE(j.at("usable").get<bool>());
  // The paper's baseline (Monte-Carlo offset, alternated with the SVD registration) finds the same offset.
  const std::vector<double> o = j.at("paper_baseline").at("p_sensor_in_marker_mm").get<std::vector<double>>();
  EXPECT_NEAR(o[0], X.translation().x(), 1.0);
  EXPECT_NEAR(o[1], X.translation().y(), 1.0);
  EXPECT_NEAR(o[2], X.translation().z(), 1.0);

  // Without rejection the outliers pull the solution away.
  const CliResult plain = run(fmt::format("handeye --pairs {} --no-robust --no-baseline --out {}", path("he.csv"),
                                          path("plain.json")));
  const nlohmann::json p = read_json("plain.json");
  EXPECT_GT(p.at("position_residual_max_mm").get<double>(), 10.0) << plain.output;
}

TEST_F(Cli, HandEyeWithoutRotationSaysSo) {
  std::string rows = "em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz\n";
  for (int i = 0; i < 10; ++i) rows += fmt::format("{},0,0,1,0,0,0,{},5,0,1,0,0,0\n", 10 * i, 10 * i + 3);
  write("flat.csv", rows);
  const CliResult r = run(fmt::format("handeye --pairs {} --no-baseline", path("flat.csv")));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, ::testing::AnyOf(HasSubstr("rotation"), HasSubstr("degenerate"), HasSubstr("Degenerate")));
}

}  // namespace
