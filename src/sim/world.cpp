#include "hybridtrack/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <string_view>

#include <fmt/format.h>

namespace hybridtrack::sim {
namespace {

/// Puts a distorter, defined in its own frame, into the EM frame.
void place(const std::variant<InducedSphere, InducedRod>& shape, const Pose& T_em_distorter,
           EmEnvironment& env, std::size_t& sphere_i, std::size_t& rod_i) {
  if (const auto* s = std::get_if<InducedSphere>(&shape)) {
    InducedSphere& out = env.spheres[sphere_i++];
    out = *s;
    out.center_mm = T_em_distorter * s->center_mm;
  } else {
    const auto& r = std::get<InducedRod>(shape);
    InducedRod& out = env.rods[rod_i++];
    out = r;
    out.center_mm = T_em_distorter * r.center_mm;
    out.axis = (T_em_distorter.rotation() * r.axis).normalized();
  }
}

/// An occluder, defined in its own frame, in the optical frame.
Occluder place(const Occluder& shape, const Pose& T_opt_occluder) {
  if (const auto* c = std::get_if<Capsule>(&shape)) {
    return Capsule{T_opt_occluder * c->a, T_opt_occluder * c->b, c->radius_mm};
  }
  const auto& b = std::get<Box>(shape);
  return Box{T_opt_occluder * b.T_world_box, b.half_extents_mm};
}

/// The scene's EM imperfections checked against their documented domains (scene.hpp).
Result<void> validate_em_imperfections(const EmDeviceSpec& em, double duration_s) {
  const auto bad = [](std::string_view key, double value, std::string_view requirement) {
    return fail(ErrorCode::InvalidArgument, fmt::format("em.{} = {} must be {}", key, value, requirement));
  };
  if (!valid_noise_tail_dof(em.noise_tail_dof)) {
    return bad("noise_tail_dof", em.noise_tail_dof, "0 (Gaussian) or > 2 (a Student-t with a finite sigma)");
  }
  if (!std::isfinite(em.burst_rate_per_min) || em.burst_rate_per_min < 0.0) {
    return bad("burst_rate_per_min", em.burst_rate_per_min, ">= 0");
  }
  if (!std::isfinite(em.burst_duration_s) || !(em.burst_duration_s > 0.0)) {
    return bad("burst_duration_s", em.burst_duration_s, "> 0");
  }
  if (!std::isfinite(em.burst_noise_factor) || !(em.burst_noise_factor >= 1.0)) {
    return bad("burst_noise_factor", em.burst_noise_factor, ">= 1");
  }
  if (!std::isfinite(em.latency_jitter_s) || !(em.latency_jitter_s >= 0.0)) {
    return bad("latency_jitter_s", em.latency_jitter_s, ">= 0");
  }
  for (int k = 0; k < 3; ++k) {
    const double drift = em.gain_drift_per_hour(k);
    if (!std::isfinite(drift)) return bad(fmt::format("gain_drift_per_hour[{}]", k), drift, "finite");
    const double end_gain = 1.0 + em.coil_gain_error(k) + drift * duration_s / 3600.0;
    if (!(1.0 + em.coil_gain_error(k) > 0.0) || !(end_gain > 0.0)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("em coil {}: gain 1 + coil_gain_error {} + gain_drift_per_hour {} * t / 3600 s is not "
                              "positive over the scene's {} s (it reaches {})",
                              k, em.coil_gain_error(k), drift, duration_s, end_gain));
    }
  }
  return {};
}

/// Interference bursts over [0, duration_s]: a Poisson process of starts, each burst
/// `duration_s` long, overlapping ones merged. Draws only from `rng`.
std::vector<NoiseBurst> draw_bursts(const EmDeviceSpec& em, double duration_s, std::mt19937_64& rng) {
  std::vector<NoiseBurst> out;
  if (!(em.burst_rate_per_min > 0.0)) return out;
  std::exponential_distribution<double> gap(em.burst_rate_per_min / 60.0);
  for (double t = gap(rng); t < duration_s; t += gap(rng)) {
    if (!out.empty() && t <= out.back().t_end_s) {
      out.back().t_end_s = t + em.burst_duration_s;
    } else {
      out.push_back(NoiseBurst{t, t + em.burst_duration_s});
    }
  }
  return out;
}

}  // namespace

SimulatedWorld::SimulatedWorld(Scene scene, OpticalTracker optical)
    : scene_(std::move(scene)),
      optical_(optical),
      em_rng_(scene_.seed * 2654435761u + 17u),
      optical_rng_(scene_.seed * 2246822519u + 29u),
      em_timing_rng_(scene_.seed * 3266489917u + 41u),
      optical_timing_rng_(scene_.seed * 668265263u + 53u) {}

