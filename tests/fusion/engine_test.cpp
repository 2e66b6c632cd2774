// FusionEngine: frame assembly from samples, latencies, unknown and bad samples, set-up
// errors, registration of EM readings and poses relative to a reference tool.
#include "hybridtrack/fusion/engine.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "fusion_test_support.hpp"
#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/fusion/engine_defaults.hpp"

namespace hybridtrack::fusion {
namespace {

using testing::axis_angle;
using testing::expect_pose_near;
using testing::kLayout;

using testing::make_pose;

constexpr std::uint32_t kOpticalDevice = 0, kEmDevice = 1;
constexpr double kOpticalLatency = 0.03, kEmLatency = 0.01;

const Pose kOptEm = make_pose(axis_angle(0.4, Eigen::Vector3d(0.2, 1.0, -0.3)), Eigen::Vector3d(120.0, -60.0, 900.0));
// The stylus about 150 mm from the emitter (small EM noise), the reference elsewhere.
const Pose kEmStylus = make_pose(axis_angle(0.9, Eigen::Vector3d(1.0, 0.5, 0.2)), Eigen::Vector3d(20.0, 10.0, -150.0));
const Pose kOptStylus = kOptEm * kEmStylus;
const Pose kOptReference =
    make_pose(axis_angle(-0.6, Eigen::Vector3d(0.0, 0.3, 1.0)), Eigen::Vector3d(-80.0, 40.0, 1100.0));

/// A tool with an optical channel (none: `optical` < 0) and EM sensors at `layout` on `channels`.
ToolDefinition tool_of(const std::string& name, int optical, const std::vector<Eigen::Vector3d>& layout = {},
                       const std::vector<std::uint32_t>& channels = {}) {
  ToolDefinition t;
  t.name = name;
  if (optical >= 0) {
    t.optical = ToolOpticalPart{};
    t.optical->channel = static_cast<std::uint32_t>(optical);
  }
  for (std::size_t i = 0; i < channels.size(); ++i) {
    ToolSensor s;
    s.name = "s" + std::to_string(i + 1);
    s.channel = channels[i];
    s.T_tool_sensor = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), layout[i]);
    s.measured = true;
    t.sensors.push_back(s);
  }
  return t;
}

std::vector<ToolDefinition> two_tools() {
  return {tool_of("Stylus", 5, kLayout, {0, 1, 2}), tool_of("Reference", 7)};
}

field::Calibration registration_only() {
  field::Calibration c;  // no model: readings are registered (eq. 1) and Ok
  c.T_opt_em = kOptEm;
  return c;
}

EngineOptions engine_options() {
  EngineOptions o;
  o.optical_device = kOpticalDevice;
  o.em_device = kEmDevice;
  o.optical_latency_s = kOpticalLatency;
  o.em_latency_s = kEmLatency;
  return o;
}

FusionEngine make_engine(const EngineOptions& o = engine_options()) {
  auto e = FusionEngine::create(two_tools(), registration_only(), o);
  EXPECT_TRUE(e) << e.error().message;
  return std::move(*e);
}

Sample optical_sample(std::uint32_t id, const Pose& T_opt_tool, double device_s, double host_s) {
  Sample s;
  s.device_id = kOpticalDevice;
  s.sensor_id = id;
  s.source = Source::Optical;
  s.status = TrackingStatus::Ok;
  s.pose = T_opt_tool;
  s.time = {device_s, host_s};
  s.error_mm = 0.2;
  return s;
}

/// EM sample of stylus sensor i with the stylus at T_em_stylus.
Sample em_sample(std::uint32_t i, const Pose& T_em_stylus, double device_s, double host_s) {
  Sample s;
  s.device_id = kEmDevice;
  s.sensor_id = i;
  s.source = Source::Em;
  s.status = TrackingStatus::Ok;
  s.pose = T_em_stylus * make_pose(Eigen::Quaterniond::Identity(), kLayout[i]);
  s.time = {device_s, host_s};
  s.error_mm = 0.5;
  return s;
}

