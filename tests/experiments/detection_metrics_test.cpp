#include "hybridtrack/experiments/detection_metrics.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace hybridtrack::experiments {
namespace {

constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
constexpr float kInff = std::numeric_limits<float>::infinity();

/// A record of `body` with systematic error `error_mm` (also the first sensor's).
DetectionRecord record(float error_mm, bool as_calibrated, bool distorted, std::uint32_t body = 0) {
  DetectionRecord r;
  r.body = body;
  r.error_mm = error_mm;
  r.first_error_mm = error_mm;
  r.as_calibrated = as_calibrated;
  r.distorted = distorted;
  r.outcome[0].evaluated = true;
  return r;
}

/// A paper-experiment record: eq. 4's Delta_det `delta_mm` (evaluated), the first sensor's
/// error, and the dwell it belongs to (-1: none).
DetectionRecord paper_record(float first_error_mm, float delta_mm, std::int32_t dwell, bool as_calibrated = false,
                             std::uint32_t body = 0) {
  DetectionRecord r;
  r.body = body;
  r.error_mm = first_error_mm;
  r.first_error_mm = first_error_mm;
  r.as_calibrated = as_calibrated;
  r.distorter_dwell = dwell;
  r.paper.evaluated = true;
  r.paper.statistic = delta_mm;
  return r;
}

/// An experiment with one two-sensor body (the paper's plate) and, when asked, a second body.
DetectionExperiment experiment_of(std::vector<DetectionRecord> records, bool two_bodies = false) {
  DetectionExperiment e;
  ExperimentBody plate;
  plate.tool_index = 0;
  plate.body.name = "Plate";
  plate.body.sensors = {"plate.s1", "plate.s2"};
  plate.sensor_index = {0, 1};
  e.bodies.push_back(plate);
  if (two_bodies) {
    ExperimentBody other = plate;
    other.tool_index = 1;
    other.body.name = "Other";
    other.sensor_index = {2, 3};
    e.bodies.push_back(other);
  }
  e.records = std::move(records);
  e.em_period_s = 1.0 / 144.0;
  return e;
}

const RecordFilter kAll = [](const DetectionRecord&) { return true; };
const FiredFn kCombined = [](const DetectionRecord& r) { return r.distorted; };

/// The performance fixture: 8 records of body 0 with finite errors, one with a NaN error
/// (fired, as calibrated) and one of body 1 (error 10 mm, not fired).
std::vector<DetectionRecord> performance_records() {
  std::vector<DetectionRecord> v;
  v.push_back(record(0.3f, true, true));  // false alarm
  v.push_back(record(0.5f, true, false));
  v.push_back(record(0.8f, true, false));
  v.push_back(record(1.0f, false, true));   // exactly 1 mm: not above 1 mm
  v.push_back(record(1.5f, false, false));  // missed above 1 mm
  v.push_back(record(2.5f, false, true));
  v.push_back(record(3.0f, false, false));  // missed above 2 mm
  v.push_back(record(2.0f, false, true));   // exactly 2 mm: above 1 mm, not above 2 mm
  v.push_back(record(kNaNf, true, true));   // no finite error: left out
  v.push_back(record(10.0f, false, false, 1));
  v[2].outcome[0].evaluated = false;  // no detector judged it
  return v;
}

const RecordFilter kBody0 = [](const DetectionRecord& r) { return r.body == 0; };

// ---------------------------------------------------------------------------------------
// Rate, detector_index

TEST(Rate, ValueIsHitsOverTotalAndNaNWhenEmpty) {
  EXPECT_DOUBLE_EQ((Rate{3, 12}.value()), 0.25);
  EXPECT_TRUE(std::isnan(Rate{}.value()));
}

TEST(DetectorIndex, KnownNamesInTheirOrder) {
  EXPECT_EQ(detector_index("pair-distance"), 0u);
  EXPECT_EQ(detector_index("shape"), 1u);
  EXPECT_EQ(detector_index("optical-cross-check"), 2u);
  EXPECT_EQ(detector_index("device-quality"), 3u);
  EXPECT_EQ(detector_index("temporal"), 4u);
  for (std::size_t k = 0; k < kDetectorCount; ++k) EXPECT_EQ(detector_index(kDetectorNames[k]), k);
}

TEST(DetectorIndex, UnknownNamesGiveTheCount) {
  EXPECT_EQ(detector_index("Shape"), kDetectorCount);  // case matters
  EXPECT_EQ(detector_index("pair"), kDetectorCount);
  EXPECT_EQ(detector_index(""), kDetectorCount);
}

// ---------------------------------------------------------------------------------------
// performance

TEST(Performance, KeepsTheNameAndCountsTheFilteredFiniteRecords) {
  const auto records = performance_records();
  const DetectorPerformance p = performance("combined", records, kBody0, kCombined);
  EXPECT_EQ(p.name, "combined");
  EXPECT_EQ(p.evaluated.total, 8u);  // not the NaN record, not body 1
  EXPECT_EQ(p.evaluated.hits, 7u);   // one record no detector judged
}

TEST(Performance, FalseAlarmsAreCountedAmongAsCalibratedRecords) {
  const auto records = performance_records();
  const DetectorPerformance p = performance("combined", records, kBody0, kCombined);
  EXPECT_EQ(p.false_alarm.total, 3u);  // the NaN-error record is as calibrated and fired, but left out
  EXPECT_EQ(p.false_alarm.hits, 1u);
}

TEST(Performance, DetectionAboveOneMmIsStrict) {
  const auto records = performance_records();
  const DetectorPerformance p = performance("combined", records, kBody0, kCombined);
  EXPECT_EQ(p.detected_1mm.total, 4u);     // 1.5, 2.5, 3.0, 2.0
  EXPECT_EQ(p.detected_1mm.hits, 2u);      // 2.5, 2.0
  EXPECT_EQ(p.alarm_below_1mm.total, 4u);  // 0.3, 0.5, 0.8, 1.0 (any environment)
  EXPECT_EQ(p.alarm_below_1mm.hits, 2u);   // 0.3, 1.0
}

TEST(Performance, DetectionAboveTwoMmAndMissedCount) {
  const auto records = performance_records();
  const DetectorPerformance p = performance("combined", records, kBody0, kCombined);
  EXPECT_EQ(p.detected_2mm.total, 2u);  // 2.5, 3.0 (2.0 is not above)
  EXPECT_EQ(p.detected_2mm.hits, 1u);
  EXPECT_EQ(p.missed_2mm, 1u);
}

TEST(Performance, MaxMissedErrorIsTheLargestUnflaggedError) {
  const auto records = performance_records();
  // Body 0 only: the unflagged 10 mm record of body 1 does not count.
  EXPECT_NEAR(performance("combined", records, kBody0, kCombined).max_missed_error_mm, 3.0, 1e-6);
  EXPECT_NEAR(performance("combined", records, kAll, kCombined).max_missed_error_mm, 10.0, 1e-6);
  // A detector that always fires misses nothing.
  const DetectorPerformance all = performance("always", records, kAll, [](const DetectionRecord&) { return true; });
  EXPECT_EQ(all.max_missed_error_mm, 0.0);
  EXPECT_EQ(all.missed_2mm, 0u);
}

TEST(Performance, RecordsWithoutAFiniteErrorAreLeftOut) {
  std::vector<DetectionRecord> records{record(kNaNf, true, true), record(kInff, false, false)};
  const DetectorPerformance p = performance("x", records, kAll, kCombined);
  EXPECT_EQ(p.evaluated.total, 0u);
  EXPECT_EQ(p.false_alarm.total, 0u);
  EXPECT_EQ(p.detected_1mm.total, 0u);
  EXPECT_EQ(p.alarm_below_1mm.total, 0u);
  EXPECT_TRUE(std::isnan(p.false_alarm.value()));
}

TEST(Performance, UsesTheGivenFiredFunction) {
  auto records = performance_records();
  // Only detector 1's outcome fires, on the 3.0 mm record: that record is no longer missed.
  records[6].outcome[1].fired = true;
  const DetectorPerformance p =
      performance("shape", records, kBody0, [](const DetectionRecord& r) { return r.outcome[1].fired; });
  EXPECT_EQ(p.detected_2mm.hits, 1u);
  EXPECT_EQ(p.missed_2mm, 1u);  // 2.5 now missed
  EXPECT_EQ(p.false_alarm.hits, 0u);
  EXPECT_NEAR(p.max_missed_error_mm, 2.5, 1e-6);
}

// ---------------------------------------------------------------------------------------
// paper_experiment

DetectionExperiment paper_fixture() {
  std::vector<DetectionRecord> v;
  // Negatives (as calibrated, no dwell).
  v.push_back(paper_record(0.2f, 0.4f, -1, true));
  v.push_back(paper_record(0.3f, 0.6f, -1, true));
  v.push_back(paper_record(0.2f, 1.0f, -1, true));  // exactly 1.0: not above the 1.0 threshold
  v.push_back(paper_record(0.4f, 1.7f, -1, true));
  // Measurements (one per dwell).
  v.push_back(paper_record(0.5f, 0.3f, 0));
  v.push_back(paper_record(1.5f, 0.5f, 1));  // exactly 0.5: not above the 0.5 threshold
  v.push_back(paper_record(2.5f, 1.2f, 2));
  v.push_back(paper_record(4.0f, 2.1f, 3));
  // Left out: not a measurement and not a negative; not evaluated; NaN error; other body.
  v.push_back(paper_record(3.0f, 5.0f, -1));
  DetectionRecord unevaluated = paper_record(3.0f, 5.0f, 4);
  unevaluated.paper.evaluated = false;
  v.push_back(unevaluated);
  v.push_back(paper_record(kNaNf, 5.0f, 5));
  v.push_back(paper_record(3.0f, 5.0f, 6, false, 1));
  v.push_back(paper_record(0.1f, 5.0f, -1, true, 1));
  return experiment_of(std::move(v), true);
}

constexpr std::array<double, 4> kPaperThresholds = {0.5, 1.0, 1.5, 2.0};

TEST(PaperExperiment, OnlyDwellRecordsAreMeasurements) {
  const PaperExperiment p = paper_experiment(paper_fixture(), 0, kPaperThresholds);
  EXPECT_EQ(p.body, 0u);
  EXPECT_EQ(p.measurements, 4u);
  EXPECT_EQ(p.error_above_1mm.total, 4u);
  EXPECT_EQ(p.error_above_1mm.hits, 3u);
}

TEST(PaperExperiment, DetectionCountsDeltaStrictlyAboveTheThreshold) {
  const PaperExperiment p = paper_experiment(paper_fixture(), 0, kPaperThresholds);
  ASSERT_EQ(p.table2.size(), 4u);
  const std::array<std::size_t, 4> hits = {2, 2, 1, 1};  // of Delta 0.5, 1.2, 2.1
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(p.table2[i].threshold_mm, kPaperThresholds[i]);
    EXPECT_EQ(p.table2[i].detected.total, 3u) << i;
    EXPECT_EQ(p.table2[i].detected.hits, hits[i]) << i;
  }
}

