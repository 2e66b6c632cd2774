#include "hybridtrack/field/calibration_file.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/field/grid_lut.hpp"
#include "hybridtrack/field/model_json.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "io/temp_dir.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::exp_so3;

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;
using TempDir = io::testing::TempDir;

/// A polynomial model fitted with orientations (degree 3).
std::shared_ptr<const FieldModel> poly_model() {
  std::mt19937_64 rng(8001);
  FieldSamples s = testing::make_samples(rng, 300, testing::dipole_field, 0.2);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  for (const Eigen::Vector3d& p : s.p_measured_em) {
    const Eigen::Quaterniond q = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
    s.q_measured_em.push_back(q);
    s.q_reference_em.push_back(exp_so3(Eigen::Vector3d(0.02 + 1e-4 * p.x(), -0.01, 2e-4 * p.z())) * q);
  }
  auto m = PolynomialModel::fit(s, PolynomialOptions{.degree = 3});
  if (!m) {
    ADD_FAILURE() << m.error().message;
    return nullptr;
  }
  return std::shared_ptr<const FieldModel>(std::move(*m));
}

/// A trilinear model on a 3 x 3 x 3 grid, 100 mm apart, without orientations.
std::shared_ptr<const FieldModel> trilinear_model() {
  FieldSamples s;
  for (int k = 0; k < 3; ++k) {
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d p = Eigen::Vector3d(-100.0, -100.0, -250.0) + 100.0 * Eigen::Vector3d(i, j, k);
        s.p_measured_em.push_back(p);
        s.p_reference_em.push_back(p + testing::dipole_field(p));
      }
    }
  }
  auto lut = fit_grid_lut(s, GridLutOptions{.spacing_mm = 100.0});
  if (!lut) {
    ADD_FAILURE() << lut.error().message;
    return nullptr;
  }
  return std::make_shared<TrilinearModel>(lut->trilinear());
}

/// A calibration with every field set, including figures that were not computed (NaN).
Calibration full_calibration() {
  Calibration c;
  c.em_device = "sim:paper-lab";
  c.optical_device = "polaris-vega-P9-01234";
  c.created_utc = "2026-12-13T23:50:00Z";
  c.source = "runs/lab/pairs.csv";
  DeviceFigures em;
  em.kind = "fob";
  em.latency_s = DeviceFigure{0.0125, 0.0007, true, 4200};
  em.jitter_mm = DeviceFigure{0.12, 0.01, true, 18};
  em.receive_jitter_s = DeviceFigure{0.0011, std::numeric_limits<double>::quiet_NaN(), true, 9000};
  em.em_jitter.sigma_ref_mm = 0.31;
  em.em_jitter.exponent = 3.7;
  em.em_jitter.measured = true;
  em.em_jitter.dwells = 18;
  c.em_figures = em;
  DeviceFigures optical;
  optical.kind = "ndi";
  optical.serial = "P9-01234";
  optical.latency_s.value = 0.0;
  optical.jitter_mm = DeviceFigure{0.04, 0.004, true, 18};
  c.optical_figures = optical;
  c.tools = {"Stylus", "Reference"};
  c.T_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d(0.31, -1.2, 0.47), Eigen::Vector3d(412.5, -133.0, -1187.25));
  c.registration.method = "svd-robust";
  c.registration.pairs = 125;
  c.registration.rejected = {3, 17, 99};
  c.registration.fre_rms_mm = 0.4125;
  c.registration.fre_max_mm = 1.0 / 3.0;
  SensorOffset stylus;
  stylus.sensor = "stylus";
  stylus.T_marker_sensor = *Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0.2, -0.3), Eigen::Vector3d(0.5, -12.0, 160.0));
  stylus.method = "monte-carlo";
  stylus.residual_rms_mm = 0.27;
  SensorOffset reference;
  reference.sensor = "reference";
  reference.T_marker_sensor = *Pose::from_rotation_vector(Eigen::Vector3d(-2.0, 0.0, 0.9), Eigen::Vector3d(1.0, 2.0, 3.0));
  reference.method = "design";
  reference.residual_rms_mm = std::numeric_limits<double>::quiet_NaN();  // stored as null
  c.sensor_offsets = {stylus, reference};
  c.model = poly_model();
  c.local_error.origin_em_mm = Eigen::Vector3d(-150.0, -100.0, -300.0);
  c.local_error.cell_mm = 50.0;
  c.local_error.cells = {3, 2, 1};
  c.local_error.quantile = 0.95;
  c.local_error.global_mm = 0.875;
  c.local_error.error_mm = {0.5, 0.625, 0.75, 1.0 / 3.0, 2.25, 0.875};
  c.fit.method = "poly";
  c.fit.samples = 300;
  c.fit.residual_rms_mm = 0.21;
  c.fit.residual_max_mm = 0.93;
  c.fit.cv_rms_mm = 0.25;
  c.fit.cv_max_mm = 1.1;
  c.fit.cv_p95_mm = 0.52;
  c.fit.folds = 5;
  c.fit.rotation_residual_rms_deg = 0.031;
  c.fit.rotation_cv_rms_deg = kNotComputed;  // stored as null
  c.fit.coverage = kNotComputed;             // stored as null
  c.fit.parameters = "degree 3, lambda 1e-06, 20 basis functions";
  c.volume_margin_mm = 7.5;
  c.out_of_volume = OutOfVolumePolicy::Drop;
  return c;
}