TEST(FusionEngine, AFrameCompletesWhenEverySensorOfItsDeviceArrived) {
  FusionEngine e = make_engine();
  EXPECT_TRUE(std::isinf(e.now_s()));
  EXPECT_TRUE(e.push(em_sample(0, kEmStylus, 5.000, 5.012)).empty());
  EXPECT_TRUE(e.push(em_sample(1, kEmStylus, 5.000, 5.012)).empty());
  const auto em = e.push(em_sample(2, kEmStylus, 5.000, 5.013));
  ASSERT_EQ(em.size(), 2u) << "one pose per tool";
  EXPECT_EQ(e.stats().em_frames, 1u);
  EXPECT_EQ(e.stats().optical_frames, 0u);
  EXPECT_EQ(em[0].tool, 0u);
  EXPECT_EQ(em[1].tool, 1u);
  // The frame's time: its first sample's host time minus the EM latency.
  EXPECT_DOUBLE_EQ(em[0].t_s, 5.012 - kEmLatency);
  EXPECT_DOUBLE_EQ(e.now_s(), 5.012 - kEmLatency);
  // The stylus from EM alone: the registered readings give its optical-frame pose.
  EXPECT_EQ(em[0].source, Source::Em);
  expect_pose_near(em[0].T_ref_tool, kOptStylus, 1e-6, 1e-8);
  EXPECT_EQ(em[0].status, TrackingStatus::Ok);
  EXPECT_EQ(e.estimator(0).stats().em, 1u);
  // The optical-only reference has no measurement yet.
  EXPECT_EQ(em[1].status, TrackingStatus::Missing);

  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, 5.0, 5.035)).empty());
  const auto opt = e.push(optical_sample(7, kOptReference, 5.0, 5.036));
  ASSERT_EQ(opt.size(), 2u);
  EXPECT_EQ(e.stats().optical_frames, 1u);
  EXPECT_DOUBLE_EQ(opt[0].t_s, 5.035 - kOpticalLatency);
  EXPECT_DOUBLE_EQ(opt[1].t_s, 5.035 - kOpticalLatency);
  EXPECT_EQ(opt[1].source, Source::Optical);
  EXPECT_EQ(opt[1].status, TrackingStatus::Ok);
  expect_pose_near(opt[1].T_ref_tool, kOptReference, 1e-9, 1e-9);
  expect_pose_near(opt[0].T_ref_tool, kOptStylus, 1e-3, 1e-5);
  EXPECT_EQ(e.estimator(0).stats().optical, 1u);
  EXPECT_EQ(e.estimator(1).stats().optical, 1u);
  EXPECT_EQ(e.stats().samples, 5u);
  EXPECT_EQ(e.stats().served, 4u);
}

TEST(FusionEngine, AFrameCompletesWhenASampleOfANewDeviceTimeArrives) {
  FusionEngine e = make_engine();
  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, 1.00, 1.03)).empty());
  // The reference's sample of that frame never comes; the next frame's first sample closes it.
  const auto first = e.push(optical_sample(5, kOptStylus, 1.02, 1.05));
  ASSERT_EQ(first.size(), 2u);
  EXPECT_DOUBLE_EQ(first[0].t_s, 1.03 - kOpticalLatency);
  EXPECT_EQ(first[0].status, TrackingStatus::Ok);
  EXPECT_EQ(first[1].status, TrackingStatus::Missing) << "the reference was not in that frame";
  EXPECT_EQ(e.stats().optical_frames, 1u);
  EXPECT_EQ(e.estimator(1).stats().optical, 0u);
  const auto second = e.push(optical_sample(7, kOptReference, 1.02, 1.05));
  ASSERT_EQ(second.size(), 2u);
  EXPECT_EQ(e.stats().optical_frames, 2u);
  EXPECT_DOUBLE_EQ(second[1].t_s, 1.05 - kOpticalLatency);
  EXPECT_EQ(second[1].status, TrackingStatus::Ok);
  // EM: sensor 0 twice at one device time also closes the frame (a repeated slot).
  EXPECT_TRUE(e.push(em_sample(0, kEmStylus, 1.04, 1.051)).empty());
  EXPECT_EQ(e.push(em_sample(0, kEmStylus, 1.04, 1.052)).size(), 2u);
  EXPECT_EQ(e.stats().em_frames, 1u);
  // flush completes the pending frame.
  EXPECT_EQ(e.flush().size(), 2u);
  EXPECT_EQ(e.stats().em_frames, 2u);
  EXPECT_TRUE(e.flush().empty()) << "nothing pending";
}