TEST(PaperExperiment, FalseAlarmsComeFromAsCalibratedRecordsOfTheBody) {
  const PaperExperiment p = paper_experiment(paper_fixture(), 0, kPaperThresholds);
  ASSERT_EQ(p.table2.size(), 4u);
  const std::array<std::size_t, 4> hits = {3, 1, 1, 0};  // of Delta 0.4, 0.6, 1.0, 1.7
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(p.table2[i].false_alarm.total, 4u) << i;
    EXPECT_EQ(p.table2[i].false_alarm.hits, hits[i]) << i;
  }
}

TEST(PaperExperiment, OtherBodyHasItsOwnRecords) {
  const PaperExperiment p = paper_experiment(paper_fixture(), 1, kPaperThresholds);
  EXPECT_EQ(p.body, 1u);
  EXPECT_EQ(p.measurements, 1u);
  ASSERT_EQ(p.table2.size(), 4u);
  EXPECT_EQ(p.table2[0].detected.total, 1u);
  EXPECT_EQ(p.table2[0].detected.hits, 1u);
  EXPECT_EQ(p.table2[0].false_alarm.total, 1u);
  EXPECT_EQ(p.table2[0].false_alarm.hits, 1u);
}

TEST(PaperExperiment, NoThresholdsGiveAnEmptyTable) {
  const PaperExperiment p = paper_experiment(paper_fixture(), 0, {});
  EXPECT_TRUE(p.table2.empty());
  EXPECT_EQ(p.measurements, 4u);
}

