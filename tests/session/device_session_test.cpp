#include "hybridtrack/session/device_session.hpp"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/fusion/engine_defaults.hpp"
#include "hybridtrack/io/tool_file.hpp"
#include "io/temp_dir.hpp"

namespace hybridtrack::session {
namespace {

using ::testing::HasSubstr;

/// A measured stylus (optical channel 1, sensors on channels 1 and 2) and a calibration made
/// with a Flock of Birds and an NDI tracker, written into a temporary folder.
class DeviceSessionFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    ToolDefinition stylus;
    stylus.name = "Stylus";
    stylus.optical = ToolOpticalPart{};
    for (std::uint32_t k = 1; k <= 2; ++k) {
      ToolSensor s;
      s.name = "s" + std::to_string(k);
      s.channel = k;
      s.T_tool_sensor = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 30.0 * k, -100));
      s.measured = true;
      stylus.sensors.push_back(s);
    }
    ASSERT_TRUE(io::write_tool_file(tool_path(), stylus));
    calibration.em_device = "fob";
    calibration.optical_device = "ndi";
    calibration.T_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, 0.3), Eigen::Vector3d(1, 2, 3));
    // A field model fitted to a 5 x 5 x 5 grid with a smooth distortion.
    io::CalibrationPairs pairs;
    for (int i = 0; i < 125; ++i) {
      const Eigen::Vector3d p(50.0 * (i % 5), 50.0 * ((i / 5) % 5), -300.0 + 50.0 * (i / 25));
      pairs.p_em.push_back(p);
      pairs.p_opt.push_back(p + Eigen::Vector3d(0.002 * p.y(), 0.0, 1e-5 * p.x() * p.x()));
      pairs.line.push_back(static_cast<std::size_t>(i) + 2);
    }
    field::CalibrateOptions options;
    options.method = "poly";
    auto fitted = field::calibrate(pairs, options);
    ASSERT_TRUE(fitted && fitted->usable());
    calibration = fitted->calibration;
    field::DeviceFigures em;
    em.kind = "fob";
    em.latency_s = field::DeviceFigure{0.012, 0.001, true, 4};
    em.em_jitter.sigma_ref_mm = 0.2;
    em.em_jitter.range_ref_mm = 300;
    em.em_jitter.exponent = 3.5;
    em.em_jitter.measured = true;
    calibration.em_figures = em;
    field::DeviceFigures optical;
    optical.kind = "ndi";
    optical.latency_s.value = 0.0;
    optical.jitter_mm = field::DeviceFigure{0.2, kNaN(), true, 30};
    calibration.optical_figures = optical;
    calibration.tools = {"Stylus"};
    write_calibration();
    config.em.driver = "fob";
    config.em.port = "/dev/null";
    config.optical.driver = "ndi";
    config.optical.port = "/dev/null";
    config.tools.files = {tool_path()};
    config.calibration.file = calibration_path();
  }
  static double kNaN() { return std::numeric_limits<double>::quiet_NaN(); }
  std::string tool_path() const { return (dir.path() / "stylus.toml").string(); }
  std::string calibration_path() const { return (dir.path() / "calibration.json").string(); }
  void write_calibration() { ASSERT_TRUE(field::write_calibration_file(calibration_path(), calibration)); }
  std::string error_of() const {
    auto s = prepare_device_session(config, fusion::FusionMode::Fused);
    EXPECT_FALSE(s);
    return s ? std::string() : s.error().message;
  }

  io::testing::TempDir dir;
  field::Calibration calibration;
  RunConfig config;
};

