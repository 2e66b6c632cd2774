#include "hybridtrack/sim/optical_tracker.hpp"

#include <fmt/format.h>

#include <cassert>
#include <cmath>
#include <numbers>

#include "hybridtrack/registration/point_registration.hpp"

namespace hybridtrack::sim {
namespace {

bool finite(const Eigen::Vector3d& v) {
  return v.allFinite();
}

std::unexpected<Error> bad_field(const char* name, double value, const char* requirement) {
  return fail(ErrorCode::InvalidArgument, fmt::format("optical tracker {} = {} must be {}", name, value, requirement));
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------------
// OpticalTool

Result<OpticalTool> OpticalTool::create(std::uint32_t tool_id, std::span<const Eigen::Vector3d> p_leds_in_tool,
                                        std::span<const Eigen::Vector3d> n_leds_in_tool, double emission_half_angle_rad,
                                        const Eigen::Vector3d& p_tip_in_tool) {
  const std::size_t n = p_leds_in_tool.size();
  if (n != n_leds_in_tool.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("tool {}: {} LED positions but {} emission directions", tool_id, n, n_leds_in_tool.size()));
  }
  if (n < kMinVisibleLeds || n > kMaxLedsPerTool) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("tool {}: {} LEDs, need {} to {}", tool_id, n, kMinVisibleLeds, kMaxLedsPerTool));
  }
  if (!std::isfinite(emission_half_angle_rad) || emission_half_angle_rad <= 0.0 ||
      emission_half_angle_rad > std::numbers::pi / 2.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("tool {}: emission half-angle {} rad is outside (0, pi/2]",
                                                        tool_id, emission_half_angle_rad));
  }
  if (!finite(p_tip_in_tool)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("tool {}: tip has a NaN or Inf coordinate", tool_id));
  }
  OpticalTool tool;
  tool.d_led_.fill(Eigen::Vector3d::Zero());
  tool.id_ = tool_id;
  tool.count_ = n;
  tool.half_angle_rad_ = emission_half_angle_rad;
  tool.p_tip_ = p_tip_in_tool;
  for (std::size_t i = 0; i < n; ++i) {
    const double norm = n_leds_in_tool[i].norm();
    if (!finite(p_leds_in_tool[i]) || !std::isfinite(norm)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("tool {}: LED {} has a NaN or Inf coordinate", tool_id, i));
    }
    if (norm < 1e-12) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("tool {}: LED {} emission direction has length {:.3g}", tool_id, i, norm));
    }
    tool.p_led_[i] = p_leds_in_tool[i];
    tool.n_led_[i] = n_leds_in_tool[i] / norm;
  }
  return tool;
}

Result<OpticalTool> OpticalTool::with_led_displacement(std::span<const Eigen::Vector3d> d_leds_in_tool_mm) const {
  if (d_leds_in_tool_mm.size() != count_) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("tool {}: {} LED displacements for {} LEDs", id_, d_leds_in_tool_mm.size(), count_));
  }
  OpticalTool bent = *this;
  for (std::size_t i = 0; i < count_; ++i) {
    if (!finite(d_leds_in_tool_mm[i])) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("tool {}: LED {} displacement has a NaN or Inf coordinate", id_, i));
    }
    bent.d_led_[i] = d_leds_in_tool_mm[i];
  }
  return bent;
}

OpticalTool make_stylus_tool(std::uint32_t tool_id) {
  std::array<Eigen::Vector3d, 16> p{};
  std::array<Eigen::Vector3d, 16> n{};
  std::size_t k = 0;
  for (const double x : {0.0, 40.0, 80.0}) {  // top facet, 2 rows of 3
    for (const double y : {-8.0, 8.0}) {
      p[k] = Eigen::Vector3d(x, y, 0.0);
      n[k] = Eigen::Vector3d::UnitZ();
      ++k;
    }
  }
  const double tilt = deg_to_rad(35.0);
  for (const double side : {1.0, -1.0}) {  // side facets, 5 LEDs each in a zigzag
    for (int j = 0; j < 5; ++j) {
      const double odd = static_cast<double>(j % 2);
      p[k] = Eigen::Vector3d(10.0 + 20.0 * j, side * (18.0 + 4.0 * odd), -(6.0 + 3.0 * odd));
      n[k] = Eigen::Vector3d(0.0, side * std::sin(tilt), std::cos(tilt));
      ++k;
    }
  }
  auto tool = OpticalTool::create(tool_id, p, n, deg_to_rad(60.0), Eigen::Vector3d(-120.0, 0.0, 0.0));
  assert(tool);
  return *tool;
}