TEST(FusionEngine, EveryCompletedFrameServesOnePosePerTool) {
  FusionEngine e = make_engine();
  std::uint64_t poses = 0, frames = 0;
  for (int k = 0; k < 60; ++k) {
    const double t = 2.0 + k / 60.0;
    for (std::uint32_t i = 0; i < 3; ++i) {
      const auto out = e.push(em_sample(i, kEmStylus, t, t + kEmLatency));
      poses += out.size();
      if (!out.empty()) ++frames;
    }
    if (k % 2 == 0) {
      for (const auto& [id, T] : {std::pair{5u, kOptStylus}, std::pair{7u, kOptReference}}) {
        const auto out = e.push(optical_sample(id, T, t, t + kOpticalLatency));
        poses += out.size();
        if (!out.empty()) ++frames;
        for (const ToolPose& p : out) EXPECT_DOUBLE_EQ(p.t_s, t);
      }
    }
  }
  EXPECT_EQ(e.stats().em_frames, 60u);
  EXPECT_EQ(e.stats().optical_frames, 30u);
  EXPECT_EQ(frames, 90u);
  EXPECT_EQ(poses, 2u * 90u);
  EXPECT_EQ(e.stats().served, poses);
  EXPECT_EQ(e.stats().samples, 60u * 3u + 30u * 2u);
  EXPECT_EQ(e.stats().unknown, 0u);
}

TEST(FusionEngine, UnknownDevicesAndSensorsAreCountedAndIgnored) {
  FusionEngine e = make_engine();
  Sample s = optical_sample(5, kOptStylus, 1.0, 1.03);
  s.device_id = 9;
  EXPECT_TRUE(e.push(s).empty());
  EXPECT_TRUE(e.push(optical_sample(6, kOptStylus, 1.0, 1.03)).empty());
  EXPECT_TRUE(e.push(em_sample(0, kEmStylus, 1.0, 1.01)).empty());
  Sample unknown_em = em_sample(1, kEmStylus, 1.0, 1.01);
  unknown_em.sensor_id = 3;
  EXPECT_TRUE(e.push(unknown_em).empty());
  unknown_em.sensor_id = 100000;
  EXPECT_TRUE(e.push(unknown_em).empty());
  EXPECT_EQ(e.stats().unknown, 4u);
  EXPECT_EQ(e.stats().samples, 5u);
  // The pending EM frame was not disturbed: its two remaining sensors complete it.
  EXPECT_TRUE(e.push(em_sample(1, kEmStylus, 1.0, 1.01)).empty());
  const auto out = e.push(em_sample(2, kEmStylus, 1.0, 1.01));
  ASSERT_EQ(out.size(), 2u);
  expect_pose_near(out[0].T_ref_tool, kOptStylus, 1e-6, 1e-8);
  EXPECT_EQ(e.stats().optical_frames, 0u);
  EXPECT_EQ(e.stats().em_frames, 1u);
}

TEST(FusionEngine, SamplesWithANonFiniteTimeAreCountedAndIgnored) {
  FusionEngine e = make_engine();
  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, kNaN, kNaN)).empty());
  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, kInf, 1.03)).empty());
  // No host time: the device time is used (not a bad time); the frame waits for its sensors.
  EXPECT_TRUE(e.push(em_sample(0, kEmStylus, 1.0, -kInf)).empty());
  EXPECT_EQ(e.stats().bad_time, 2u);
  EXPECT_EQ(e.stats().unknown, 0u);
  EXPECT_EQ(e.estimator(0).stats().optical, 0u);
  // Nothing of the bad samples is pending: flush serves only the EM frame.
  const auto out = e.flush();
  EXPECT_EQ(out.size(), 2u);
  EXPECT_EQ(e.stats().optical_frames, 0u);
  EXPECT_EQ(e.stats().em_frames, 1u);
  EXPECT_DOUBLE_EQ(e.now_s(), 1.0) << "without a host time, the device time";
}