TEST_F(DeviceSessionFiles, EverythingComesFromTheCalibrationAndTheToolFiles) {
  auto s = prepare_device_session(config, fusion::FusionMode::Fused);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->tools.size(), 1u);
  EXPECT_EQ(s->tools[0].name, "Stylus");
  EXPECT_EQ(s->options.em_latency_s, 0.012);
  EXPECT_EQ(s->options.optical_latency_s, 0.0);
  EXPECT_EQ(s->options.detectors.noise.sigma_ref_mm, 0.2);
  EXPECT_EQ(s->options.detectors.noise.exponent, 3.5);
  EXPECT_EQ(s->options.fusion.calibration_allowance_mm, calibration.fit.cv_p95_mm);
  ASSERT_TRUE(s->optical_error_mm);
  EXPECT_NEAR(*s->optical_error_mm, 0.2 * std::sqrt(3.0), 1e-12);
  ASSERT_EQ(s->figures.size(), 6u);
  EXPECT_THAT(s->figures[1], HasSubstr("optical latency 0.0 ms (assumed"));
  EXPECT_THAT(s->figures[2], HasSubstr("EM latency 12.0 ms (measured over 4 samples, sd 1.00 ms)"));
  // The clock's share: the assumed optical sd and the measured EM one, no jitter measured.
  const double clock_bound_s = fusion::kTimeBoundSigmas * std::hypot(fusion::kAssumedLatencySdS, 0.001);
  EXPECT_NEAR(s->options.fusion.time_bound_s, clock_bound_s, 1e-12);
  EXPECT_THAT(s->figures[3], HasSubstr(fmt::format("clock bound {:.1f} ms", 1000.0 * clock_bound_s)));
  EXPECT_THAT(s->figures[3], HasSubstr("optical latency sd 5.0 ms (assumed: set devices.optical.latency_sd_s)"));
  EXPECT_THAT(s->figures[3], HasSubstr("receive jitter not measured optical, not measured EM"));
  EXPECT_THAT(s->figures[4], HasSubstr("EM jitter 0.200 mm per axis at 300 mm, growing as r^3.5"));
  // A configured optical latency sd wins.
  config.optical.latency_sd_s = 0.001;
  s = prepare_device_session(config, fusion::FusionMode::Fused);
  ASSERT_TRUE(s);
  EXPECT_NEAR(s->options.fusion.time_bound_s, fusion::kTimeBoundSigmas * std::hypot(0.001, 0.001), 1e-12);
  EXPECT_THAT(s->figures[3], HasSubstr("optical latency sd 1.0 ms (configured)"));
  config.optical.latency_sd_s.reset();
  // A configured latency wins, and says so.
  config.em.latency_s = 0.02;
  s = prepare_device_session(config, fusion::FusionMode::Arbitration);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->options.em_latency_s, 0.02);
  EXPECT_THAT(s->figures[2], HasSubstr("(configured)"));
  EXPECT_EQ(s->options.detectors.fixed_threshold_mm, 1.0);  // the paper's check at 1 mm
}

TEST_F(DeviceSessionFiles, AnEmTrackerFasterThanTheOpticalShiftsBothLatencies) {
  calibration.em_figures->latency_s.value = -0.004;
  write_calibration();
  auto s = prepare_device_session(config, fusion::FusionMode::Fused);
  ASSERT_TRUE(s) << s.error().message;
  EXPECT_EQ(s->options.em_latency_s, 0.0);
  EXPECT_NEAR(s->options.optical_latency_s, 0.004, 1e-15);
}

TEST_F(DeviceSessionFiles, RefusalsNameWhatIsMissingAndHowToMakeIt) {
  RunConfig c = config;
  config.tools.files.clear();
  EXPECT_THAT(error_of(), HasSubstr("tools.files: a run on fob, ndi or replay devices needs a tool file"));
  config = c;
  config.calibration.file.clear();
  EXPECT_THAT(error_of(), HasSubstr("`hybridtrack collect --config FILE --out DIR` and `hybridtrack calibrate-session"));
  config = c;
  config.fusion.calibrate_latency = true;
  EXPECT_THAT(error_of(), HasSubstr("fusion.calibrate_latency: only for simulated devices"));
  config = c;
  config.em.driver = "ndi";
  EXPECT_THAT(error_of(), HasSubstr("made with EM device kind 'fob', but devices.em.driver is \"ndi\""));
  config = c;
  config.em.driver = "replay";  // a recording of these devices may use their calibration
  EXPECT_TRUE(prepare_device_session(config, fusion::FusionMode::Fused));
  config = c;
  config.fusion.reference = "Reference";
  EXPECT_THAT(error_of(), HasSubstr("fusion.reference: 'Reference' is not a tracked tool"));
  config = c;
  config.tools.files = {(dir.path() / "missing.toml").string()};
  EXPECT_THAT(error_of(), HasSubstr("missing.toml: no such tool file"));
  config = c;
  calibration.model.reset();
  write_calibration();
  EXPECT_THAT(error_of(), HasSubstr("holds a registration only, no field model"));
}