// ---------------------------------------------------------------------------------------
// figure5, figure6

DetectionRecord binned(float first_error_mm, float delta_mm, float to_sensor_mm, float to_emitter_mm,
                       std::int32_t dwell = 0, bool paper_fired = false) {
  DetectionRecord r = paper_record(first_error_mm, delta_mm, dwell);
  r.distorter_to_sensor_mm = to_sensor_mm;
  r.distorter_to_emitter_mm = to_emitter_mm;
  r.paper.fired = paper_fired;
  return r;
}

DetectionExperiment figure5_fixture() {
  std::vector<DetectionRecord> v;
  v.push_back(binned(1.0f, 0.2f, 10.0f, 500.0f));
  v.push_back(binned(2.0f, 0.4f, 40.0f, 500.0f, 1));
  v.push_back(binned(4.0f, 0.9f, 49.9f, 500.0f, 2));
  v.push_back(binned(0.5f, 0.1f, 120.0f, 500.0f, 3));
  v.push_back(binned(3.0f, 1.0f, 150.0f, 500.0f, 4));  // on the edge: bin [150, 200)
  // Left out: no dwell; paper check not evaluated; NaN error; other body; no moved distorter.
  v.push_back(binned(9.0f, 9.0f, 20.0f, 500.0f, -1));
  DetectionRecord unevaluated = binned(9.0f, 9.0f, 20.0f, 500.0f, 5);
  unevaluated.paper.evaluated = false;
  v.push_back(unevaluated);
  DetectionRecord nan_error = binned(9.0f, 9.0f, 20.0f, 500.0f, 6);
  nan_error.error_mm = kNaNf;
  v.push_back(nan_error);
  DetectionRecord other = binned(9.0f, 9.0f, 20.0f, 500.0f, 7);
  other.body = 1;
  v.push_back(other);
  v.push_back(binned(9.0f, 9.0f, kInff, kInff, 8));
  return experiment_of(std::move(v), true);
}

