#pragma once
/// A simulated optical tracking system of the paper's kind (Flashpoint 5000 class: active
/// infrared LEDs on the tools, a camera bar, LEDs strobed one after another).
///
/// Frames: `opt` is the camera-bar frame: origin at the bar centre, x along the bar
/// (towards the right camera), z forward along the viewing direction, y = z x x (down).
/// `tool` is a tool's own frame; `T_opt_tool` maps tool points into `opt`.
/// Units: mm, radians, seconds.
///
/// What is modelled: the measurement volume; each LED's emission cone (the line to every
/// camera must lie inside it); line-of-sight blocking by `Occluder`s (for every camera);
/// anisotropic per-LED localisation noise that grows with range; the tool pose fitted to
/// the visible noisy LEDs by `registration::register_points`; sequential LED firing,
/// which sets the update rate; transport latency and a device clock offset.
/// Not modelled: self-occlusion by the tool body, LED mix-ups, reflections, motion of a
/// tool during its firing sequence (one pose per call).

#include <Eigen/Core>
#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <span>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/sim/occluders.hpp"

namespace hybridtrack::sim {

/// Most LEDs one tool may carry (fixed-capacity storage, no heap per measurement).
inline constexpr std::size_t kMaxLedsPerTool = 32;

/// Fewest visible LEDs from which a tool pose is computed.
inline constexpr std::size_t kMinVisibleLeds = 3;

/// A rigid tool carrying LEDs. Holds its invariants: 3..kMaxLedsPerTool LEDs with finite
/// positions, unit emission directions, an emission half-angle in (0, pi/2].
class OpticalTool {
 public:
  /// Builds a tool. `p_leds_in_tool` are LED centres (tool frame, mm); `n_leds_in_tool`
  /// their emission directions (tool frame, any non-zero length: normalised here);
  /// `emission_half_angle_rad` the half-angle of every LED's emission cone;
  /// `p_tip_in_tool` the point the tool reports (tip of a stylus; tool frame, mm).
  /// Fails (InvalidArgument) on mismatched counts, fewer than 3 or more than
  /// kMaxLedsPerTool LEDs, NaN/Inf, a zero direction or a half-angle outside (0, pi/2].
  [[nodiscard]] static Result<OpticalTool> create(std::uint32_t tool_id,
                                                  std::span<const Eigen::Vector3d> p_leds_in_tool,
                                                  std::span<const Eigen::Vector3d> n_leds_in_tool,
                                                  double emission_half_angle_rad, const Eigen::Vector3d& p_tip_in_tool);

  /// Tool handle; reported as `Sample::sensor_id`.
  [[nodiscard]] std::uint32_t id() const { return id_; }
  /// Number of LEDs (3..kMaxLedsPerTool).
  [[nodiscard]] std::size_t led_count() const { return count_; }
  /// LED centres in the tool frame (mm), `led_count()` of them.
  [[nodiscard]] std::span<const Eigen::Vector3d> p_leds_in_tool() const { return {p_led_.data(), count_}; }
  /// Unit LED emission directions in the tool frame, `led_count()` of them.
  [[nodiscard]] std::span<const Eigen::Vector3d> n_leds_in_tool() const { return {n_led_.data(), count_}; }
  /// Half-angle of the LED emission cones (rad).
  [[nodiscard]] double emission_half_angle_rad() const { return half_angle_rad_; }
  /// The tool's reported point (stylus tip) in the tool frame (mm).
  [[nodiscard]] const Eigen::Vector3d& p_tip_in_tool() const { return p_tip_; }

  /// The same tool with a bent marker: LED i actually sits at p_leds_in_tool()[i] +
  /// `d_leds_in_tool_mm`[i] (tool frame, mm), while the tracker still fits the design
  /// geometry `p_leds_in_tool()`. One displacement per LED (zero for a straight one). Fails
  /// (InvalidArgument) on a count other than `led_count()` or a NaN/Inf entry, naming it.
  [[nodiscard]] Result<OpticalTool> with_led_displacement(std::span<const Eigen::Vector3d> d_leds_in_tool_mm) const;
  /// How far each LED actually sits from its design position (tool frame, mm),
  /// `led_count()` of them; all zero unless `with_led_displacement` bent the marker.
  [[nodiscard]] std::span<const Eigen::Vector3d> led_displacement_mm() const { return {d_led_.data(), count_}; }
  /// Where LED `i` actually is (design position plus displacement; tool frame, mm).
  [[nodiscard]] Eigen::Vector3d p_led_actual_in_tool(std::size_t i) const { return p_led_[i] + d_led_[i]; }

 private:
  OpticalTool() = default;

