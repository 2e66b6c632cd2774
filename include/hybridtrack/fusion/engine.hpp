#pragma once
/// The hybrid tracker's state: every device sample goes in, one pose per tool comes out each
/// time a device frame is complete (so the output rate is that of the devices together, the
/// faster one setting the pace). Single-threaded and allocation-free per sample: the
/// real-time pipeline (`pipeline.hpp`) calls it from its one fusion thread.
///
/// Per sample: its measurement time is put on one clock, t = host_s - latency of its device
/// (from the configuration or temporal calibration); samples of one device with the same
/// device time form a frame. An optical frame goes to each tool's estimator as its optical
/// pose. An EM frame is corrected (`field::EmCorrector`: field model, registration into the
/// optical frame, volume check), each tool's sensors become one tool pose with the detectors'
/// verdict (`EmToolMeasurer`), and that goes to the tool's estimator. Then every tool is
/// served at the newest measurement time seen (`ToolEstimator`), optionally relative to a
/// tracked reference tool.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector_set.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/fusion/em_tool.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"
#include "hybridtrack/fusion/tool_pose.hpp"

namespace hybridtrack::fusion {

/// Settings of the engine.
struct EngineOptions {
  std::uint32_t optical_device = 0;  ///< device_id of the optical tracker's samples
  std::uint32_t em_device = 1;       ///< device_id of the EM tracker's samples
  double optical_latency_s = 0.0;    ///< host receive time minus measurement time (s, >= 0)
  double em_latency_s = 0.0;
  FusionOptions fusion;
  /// Detectors judging each tool's EM sensors (bits of `detection::kDetectorNames`; those
  /// that do not apply to a tool, and the optical cross-check, are left out per tool), with
  /// the EM noise model.
  detection::DetectorSetOptions detectors;
  /// Serve poses relative to this tool (index into the tools); none: the optical frame.
  std::optional<std::size_t> reference_tool;
};

/// Counters of the engine.
/// How far a device's sample may lie before the newest one of that device (s): more is a
/// clock going backwards, and the sample is dropped (`EngineStats::time_backwards`).
inline constexpr double kTimeBackwardsToleranceS = 0.1;

struct EngineStats {
  std::uint64_t samples = 0;
  std::uint64_t optical_frames = 0;
  std::uint64_t em_frames = 0;
  std::uint64_t unknown = 0;      ///< samples of an unknown device or sensor
  std::uint64_t bad_time = 0;     ///< samples with a non-finite time
  /// Samples dropped because their measurement time lies more than `kTimeBackwardsToleranceS`
  /// before the newest of their device's (a clock that jumped back): they would be fused as
  /// if they were old.
  std::uint64_t time_backwards = 0;
  std::uint64_t served = 0;       ///< poses served
};

/// The fusion state of one session (see the file comment).
class FusionEngine {
 public:
  /// Checks the tools (unique names; their optical channel and their EM sensors' channels are
  /// the sensor ids of the devices' samples; sensor layouts; detectors that can be built), the
  /// options and the calibration; the message names what is wrong.
  [[nodiscard]] static Result<FusionEngine> create(std::vector<ToolDefinition> tools,
                                                   const field::Calibration& calibration, const EngineOptions& options);

  /// Feeds one sample. When it completes a frame (or starts a new one of its device), the
  /// poses served for it, one per tool in tool order; otherwise empty. The span stays valid
  /// until the next call.
  [[nodiscard]] std::span<const ToolPose> push(const Sample& sample);
  /// Completes the pending frames (end of stream); their poses, as `push`.
  [[nodiscard]] std::span<const ToolPose> flush();

  [[nodiscard]] const std::vector<ToolDefinition>& tools() const { return tools_; }
  [[nodiscard]] const ToolEstimator& estimator(std::size_t tool) const { return estimators_[tool]; }
  [[nodiscard]] const EngineStats& stats() const { return stats_; }
  [[nodiscard]] const EngineOptions& options() const { return options_; }
  /// Newest measurement time seen (aligned clock, s); -inf before the first sample.
  [[nodiscard]] double now_s() const { return now_s_; }

 private:
  struct Frame {
    bool open = false;
    double device_s = 0.0;
    double t_s = 0.0;  ///< aligned measurement time
    std::size_t received = 0;
    std::vector<Sample> samples;  ///< by slot
    std::vector<char> present;    ///< by slot
  };
  FusionEngine() = default;
  void process_optical();
  void process_em();
  std::span<const ToolPose> serve();
  std::span<const ToolPose> complete(Frame& frame, bool optical);
  /// A change of the field one tool saw makes every other tool's held bias suspect (fused mode).
  void spread_field_change();

  std::vector<ToolDefinition> tools_;
  EngineOptions options_;
  std::unique_ptr<field::EmCorrector> corrector_;
  std::vector<ToolEstimator> estimators_;
  std::vector<std::optional<EmToolMeasurer>> measurers_;
  std::vector<std::size_t> optical_slot_of_id_;      ///< sensor_id -> optical slot (npos: unknown)
  std::vector<std::size_t> em_slot_of_id_;           ///< sensor_id -> EM slot
  std::vector<std::size_t> optical_tool_of_slot_;    ///< optical slot -> tool
  std::vector<std::size_t> em_first_slot_;           ///< tool -> first EM slot (its sensors are consecutive)
  std::vector<EmSensorInput> inputs_;                ///< scratch, one per EM slot
  Frame optical_, em_;
  std::vector<ToolPose> out_;
  double now_s_ = -std::numeric_limits<double>::infinity();
  /// Newest measurement time per device (optical, EM), for the clock-backwards check (s).
  double newest_optical_s_ = -std::numeric_limits<double>::infinity();
  double newest_em_s_ = -std::numeric_limits<double>::infinity();
  double field_change_spread_s_ = -std::numeric_limits<double>::infinity();  ///< the newest change spread
  EngineStats stats_;
};

}  // namespace hybridtrack::fusion
