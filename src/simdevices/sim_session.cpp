#include "hybridtrack/simdevices/sim_session.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <cstdlib>

#include "hybridtrack/detection/detector_set.hpp"
#include "hybridtrack/fusion/engine_defaults.hpp"
#include "hybridtrack/simdevices/device_figures.hpp"
#include "hybridtrack/simdevices/em_noise_model.hpp"

namespace hybridtrack::simdevices {

Result<SimSession> make_sim_session(const sim::SimulatedWorld& world, std::span<const std::string> track) {
  const sim::Scene& scene = world.scene();
  for (const std::string& name : track) {
    const bool known = std::any_of(scene.tools.begin(), scene.tools.end(),
                                   [&](const sim::ToolSpec& t) { return t.name == name; });
    if (!known) {
      std::string names;
      for (const sim::ToolSpec& t : scene.tools) names += (names.empty() ? "" : ", ") + t.name;
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("tool '{}' is not in scenario '{}' (its tools: {})", name, scene.name, names));
    }
  }
  SimSession session;
  for (std::size_t t = 0; t < scene.tools.size(); ++t) {
    const sim::ToolSpec& spec = scene.tools[t];
    if (!track.empty() && std::find(track.begin(), track.end(), spec.name) == track.end()) continue;
    // The scene's tool as a tool definition: its LED handle and its sensors' indices are the
    // simulated devices' channels, its sensor offsets the scene's own (measured: exact).
    ToolDefinition tool;
    tool.name = spec.name;
    if (spec.optical) {
      tool.optical = ToolOpticalPart{};
      tool.optical->channel = spec.optical->id();
    }
    for (std::size_t i = 0; i < world.em_sensors().size(); ++i) {
      const sim::EmSensorRef& ref = world.em_sensors()[i];
      if (ref.tool_index != t) continue;
      const sim::EmSensorSpec& s = spec.em_sensors[ref.sensor_in_tool];
      ToolSensor sensor;
      sensor.name = s.name;
      sensor.channel = static_cast<std::uint32_t>(i);
      sensor.T_tool_sensor = s.T_tool_sensor;
      sensor.measured = true;
      sensor.provenance = "the simulated scene";
      tool.sensors.push_back(std::move(sensor));
    }
    if (!tool.optical && tool.sensors.empty()) continue;  // nothing tracks it
    session.tools.push_back(std::move(tool));
    session.scene_tool.push_back(t);
  }
  if (session.tools.empty()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("scenario '{}' has no tracked tool", scene.name));
  }
  return session;
}

fusion::EngineOptions default_engine_options(const sim::SimulatedWorld& world, const field::Calibration& calibration,
                                             fusion::FusionMode mode) {
  return default_engine_options(world.scene(), calibration, mode);
}

fusion::EngineOptions default_engine_options(const sim::Scene& scene, const field::Calibration& calibration,
                                             fusion::FusionMode mode) {
  // The policy real devices use (`fusion::default_engine_options`), with the figures the
  // calibration measured; a calibration without them (a file made by `calibrate`) leaves
  // the devices' stated figures.
  const field::DeviceFigures* em = calibration.em_figures ? &*calibration.em_figures : nullptr;
  const field::DeviceFigures* optical = calibration.optical_figures ? &*calibration.optical_figures : nullptr;
  const detection::NoiseModel noise = em ? fusion::noise_model_of(em->em_jitter) : noise_model_of(scene.em);
  fusion::EngineOptions o = fusion::default_engine_options(mode, noise, calibration);
  o.optical_device = scene.optical.device_id;
  o.em_device = scene.em.device_id;
  const auto value_or = [](const field::DeviceFigures* f, double stated) {
    return f != nullptr && std::isfinite(f->latency_s.value) ? f->latency_s.value : stated;
  };
  o.optical_latency_s = value_or(optical, stated_optical_latency_s(scene));
  o.em_latency_s = value_or(em, scene.em.latency_s);
  // Temporal calibration measures the EM latency against the optical one: an EM tracker
  // faster than the stated optical latency shifts both (only their difference is known).
  if (o.em_latency_s < 0.0) {
    o.optical_latency_s -= o.em_latency_s;
    o.em_latency_s = 0.0;
  }
  return o;
}

