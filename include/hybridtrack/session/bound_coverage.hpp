#pragma once
/// Step 5 of a calibration session: how far EM's error bound must be stretched to hold in
/// occlusions, measured on the session's own recording. Occlusions are cut into the run (the
/// tools' optical samples reported Missing for 0.5-8 s at a time, the reference's kept) and
/// the fusion engine serves each tool from EM alone, while the optical poses held back say
/// where the tool really was. The run is split in halves and each half is judged under a
/// calibration fitted to the other half's pairs, so the static model is judged where it was
/// not fitted. Each EM pose of a gap that could be served `Ok` (bound within the error
/// limit) is judged by its excess, error - bound; the `confidence` quantile of the excesses
/// (at the conformal rank ceil((n + 1) confidence), at least 0) is the allowance the
/// calibration records (`field::BoundCoverage`) and the engine adds to EM's systematic bound,
/// so that on occlusions like these that share of such poses lies within its bound.

#include <functional>
#include <string>
#include <vector>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/io/calibration_csv.hpp"

namespace hybridtrack::session {

struct BoundCoverageOptions {
  double settle_s = 5.0;   ///< visible time at the start of each half (s): the online bias settles
  double visible_s = 4.0;  ///< visible time between two gaps (s)
  std::vector<double> gap_s{0.5, 1.0, 2.0, 3.0, 5.0, 8.0};  ///< gap lengths, cycled (s)
  /// Schedules run per half, each shifted by visible_s / phases and starting one gap length
  /// further on, so that gaps fall on different motion.
  std::size_t phases = 4;
  double max_truth_gap_s = 0.1;  ///< optical poses further apart do not interpolate a truth (s)
  double confidence = 0.999;     ///< the bound's stated coverage, in (0, 1)
};

struct BoundCoverageReport {
  field::BoundCoverage coverage;  ///< measured false when no gap could be judged
  std::vector<double> gap_excess_mm;  ///< per judged gap, its largest excess (mm, may be < 0)
  double worst_excess_mm = 0.0;       ///< the largest excess of any pose (mm)
  std::string why_not;             ///< why not measured (a half could not be calibrated, no gaps)
  [[nodiscard]] bool usable() const { return coverage.measured; }
};

/// The engine settings for a calibration (the session's, with its latencies and noise).
using EngineOptionsFor = std::function<fusion::EngineOptions(const field::Calibration&)>;

/// Measures the coverage (see the file comment) on a session's samples (each device's in
/// host receive order), its tools, its calibration pairs with each pair's host time
/// (`pair_t_s`, same length), the fit's options and the engine settings. The engine is run
/// in fused mode without the allowance.
[[nodiscard]] BoundCoverageReport measure_bound_coverage(const std::vector<Sample>& optical,
                                                         const std::vector<Sample>& em,
                                                         const std::vector<ToolDefinition>& tools,
                                                         const io::CalibrationPairs& pairs,
                                                         const std::vector<double>& pair_t_s,
                                                         const field::CalibrateOptions& calibrate,
                                                         const EngineOptionsFor& engine_options,
                                                         const BoundCoverageOptions& options = {});

}  // namespace hybridtrack::session
