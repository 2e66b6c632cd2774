#pragma once
/// A simulated world as the fusion engine sees it: its tools (LED handles, EM sensor ids and
/// layouts), its devices (ids, latencies), the engine settings hybridtrack uses by default,
/// and its samples in the order a host would receive them.

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/registration/temporal_calibration.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {

/// The engine's tools of a world and where each is in the scene.
struct SimSession {
  std::vector<ToolDefinition> tools;
  std::vector<std::size_t> scene_tool;  ///< per engine tool: index into `Scene::tools`
};

/// The tools named in `track` (empty: every tool), in scene order, with their LED handle
/// (`OpticalTool::id`) and EM sensors (`SimulatedWorld::em_sensors` index as sensor id,
/// layout from the scene's T_tool_sensor). Fails naming an unknown tool.
[[nodiscard]] Result<SimSession> make_sim_session(const sim::SimulatedWorld& world,
                                                  std::span<const std::string> track = {});

/// hybridtrack's default engine settings (`fusion::default_engine_options`) for a world and a
/// calibration, configured as a real run is from its calibration file: the latencies and
/// the EM jitter law the calibration measured (`measure_sim_device_figures`), the devices'
/// stated figures where it holds none, and the scene's device ids (what the devices report).
[[nodiscard]] fusion::EngineOptions default_engine_options(const sim::SimulatedWorld& world,
                                                           const field::Calibration& calibration,
                                                           fusion::FusionMode mode);
/// The same for a scene (its devices' ids and stated figures).
[[nodiscard]] fusion::EngineOptions default_engine_options(const sim::Scene& scene,
                                                           const field::Calibration& calibration,
                                                           fusion::FusionMode mode);

/// The EM device's latency (s) estimated by temporal calibration (motion cross-correlation
/// of one EM sensor against the optical pose of its tool, `registration::estimate_time_offset`)
/// over [from_s, to_s) of `world` (which this advances from t = 0), given the optical latency.
/// Fails when no tool has both LEDs and an EM sensor, or when the estimate is not usable
/// (with its reasons).
[[nodiscard]] Result<double> estimate_em_latency(sim::SimulatedWorld& world, double optical_latency_s,
                                                 double from_s, double to_s);

/// The world's device output in host receive order: every EM cycle (all sensors) and every
/// optical frame (all tools with LEDs), each sample stamped as the device would. Frames with
/// the same host time: EM first. Allocation-free once running.
class SimulatedStream {
 public:
  /// Streams `world` from t = 0 to `t_end_s` (true time, s).
  SimulatedStream(sim::SimulatedWorld& world, double t_end_s);

  /// The next sample; false at the end.
  bool next(Sample& out);
  /// True time (s) of the frame the last sample came from.
  [[nodiscard]] double frame_true_s() const { return frame_true_s_; }

 private:
  void load_em();
  void load_optical();

  sim::SimulatedWorld& world_;
  double t_end_s_;
  bool has_optical_;
  std::size_t em_k_ = 0, optical_k_ = 0;
  std::vector<sim::EmReading> em_;
  std::vector<sim::OpticalReading> optical_;
  bool em_loaded_ = false, optical_loaded_ = false;  ///< a frame is in the buffer (not past the end)
  bool started_ = false;
  enum class Current { None, Em, Optical } current_ = Current::None;
  std::size_t em_pos_ = 0, optical_pos_ = 0;
  double frame_true_s_ = 0.0;
};

}  // namespace hybridtrack::simdevices