Result<double> estimate_em_latency(sim::SimulatedWorld& world, double optical_latency_s, double from_s,
                                   double to_s) {
  // Per tool with LEDs and EM sensors: its first sensor against its optical pose. The tool
  // that moves most gives the estimate (a still tool has nothing to correlate).
  const sim::Scene& scene = world.scene();
  struct Series {
    std::uint32_t optical_id = 0;
    std::uint32_t sensor = 0;
    Eigen::Vector3d p_tool_sensor;
    std::vector<double> t_opt, t_em;
    std::vector<Eigen::Vector3d> p_opt, p_em;
  };
  std::vector<Series> series;
  for (std::size_t i = 0; i < world.em_sensors().size(); ++i) {
    const sim::EmSensorRef& ref = world.em_sensors()[i];
    const sim::ToolSpec& tool = scene.tools[ref.tool_index];
    if (!tool.optical || ref.sensor_in_tool != 0) continue;
    Series s;
    s.optical_id = tool.optical->id();
    s.sensor = static_cast<std::uint32_t>(i);
    s.p_tool_sensor = tool.em_sensors[0].T_tool_sensor.translation();
    series.push_back(std::move(s));
  }
  if (series.empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("scenario '{}': no tool has both LEDs and an EM sensor to calibrate the EM latency with",
                            scene.name));
  }
  SimulatedStream stream(world, to_s);
  Sample sample;
  while (stream.next(sample)) {
    if (sample.status != TrackingStatus::Ok || stream.frame_true_s() < from_s) continue;
    for (Series& s : series) {
      if (sample.device_id == scene.optical.device_id && sample.sensor_id == s.optical_id) {
        s.t_opt.push_back(sample.time.host_s - optical_latency_s);
        s.p_opt.push_back(sample.pose * s.p_tool_sensor);
      } else if (sample.device_id == scene.em.device_id && sample.sensor_id == s.sensor) {
        s.t_em.push_back(sample.time.host_s);
        s.p_em.push_back(sample.pose.translation());
      }
    }
  }
  std::optional<registration::TemporalCalibrationReport> best;
  std::string why;
  for (const Series& s : series) {
    auto report = registration::estimate_time_offset(s.t_opt, s.p_opt, s.t_em, s.p_em);
    if (!report) {
      why = report.error().message;
      continue;
    }
    if (!report->usable()) {
      why = report->degeneracy();
      continue;
    }
    if (!best || report->reference_speed_sd_mm_s > best->reference_speed_sd_mm_s) best = *report;
  }
  if (!best) {
    return fail(ErrorCode::Degenerate, fmt::format("EM latency: the temporal calibration is not usable: {}", why));
  }
  return best->lag_s;
}

SimulatedStream::SimulatedStream(sim::SimulatedWorld& world, double t_end_s)
    : world_(world), t_end_s_(t_end_s), has_optical_(!world.optical_tools().empty()) {}

void SimulatedStream::load_em() {
  const double t = static_cast<double>(em_k_) * world_.em_period_s();
  em_loaded_ = t < t_end_s_;
  if (!em_loaded_) return;
  world_.em_cycle(t, em_);
  em_pos_ = 0;
}

void SimulatedStream::load_optical() {
  const double t = static_cast<double>(optical_k_) * world_.optical_period_s();
  optical_loaded_ = has_optical_ && t < t_end_s_;
  if (!optical_loaded_) return;
  world_.optical_frame(t, optical_);
  optical_pos_ = 0;
}

bool SimulatedStream::next(Sample& out) {
  if (!started_) {
    started_ = true;
    load_em();
    load_optical();
  }
  for (;;) {
    if (current_ == Current::Em && em_pos_ < em_.size()) {
      out = em_[em_pos_].sample;
      frame_true_s_ = em_[em_pos_++].t_true_s;
      return true;
    }
    if (current_ == Current::Optical && optical_pos_ < optical_.size()) {
      out = optical_[optical_pos_].measurement.sample;
      frame_true_s_ = optical_[optical_pos_++].t_true_s;
      return true;
    }
    // The current frame is done: load that device's next one, then take the frame the host
    // receives first.
    if (current_ == Current::Em) {
      ++em_k_;
      load_em();
    } else if (current_ == Current::Optical) {
      ++optical_k_;
      load_optical();
    }
    const bool em = em_loaded_;
    const bool optical = optical_loaded_;
    if (!em && !optical) {
      current_ = Current::None;
      return false;
    }
    if (em && optical) {
      const double h_em = em_.empty() ? -1.0 : em_[0].sample.time.host_s;
      const double h_optical = optical_.empty() ? -1.0 : optical_[0].measurement.sample.time.host_s;
      current_ = h_em <= h_optical ? Current::Em : Current::Optical;
    } else {
      current_ = em ? Current::Em : Current::Optical;
    }
  }
}

}  // namespace hybridtrack::simdevices