TEST(Figure5, BinsOf50MmWithoutEmptyBins) {
  const auto bins = figure5(figure5_fixture(), 0);
  ASSERT_EQ(bins.size(), 3u);
  EXPECT_EQ(bins[0].from_mm, 0.0);
  EXPECT_EQ(bins[0].to_mm, 50.0);
  EXPECT_EQ(bins[1].from_mm, 100.0);
  EXPECT_EQ(bins[1].to_mm, 150.0);
  EXPECT_EQ(bins[2].from_mm, 150.0);
  EXPECT_EQ(bins[2].to_mm, 200.0);
  EXPECT_EQ(bins[0].n, 3u);
  EXPECT_EQ(bins[1].n, 1u);
  EXPECT_EQ(bins[2].n, 1u);
}

TEST(Figure5, MeanAndSampleSdOfErrorAndDelta) {
  const auto bins = figure5(figure5_fixture(), 0);
  ASSERT_EQ(bins.size(), 3u);
  // Errors 1, 2, 4: mean 7/3, sample variance 7/3. Delta 0.2, 0.4, 0.9: mean 0.5, variance 0.13.
  EXPECT_NEAR(bins[0].error_mean_mm, 7.0 / 3.0, 1e-6);
  EXPECT_NEAR(bins[0].error_sd_mm, std::sqrt(7.0 / 3.0), 1e-6);
  EXPECT_NEAR(bins[0].delta_mean_mm, 0.5, 1e-6);
  EXPECT_NEAR(bins[0].delta_sd_mm, std::sqrt(0.13), 1e-6);
  // One record: its values, sd 0.
  EXPECT_NEAR(bins[1].error_mean_mm, 0.5, 1e-6);
  EXPECT_NEAR(bins[1].delta_mean_mm, 0.1, 1e-6);
  EXPECT_EQ(bins[1].error_sd_mm, 0.0);
  EXPECT_EQ(bins[1].delta_sd_mm, 0.0);
}