  std::uint32_t id_ = 0;
  std::size_t count_ = 0;
  std::array<Eigen::Vector3d, kMaxLedsPerTool> p_led_{};
  std::array<Eigen::Vector3d, kMaxLedsPerTool> n_led_{};
  std::array<Eigen::Vector3d, kMaxLedsPerTool> d_led_{};  ///< actual minus design LED position (mm)
  double half_angle_rad_ = 0.0;
  Eigen::Vector3d p_tip_ = Eigen::Vector3d::Zero();
};

/// A 16-LED pointing stylus like the paper's (paper 2.2). Tool frame: the long axis is x,
/// the LEDs face +z, the tip is at (-120, 0, 0) mm. LEDs on three facets of the handle,
/// x in 0..90 mm: 6 on the top facet (normal +z), 5 on each side facet (normals tilted
/// 35 deg towards +y and -y). Emission half-angle 60 deg. Face it to the bar with tool
/// +z pointing to opt -z.
[[nodiscard]] OpticalTool make_stylus_tool(std::uint32_t tool_id = 0);

/// A 4-LED planar reference frame (dynamic reference body): LEDs at (0,0,0), (70,0,0),
/// (0,55,0), (-35,-45,0) mm facing +z, emission half-angle 65 deg; its reported point
/// is the tool origin.
[[nodiscard]] OpticalTool make_reference_tool(std::uint32_t tool_id = 1);

/// Camera-bar geometry, noise model, timing. Defaults are this simulation's documented
/// assumptions for a Flashpoint 5000 class system, not manufacturer figures. With them
/// the tip of the 16-LED stylus facing the bar with all LEDs seen has an RMS 3-D error of
/// about 0.36 mm at 600 mm depth, 0.65 mm at 1500 mm and 1.3 mm at 2300 mm: the paper's
/// 0.3-1.5 mm. Near the volume's far face (or edges) some LEDs drop out and it grows.
struct OpticalTrackerConfig {
  std::uint32_t device_id = 0;  ///< reported as `Sample::device_id`
  /// Distance between the two cameras, which sit at (-baseline/2, 0, 0) and
  /// (+baseline/2, 0, 0) in opt (mm).
  double baseline_mm = 800.0;
  /// Measurement volume: a frustum with its apex at the bar centre,
  /// min_depth <= z <= max_depth, |x| <= z tan(half_angle_x), |y| <= z tan(half_angle_y).
  double min_depth_mm = 600.0;
  double max_depth_mm = 2400.0;                ///< far end of the volume (mm, along opt z)
  double half_angle_x_rad = deg_to_rad(30.0);  ///< horizontal half-angle of the volume (rad)
  double half_angle_y_rad = deg_to_rad(25.0);  ///< vertical half-angle of the volume (rad)
  /// Angular noise of one camera's bearing to an LED (rad, 1 sigma). Triangulation gives,
  /// at range r from the bar centre: lateral sigma = angular_sigma r, depth sigma (along
  /// the ray from the bar centre) = sqrt(2) angular_sigma r^2 / baseline; each is added
  /// in quadrature to `floor_sigma_mm`.
  double angular_sigma_rad = 9.5e-5;
  double floor_sigma_mm = 0.18;  ///< range-independent LED localisation noise (mm, 1 sigma per axis)
  /// Time of one LED's strobe slot (s). The LEDs of all tools fire one after another, so
  /// a frame takes frame_overhead_s + led_slot_s * (total LED count).
  double led_slot_s = 1e-3;
  double frame_overhead_s = 0.0;  ///< fixed time per frame besides the LED slots (s)
  double latency_s = 0.020;       ///< host receive time minus true measurement time (s, >= 0)
  double clock_offset_s = 0.0;    ///< device clock minus true time (s, any sign)
  /// Random extra delay of each frame's host receive time, uniform in [0, latency_jitter_s)
  /// (s, >= 0; mean latency_jitter_s / 2; see `draw_host_delay_s`).
  double latency_jitter_s = 0.0;
  /// The latency the device's documentation states, which a user would configure (s, >= 0);
  /// unset: latency_s. Never used by the simulation: it is what a user is told, and
  /// `latency_s` is the truth.
  std::optional<double> stated_latency_s;
  /// The stated latency's uncertainty (s, 1 sd, >= 0) as the documentation gives it; unset:
  /// none stated (a user then assumes one). Never used by the simulation either.
  std::optional<double> stated_latency_sd_s;