/// Equal to 1e-12 entry by entry.
void expect_pose_near(const Pose& a, const Pose& b, const std::string& what) {
  EXPECT_LT((a.matrix() - b.matrix()).cwiseAbs().maxCoeff(), 1e-12) << what << "\n" << a.matrix() << "\n" << b.matrix();
}

/// Equal, NaN equal to NaN.
void expect_same_figure(double a, double b, const std::string& what) {
  if (std::isnan(b)) {
    EXPECT_TRUE(std::isnan(a)) << what << " = " << a;
  } else {
    EXPECT_EQ(a, b) << what;
  }
}

void expect_same_model_values(const FieldModel& a, const FieldModel& b) {
  std::mt19937_64 rng(8002);
  for (int m = 0; m < 100; ++m) {
    const Eigen::Vector3d p = 1.3 * testing::random_point(rng);
    EXPECT_EQ(a.position_offset(p), b.position_offset(p)) << p.transpose();
    EXPECT_EQ(a.rotation_correction(p), b.rotation_correction(p)) << p.transpose();
  }
}

std::string read_all(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_all(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

// --- round trips --------------------------------------------------------------------------

TEST(CalibrationFile, EveryFieldRoundTripsThroughAFile) {
  TempDir dir;
  const Calibration c = full_calibration();
  ASSERT_NE(c.model, nullptr);
  const fs::path path = dir / "calibration.json";
  auto written = write_calibration_file(path, c);
  ASSERT_TRUE(written) << written.error().message;
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;

  EXPECT_EQ(r->em_device, c.em_device);
  EXPECT_EQ(r->optical_device, c.optical_device);
  ASSERT_TRUE(r->em_figures);
  EXPECT_EQ(r->em_figures->kind, "fob");
  EXPECT_EQ(r->em_figures->serial, "");
  EXPECT_EQ(r->em_figures->latency_s.value, 0.0125);
  EXPECT_EQ(r->em_figures->latency_s.sd, 0.0007);
  EXPECT_TRUE(r->em_figures->latency_s.measured);
  EXPECT_EQ(r->em_figures->latency_s.samples, 4200u);
  EXPECT_EQ(r->em_figures->receive_jitter_s.value, 0.0011);
  EXPECT_TRUE(r->em_figures->receive_jitter_s.measured);
  EXPECT_EQ(r->em_figures->receive_jitter_s.samples, 9000u);
  EXPECT_FALSE(r->optical_figures->receive_jitter_s.measured);
  EXPECT_EQ(r->em_figures->em_jitter.sigma_ref_mm, 0.31);
  EXPECT_EQ(r->em_figures->em_jitter.exponent, 3.7);
  EXPECT_TRUE(r->em_figures->em_jitter.measured);
  EXPECT_EQ(r->em_figures->em_jitter.dwells, 18u);
  ASSERT_TRUE(r->optical_figures);
  EXPECT_EQ(r->optical_figures->kind, "ndi");
  EXPECT_EQ(r->optical_figures->serial, "P9-01234");
  EXPECT_FALSE(r->optical_figures->latency_s.measured);
  EXPECT_TRUE(std::isnan(r->optical_figures->latency_s.sd));
  EXPECT_EQ(r->optical_figures->jitter_mm.value, 0.04);
  EXPECT_EQ(r->tools, c.tools);
  EXPECT_EQ(r->created_utc, c.created_utc);
  EXPECT_EQ(r->source, c.source);
  expect_pose_near(r->T_opt_em, c.T_opt_em, "T_opt_em");

  EXPECT_EQ(r->registration.method, c.registration.method);
  EXPECT_EQ(r->registration.pairs, c.registration.pairs);
  EXPECT_EQ(r->registration.rejected, c.registration.rejected);
  EXPECT_EQ(r->registration.fre_rms_mm, c.registration.fre_rms_mm);
  EXPECT_EQ(r->registration.fre_max_mm, c.registration.fre_max_mm);

  ASSERT_EQ(r->sensor_offsets.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(r->sensor_offsets[i].sensor, c.sensor_offsets[i].sensor);
    EXPECT_EQ(r->sensor_offsets[i].method, c.sensor_offsets[i].method);
    expect_pose_near(r->sensor_offsets[i].T_marker_sensor, c.sensor_offsets[i].T_marker_sensor, "T_marker_sensor");
    expect_same_figure(r->sensor_offsets[i].residual_rms_mm, c.sensor_offsets[i].residual_rms_mm, "residual_rms_mm");
  }
  EXPECT_TRUE(std::isnan(r->sensor_offsets[1].residual_rms_mm));

  EXPECT_EQ(r->fit.method, c.fit.method);
  EXPECT_EQ(r->fit.samples, c.fit.samples);
  EXPECT_EQ(r->fit.folds, c.fit.folds);
  EXPECT_EQ(r->fit.parameters, c.fit.parameters);
  expect_same_figure(r->fit.residual_rms_mm, c.fit.residual_rms_mm, "residual_rms_mm");
  expect_same_figure(r->fit.residual_max_mm, c.fit.residual_max_mm, "residual_max_mm");
  expect_same_figure(r->fit.cv_rms_mm, c.fit.cv_rms_mm, "cv_rms_mm");
  expect_same_figure(r->fit.cv_max_mm, c.fit.cv_max_mm, "cv_max_mm");
  expect_same_figure(r->fit.cv_p95_mm, c.fit.cv_p95_mm, "cv_p95_mm");
  expect_same_figure(r->fit.rotation_residual_rms_deg, c.fit.rotation_residual_rms_deg, "rotation_residual_rms_deg");
  expect_same_figure(r->fit.rotation_cv_rms_deg, c.fit.rotation_cv_rms_deg, "rotation_cv_rms_deg");
  expect_same_figure(r->fit.coverage, c.fit.coverage, "coverage");
  EXPECT_TRUE(std::isnan(r->fit.rotation_cv_rms_deg));
  EXPECT_TRUE(std::isnan(r->fit.coverage));

  EXPECT_EQ(r->volume_margin_mm, c.volume_margin_mm);
  EXPECT_EQ(r->out_of_volume, OutOfVolumePolicy::Drop);
  EXPECT_EQ(r->method(), "poly");
  ASSERT_NE(r->model, nullptr);
  EXPECT_EQ(r->model->method(), c.model->method());
  EXPECT_TRUE(r->model->corrects_orientation());
  EXPECT_EQ(r->model->volume().min_mm, c.model->volume().min_mm);
  EXPECT_EQ(r->model->volume().max_mm, c.model->volume().max_mm);
  expect_same_model_values(*r->model, *c.model);

  EXPECT_EQ(r->local_error.origin_em_mm, c.local_error.origin_em_mm);
  EXPECT_EQ(r->local_error.cell_mm, c.local_error.cell_mm);
  EXPECT_EQ(r->local_error.cells, c.local_error.cells);
  EXPECT_EQ(r->local_error.quantile, c.local_error.quantile);
  EXPECT_EQ(r->local_error.global_mm, c.local_error.global_mm);
  EXPECT_EQ(r->local_error.error_mm, c.local_error.error_mm);
}

TEST(CalibrationFile, NotComputedFiguresAreStoredAsNull) {
  auto j = calibration_to_json(full_calibration());
  ASSERT_TRUE(j) << j.error().message;
  EXPECT_TRUE((*j)["fit"]["rotation_cv_rms_deg"].is_null());
  EXPECT_TRUE((*j)["fit"]["coverage"].is_null());
  EXPECT_TRUE((*j)["sensor_offsets"][1]["residual_rms_mm"].is_null());
  EXPECT_TRUE((*j)["fit"]["cv_rms_mm"].is_number());
  EXPECT_EQ((*j)["format"], "hybridtrack-calibration");
  EXPECT_EQ((*j)["version"], 2);
  EXPECT_EQ((*j)["method"], "poly");
  EXPECT_EQ((*j)["out_of_volume"], "drop");
  EXPECT_EQ((*j)["T_opt_em"].size(), 16u);
  EXPECT_EQ((*j)["checksum"], calibration_checksum(*j));
  EXPECT_THAT((*j)["checksum"].get<std::string>(), ::testing::MatchesRegex("crc32:[0-9a-f]{8}"));
}

TEST(CalibrationFile, PassPolicyAndATrilinearModelRoundTrip) {
  TempDir dir;
  Calibration c = full_calibration();
  c.model = trilinear_model();
  ASSERT_NE(c.model, nullptr);
  c.fit.method = "trilinear";
  c.out_of_volume = OutOfVolumePolicy::PassUncorrected;
  c.volume_margin_mm = 0.0;
  const fs::path path = dir / "c.json";
  ASSERT_TRUE(write_calibration_file(path, c));
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->out_of_volume, OutOfVolumePolicy::PassUncorrected);
  EXPECT_EQ(r->volume_margin_mm, 0.0);
  EXPECT_EQ(r->method(), "trilinear");
  ASSERT_NE(r->model, nullptr);
  EXPECT_FALSE(r->model->corrects_orientation());
  expect_same_model_values(*r->model, *c.model);
}

TEST(CalibrationFile, RegistrationOnlyCalibrationRoundTrips) {
  TempDir dir;
  Calibration c = full_calibration();
  c.model = nullptr;
  c.fit = FitReport{};
  const fs::path path = dir / "registration-only.json";
  ASSERT_TRUE(write_calibration_file(path, c));
  const json stored = json::parse(read_all(path));
  EXPECT_EQ(stored["method"], "none");
  EXPECT_TRUE(stored["model"].is_null());
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->model, nullptr);
  EXPECT_EQ(r->method(), "none");
  EXPECT_EQ(r->fit.method, "");
  EXPECT_EQ(r->em_device, c.em_device);
  expect_pose_near(r->T_opt_em, c.T_opt_em, "T_opt_em");
  EXPECT_EQ(r->registration.rejected, c.registration.rejected);
  EXPECT_EQ(r->sensor_offsets.size(), 2u);
}