TEST(FusionEngine, SamplesOfADeviceWhoseClockWentBackAreCountedAndDropped) {
  FusionEngine e = make_engine();
  (void)e.push(optical_sample(5, kOptStylus, 2.0, 2.03));
  (void)e.push(optical_sample(6, kOptStylus, 2.0, 2.03));
  // 0.25 s before the newest optical sample: a clock that jumped back.
  (void)e.push(optical_sample(5, kOptStylus, 1.75, 1.78));
  EXPECT_EQ(e.stats().time_backwards, 1u);
  // Within the tolerance (0.05 s back, as devices with other latencies interleave): taken.
  (void)e.push(optical_sample(5, kOptStylus, 1.98, 1.98));
  EXPECT_EQ(e.stats().time_backwards, 1u);
  // The other device has its own newest time.
  (void)e.push(em_sample(0, kEmStylus, 1.5, 1.51));
  EXPECT_EQ(e.stats().time_backwards, 1u);
  EXPECT_EQ(e.stats().bad_time, 0u);
}

TEST(FusionEngine, ReadingsAreRegisteredWithTheCalibration) {
  // A second calibration with another T_opt_em moves the EM-only pose accordingly.
  field::Calibration c = registration_only();
  const Pose shift = make_pose(axis_angle(0.05, Eigen::Vector3d::UnitZ()), Eigen::Vector3d(3.0, -2.0, 1.0));
  c.T_opt_em = shift * kOptEm;
  auto e = FusionEngine::create(two_tools(), c, engine_options());
  ASSERT_TRUE(e) << e.error().message;
  for (std::uint32_t i = 0; i < 2; ++i) (void)e->push(em_sample(i, kEmStylus, 1.0, 1.01));
  const auto out = e->push(em_sample(2, kEmStylus, 1.0, 1.01));
  ASSERT_EQ(out.size(), 2u);
  expect_pose_near(out[0].T_ref_tool, shift * kOptStylus, 1e-6, 1e-8);
}

TEST(FusionEngine, PosesCanBeServedRelativeToAReferenceTool) {
  EngineOptions o = engine_options();
  o.reference_tool = 1;
  FusionEngine e = make_engine(o);
  (void)e.push(optical_sample(5, kOptStylus, 1.0, 1.03));
  const auto out = e.push(optical_sample(7, kOptReference, 1.0, 1.03));
  ASSERT_EQ(out.size(), 2u);
  expect_pose_near(out[0].T_ref_tool, kOptReference.inverse() * kOptStylus, 1e-9, 1e-9);
  // The reference itself stays in the optical frame.
  expect_pose_near(out[1].T_ref_tool, kOptReference, 1e-9, 1e-9);
  // The stylus's bound includes the reference's and its rotation error times the lever.
  FusionEngine plain = make_engine();
  (void)plain.push(optical_sample(5, kOptStylus, 1.0, 1.03));
  const auto absolute = plain.push(optical_sample(7, kOptReference, 1.0, 1.03));
  const double lever = translation_distance_mm(kOptStylus, kOptReference);
  const double rot_sigma = e.estimator(1).filter().rotation_sigma_rad(e.now_s());
  EXPECT_NEAR(out[0].error_bound_mm,
              absolute[0].error_bound_mm + absolute[1].error_bound_mm + o.fusion.bound_sigmas * rot_sigma * lever,
              1e-9);
  // A reference that is not Ok makes the relative pose not Ok.
  Sample gone = optical_sample(7, kOptReference, 1.02, 1.05);
  gone.status = TrackingStatus::Missing;
  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, 1.02, 1.05)).empty());
  EXPECT_EQ(e.push(gone).size(), 2u);
  EXPECT_TRUE(e.push(optical_sample(5, kOptStylus, 1.2, 1.23)).empty());
  const auto last = e.flush();
  ASSERT_EQ(last.size(), 2u);
  EXPECT_NE(last[1].status, TrackingStatus::Ok) << "the reference is 0.2 s old";
  EXPECT_NE(last[0].status, TrackingStatus::Ok) << "so is every pose relative to it";
}