double SimulatedWorld::HostClock::stamp(double t_s, double host_s) {
  if (t_s > last_t_s) host_s = std::max(host_s, last_host_s);
  last_t_s = t_s;
  last_host_s = host_s;
  return host_s;
}

double SimulatedWorld::em_noise_factor(double t_s) const {
  const auto after = std::upper_bound(bursts_.begin(), bursts_.end(), t_s,
                                      [](double t, const NoiseBurst& b) { return t < b.t_begin_s; });
  if (after == bursts_.begin()) return 1.0;
  return t_s < (after - 1)->t_end_s ? scene_.em.burst_noise_factor : 1.0;
}

Result<SimulatedWorld> SimulatedWorld::create(Scene scene) {
  if (!(scene.em.rate_hz > 0.0) || !std::isfinite(scene.em.rate_hz)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("em.rate_hz = {} must be > 0", scene.em.rate_hz));
  }
  if (!(scene.em.position_noise_mm >= 0.0) || !(scene.em.noise_range_mm > 0.0) || !(scene.em.max_range_mm > 0.0)) {
    return fail(ErrorCode::InvalidArgument, "em.position_noise_mm must be >= 0, em.noise_range_mm and "
                                            "em.max_range_mm > 0");
  }
  if (!(scene.duration_s > 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("duration_s = {} must be > 0", scene.duration_s));
  }
  if (auto v = validate_em_imperfections(scene.em, scene.duration_s); !v) return std::unexpected(v.error());
  auto optical = OpticalTracker::create(scene.optical);
  if (!optical) return std::unexpected(optical.error().with_context("optical"));
  SimulatedWorld world(std::move(scene), *optical);
  const Scene& s = world.scene_;

  world.emitter_.coil_matrix = coil_matrix_with_errors(s.em.coil_gain_error, s.em.coil_tilt_rad);
  world.coil_directions_ = coil_matrix_with_errors(Eigen::Vector3d::Zero(), s.em.coil_tilt_rad);
  world.gains_drift_ = !s.em.gain_drift_per_hour.isZero(0.0);
  {
    std::mt19937_64 burst_rng(s.seed * 2862933555777941757ULL + 3037000493ULL);
    world.bursts_ = draw_bursts(s.em, s.duration_s, burst_rng);
  }
  world.solver_.coil_moment = world.emitter_.coil_moment;
  world.solver_.hemisphere = s.em.hemisphere;
  world.field_sigma_fu_ = s.em.position_noise_mm > 0.0
                              ? field_noise_sigma(world.emitter_.coil_moment, s.em.position_noise_mm, s.em.noise_range_mm)
                              : 0.0;

  std::vector<std::size_t> led_counts;
  for (std::size_t t = 0; t < s.tools.size(); ++t) {
    for (std::size_t k = 0; k < s.tools[t].em_sensors.size(); ++k) {
      world.sensors_.push_back(EmSensorRef{t, k, s.tools[t].em_sensors[k].name});
    }
    if (s.tools[t].optical) {
      world.optical_tools_.push_back(t);
      led_counts.push_back(s.tools[t].optical->led_count());
    }
  }
  world.optical_period_s_ = world.optical_.frame_period_s(led_counts);
  if (!world.optical_tools_.empty() && !(world.optical_period_s_ > 0.0)) {
    return fail(ErrorCode::InvalidArgument, "optical frame period is zero (led_slot_s and frame_overhead_s are 0)");
  }

  std::size_t spheres = 0, rods = 0;
  for (const DistorterSpec& d : s.distorters) (std::holds_alternative<InducedSphere>(d.shape) ? spheres : rods)++;
  world.environment_.spheres.resize(spheres);
  world.environment_.rods.resize(rods);
  world.occluders_opt_.resize(s.occluders.size());
  world.update_environment(0.0);
  if (auto v = validate(world.environment_); !v) return std::unexpected(v.error().with_context("distorters"));
  return world;
}

Pose SimulatedWorld::T_em_sensor(std::size_t sensor, double t_s) const {
  return sensor_pose(sensor, T_world_em(t_s).inverse(), t_s);
}

Pose SimulatedWorld::sensor_pose(std::size_t sensor, const Pose& T_em_world, double t_s) const {
  const EmSensorRef& ref = sensors_[sensor];
  const ToolSpec& tool = scene_.tools[ref.tool_index];
  return T_em_world * tool.T_world_tool.pose_at(t_s) * tool.em_sensors[ref.sensor_in_tool].T_tool_sensor;
}

