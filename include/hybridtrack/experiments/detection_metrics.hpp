#pragma once
/// Figures of a detection experiment (`detection_experiment.hpp`): detection and false-alarm
/// rates, the paper's Table 2 and Figs. 5-6, and ROC curves. "Positive" means a body whose
/// systematic error exceeds an error limit (1 or 2 mm); "negative" means a cycle with the
/// environment as calibrated (no distorter moved): the false-alarm rate is measured there.

#include <cstddef>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/experiments/detection_experiment.hpp"

namespace hybridtrack::experiments {

/// hits of total, and their ratio (NaN when total is 0).
struct Rate {
  std::size_t hits = 0;
  std::size_t total = 0;
  [[nodiscard]] double value() const {
    return total == 0 ? std::numeric_limits<double>::quiet_NaN()
                      : static_cast<double>(hits) / static_cast<double>(total);
  }
};

/// Which records a figure uses.
using RecordFilter = std::function<bool(const DetectionRecord&)>;

/// Whether a record fired, for one detector, the combination, or the paper's check.
using FiredFn = std::function<bool(const DetectionRecord&)>;

/// One detector's (or the combination's) performance over the selected records.
struct DetectorPerformance {
  std::string name;
  Rate evaluated;                    ///< selected records it judged
  Rate false_alarm;                  ///< fired among the negatives
  Rate detected_1mm;                 ///< fired among records with error > 1 mm
  Rate detected_2mm;                 ///< fired among records with error > 2 mm
  Rate alarm_below_1mm;              ///< fired among records with error <= 1 mm, any environment (availability cost)
  std::size_t missed_2mm = 0;        ///< records with error > 2 mm it did not flag
  double max_missed_error_mm = 0.0;  ///< largest error among records it did not flag (mm)
};

/// Performance of `fired` over the records `filter` keeps (records without a finite error
/// are left out). `judged_by` says whether the detector judged a record (for `evaluated`);
/// empty: whether any detector did (the combination's meaning).
[[nodiscard]] DetectorPerformance performance(std::string name, std::span<const DetectionRecord> records,
                                              const RecordFilter& filter, const FiredFn& fired,
                                              const FiredFn& judged_by = {});

/// One row of the paper's Table 2: the eq. 4 check at a fixed threshold.
struct PaperThresholdRow {
  double threshold_mm = 0.0;
  Rate detected;     ///< among the measurements with first-sensor error > 1 mm
  Rate false_alarm;  ///< among the negatives of the same body
};

/// The paper's experiment (2.5, 3.2): one measurement per dwell of a moved distorter.
struct PaperExperiment {
  std::size_t body = 0;                   ///< index into the experiment's bodies
  std::size_t measurements = 0;           ///< dwells with a judged measurement
  Rate error_above_1mm;                   ///< measurements with first-sensor error > 1 mm (paper: 77 %)
  std::vector<PaperThresholdRow> table2;  ///< at 0.5, 1.0, 1.5, 2.0 mm
};

/// Table 2 for `body` (which needs >= 2 sensors), thresholds in mm.
[[nodiscard]] PaperExperiment paper_experiment(const DetectionExperiment& experiment, std::size_t body,
                                               std::span<const double> thresholds_mm);

/// One distance bin of Fig. 5 or Fig. 6.
struct DistanceBin {
  double from_mm = 0.0;
  double to_mm = 0.0;
  std::size_t n = 0;
  double error_mean_mm = 0.0;  ///< first-sensor error
  double error_sd_mm = 0.0;
  double delta_mean_mm = 0.0;  ///< eq. 4's Delta_det
  double delta_sd_mm = 0.0;
  double share = 0.0;  ///< n over all records binned
};

/// Fig. 5: the paper-experiment measurements of `body` binned by distorter-to-sensor distance
/// (empty when bin_mm is not finite and > 0).
[[nodiscard]] std::vector<DistanceBin> figure5(const DetectionExperiment& experiment, std::size_t body,
                                               double bin_mm = 50.0);
/// Fig. 6: the measurements with first-sensor error > 1 mm that the paper's check missed,
/// binned by distorter-to-emitter distance (empty when bin_mm is not finite and > 0).
[[nodiscard]] std::vector<DistanceBin> figure6(const DetectionExperiment& experiment, std::size_t body,
                                               double bin_mm = 50.0);

/// Scores of the selected records under `score` (records without a finite error are left
/// out); a detector that did not judge a record scores -inf there (it never fires).
struct ScoreSets {
  std::vector<float> negative;  ///< environment as calibrated
  std::vector<float> above_1mm;
  std::vector<float> above_2mm;
};
[[nodiscard]] ScoreSets score_sets(std::span<const DetectionRecord> records, const RecordFilter& filter,
                                   const std::function<float(const DetectionRecord&)>& score);

/// One point of a ROC curve: the detector fires when its score exceeds `scale` (1 is its
/// configured threshold; the noise-model thresholds scale with it).
struct RocPoint {
  double scale = 1.0;
  double false_alarm_rate = 0.0;
  double detection_1mm = 0.0;
  double detection_2mm = 0.0;
};

/// The ROC curve: one point at scale 1 and one at each target false-alarm rate f, with the
/// scale set to the (1 - f) empirical quantile of the negative scores; sorted by false-alarm
/// rate. Empty when there are no negatives; target rates outside [0, 1] (or NaN) add no point.
[[nodiscard]] std::vector<RocPoint> roc_curve(const ScoreSets& scores,
                                              std::span<const double> target_false_alarm_rates);

/// The combination's score: the largest score of the detectors that judged the record
/// (-inf when none did).
[[nodiscard]] float combined_score(const DetectionRecord& record);

}  // namespace hybridtrack::experiments