/// Six seconds of a stylus (three sensors) and a single-sensor reference, EM at 150 Hz and
/// the optics every third cycle: the stylus's EM residual steps by 6 mm at `shift_s` (its
/// bias jumps while the optics see it); the optics see the reference while
/// `reference_seen(t, engine)`. The reference's served poses.
struct FieldChangeRun {
  std::vector<ToolPose> reference;
  double stylus_jump_s = 0.0;  ///< the optical frame at which the stylus's bias had jumped; 0: none

  [[nodiscard]] const ToolPose& at(double t) const {
    return *std::find_if(reference.begin(), reference.end(), [t](const ToolPose& p) { return p.t_s >= t; });
  }
};

template <class Seen>
FieldChangeRun run_field_change(double shift_s, Seen reference_seen) {
  std::vector<ToolDefinition> tools = {tool_of("Stylus", 5, kLayout, {0, 1, 2}),
                                       tool_of("Reference", 7, {Eigen::Vector3d::Zero()}, {3})};
  auto made = FusionEngine::create(tools, registration_only(), engine_options());
  EXPECT_TRUE(made) << made.error().message;
  FusionEngine e = std::move(*made);
  const Pose kEmReference = kOptEm.inverse() * kOptReference;
  const Eigen::Vector3d kStylusShift(6.0, 0.0, 0.0);
  FieldChangeRun run;
  for (int k = 0; k < 6 * 150; ++k) {
    const double t = k / 150.0;
    const Pose T_em_stylus =
        t < shift_s ? kEmStylus : make_pose(kEmStylus.rotation(), kEmStylus.translation() + kStylusShift);
    for (std::uint32_t i = 0; i < 3; ++i) (void)e.push(em_sample(i, T_em_stylus, t, t + kEmLatency));
    Sample ref = em_sample(0, kEmReference, t, t + kEmLatency);
    ref.sensor_id = 3;
    ref.pose = kEmReference;
    const auto out = e.push(ref);
    if (!out.empty()) run.reference.push_back(out[1]);
    if (k % 3 != 0) continue;
    (void)e.push(optical_sample(5, kOptStylus, t, t + kOpticalLatency));
    if (run.stylus_jump_s == 0.0 && e.estimator(0).bias().jumps() > 0) run.stylus_jump_s = t;
    if (reference_seen(t, run)) (void)e.push(optical_sample(7, kOptReference, t, t + kOpticalLatency));
  }
  return run;
}

// A change of the field one tool sees (here the stylus's bias jumps while the optics see
// it) makes the bias an occluded tool holds suspect: its bridge stops, flagged.
TEST(FusionEngine, AFieldChangeOneToolSeesStopsTheBridgeOfAnother) {
  const FieldChangeRun run = run_field_change(4.0, [](double t, const FieldChangeRun&) { return t < 3.0; });
  EXPECT_EQ(run.at(3.5).status, TrackingStatus::Ok) << "bridged with the held bias";
  EXPECT_EQ(run.at(3.5).flags & kFlagFieldChanged, 0u);
  EXPECT_GT(run.stylus_jump_s, 4.0) << "the stylus's residual jumped";
  EXPECT_NE(run.at(4.5).status, TrackingStatus::Ok);
  EXPECT_NE(run.at(4.5).flags & kFlagFieldChanged, 0u);
  EXPECT_NE(run.at(5.9).status, TrackingStatus::Ok);
}

// The same change while the optics still see the reference: its bias is not held until it
// has settled on residuals since, so an occlusion 0.2 s later is not bridged with a mean
// that may still hold the field from before (a table tilt moves it slowly, frame by frame).
TEST(FusionEngine, AFieldChangeJustBeforeAnOcclusionStopsTheBridgeToo) {
  const FieldChangeRun run = run_field_change(3.0, [](double t, const FieldChangeRun& r) {
    return r.stylus_jump_s == 0.0 || t < r.stylus_jump_s + 0.2;
  });
  ASSERT_GT(run.stylus_jump_s, 3.0) << "the stylus's residual jumped";
  ASSERT_LT(run.stylus_jump_s, 3.2);
  EXPECT_EQ(run.at(2.9).status, TrackingStatus::Ok);
  for (const double t : {run.stylus_jump_s + 0.3, run.stylus_jump_s + 1.0, 5.9}) {
    EXPECT_NE(run.at(t).status, TrackingStatus::Ok) << t;
    EXPECT_NE(run.at(t).flags & kFlagFieldChanged, 0u) << t;
  }
}