void SimulatedWorld::update_environment(double t_s) { update_environment(t_s, T_world_em(t_s).inverse()); }

void SimulatedWorld::update_environment(double t_s, const Pose& T_em_world) {
  std::size_t sphere_i = 0, rod_i = 0;
  for (const DistorterSpec& d : scene_.distorters) {
    place(d.shape, T_em_world * d.T_world_distorter.pose_at(t_s), environment_, sphere_i, rod_i);
  }
  environment_.earth_field = T_em_world.rotation() * scene_.em.earth_field_world;
  if (gains_drift_) {
    const Eigen::Vector3d gain = scene_.em.coil_gain_error + scene_.em.gain_drift_per_hour * (t_s / 3600.0);
    emitter_.coil_matrix = coil_matrix_with_gains(coil_directions_, gain);
  }
}

void SimulatedWorld::em_cycle(double t_s, std::vector<EmReading>& out) {
  const Pose T_em_world = T_world_em(t_s).inverse();
  update_environment(t_s, T_em_world);
  out.resize(sensors_.size());
  double host_s = t_s + scene_.em.latency_s;
  if (scene_.em.latency_jitter_s > 0.0) {
    host_s += std::uniform_real_distribution<double>(0.0, scene_.em.latency_jitter_s)(em_timing_rng_);
  }
  const Timestamps time{t_s + scene_.em.clock_offset_s, em_clock_.stamp(t_s, host_s)};
  const double sigma_fu = bursts_.empty() ? field_sigma_fu_ : field_sigma_fu_ * em_noise_factor(t_s);
  for (std::size_t i = 0; i < sensors_.size(); ++i) {
    EmReading& r = out[i];
    r.t_true_s = t_s;
    r.sensor_index = i;
    r.T_em_sensor_true = sensor_pose(i, T_em_world, t_s);
    r.coupling = subtract_background(measure_raw_cycle(emitter_, environment_, r.T_em_sensor_true));
    add_field_noise(r.coupling, sigma_fu, em_rng_, scene_.em.noise_tail_dof);

    Sample& s = r.sample;
    s = Sample{};
    s.device_id = scene_.em.device_id;
    s.sensor_id = static_cast<std::uint32_t>(i);
    s.source = Source::Em;
    s.time = time;
    const auto solved = solve_pose(r.coupling, solver_);
    if (!solved) continue;  // Invalid: the device could not form a pose
    s.pose = solved->T_emitter_sensor;
    s.device_quality = solved->field_residual;
    const double range = s.pose.translation().norm();
    const double jitter = predicted_jitter(emitter_.coil_moment, field_sigma_fu_, range).position_rms_mm;
    s.error_mm = std::hypot(kEmNominalAccuracyMm, jitter);
    if (!solved->usable()) {
      s.status = TrackingStatus::Invalid;
    } else if (range > scene_.em.max_range_mm) {
      s.status = TrackingStatus::OutOfVolume;
    } else {
      s.status = TrackingStatus::Ok;
    }
  }
}

std::optional<Pose> SimulatedWorld::noise_free_reading(const Pose& T_em_sensor_true) const {
  const auto solved = solve_pose(subtract_background(measure_raw_cycle(emitter_, environment_, T_em_sensor_true)), solver_);
  if (!solved || !solved->usable()) return std::nullopt;
  return solved->T_emitter_sensor;
}

void SimulatedWorld::optical_frame(double t_s, std::vector<OpticalReading>& out) {
  const Pose T_opt_world = scene_.T_world_opt.inverse();
  for (std::size_t k = 0; k < scene_.occluders.size(); ++k) {
    occluders_opt_[k] = place(scene_.occluders[k].shape, T_opt_world * scene_.occluders[k].T_world_occluder.pose_at(t_s));
  }
  out.resize(optical_tools_.size());
  const double host_s = optical_clock_.stamp(t_s, t_s + optical_.draw_host_delay_s(optical_timing_rng_));
  for (std::size_t k = 0; k < optical_tools_.size(); ++k) {
    const std::size_t t = optical_tools_[k];
    OpticalReading& r = out[k];
    r.t_true_s = t_s;
    r.tool_index = t;
    r.T_opt_tool_true = T_opt_world * scene_.tools[t].T_world_tool.pose_at(t_s);
    r.measurement = optical_.measure(*scene_.tools[t].optical, r.T_opt_tool_true, t_s, occluders_opt_, optical_rng_);
    r.measurement.sample.time.host_s = host_s;
  }
}

}  // namespace hybridtrack::sim