OpticalTool make_reference_tool(std::uint32_t tool_id) {
  const std::array<Eigen::Vector3d, 4> p{Eigen::Vector3d(0.0, 0.0, 0.0), Eigen::Vector3d(70.0, 0.0, 0.0),
                                         Eigen::Vector3d(0.0, 55.0, 0.0), Eigen::Vector3d(-35.0, -45.0, 0.0)};
  std::array<Eigen::Vector3d, 4> n{};
  n.fill(Eigen::Vector3d::UnitZ());
  auto tool = OpticalTool::create(tool_id, p, n, deg_to_rad(65.0), Eigen::Vector3d::Zero());
  assert(tool);
  return *tool;
}

// ---------------------------------------------------------------------------------------------------------------------
// OpticalTracker

Result<OpticalTracker> OpticalTracker::create(const OpticalTrackerConfig& c) {
  const double half_pi = std::numbers::pi / 2.0;
  const auto bad = [](double v) { return !std::isfinite(v); };
  if (bad(c.baseline_mm) || c.baseline_mm <= 0.0) return bad_field("baseline_mm", c.baseline_mm, "> 0");
  if (bad(c.min_depth_mm) || c.min_depth_mm <= 0.0) return bad_field("min_depth_mm", c.min_depth_mm, "> 0");
  if (bad(c.max_depth_mm) || c.max_depth_mm <= c.min_depth_mm) {
    return bad_field("max_depth_mm", c.max_depth_mm, "> min_depth_mm");
  }
  if (bad(c.half_angle_x_rad) || c.half_angle_x_rad <= 0.0 || c.half_angle_x_rad >= half_pi) {
    return bad_field("half_angle_x_rad", c.half_angle_x_rad, "in (0, pi/2)");
  }
  if (bad(c.half_angle_y_rad) || c.half_angle_y_rad <= 0.0 || c.half_angle_y_rad >= half_pi) {
    return bad_field("half_angle_y_rad", c.half_angle_y_rad, "in (0, pi/2)");
  }
  if (bad(c.angular_sigma_rad) || c.angular_sigma_rad < 0.0) {
    return bad_field("angular_sigma_rad", c.angular_sigma_rad, ">= 0");
  }
  if (bad(c.floor_sigma_mm) || c.floor_sigma_mm < 0.0) return bad_field("floor_sigma_mm", c.floor_sigma_mm, ">= 0");
  if (bad(c.led_slot_s) || c.led_slot_s <= 0.0) return bad_field("led_slot_s", c.led_slot_s, "> 0");
  if (bad(c.frame_overhead_s) || c.frame_overhead_s < 0.0) {
    return bad_field("frame_overhead_s", c.frame_overhead_s, ">= 0");
  }
  if (bad(c.latency_s) || c.latency_s < 0.0) return bad_field("latency_s", c.latency_s, ">= 0");
  if (bad(c.clock_offset_s)) return bad_field("clock_offset_s", c.clock_offset_s, "finite");
  if (bad(c.latency_jitter_s) || c.latency_jitter_s < 0.0) {
    return bad_field("latency_jitter_s", c.latency_jitter_s, ">= 0");
  }
  if (c.stated_latency_s && (bad(*c.stated_latency_s) || *c.stated_latency_s < 0.0)) {
    return bad_field("stated_latency_s", *c.stated_latency_s, ">= 0");
  }
  if (c.stated_latency_sd_s && (bad(*c.stated_latency_sd_s) || *c.stated_latency_sd_s < 0.0)) {
    return bad_field("stated_latency_sd_s", *c.stated_latency_sd_s, ">= 0");
  }
  return OpticalTracker(c);
}

Eigen::Vector3d OpticalTracker::camera_position_opt(std::size_t camera) const {
  assert(camera < 2);
  const double half = 0.5 * config_.baseline_mm;
  return Eigen::Vector3d(camera == 0 ? -half : half, 0.0, 0.0);
}

bool OpticalTracker::in_measurement_volume(const Eigen::Vector3d& p_opt) const {
  const double z = p_opt.z();
  if (!(z >= config_.min_depth_mm && z <= config_.max_depth_mm)) return false;  // also rejects NaN
  return std::abs(p_opt.x()) <= z * std::tan(config_.half_angle_x_rad) &&
         std::abs(p_opt.y()) <= z * std::tan(config_.half_angle_y_rad);
}

bool OpticalTracker::led_visible(const Eigen::Vector3d& p_led_opt, const Eigen::Vector3d& n_led_opt,
                                 double emission_half_angle_rad, std::span<const Occluder> occluders) const {
  if (!in_measurement_volume(p_led_opt)) return false;
  const double cos_half = std::cos(emission_half_angle_rad);
  for (std::size_t camera = 0; camera < 2; ++camera) {
    const Eigen::Vector3d p_cam_opt = camera_position_opt(camera);
    const Eigen::Vector3d to_camera = p_cam_opt - p_led_opt;
    if (n_led_opt.dot(to_camera) < cos_half * to_camera.norm()) return false;  // outside the emission cone
    if (any_blocks(occluders, p_led_opt, p_cam_opt)) return false;
  }
  return true;
}