TEST(Figure5, ShareIsOfAllBinnedRecords) {
  const auto bins = figure5(figure5_fixture(), 0);
  ASSERT_EQ(bins.size(), 3u);
  EXPECT_DOUBLE_EQ(bins[0].share, 0.6);
  EXPECT_DOUBLE_EQ(bins[1].share, 0.2);
  EXPECT_DOUBLE_EQ(bins[2].share, 0.2);
}

TEST(Figure5, BinWidthIsAParameter) {
  const auto bins = figure5(figure5_fixture(), 0, 100.0);
  ASSERT_EQ(bins.size(), 2u);
  EXPECT_EQ(bins[0].to_mm, 100.0);
  EXPECT_EQ(bins[0].n, 3u);
  EXPECT_EQ(bins[1].from_mm, 100.0);
  EXPECT_EQ(bins[1].n, 2u);
  EXPECT_NEAR(bins[1].error_mean_mm, 1.75, 1e-6);
}

TEST(Figure5, OtherBodyAndNoMeasurements) {
  const auto other = figure5(figure5_fixture(), 1);
  ASSERT_EQ(other.size(), 1u);
  EXPECT_EQ(other[0].n, 1u);
  EXPECT_DOUBLE_EQ(other[0].share, 1.0);
  EXPECT_TRUE(figure5(experiment_of({}), 0).empty());
}

TEST(Figure6, KeepsMissedRecordsAboveOneMmBinnedByEmitterDistance) {
  std::vector<DetectionRecord> v;
  // The distorter-to-sensor distance (10 mm) would put all in bin 0: Fig. 6 uses the emitter's.
  v.push_back(binned(1.0f, 0.1f, 10.0f, 210.0f, 0));  // not above 1 mm
  v.push_back(binned(1.5f, 0.3f, 10.0f, 220.0f, 1));
  v.push_back(binned(2.5f, 0.7f, 10.0f, 240.0f, 2));
  v.push_back(binned(3.0f, 1.9f, 10.0f, 230.0f, 3, true));  // the paper's check fired
  v.push_back(binned(2.0f, 0.9f, 10.0f, 330.0f, 4));
  const auto bins = figure6(experiment_of(std::move(v)), 0);
  ASSERT_EQ(bins.size(), 2u);
  EXPECT_EQ(bins[0].from_mm, 200.0);
  EXPECT_EQ(bins[0].to_mm, 250.0);
  EXPECT_EQ(bins[0].n, 2u);
  EXPECT_NEAR(bins[0].error_mean_mm, 2.0, 1e-6);
  EXPECT_NEAR(bins[0].error_sd_mm, std::sqrt(0.5), 1e-6);
  EXPECT_NEAR(bins[0].delta_mean_mm, 0.5, 1e-6);
  EXPECT_NEAR(bins[0].delta_sd_mm, std::sqrt(0.08), 1e-6);
  EXPECT_NEAR(bins[0].share, 2.0 / 3.0, 1e-12);
  EXPECT_EQ(bins[1].from_mm, 300.0);
  EXPECT_EQ(bins[1].n, 1u);
  EXPECT_NEAR(bins[1].error_mean_mm, 2.0, 1e-6);
  EXPECT_NEAR(bins[1].share, 1.0 / 3.0, 1e-12);
}

// ---------------------------------------------------------------------------------------
// score_sets