TEST(CalibrationFile, ReindentedFileStillLoads) {
  TempDir dir;
  const fs::path path = dir / "c.json";
  ASSERT_TRUE(write_calibration_file(path, full_calibration()));
  const std::string original = read_all(path);
  const std::string reindented = json::parse(original).dump(4);
  ASSERT_NE(reindented, original);
  write_all(path, reindented);
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->method(), "poly");
  write_all(path, json::parse(original).dump());  // compact, no trailing newline
  EXPECT_TRUE(read_calibration_file(path));
}

TEST(CalibrationFile, ExpectedDevicesAreChecked) {
  TempDir dir;
  const fs::path path = dir / "c.json";
  ASSERT_TRUE(write_calibration_file(path, full_calibration()));
  EXPECT_TRUE(read_calibration_file(path, CalibrationExpectation{.em_device = "sim:paper-lab", .optical_device = ""}));
  EXPECT_TRUE(read_calibration_file(path, CalibrationExpectation{.em_device = "", .optical_device = ""}));
  auto wrong_em = read_calibration_file(path, CalibrationExpectation{.em_device = "aurora-SN-4711", .optical_device = ""});
  ASSERT_FALSE(wrong_em);
  EXPECT_THAT(wrong_em.error().message, HasSubstr("'sim:paper-lab'"));
  EXPECT_THAT(wrong_em.error().message, HasSubstr("'aurora-SN-4711'"));
  EXPECT_THAT(wrong_em.error().message, HasSubstr("EM device"));
  EXPECT_THAT(wrong_em.error().message, HasSubstr(path.string()));
  auto wrong_optical = read_calibration_file(path, CalibrationExpectation{.em_device = "", .optical_device = "other-camera"});
  ASSERT_FALSE(wrong_optical);
  EXPECT_THAT(wrong_optical.error().message, HasSubstr("optical device"));
  EXPECT_THAT(wrong_optical.error().message, HasSubstr("'other-camera'"));
}

