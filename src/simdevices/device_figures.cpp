#include "hybridtrack/simdevices/device_figures.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/field/jitter_law_fit.hpp"
#include "hybridtrack/field/motion_jitter.hpp"
#include "hybridtrack/registration/registered_time_offset.hpp"
#include "hybridtrack/session/calibration_steps.hpp"
#include "hybridtrack/session/receive_jitter.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"

namespace hybridtrack::simdevices {

double stated_optical_latency_s(const sim::Scene& scene) { return scene.optical.stated_latency(); }

Result<SimDeviceSamples> sim_device_samples(const sim::Scene& scene, double until_s) {
  auto world = sim::SimulatedWorld::create(scene);
  if (!world) return std::unexpected(world.error().with_context(scene.name));
  auto session = make_sim_session(*world);
  if (!session) return std::unexpected(session.error());
  SimDeviceSamples out;
  out.tools = std::move(session->tools);
  SimulatedStream stream(*world, until_s);
  Sample s;
  while (stream.next(s)) {
    if (s.device_id == scene.optical.device_id) {
      out.optical.push_back(s);
    } else if (s.device_id == scene.em.device_id) {
      out.em.push_back(s);
    }
  }
  return out;
}

SimDeviceFigures measure_sim_device_figures(const sim::Scene& scene, const SimDeviceSamples& samples) {
  const std::vector<Sample>& optical = samples.optical;
  const std::vector<Sample>& em = samples.em;
  std::map<std::uint32_t, std::pair<std::vector<double>, std::vector<Pose>>> em_by_sensor;
  for (const Sample& s : em) {
    if (s.status != TrackingStatus::Ok) continue;
    auto& [t, T] = em_by_sensor[s.sensor_id];
    t.push_back(s.time.device_s);  // the device's own cycle clock: no transport jitter
    T.push_back(s.pose);
  }

  SimDeviceFigures out;
  const std::string kind = "sim:" + scene.name;
  out.em.kind = out.optical.kind = kind;
  out.em.model = out.optical.model = "simulated";
  const double optical_latency = stated_optical_latency_s(scene);
  const double optical_latency_sd = scene.optical.stated_latency_sd_s.value_or(kNaN);
  out.optical.latency_s = field::DeviceFigure{optical_latency, optical_latency_sd, false, 0};
  out.notes.push_back(fmt::format("optical latency {:.1f} ms{}: as the device states it (not measurable from its data)",
                                  1000.0 * optical_latency,
                                  std::isfinite(optical_latency_sd)
                                      ? fmt::format(", sd {:.1f} ms", 1000.0 * optical_latency_sd)
                                      : std::string(", no uncertainty stated")));
  out.optical.receive_jitter_s = session::receive_jitter_s(optical);
  out.em.receive_jitter_s = session::receive_jitter_s(em);
  out.notes.push_back(fmt::format("receive jitter {:.2f} ms optical, {:.2f} ms EM (sd, from the frame intervals)",
                                  1000.0 * out.optical.receive_jitter_s.value, 1000.0 * out.em.receive_jitter_s.value));

  // The EM latency against the optical one.
  session::ToolSensorCalibration tools;
  tools.tools = samples.tools;
  for (const ToolDefinition& t : samples.tools) tools.calibrated_tools.push_back(t.name);
  const session::LatencyBetweenDwells latency = session::em_latency_between_dwells(optical, em, tools);
  if (latency.best) {
    out.em.latency_s = field::DeviceFigure{optical_latency + latency.best->offset_s, latency.best->uncertainty_s, true,
                                           latency.best->segments_used};
    out.notes.push_back(fmt::format("EM latency {:.1f} ms: optical + {:.1f} ms by temporal calibration (sd {:.2f} ms)",
                                    1000.0 * out.em.latency_s.value, 1000.0 * latency.best->offset_s,
                                    1000.0 * latency.best->uncertainty_s));
  } else {
    out.em.latency_s = field::DeviceFigure{optical_latency, kNaN, false, 0};
    out.notes.push_back(fmt::format("EM latency: not measured ({}); assumed equal to the optical", latency.why_not));
  }

  // The EM jitter law from the moving sensors.
  field::MotionJitterWindows windows;
  for (const auto& [sensor, series] : em_by_sensor) {
    field::append_windows(windows, field::motion_jitter_windows(series.first, series.second));
  }
  auto jitter = field::fit_em_jitter_law(windows.range_mm, windows.sd_mm, windows.rotation_sd_deg);
  if (jitter && jitter->usable()) {
    out.em.em_jitter = jitter->law;
    std::vector<double> sd_mm = windows.sd_mm;
    const double median_sd = upper_median_in_place(sd_mm);
    out.em.jitter_mm = field::DeviceFigure{median_sd, kNaN, true, windows.sd_mm.size()};
    out.notes.push_back(fmt::format("EM jitter {:.3f} mm per axis at {:.0f} mm, as r^{:.1f} ({} 1 s windows of moving "
                                    "sensors, ranges {:.0f}-{:.0f} mm)",
                                    jitter->law.sigma_ref_mm, jitter->law.range_ref_mm, jitter->law.exponent,
                                    jitter->dwells, jitter->range_min_mm, jitter->range_max_mm));
  } else {
    // The device's stated jitter (3-D RMS at its range) as a per-axis law growing as r^4.
    out.em.em_jitter.sigma_ref_mm = scene.em.position_noise_mm / std::sqrt(3.0);
    out.em.em_jitter.range_ref_mm = scene.em.noise_range_mm;
    out.notes.push_back(fmt::format("EM jitter: not measured ({}); as the device states it",
                                    jitter ? "fewer than two windows of a moving sensor" : jitter.error().message));
  }
  return out;
}

void refine_em_latency(const SimDeviceSamples& samples, const field::Calibration& calibration,
                       SimDeviceFigures& figures) {
  const double optical_latency = figures.optical.latency_s.value;
  const double start = figures.em.latency_s.value - optical_latency;
  const field::EmCorrector corrector(calibration);
  std::optional<registration::RegisteredOffsetReport> best;
  std::string why = "no tool with a marker and EM sensors";
  for (const ToolDefinition& tool : samples.tools) {
    if (!tool.has_optical() || !tool.has_em()) continue;
    const ToolSensor& sensor = tool.sensors[0];
    std::vector<double> t_opt, t_em;
    std::vector<Eigen::Vector3d> p_opt, p_em;
    for (const Sample& s : samples.optical) {
      if (s.sensor_id != tool.optical->channel || s.status != TrackingStatus::Ok) continue;
      const double t = s.time.host_s - optical_latency;
      if (!t_opt.empty() && !(t > t_opt.back())) continue;
      t_opt.push_back(t);
      p_opt.push_back(s.pose * sensor.T_tool_sensor.translation());
    }
    for (const Sample& s : samples.em) {
      if (s.sensor_id != sensor.channel || s.status != TrackingStatus::Ok) continue;
      const field::CorrectedReading r = corrector.correct(s.pose.translation());
      if (!r.has_position || r.status != TrackingStatus::Ok) continue;
      const double t = s.time.host_s - optical_latency;  // both on the optical's clock
      if (!t_em.empty() && !(t > t_em.back())) continue;
      t_em.push_back(t);
      p_em.push_back(r.p_opt_mm);
    }
    registration::RegisteredOffsetOptions o;
    o.initial_offset_s = start;
    auto r = registration::registered_time_offset(t_opt, p_opt, t_em, p_em, o);
    if (!r) {
      why = r.error().message;
      continue;
    }
    if (!r->usable()) {
      why = r->degeneracy();
      continue;
    }
    if (!best || r->readings > best->readings) best = *r;
  }
  if (!best) {
    figures.notes.push_back(fmt::format("EM latency not refined by the registration ({})", why));
    return;
  }
  figures.em.latency_s = field::DeviceFigure{optical_latency + best->offset_s, best->uncertainty_s, true,
                                             best->readings};
  figures.notes.push_back(fmt::format("EM latency refined by the registration: {:.2f} ms (sd {:.2f} ms, {} fast "
                                      "readings, residual {:.2f} mm RMS)",
                                      1000.0 * figures.em.latency_s.value, 1000.0 * best->uncertainty_s,
                                      best->readings, best->residual_rms_mm));
}

}  // namespace hybridtrack::simdevices