TEST(ScoreSets, SplitsScoresAndTurnsNaNIntoMinusInfinity) {
  std::vector<DetectionRecord> v;
  v.push_back(record(0.3f, true, false));
  v.push_back(record(0.4f, true, false));
  v.push_back(record(1.0f, false, false));  // neither negative nor above 1 mm
  v.push_back(record(1.5f, false, false));
  v.push_back(record(2.5f, false, false));
  v.push_back(record(1.2f, true, false));      // as calibrated with a static error: both sets
  v.push_back(record(kNaNf, true, false));     // left out
  v.push_back(record(5.0f, false, false, 1));  // filtered out
  const std::array<float, 8> scores = {0.5f, kNaNf, 0.7f, 1.2f, 3.0f, 0.9f, 9.0f, 9.0f};
  for (std::size_t i = 0; i < v.size(); ++i) v[i].outcome[0].score = scores[i];
  const ScoreSets s = score_sets(v, kBody0, [](const DetectionRecord& r) { return r.outcome[0].score; });
  ASSERT_EQ(s.negative.size(), 3u);
  EXPECT_EQ(s.negative[0], 0.5f);
  EXPECT_EQ(s.negative[1], -kInff);
  EXPECT_EQ(s.negative[2], 0.9f);
  ASSERT_EQ(s.above_1mm.size(), 3u);
  EXPECT_EQ(s.above_1mm[0], 1.2f);
  EXPECT_EQ(s.above_1mm[1], 3.0f);
  EXPECT_EQ(s.above_1mm[2], 0.9f);
  ASSERT_EQ(s.above_2mm.size(), 1u);
  EXPECT_EQ(s.above_2mm[0], 3.0f);
}

// ---------------------------------------------------------------------------------------
// roc_curve

/// Negatives 0.1, 0.2, ..., 1.0.
ScoreSets tenth_negatives() {
  ScoreSets s;
  for (int i = 1; i <= 10; ++i) s.negative.push_back(static_cast<float>(0.1 * i));
  s.above_1mm = {0.5f, 0.85f, 1.5f, 2.0f};
  s.above_2mm = {0.9f, 2.0f};
  return s;
}

TEST(RocCurve, TargetRateSetsTheScaleToTheQuantileOfTheNegatives) {
  const std::array<double, 1> targets = {0.2};
  const auto curve = roc_curve(tenth_negatives(), targets);
  ASSERT_EQ(curve.size(), 2u);
  // Sorted by false-alarm rate: scale 1 (no negative above 1.0) first.
  EXPECT_EQ(curve[0].scale, 1.0);
  EXPECT_EQ(curve[0].false_alarm_rate, 0.0);
  EXPECT_DOUBLE_EQ(curve[0].detection_1mm, 0.5);
  EXPECT_DOUBLE_EQ(curve[0].detection_2mm, 0.5);
  EXPECT_NEAR(curve[1].scale, 0.8, 1e-6);
  EXPECT_DOUBLE_EQ(curve[1].false_alarm_rate, 0.2);  // 0.9 and 1.0
  EXPECT_DOUBLE_EQ(curve[1].detection_1mm, 0.75);
  EXPECT_DOUBLE_EQ(curve[1].detection_2mm, 1.0);
}

TEST(RocCurve, PointAtScaleOneIsAlwaysPresent) {
  const auto none = roc_curve(tenth_negatives(), {});
  ASSERT_EQ(none.size(), 1u);
  EXPECT_EQ(none[0].scale, 1.0);
  // A target of 0 gives the largest negative, 1.0: the same point, not a duplicate.
  const std::array<double, 1> zero = {0.0};
  const auto same = roc_curve(tenth_negatives(), zero);
  ASSERT_EQ(same.size(), 1u);
  EXPECT_EQ(same[0].scale, 1.0);
}

TEST(RocCurve, SortedByFalseAlarmRate) {
  const std::array<double, 3> targets = {0.5, 0.1, 1.0};
  const auto curve = roc_curve(tenth_negatives(), targets);
  ASSERT_EQ(curve.size(), 4u);
  const std::array<double, 4> scales = {1.0, 0.9, 0.5, 0.1};
  const std::array<double, 4> rates = {0.0, 0.1, 0.5, 0.9};
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(curve[i].scale, scales[i], 1e-6) << i;
    EXPECT_NEAR(curve[i].false_alarm_rate, rates[i], 1e-12) << i;
  }
}