TEST(CalibrationFile, OverwritingLeavesOnlyTheFile) {
  TempDir dir;
  const fs::path path = dir / "c.json";
  ASSERT_TRUE(write_calibration_file(path, full_calibration()));
  Calibration second = full_calibration();
  second.source = "second.csv";
  ASSERT_TRUE(write_calibration_file(path, second));
  std::vector<fs::path> entries(fs::directory_iterator(dir.path()), fs::directory_iterator());
  ASSERT_EQ(entries.size(), 1u);
  EXPECT_EQ(entries[0].filename(), "c.json");
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->source, "second.csv");
}

TEST(CalibrationFile, WritingIntoAMissingDirectoryFailsNamingThePathAndLeavesNothing) {
  TempDir dir;
  const fs::path path = dir / "no-such-folder" / "c.json";
  auto written = write_calibration_file(path, full_calibration());
  ASSERT_FALSE(written);
  EXPECT_EQ(written.error().code, ErrorCode::Io);
  EXPECT_THAT(written.error().message, HasSubstr(path.string()));
  EXPECT_FALSE(fs::exists(path.parent_path()));
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

// --- damaged files ------------------------------------------------------------------------

class DamagedCalibrationFile : public ::testing::Test {
 protected:
  void SetUp() override {
    auto written = write_calibration_file(path, full_calibration());
    ASSERT_TRUE(written) << written.error().message;
    text = read_all(path);
    ASSERT_TRUE(read_calibration_file(path)) << "the undamaged file must load";
  }
  /// The error of loading `damaged` from the file; a failure when it loads.
  std::string error_of(const std::string& damaged) {
    write_all(path, damaged);
    auto r = read_calibration_file(path);
    if (r) {
      ADD_FAILURE() << "the damaged file loaded";
      return {};
    }
    EXPECT_THAT(r.error().message, HasSubstr(path.string()));
    return r.error().message;
  }
  /// The file's object with `edit` applied and the checksum recomputed, as text.
  template <class Edit>
  std::string edited(Edit edit) const {
    json j = json::parse(text);
    edit(j);
    j["checksum"] = calibration_checksum(j);
    return j.dump(2);
  }
  TempDir dir;
  fs::path path = dir / "calibration.json";
  std::string text;
};

TEST_F(DamagedCalibrationFile, MissingFileIsNamed) {
  const fs::path missing = dir / "absent.json";
  auto r = read_calibration_file(missing);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Io);
  EXPECT_THAT(r.error().message, HasSubstr(missing.string()));
}

