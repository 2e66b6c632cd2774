#include "hybridtrack/fusion/em_input.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::fusion {
namespace {

/// A field model that adds 1 mm along x everywhere inside the box [-100, 100]^3 mm.
class ConstantOffset final : public field::FieldModel {
 public:
  ConstantOffset() {
    volume_.min_mm = Eigen::Vector3d::Constant(-100.0);
    volume_.max_mm = Eigen::Vector3d::Constant(100.0);
  }
  [[nodiscard]] std::string_view method() const override { return "constant"; }
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d&) const override { return {1.0, 0.0, 0.0}; }
  [[nodiscard]] bool corrects_orientation() const override { return false; }
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d&) const override {
    return Eigen::Vector3d::Zero();
  }
  [[nodiscard]] const field::Volume& volume() const override { return volume_; }

 private:
  field::Volume volume_;
};

/// A calibration whose registration shifts by +10 mm along z, with the constant model.
field::Calibration calibration(field::OutOfVolumePolicy policy) {
  field::Calibration c;
  c.T_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, 0.0, 10.0));
  c.model = std::make_shared<ConstantOffset>();
  c.out_of_volume = policy;
  return c;
}

Sample em_sample(const Eigen::Vector3d& p_em, TrackingStatus status = TrackingStatus::Ok) {
  Sample s;
  s.status = status;
  s.pose = *Pose::from_rotation_vector(Eigen::Vector3d::Zero(), p_em);
  s.device_quality = 0.25;
  return s;
}

TEST(CorrectedEmInput, InsideTheVolumeIsCorrectedRegisteredAndJudged) {
  const field::EmCorrector corrector(calibration(field::OutOfVolumePolicy::PassUncorrected));
  const EmSensorInput in = corrected_em_input(corrector, em_sample({30.0, 40.0, 0.0}));
  EXPECT_EQ(in.status, TrackingStatus::Ok);
  ASSERT_TRUE(in.reading.valid);
  // eq. (3): T_opt_em (p + Delta(p)) = (31, 40, 10).
  EXPECT_LT((in.reading.p_mm - Eigen::Vector3d(31.0, 40.0, 10.0)).norm(), 1e-12);
  EXPECT_TRUE(in.reading.has_orientation);
  EXPECT_DOUBLE_EQ(in.reading.range_mm, 50.0);  // |p_em|, the distance from the emitter
  EXPECT_DOUBLE_EQ(in.reading.device_quality, 0.25);
  EXPECT_TRUE(poses_tool(in));
  EXPECT_TRUE(judged_by_detectors(in));
}

TEST(CorrectedEmInput, OutsideTheVolumeIsRegisteredUncorrectedAndNotJudged) {
  const field::EmCorrector corrector(calibration(field::OutOfVolumePolicy::PassUncorrected));
  const EmSensorInput in = corrected_em_input(corrector, em_sample({300.0, 0.0, 0.0}));
  EXPECT_EQ(in.status, TrackingStatus::OutOfVolume);
  ASSERT_TRUE(in.reading.valid);
  EXPECT_LT((in.reading.p_mm - Eigen::Vector3d(300.0, 0.0, 10.0)).norm(), 1e-12);  // no offset
  EXPECT_TRUE(poses_tool(in));
  EXPECT_FALSE(judged_by_detectors(in));
}

TEST(CorrectedEmInput, TheDropPolicyGivesNoReadingOutside) {
  const field::EmCorrector corrector(calibration(field::OutOfVolumePolicy::Drop));
  const EmSensorInput in = corrected_em_input(corrector, em_sample({300.0, 0.0, 0.0}));
  EXPECT_EQ(in.status, TrackingStatus::OutOfVolume);
  EXPECT_FALSE(in.reading.valid);
  EXPECT_FALSE(poses_tool(in));
  EXPECT_FALSE(judged_by_detectors(in));
}

TEST(CorrectedEmInput, ADeviceStatusOtherThanOkIsKeptWithoutAReading) {
  const field::EmCorrector corrector(calibration(field::OutOfVolumePolicy::PassUncorrected));
  for (const TrackingStatus status : {TrackingStatus::Missing, TrackingStatus::Invalid, TrackingStatus::OutOfVolume}) {
    const EmSensorInput in = corrected_em_input(corrector, em_sample({0.0, 0.0, 0.0}, status));
    EXPECT_EQ(in.status, status);
    EXPECT_FALSE(in.reading.valid);
    EXPECT_FALSE(poses_tool(in));
  }
}

TEST(CorrectedEmInput, ANonFiniteReadingIsInvalid) {
  const field::EmCorrector corrector(calibration(field::OutOfVolumePolicy::PassUncorrected));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const EmSensorInput in =
      corrected_em_input(corrector, TrackingStatus::Ok, Eigen::Vector3d(nan, 0.0, 0.0), nullptr, nan);
  EXPECT_EQ(in.status, TrackingStatus::Invalid);
  EXPECT_FALSE(poses_tool(in));
}

TEST(CorrectedEmInput, WithoutAModelTheReadingIsOnlyRegistered) {
  field::Calibration c = calibration(field::OutOfVolumePolicy::PassUncorrected);
  c.model = nullptr;
  const field::EmCorrector corrector(c);
  const EmSensorInput in = corrected_em_input(corrector, TrackingStatus::Ok, Eigen::Vector3d(500.0, 0.0, 0.0), nullptr,
                                              std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(in.status, TrackingStatus::Ok);
  EXPECT_FALSE(in.reading.has_orientation);
  EXPECT_LT((in.reading.p_mm - Eigen::Vector3d(500.0, 0.0, 10.0)).norm(), 1e-12);
}

}  // namespace
}  // namespace hybridtrack::fusion