  /// `stated_latency_s`, or `latency_s` when it is unset (s).
  [[nodiscard]] double stated_latency() const { return stated_latency_s.value_or(latency_s); }
};

/// One simulated measurement of one tool.
struct OpticalMeasurement {
  /// `pose` is the fitted T_opt_tool (mm) when `status` is Ok; when it is Missing the pose
  /// is the identity and `error_mm` is +Inf. `error_mm` is the predicted RMS error of the
  /// tool origin (Fitzpatrick-West-Maurer TRE from the model's LED noise);
  /// `device_quality` is the FRE (mm). source = Optical; device_s = t_true +
  /// clock_offset_s, host_s = t_true + latency_s.
  Sample sample;
  std::bitset<kMaxLedsPerTool> visible_leds;  ///< bit i: LED i of the tool was seen
  std::size_t visible_count = 0;              ///< number of bits set in `visible_leds`
  /// Fiducial registration error of the fit (RMS over the visible LEDs, mm); NaN when
  /// no pose was fitted.
  double fre_rms_mm = std::numeric_limits<double>::quiet_NaN();
};

/// The simulated camera bar. Immutable after construction; `measure` is const and
/// draws all randomness from the caller's generator, so a seeded run is reproducible.
class OpticalTracker {
 public:
  /// Validates `config`: finite values, baseline > 0, 0 < min_depth < max_depth, volume
  /// half-angles in (0, pi/2), noise >= 0, led_slot_s > 0, frame_overhead_s >= 0,
  /// latency_s >= 0, latency_jitter_s >= 0, stated_latency_s and stated_latency_sd_s >= 0 when set. Fails with
  /// InvalidArgument naming the field.
  [[nodiscard]] static Result<OpticalTracker> create(const OpticalTrackerConfig& config = {});

  /// The configuration in use.
  [[nodiscard]] const OpticalTrackerConfig& config() const { return config_; }

  /// Position of camera 0 (left, -x) or 1 (right, +x) in opt (mm). Asserts camera < 2.
  [[nodiscard]] Eigen::Vector3d camera_position_opt(std::size_t camera) const;

  /// True when `p_opt` (opt frame, mm) is inside the measurement volume (boundary included).
  [[nodiscard]] bool in_measurement_volume(const Eigen::Vector3d& p_opt) const;

  /// True when an LED at `p_led_opt` emitting along the unit `n_led_opt` (both opt) with
  /// emission half-angle `emission_half_angle_rad` is seen: it is in the measurement
  /// volume, and for both cameras the direction to the camera lies inside the emission
  /// cone and no occluder (opt frame) blocks the LED-to-camera segment.
  [[nodiscard]] bool led_visible(const Eigen::Vector3d& p_led_opt, const Eigen::Vector3d& n_led_opt,
                                 double emission_half_angle_rad, std::span<const Occluder> occluders) const;

  /// Lateral (perpendicular to the viewing ray) LED noise at `range_mm` from the bar centre
  /// (mm, 1 sigma per lateral axis).
  [[nodiscard]] double lateral_sigma_mm(double range_mm) const;
  /// Depth (along the viewing ray) LED noise at `range_mm` from the bar centre (mm, 1 sigma).
  [[nodiscard]] double depth_sigma_mm(double range_mm) const;

  /// Measures `tool` at its true pose `T_opt_tool_true` at true time `t_true_s` (for a
  /// strobed tool: the middle of its firing sequence), with `occluders` in opt. Sees each
  /// LED where it actually is (`OpticalTool::p_led_actual_in_tool`: a bent marker's LEDs
  /// are off their design positions), adds noise to each visible LED and fits T_opt_tool
  /// to them with the DESIGN geometry, as a real tracker does: a bent marker biases the
  /// pose by an amount that depends on which LEDs are seen. Fewer than kMinVisibleLeds
  /// visible LEDs, or collinear ones, give status Missing (never Ok). The host time is
  /// t_true + latency_s (no jitter: `SimulatedWorld` adds one draw per frame).
  [[nodiscard]] OpticalMeasurement measure(const OpticalTool& tool, const Pose& T_opt_tool_true, double t_true_s,
                                           std::span<const Occluder> occluders, std::mt19937_64& rng) const;

  /// Times stamped on a measurement taken at true time `t_true_s`: device_s = t_true +
  /// clock_offset_s, host_s = t_true + latency_s (s).
  [[nodiscard]] Timestamps timestamps(double t_true_s) const;

  /// The host receive delay of one frame (s): latency_s plus a draw uniform in
  /// [0, latency_jitter_s) from `rng`; exactly latency_s, drawing nothing, without jitter.
  [[nodiscard]] double draw_host_delay_s(std::mt19937_64& rng) const;

  /// Duration of one firing cycle for tools with `led_counts_per_tool` LEDs (s):
  /// frame_overhead_s + led_slot_s * sum of the counts.
  [[nodiscard]] double frame_period_s(std::span<const std::size_t> led_counts_per_tool) const;

  /// Update rate of every tool when tools with `led_counts_per_tool` LEDs are tracked
  /// together (Hz): 1 / frame_period_s. Falls as LEDs or tools are added (the paper's
  /// "low sampling rate" case); +Inf for no LEDs and no overhead.
  [[nodiscard]] double tool_update_rate_hz(std::span<const std::size_t> led_counts_per_tool) const;

 private:
  explicit OpticalTracker(const OpticalTrackerConfig& config) : config_(config) {}

  OpticalTrackerConfig config_;
};

}  // namespace hybridtrack::sim