TEST_F(DamagedCalibrationFile, EmptyFileIsNotJson) {
  const std::string e = error_of("");
  EXPECT_THAT(e, HasSubstr("not valid JSON"));
}

TEST_F(DamagedCalibrationFile, TruncatedFileIsNotJson) {
  ASSERT_EQ(text.back(), '\n');
  ASSERT_EQ(text[text.size() - 2], '}');
  for (const std::size_t keep : {std::size_t{1}, std::size_t{40}, text.size() / 3, text.size() / 2,
                                 text.size() - 100, text.size() - 2 /* closing brace removed */}) {
    EXPECT_THAT(error_of(text.substr(0, keep)), HasSubstr("not valid JSON")) << "kept " << keep << " bytes";
  }
}

TEST_F(DamagedCalibrationFile, ChangedDigitFailsTheChecksum) {
  // The margin 7.5 becomes 8.5; then one digit of the registration's translation.
  const std::size_t margin = text.find("\"volume_margin_mm\": 7.5");
  ASSERT_NE(margin, std::string::npos);
  std::string damaged = text;
  damaged[margin + std::string("\"volume_margin_mm\": ").size()] = '8';
  std::string e = error_of(damaged);
  EXPECT_THAT(e, HasSubstr("checksum"));

  const std::size_t pose = text.find("\"T_opt_em\"");
  ASSERT_NE(pose, std::string::npos);
  std::size_t digit = pose + 10;
  while (!std::isdigit(static_cast<unsigned char>(text[digit]))) ++digit;
  damaged = text;
  damaged[digit] = damaged[digit] == '9' ? '8' : static_cast<char>(damaged[digit] + 1);
  e = error_of(damaged);
  EXPECT_THAT(e, HasSubstr("checksum"));
  EXPECT_THAT(e, HasSubstr("does not match"));
}