TEST(FusionEngine, CreateNamesTheToolThatIsWrong) {
  const auto error_of = [](std::vector<ToolDefinition> tools, const EngineOptions& o = engine_options()) {
    auto e = FusionEngine::create(std::move(tools), registration_only(), o);
    return e ? std::string() : e.error().message;
  };
  EXPECT_EQ(error_of(two_tools()), "");

  auto tools = two_tools();
  tools[1].name = "Stylus";
  std::string m = error_of(tools);
  EXPECT_NE(m.find("'Stylus'"), std::string::npos) << m;
  EXPECT_NE(m.find("not unique"), std::string::npos) << m;

  tools = two_tools();
  tools[1].optical->channel = 5;
  m = error_of(tools);
  EXPECT_NE(m.find("tool 'Reference'"), std::string::npos) << m;
  EXPECT_NE(m.find("optical id 5"), std::string::npos) << m;

  tools = two_tools();
  tools[1] = tool_of("Reference", 7, kLayout, {3, 2, 4});
  m = error_of(tools);
  EXPECT_NE(m.find("tool 'Reference'"), std::string::npos) << m;
  EXPECT_NE(m.find("EM id 2"), std::string::npos) << m;

  tools = two_tools();
  tools[1].optical.reset();
  m = error_of(tools);
  EXPECT_NE(m.find("'Reference' has neither LEDs nor EM sensors"), std::string::npos) << m;

  EXPECT_NE(error_of({}).find("no tools"), std::string::npos);
  EngineOptions o = engine_options();
  o.reference_tool = 2;
  EXPECT_NE(error_of(two_tools(), o).find("reference tool index 2"), std::string::npos);
  o = engine_options();
  o.em_device = o.optical_device;
  EXPECT_NE(error_of(two_tools(), o).find("both 0"), std::string::npos);
  o = engine_options();
  o.em_latency_s = -0.1;
  EXPECT_NE(error_of(two_tools(), o).find("em latency_s -0.1"), std::string::npos);
}

TEST(EngineDefaults, TheClockBoundComesFromTheCalibrationsLatencyFigures) {
  field::Calibration c;  // no device figures: both latencies taken on trust
  const double assumed = kTimeBoundSigmas * std::sqrt(2.0) * kAssumedLatencySdS;
  EXPECT_NEAR(time_bound_s(c), assumed, 1e-12);
  EXPECT_NEAR(default_engine_options(FusionMode::Fused, {}, c).fusion.time_bound_s, assumed, 1e-12);

  field::DeviceFigures optical, em;
  optical.latency_s = field::DeviceFigure{0.020, 0.004, false, 0};  // stated, with its sd
  optical.receive_jitter_s = field::DeviceFigure{0.0008, kNaN, true, 3000};
  em.latency_s = field::DeviceFigure{0.031, 0.0003, true, 12};      // measured against the optics
  em.receive_jitter_s = field::DeviceFigure{0.0014, kNaN, true, 9000};
  c.optical_figures = optical;
  c.em_figures = em;
  const double expected = kTimeBoundSigmas * std::sqrt(0.004 * 0.004 + 0.0003 * 0.0003 + 0.0008 * 0.0008 +
                                                       0.0014 * 0.0014);
  EXPECT_NEAR(time_bound_s(c), expected, 1e-12);
  // A configured optical sd overrides the calibration's.
  EXPECT_NEAR(time_bound_s(c, 0.001),
              kTimeBoundSigmas * std::sqrt(0.001 * 0.001 + 0.0003 * 0.0003 + 0.0008 * 0.0008 + 0.0014 * 0.0014),
              1e-12);
  // An EM latency that was not measured is uncertain by the assumed sd.
  c.em_figures->latency_s.measured = false;
  EXPECT_NEAR(time_bound_s(c), kTimeBoundSigmas * std::sqrt(0.004 * 0.004 + kAssumedLatencySdS * kAssumedLatencySdS +
                                                            0.0008 * 0.0008 + 0.0014 * 0.0014),
              1e-12);
}

}  // namespace
}  // namespace hybridtrack::fusion