TEST(RocCurve, NonFiniteQuantilesAddNoPoint) {
  ScoreSets s;
  s.negative.assign(9, -kInff);  // the detector judged only one negative
  s.negative.push_back(0.5f);
  s.above_1mm = {2.0f};
  const std::array<double, 1> targets = {0.5};
  const auto curve = roc_curve(s, targets);
  ASSERT_EQ(curve.size(), 1u);
  EXPECT_EQ(curve[0].scale, 1.0);
  EXPECT_EQ(curve[0].false_alarm_rate, 0.0);
  EXPECT_EQ(curve[0].detection_1mm, 1.0);
}

TEST(RocCurve, EmptyWithoutNegatives) {
  ScoreSets s;
  s.above_1mm = {2.0f};
  s.above_2mm = {3.0f};
  const std::array<double, 2> targets = {0.01, 0.1};
  EXPECT_TRUE(roc_curve(s, targets).empty());
}

// ---------------------------------------------------------------------------------------
// combined_score

TEST(CombinedScore, LargestScoreOfTheEvaluatedOutcomes) {
  DetectionRecord r;
  r.outcome[0].evaluated = true;
  r.outcome[0].score = 0.4f;
  r.outcome[1].evaluated = false;  // not judged: its score is ignored
  r.outcome[1].score = 5.0f;
  r.outcome[2].evaluated = true;
  r.outcome[2].score = 1.3f;
  r.outcome[4].evaluated = true;
  r.outcome[4].score = kNaNf;
  EXPECT_EQ(combined_score(r), 1.3f);
}

TEST(CombinedScore, MinusInfinityWhenNoneJudged) {
  DetectionRecord r;
  EXPECT_EQ(combined_score(r), -kInff);
  r.outcome[3].score = 2.0f;  // a score without evaluation
  EXPECT_EQ(combined_score(r), -kInff);
  r.outcome[3].evaluated = true;
  r.outcome[3].score = kNaNf;
  EXPECT_EQ(combined_score(r), -kInff);
}

}  // namespace

TEST(Performance, JudgedByCountsOnlyTheRecordsThatDetectorJudged) {
  std::vector<DetectionRecord> records(4);
  for (std::size_t i = 0; i < records.size(); ++i) {
    records[i].error_mm = 0.5f;
    records[i].outcome[0].evaluated = true;        // pair-distance judged all four
    records[i].outcome[2].evaluated = i % 2 == 0;  // the cross-check two of them
  }
  const FiredFn never = [](const DetectionRecord&) { return false; };
  const RecordFilter all = [](const DetectionRecord&) { return true; };
  EXPECT_EQ(performance("any", records, all, never).evaluated.hits, 4u);
  const auto p =
      performance("cross-check", records, all, never, [](const DetectionRecord& r) { return r.outcome[2].evaluated; });
  EXPECT_EQ(p.evaluated.hits, 2u);
  EXPECT_EQ(p.evaluated.total, 4u);
}

TEST(Figure5, ABinWidthThatIsNotPositiveGivesNoBins) {
  for (const double w : {0.0, -50.0, std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_TRUE(figure5(figure5_fixture(), 0, w).empty()) << w;
    EXPECT_TRUE(figure6(figure5_fixture(), 0, w).empty()) << w;
  }
}

TEST(RocCurve, TargetRatesOutsideTheUnitIntervalAddNoPoint) {
  ScoreSets s;
  s.negative = {0.1f, 0.2f, 0.3f, 0.4f};
  const std::array<double, 3> targets = {std::numeric_limits<double>::quiet_NaN(), -0.5, 1.5};
  const auto curve = roc_curve(s, targets);
  ASSERT_EQ(curve.size(), 1u);  // only the point at scale 1
  EXPECT_EQ(curve[0].scale, 1.0);
}

}  // namespace hybridtrack::experiments