TEST_F(DeviceSessionFiles, ACalibrationOfASimulatedRoomOrOfOtherToolsIsRefused) {
  field::DeviceFigures sim = *calibration.em_figures;
  sim.kind = "sim:or-case";
  calibration.em_figures = sim;
  write_calibration();
  EXPECT_THAT(error_of(), HasSubstr("made for the simulated EM device 'sim:or-case'"));
  calibration.em_figures.reset();
  write_calibration();
  EXPECT_THAT(error_of(), HasSubstr("holds no device figures"));
  SetUp();
  calibration.tools = {"Needle"};
  write_calibration();
  EXPECT_THAT(error_of(), HasSubstr("made for the tools Needle, not for 'Stylus'"));
}

TEST_F(DeviceSessionFiles, AToolWhoseSensorWasNotMeasuredIsRefused) {
  auto tool = io::read_tool_file(tool_path());
  ASSERT_TRUE(tool);
  tool->sensors[1].measured = false;
  ASSERT_TRUE(io::write_tool_file(tool_path(), *tool));
  EXPECT_THAT(error_of(), HasSubstr("sensor 's2' of 'Stylus' has no measured T_tool_sensor"));
}

}  // namespace
}  // namespace hybridtrack::session

namespace hybridtrack::session {
namespace {

field::Calibration calibration_with_serials(std::string em_serial, std::string optical_serial) {
  field::Calibration c;
  c.em_figures = field::DeviceFigures{};
  c.em_figures->kind = "fob";
  c.em_figures->model = "6DFOB";
  c.em_figures->serial = std::move(em_serial);
  c.optical_figures = field::DeviceFigures{};
  c.optical_figures->kind = "ndi";
  c.optical_figures->serial = std::move(optical_serial);
  return c;
}

TEST(DeviceIdentity, TheCalibrationsSerialNumberMustBeTheConnectedDevices) {
  const field::Calibration c = calibration_with_serials("1001", "P9-00001");
  EXPECT_TRUE(check_device_identity("em", "6DFOB", "1001", c, "cal.json"));
  EXPECT_TRUE(check_device_identity("optical", "Polaris", "P9-00001", c, "cal.json"));
  const auto other = check_device_identity("em", "6DFOB", "1002", c, "cal.json");
  ASSERT_FALSE(other);
  EXPECT_THAT(other.error().message,
              ::testing::HasSubstr("devices.em: the connected device (6DFOB) is serial 1002, but calibration.file "
                                   "cal.json was made with 6DFOB serial 1001: make it with `hybridtrack collect"));
  const auto none = check_device_identity("optical", "", "", c, "cal.json");
  ASSERT_FALSE(none);
  EXPECT_THAT(none.error().message, ::testing::HasSubstr("devices.optical: the connected device reports no serial "
                                                         "number, but calibration.file cal.json was made with serial "
                                                         "P9-00001"));
}

TEST(DeviceIdentity, NothingToCompareIsNoRefusal) {
  // A calibration made from replayed files names no serial; an old one has no figures.
  EXPECT_TRUE(check_device_identity("em", "6DFOB", "1001", calibration_with_serials("", ""), "cal.json"));
  EXPECT_TRUE(check_device_identity("em", "6DFOB", "1001", field::Calibration{}, "cal.json"));
}

}  // namespace
}  // namespace hybridtrack::session
