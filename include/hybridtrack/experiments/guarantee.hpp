#pragma once
/// The measured guarantee of the hybrid tracker (`hybridtrack bench guarantee`): a scenario is
/// run for several noise seeds through the fusion engine in each mode, every served pose is
/// compared with the simulator's truth, and the figures say how often a pose was `Ok`, how
/// wrong the `Ok` poses were, whether any `Ok` pose broke the 2 mm claim or its own bound,
/// and what the pipeline costs per sample.
///
/// Truth: the true T_ref_tool at the pose's time (the aligned clock is the simulator's true
/// time once the latencies are removed); the error is the distance of the tool origin (mm).

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::experiments {

/// Settings of `run_guarantee`.
struct GuaranteeOptions {
  std::vector<std::uint64_t> seeds{2, 3, 4};  ///< noise seeds of the runs
  std::vector<fusion::FusionMode> modes{fusion::FusionMode::Arbitration, fusion::FusionMode::Fused};
  double duration_s = 0.0;      ///< > 0: run this long instead of the whole scene (s)
  double claim_mm = 2.0;        ///< the paper's claim: an Ok pose above this counts against it (mm)
  double bound_margin_mm = 0.0; ///< an Ok pose with error > bound + margin breaks its bound (mm)
  /// Violations listed per mode (the worst by true error); the counts stay exact beyond it.
  std::size_t max_violations = 50;
  /// Changes the engine options of a mode before the run (tests, ablations); may be empty.
  std::function<void(fusion::FusionMode, fusion::EngineOptions&)> tweak;
  /// Fault injection (tests): called with a copy of every sample before it is pushed, with the
  /// seed; it may change the sample, and returning false drops it. May be empty.
  std::function<bool(std::uint64_t seed, Sample&)> mutate;
  /// Called with every served pose, its true error (mm) and the seed; may be empty.
  std::function<void(fusion::FusionMode, std::uint64_t seed, const fusion::ToolPose&, double error_mm)> on_pose;
  /// Called now and then with (run number, runs, fraction of this run done); may be empty.
  std::function<void(std::size_t, std::size_t, double)> progress;
};

/// The figures of a set of served poses.
struct PoseFigures {
  std::uint64_t served = 0;
  std::uint64_t ok = 0;
  double ok_share = 0.0;            ///< ok / served
  double ok_error_mean_mm = 0.0;    ///< of the Ok poses' true errors (NaN with none)
  double ok_error_p95_mm = 0.0;
  double ok_error_p99_mm = 0.0;
  double ok_error_max_mm = 0.0;
  std::uint64_t ok_above_claim = 0; ///< Ok poses with true error > claim_mm
  std::uint64_t ok_above_bound = 0; ///< Ok poses with true error > error_bound_mm + margin
  double ok_bound_mean_mm = 0.0;    ///< mean error bound of the Ok poses
  /// Largest true error minus error bound over the Ok poses (mm): > margin breaks the bound,
  /// negative when every Ok pose is within it; NaN with no Ok pose.
  double ok_excess_max_mm = 0.0;
};

/// An Ok pose whose true error exceeds the claim or its own bound (+ margin).
struct Violation {
  fusion::FusionMode mode = fusion::FusionMode::Fused;
  std::uint64_t seed = 0;  ///< noise seed of the run
  std::string tool;        ///< the tool's name
  double t_s = 0.0;        ///< the pose's time (s)
  double error_mm = 0.0;   ///< true error of the tool origin (mm)
  double bound_mm = 0.0;   ///< the pose's own `error_bound_mm` (mm)
  double age_s = 0.0;      ///< the pose's `age_s` (s)
  Source source = Source::None;
  std::uint32_t flags = 0;     ///< `ToolPoseFlag` bits
  bool beyond_claim = false;   ///< error > claim_mm
  bool beyond_bound = false;   ///< error > bound + bound_margin_mm
  /// "beyond 2 mm", "beyond its bound" or "beyond 2 mm and its bound", then
  /// "; occluded, age 0.84 s" when the optics had no current pose of the tool.
  std::string reason;
};

/// The reason text of a violation (see `Violation::reason`).
[[nodiscard]] std::string violation_reason(bool beyond_claim, bool beyond_bound, double claim_mm, bool occluded,
                                           double age_s);

/// One tool's share of Ok poses.
struct ToolFigures {
  std::string name;
  PoseFigures all;
  PoseFigures occluded;  ///< poses served while the optics had no current pose of the tool
  PoseFigures visible;   ///< the others: poses whose flags lack `fusion::kFlagOccluded`
};

/// One mode over all seeds.
struct ModeFigures {
  fusion::FusionMode mode = fusion::FusionMode::Fused;
  PoseFigures all;
  PoseFigures occluded;  ///< poses flagged `fusion::kFlagOccluded`
  PoseFigures visible;   ///< poses not flagged `fusion::kFlagOccluded`
  std::vector<ToolFigures> tools;
  /// Served poses by source (none, optical, em, fused) and by status (`TrackingStatus` order).
  std::array<std::uint64_t, 4> by_source{};
  std::array<std::uint64_t, 8> by_status{};
  std::uint64_t samples = 0;           ///< samples pushed
  double cost_per_sample_ns = 0.0;     ///< engine time per sample (wall, one thread, with the clock reads)
  double latency_p50_us = 0.0;         ///< sample arrival to its poses out, for samples that complete a frame
  double latency_p99_us = 0.0;
  double latency_max_us = 0.0;
  std::uint64_t registration_drift = 0;  ///< served poses flagged with a registration drift
  /// Ok poses beyond the claim or their bound (+ margin), or both: exact.
  std::uint64_t violation_count = 0;
  /// The worst `GuaranteeOptions::max_violations` of them by true error, worst first (ties:
  /// earlier seed, time, then the tool in session order).
  std::vector<Violation> violations;
};

/// What `run_guarantee` measured.
struct GuaranteeReport {
  std::string scenario;
  std::vector<std::uint64_t> seeds;
  double duration_s = 0.0;  ///< per seed (s)
  double claim_mm = 2.0;
  double bound_margin_mm = 0.0;
  std::vector<ModeFigures> modes;
};

/// Runs the scene for each seed (the calibration is applied as given) in each mode.
/// Fails when the scene cannot be simulated or the engine cannot be set up (naming why).
[[nodiscard]] Result<GuaranteeReport> run_guarantee(const sim::Scene& scene, const field::Calibration& calibration,
                                                    const GuaranteeOptions& options);

}  // namespace hybridtrack::experiments