TEST_F(DamagedCalibrationFile, VersionThreeIsRefused) {
  const std::string e = error_of(edited([](json& j) { j["version"] = 3; }));
  EXPECT_THAT(e, HasSubstr("version 3"));
  EXPECT_THAT(e, HasSubstr("not supported"));
}

TEST_F(DamagedCalibrationFile, VersionOneLoadsWithoutDeviceFigures) {
  write_all(path, edited([](json& j) {
    j["version"] = 1;
    j.erase("devices");
    j.erase("tools");
  }));
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->em_figures);
  EXPECT_FALSE(r->optical_figures);
  EXPECT_TRUE(r->tools.empty());
}

TEST_F(DamagedCalibrationFile, VersionTwoNeedsItsDevicesAndAValidJitterLaw) {
  EXPECT_THAT(error_of(edited([](json& j) { j.erase("devices"); })), HasSubstr("devices"));
  EXPECT_THAT(error_of(edited([](json& j) { j["devices"]["em"]["em_jitter"]["range_ref_mm"] = 0; })),
              HasSubstr("devices.em.em_jitter: the jitter law needs"));
  EXPECT_THAT(error_of(edited([](json& j) { j["devices"]["em"]["latency_s"].erase("measured"); })),
              HasSubstr("devices.em.latency_s"));
  EXPECT_THAT(error_of(edited([](json& j) { j["tools"] = 3; })), HasSubstr("tools: expected an array"));
}

TEST_F(DamagedCalibrationFile, AnotherFormatIsRefused) {
  const std::string e = error_of(edited([](json& j) { j["format"] = "hybridtrack-scene"; }));
  EXPECT_THAT(e, HasSubstr("format"));
  EXPECT_THAT(e, HasSubstr("hybridtrack-scene"));
  EXPECT_THAT(error_of(edited([](json& j) { j.erase("format"); })), HasSubstr("format is missing"));
  EXPECT_THAT(error_of("[1, 2, 3]"), HasSubstr("not a JSON object"));
}

TEST_F(DamagedCalibrationFile, RemovedChecksumIsRefused) {
  json j = json::parse(text);
  j.erase("checksum");
  EXPECT_THAT(error_of(j.dump(2)), HasSubstr("checksum"));
}

TEST_F(DamagedCalibrationFile, RemovedRequiredFieldIsNamedNotTheChecksum) {
  struct Case {
    const char* pointer;  ///< JSON pointer of the member to remove
    const char* named;    ///< what the message must name
  };
  for (const Case c : {Case{"/em_device", "em_device"}, Case{"/created_utc", "created_utc"},
                       Case{"/source", "source"}, Case{"/T_opt_em", "T_opt_em"}, Case{"/method", "method"},
                       Case{"/registration/rejected", "registration.rejected"},
                       Case{"/registration/fre_rms_mm", "registration.fre_rms_mm"},
                       Case{"/sensor_offsets/1/T_marker_sensor", "sensor_offsets[1].T_marker_sensor"},
                       Case{"/sensor_offsets/0/method", "sensor_offsets[0].method"},
                       Case{"/volume_margin_mm", "volume_margin_mm"}, Case{"/out_of_volume", "out_of_volume"},
                       Case{"/fit/cv_p95_mm", "fit.cv_p95_mm"}, Case{"/fit/folds", "fit.folds"},
                       Case{"/model/lambda", "model.lambda"}, Case{"/model/volume", "model.volume"},
                       Case{"/model", "model"}, Case{"/fit", "fit"}}) {
    const json::json_pointer ptr(c.pointer);
    const std::string e = error_of(edited([&](json& j) { j.at(ptr.parent_pointer()).erase(ptr.back()); }));
    EXPECT_THAT(e, HasSubstr(std::string(c.named) + ": missing")) << c.pointer;
    EXPECT_THAT(e, Not(HasSubstr("checksum"))) << c.pointer;
  }
}