double OpticalTracker::lateral_sigma_mm(double range_mm) const {
  const double angular = config_.angular_sigma_rad * range_mm;
  return std::hypot(config_.floor_sigma_mm, angular);
}

double OpticalTracker::depth_sigma_mm(double range_mm) const {
  const double triangulation =
      std::numbers::sqrt2 * config_.angular_sigma_rad * range_mm * range_mm / config_.baseline_mm;
  return std::hypot(config_.floor_sigma_mm, triangulation);
}

Timestamps OpticalTracker::timestamps(double t_true_s) const {
  return Timestamps{.device_s = t_true_s + config_.clock_offset_s, .host_s = t_true_s + config_.latency_s};
}

double OpticalTracker::draw_host_delay_s(std::mt19937_64& rng) const {
  if (!(config_.latency_jitter_s > 0.0)) return config_.latency_s;
  return config_.latency_s + std::uniform_real_distribution<double>(0.0, config_.latency_jitter_s)(rng);
}

double OpticalTracker::frame_period_s(std::span<const std::size_t> led_counts_per_tool) const {
  std::size_t total = 0;
  for (const std::size_t count : led_counts_per_tool) total += count;
  return config_.frame_overhead_s + config_.led_slot_s * static_cast<double>(total);
}

double OpticalTracker::tool_update_rate_hz(std::span<const std::size_t> led_counts_per_tool) const {
  const double period = frame_period_s(led_counts_per_tool);
  return period > 0.0 ? 1.0 / period : std::numeric_limits<double>::infinity();
}

OpticalMeasurement OpticalTracker::measure(const OpticalTool& tool, const Pose& T_opt_tool_true, double t_true_s,
                                           std::span<const Occluder> occluders, std::mt19937_64& rng) const {
  OpticalMeasurement out;
  out.sample.device_id = config_.device_id;
  out.sample.sensor_id = tool.id();
  out.sample.source = Source::Optical;
  out.sample.status = TrackingStatus::Missing;
  out.sample.time = timestamps(t_true_s);

  std::array<Eigen::Vector3d, kMaxLedsPerTool> p_seen_in_tool{};
  std::array<Eigen::Vector3d, kMaxLedsPerTool> p_measured_opt{};
  std::normal_distribution<double> unit_normal(0.0, 1.0);
  const Eigen::Matrix3d R_opt_tool = T_opt_tool_true.rotation_matrix();
  const std::span<const Eigen::Vector3d> p_leds = tool.p_leds_in_tool();
  const std::span<const Eigen::Vector3d> n_leds = tool.n_leds_in_tool();
  double fle_sq_sum = 0.0;
  std::size_t seen = 0;
  for (std::size_t i = 0; i < tool.led_count(); ++i) {
    // Where the LED actually is (a bent marker's is off its design position); the fit
    // below uses the design position.
    const Eigen::Vector3d p_led_opt = T_opt_tool_true * tool.p_led_actual_in_tool(i);
    const Eigen::Vector3d n_led_opt = R_opt_tool * n_leds[i];
    if (!led_visible(p_led_opt, n_led_opt, tool.emission_half_angle_rad(), occluders)) continue;
    const double range = p_led_opt.norm();
    const Eigen::Vector3d u_depth = p_led_opt / range;
    const Eigen::Vector3d u_lat1 = u_depth.unitOrthogonal();
    const Eigen::Vector3d u_lat2 = u_depth.cross(u_lat1);
    const double s_lat = lateral_sigma_mm(range);
    const double s_depth = depth_sigma_mm(range);
    const double g_depth = unit_normal(rng);
    const double g_lat1 = unit_normal(rng);
    const double g_lat2 = unit_normal(rng);
    p_measured_opt[seen] = p_led_opt + s_depth * g_depth * u_depth + s_lat * (g_lat1 * u_lat1 + g_lat2 * u_lat2);
    p_seen_in_tool[seen] = p_leds[i];
    fle_sq_sum += 2.0 * s_lat * s_lat + s_depth * s_depth;
    out.visible_leds.set(i);
    ++seen;
  }
  out.visible_count = seen;
  if (seen < kMinVisibleLeds) return out;

  auto fit = registration::register_points(std::span<const Eigen::Vector3d>(p_seen_in_tool.data(), seen),
                                           std::span<const Eigen::Vector3d>(p_measured_opt.data(), seen));
  if (!fit || !fit->usable()) return out;  // collinear visible LEDs: no pose
  const double fle_rms_mm = std::sqrt(fle_sq_sum / static_cast<double>(seen));
  out.sample.pose = fit->T_fixed_moving;
  out.sample.status = TrackingStatus::Ok;
  out.sample.error_mm = fit->predicted_tre_mm(Eigen::Vector3d::Zero(), fle_rms_mm);
  out.sample.device_quality = fit->fre_rms_mm;
  out.fre_rms_mm = fit->fre_rms_mm;
  return out;
}

}  // namespace hybridtrack::sim