TEST_F(DamagedCalibrationFile, MalformedFieldsAreNamed) {
  EXPECT_THAT(error_of(edited([](json& j) { j["T_opt_em"][3] = "412.5"; })), HasSubstr("T_opt_em[3]"));
  EXPECT_THAT(error_of(edited([](json& j) { j["T_opt_em"].erase(15); })), HasSubstr("T_opt_em"));
  EXPECT_THAT(error_of(edited([](json& j) { j["T_opt_em"][0] = 2.0; })), HasSubstr("T_opt_em"));  // not a rotation
  EXPECT_THAT(error_of(edited([](json& j) { j["volume_margin_mm"] = -1.0; })), HasSubstr("volume_margin_mm"));
  EXPECT_THAT(error_of(edited([](json& j) { j["out_of_volume"] = "extrapolate"; })), HasSubstr("out_of_volume"));
  EXPECT_THAT(error_of(edited([](json& j) { j["registration"]["rejected"][1] = -4; })),
              HasSubstr("registration.rejected"));
  EXPECT_THAT(error_of(edited([](json& j) { j["fit"]["samples"] = "300"; })), HasSubstr("fit.samples"));
}

TEST_F(DamagedCalibrationFile, ALocalErrorMapThatDoesNotFitItsShapeIsNamed) {
  EXPECT_THAT(error_of(edited([](json& j) { j["local_error"]["error_mm"].erase(5); })),
              HasSubstr("local_error.error_mm"));
  EXPECT_THAT(error_of(edited([](json& j) { j["local_error"]["cells"][1] = 2.5; })), HasSubstr("local_error.cells[1]"));
  EXPECT_THAT(error_of(edited([](json& j) { j["local_error"]["error_mm"][4] = -0.1; })),
              HasSubstr("value -0.1 of cell 4"));
  EXPECT_THAT(error_of(edited([](json& j) { j["local_error"]["cell_mm"] = 0.0; })), HasSubstr("cell_mm 0"));
  EXPECT_THAT(error_of(edited([](json& j) { j["local_error"].erase("global_mm"); })),
              HasSubstr("local_error.global_mm: missing"));
}

TEST_F(DamagedCalibrationFile, AFileWithoutALocalErrorMapLoadsWithAnEmptyOne) {
  const std::string without = edited([](json& j) { j.erase("local_error"); });
  write_all(path, without);
  auto r = read_calibration_file(path);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_TRUE(r->local_error.empty());
  EXPECT_TRUE(std::isnan(r->local_error.at(Eigen::Vector3d::Zero())));
}

TEST_F(DamagedCalibrationFile, MethodDisagreeingWithTheModelIsRefused) {
  // The model is replaced by a trilinear one while "method" still says poly.
  const std::shared_ptr<const FieldModel> trilinear = trilinear_model();
  ASSERT_NE(trilinear, nullptr);
  auto trilinear_json = model_to_json(*trilinear);
  ASSERT_TRUE(trilinear_json);
  const std::string e = error_of(edited([&](json& j) { j["model"] = *trilinear_json; }));
  EXPECT_THAT(e, HasSubstr("'poly'"));
  EXPECT_THAT(e, HasSubstr("'trilinear'"));
  EXPECT_THAT(e, Not(HasSubstr("checksum")));
}

TEST_F(DamagedCalibrationFile, NullModelWithMethodRbfIsRefused) {
  const std::string e = error_of(edited([](json& j) {
    j["method"] = "rbf";
    j["model"] = nullptr;
  }));
  EXPECT_THAT(e, HasSubstr("'rbf'"));
  EXPECT_THAT(e, HasSubstr("no model"));
}

TEST_F(DamagedCalibrationFile, TopLevelVolumeMissingOrDisagreeingWithTheModelIsRefused) {
  // The header lists "volume" among the fields of the file and says reading fails on a
  // missing or malformed field.
  EXPECT_THAT(error_of(edited([](json& j) { j.erase("volume"); })), HasSubstr("volume"));
  EXPECT_THAT(error_of(edited([](json& j) { j["volume"]["max_mm"][0] = 5000.0; })), HasSubstr("volume"));
}

}  // namespace
}  // namespace hybridtrack::field
