#include "hybridtrack/sim/world_family.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <random>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// or-case's timeline and places the family keeps (world frame, mm; s).
constexpr double kNavigationStartS = 62.0;  ///< after the free-hand calibration sweep
const Eigen::Vector3d kWorkspaceCentre(-40.0, 0.0, 110.0);  ///< where the stylus navigates
const Eigen::Vector3d kForearmIn(0.0, -305.0, 650.0);       ///< the forearm blocking the camera's view
const Eigen::Vector3d kInstrumentAway(0.0, 1500.0, 0.0);    ///< the steel instrument out of the room
/// Generator 2's figures (see the header's comment for all of its ranges).
constexpr double kStatedOpticalLatencyS = 0.020;  ///< what the optical tracker's documentation states
constexpr double kStatedOpticalLatencySdS = 0.004;  ///< ... and how sure it is (1 sd)
constexpr double kBumpS = 0.3;                    ///< a bump of the reference takes this long
constexpr double kMinKeyGapS = 0.1;               ///< breathing keys this far from fixed ones at least
constexpr double kPathStepS = 0.02;               ///< the sensors' paths are sampled this often
constexpr double kAnchorUntilS = 120.0;           ///< close steel is placed near the path before this
constexpr std::pair<int, int> kCloseSteelPieces{0, 4};
constexpr std::pair<double, double> kCloseSteelMm{30.0, 200.0};  ///< closest approach to a sensor path
constexpr double kApproachToleranceMm = 1.0;   ///< a close piece's closest approach is its drawn one within this
constexpr double kMinSteelToPathMm = 30.0;     ///< no static steel's surface comes nearer to a sensor's path
constexpr double kMinSteelToEmitterMm = 50.0;  ///< nor to the emitter's centre

/// The streams a world draws from: v1's draws (navigation, occlusions, the instrument, far
/// steel) and, apart, those generator 2 added, so the v1 parts of a world stay what they were.
constexpr std::uint32_t kStreamV1 = 0x6a09e667U;
constexpr std::uint32_t kStreamV2 = 0xbb67ae85U;

/// Draws of one world, in a fixed order from its seed and stream.
class Draw {
 public:
  explicit Draw(std::uint64_t seed, std::uint32_t stream = kStreamV1) {
    std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32), stream};
    rng_.seed(seq);
  }
  double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }
  double normal(double mean, double sd) { return std::normal_distribution<double>(mean, sd)(rng_); }
  bool chance(double p) { return uniform(0.0, 1.0) < p; }
  double log_uniform(double lo, double hi) { return std::exp(uniform(std::log(lo), std::log(hi))); }
  int integer(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng_); }
  std::uint64_t seed() { return rng_(); }
  Eigen::Vector3d direction() {
    const double z = uniform(-1.0, 1.0), phi = uniform(0.0, 2.0 * kPi), r = std::sqrt(1.0 - z * z);
    return {r * std::cos(phi), r * std::sin(phi), z};
  }
  Eigen::Quaterniond rotation() {  // uniform on SO(3)
    const double u1 = uniform(0.0, 1.0), u2 = uniform(0.0, 2.0 * kPi), u3 = uniform(0.0, 2.0 * kPi);
    return Eigen::Quaterniond(std::sqrt(u1) * std::cos(u3), std::sqrt(1.0 - u1) * std::sin(u2),
                              std::sqrt(1.0 - u1) * std::cos(u2), std::sqrt(u1) * std::sin(u3));
  }

 private:
  std::mt19937_64 rng_;
};

Pose at(const Eigen::Vector3d& p, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) {
  return *Pose::from_quaternion(q.normalized(), p);
}

/// The stylus: or-case's approach and calibration sweep, then navigation until `end_s`.
Result<Trajectory> stylus_path(const Trajectory& or_case, double end_s, Draw& draw) {
  const auto& segments = or_case.segments();
  if (segments.size() < 2) return fail(ErrorCode::InvalidArgument, "or-case's stylus path has changed");
  TrajectoryBuilder b(or_case.pose_at(0.0));
  if (auto r = b.move_to(or_case.pose_at(segments[0].t_end_s), segments[0].t_end_s); !r) return std::unexpected(r.error());
  // The sweep as or-case has it (scripts/make-or-case.py): 59 s about the workspace.
  if (auto r = b.smooth_random(59.0, Eigen::Vector3d(90, 90, 70), 20.0 * kPi / 180.0, 3.0, 9.0, 21, 1.0); !r) {
    return std::unexpected(r.error());
  }
  while (b.time_s() < end_s - 1e-9) {
    const double left = end_s - b.time_s();
    const double stretch = std::min(left, draw.uniform(5.0, 40.0));
    const double min_period = draw.uniform(0.5, 2.5);
    const Eigen::Vector3d amplitude(draw.uniform(30, 110), draw.uniform(30, 110), draw.uniform(30, 80));
    const double angle = draw.uniform(10.0, 60.0) * kPi / 180.0;
    if (stretch > 2.0) {
      if (auto r = b.smooth_random(stretch - 1.0, amplitude, angle, min_period, min_period + draw.uniform(0.5, 4.0),
                                   draw.seed(), 1.0);
          !r) {
        return std::unexpected(r.error());
      }
    } else if (auto r = b.hold(stretch); !r) {
      return std::unexpected(r.error());
    }
    if (end_s - b.time_s() > 0.5 && draw.uniform(0.0, 1.0) < 0.5) {
      if (auto r = b.hold(std::min(end_s - b.time_s(), draw.uniform(0.5, 5.0))); !r) return std::unexpected(r.error());
    }
  }
  return b.build();
}

/// The forearm: out of the way until navigation, then occlusions of random lengths.
Result<Trajectory> forearm_path(const Pose& away, double end_s, Draw& draw) {
  TrajectoryBuilder b(away);
  if (auto r = b.hold(kNavigationStartS); !r) return std::unexpected(r.error());
  const Pose in = at(kForearmIn, away.rotation());
  while (true) {
    const double clear = draw.uniform(2.0, 30.0);
    const double kind = draw.uniform(0.0, 1.0);
    const double blocked = kind < 0.70 ? draw.uniform(0.3, 3.0) : kind < 0.95 ? draw.uniform(3.0, 10.0)
                                                                               : draw.uniform(10.0, 25.0);
    const double move = draw.uniform(0.3, 0.6);
    if (b.time_s() + clear + 2.0 * move + blocked > end_s) break;
    if (auto r = b.hold(clear); !r) return std::unexpected(r.error());
    if (auto r = b.move_to(in, move); !r) return std::unexpected(r.error());
    if (auto r = b.hold(blocked); !r) return std::unexpected(r.error());
    if (auto r = b.move_to(away, move); !r) return std::unexpected(r.error());
  }
  if (b.time_s() < end_s) {
    if (auto r = b.hold(end_s - b.time_s()); !r) return std::unexpected(r.error());
  }
  return b.build();
}

/// The steel instrument: brought near the site and taken away again 0-3 times.
Result<Trajectory> instrument_path(double end_s, Draw& draw, std::vector<SceneEvent>& events) {
  const Pose away = at(kInstrumentAway);
  TrajectoryBuilder b(away);
  const int visits = draw.integer(0, 3);
  // The visits' start times, in order, within the navigation.
  std::vector<double> starts;
  starts.reserve(static_cast<std::size_t>(visits));
  for (int k = 0; k < visits; ++k) starts.push_back(draw.uniform(kNavigationStartS + 10.0, end_s - 50.0));
  std::sort(starts.begin(), starts.end());
  for (const double t : starts) {
    if (t <= b.time_s() + 1.0) continue;  // overlaps the visit before
    const double stay = draw.uniform(5.0, 40.0);
    if (t + 4.0 + stay > end_s) break;
    const Pose near = at(kWorkspaceCentre + draw.uniform(60.0, 200.0) * draw.direction(), draw.rotation());
    if (auto r = b.hold(t - b.time_s()); !r) return std::unexpected(r.error());
    if (auto r = b.move_to(near, 2.0); !r) return std::unexpected(r.error());
    if (auto r = b.hold(stay); !r) return std::unexpected(r.error());
    if (auto r = b.move_to(away, 2.0); !r) return std::unexpected(r.error());
    events.push_back({t, "steel instrument brought near the site"});
    events.push_back({t + 2.0 + stay, "steel instrument taken away"});
  }
  if (b.time_s() < end_s) {
    if (auto r = b.hold(end_s - b.time_s()); !r) return std::unexpected(r.error());
  }
  return b.build();
}

/// 0-4 pieces of static steel near the site (see the file comment).
std::vector<DistorterSpec> static_steel(Draw& draw) {
  std::vector<DistorterSpec> out;
  const int pieces = draw.integer(0, 4);
  for (int k = 0; k < pieces; ++k) {
    DistorterSpec d;
    const double mu_r = draw.log_uniform(50.0, 1000.0);
    if (draw.uniform(0.0, 1.0) < 0.6) {
      InducedRod rod;
      rod.length_mm = draw.uniform(80.0, 200.0);
      rod.diameter_mm = draw.uniform(4.0, 15.0);
      rod.mu_r = mu_r;
      rod.segments = 8;
      d.shape = rod;
      d.name = fmt::format("retractor {}", k + 1);
    } else {
      InducedSphere sphere;
      sphere.radius_mm = draw.uniform(8.0, 25.0);
      sphere.mu_r = mu_r;
      d.shape = sphere;
      d.name = fmt::format("clamp {}", k + 1);
    }
    d.T_world_distorter = Trajectory::constant(at(kWorkspaceCentre + draw.uniform(150.0, 300.0) * draw.direction(),
                                                  draw.rotation()));
    out.push_back(std::move(d));
  }
  return out;
}

// ---- generator 2: the devices' imperfections, a bent marker, a moving reference, close steel

/// The devices of a world: or-case's, made imperfect the way real ones are (file comment).
void draw_devices(Scene& scene, Draw& draw) {
  OpticalTrackerConfig& optical = scene.optical;
  optical.stated_latency_s = kStatedOpticalLatencyS;
  optical.stated_latency_sd_s = kStatedOpticalLatencySdS;
  optical.latency_s = kStatedOpticalLatencyS + std::clamp(draw.normal(0.0, kStatedOpticalLatencySdS), -0.010, 0.010);
  optical.latency_jitter_s = draw.uniform(0.0, 0.003);

  EmDeviceSpec& em = scene.em;
  em.latency_s = draw.uniform(0.005, 0.040);
  em.latency_jitter_s = draw.uniform(0.0, 0.005);
  em.position_noise_mm *= draw.uniform(0.7, 1.8);
  // Every value is drawn whether it is used or not, so one choice does not shift the next.
  const bool gaussian = draw.chance(0.3);
  const double dof = draw.log_uniform(3.0, 30.0);
  em.noise_tail_dof = gaussian ? 0.0 : dof;
  const bool bursts = draw.chance(0.4);
  const double rate = draw.uniform(0.2, 2.0), length = draw.uniform(0.2, 2.0), factor = draw.uniform(5.0, 20.0);
  if (bursts) {
    em.burst_rate_per_min = rate;
    em.burst_duration_s = length;
    em.burst_noise_factor = factor;
  }
  for (int k = 0; k < 3; ++k) em.gain_drift_per_hour(k) = draw.uniform(-0.003, 0.003);
}

/// In 30 % of worlds one LED of the stylus sits 0.3-1.5 mm off its design position.
Result<void> bend_stylus_marker(ToolSpec& stylus, Draw& draw) {
  const bool bent = draw.chance(0.3);
  const Eigen::Vector3d d_led = draw.uniform(0.3, 1.5) * draw.direction();
  if (!stylus.optical) return fail(ErrorCode::InvalidArgument, "or-case's stylus has no LEDs");
  const int led = draw.integer(0, static_cast<int>(stylus.optical->led_count()) - 1);
  if (!bent) return {};
  std::vector<Eigen::Vector3d> d_leds(stylus.optical->led_count(), Eigen::Vector3d::Zero());
  d_leds[static_cast<std::size_t>(led)] = d_led;
  auto tool = stylus.optical->with_led_displacement(d_leds);
  if (!tool) return std::unexpected(tool.error());
  stylus.optical = std::move(*tool);
  return {};
}

/// How the patient reference moves besides the table (file comment).
struct ReferenceMotion {
  bool breathing = false;
  double amplitude_mm = 0.0;  ///< half the peak-to-peak excursion
  double frequency_hz = 0.25;
  double phase_rad = 0.0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  ///< world frame, unit
  struct Bump {
    double t_s = 0.0;                                    ///< the shift starts (s)
    Eigen::Vector3d shift_mm = Eigen::Vector3d::Zero();  ///< world frame
  };
  std::vector<Bump> bumps;  ///< in time order, kBumpS apart at least

  /// Offset from the table-borne pose at a key time (world frame, mm). A bump counts once
  /// it is over (keys sit on its start and end).
  [[nodiscard]] Eigen::Vector3d offset_mm(double t_s) const {
    Eigen::Vector3d out = Eigen::Vector3d::Zero();
    if (breathing) out += amplitude_mm * std::sin(2.0 * kPi * frequency_hz * t_s + phase_rad) * direction;
    for (const Bump& b : bumps) {
      if (t_s >= b.t_s + kBumpS - 1e-9) out += b.shift_mm;
    }
    return out;
  }
};

/// The reference's motion; a bump drawn during one of or-case's own moves of the reference
/// (the table tilt) is put off until just after it, so that move stays or-case's exactly.
ReferenceMotion draw_reference_motion(const Trajectory& table_borne, double end_s, Draw& draw,
                                      std::vector<SceneEvent>& events) {
  ReferenceMotion m;
  m.breathing = draw.chance(0.5);
  m.amplitude_mm = draw.uniform(0.5, 3.0);
  m.frequency_hz = draw.uniform(0.15, 0.35);
  m.phase_rad = draw.uniform(0.0, 2.0 * kPi);
  // Mostly vertical (the chest rises and falls): within 30 deg of world z.
  const double tilt = std::acos(draw.uniform(std::cos(30.0 * kPi / 180.0), 1.0)),
               azimuth = draw.uniform(0.0, 2.0 * kPi);
  m.direction = Eigen::Vector3d(std::sin(tilt) * std::cos(azimuth), std::sin(tilt) * std::sin(azimuth), std::cos(tilt));
  const int bumps = draw.integer(0, 2);
  for (int k = 0; k < bumps; ++k) {
    ReferenceMotion::Bump b;
    b.t_s = draw.uniform(kNavigationStartS + 5.0, end_s - 10.0);
    b.shift_mm = draw.uniform(2.0, 15.0) * draw.direction();
    for (const TrajectorySegment& s : table_borne.segments()) {
      const bool moves = !std::holds_alternative<Pose>(s.motion);
      if (moves && b.t_s > s.t_begin_s - kBumpS - kMinKeyGapS && b.t_s < s.t_end_s + kMinKeyGapS) {
        b.t_s = s.t_end_s + kMinKeyGapS;
      }
    }
    m.bumps.push_back(b);
  }
  std::sort(m.bumps.begin(), m.bumps.end(), [](const auto& a, const auto& b) { return a.t_s < b.t_s; });
  // Two bumps within one bump's time of each other are one.
  for (std::size_t k = 1; k < m.bumps.size(); ++k) {
    if (m.bumps[k].t_s < m.bumps[k - 1].t_s + 2.0 * kBumpS) {
      m.bumps[k - 1].shift_mm += m.bumps[k].shift_mm;
      m.bumps.erase(m.bumps.begin() + static_cast<std::ptrdiff_t>(k));
      --k;
    }
  }
  for (const auto& b : m.bumps) {
    events.push_back({b.t_s, fmt::format("reference tool bumped by {:.1f} mm", b.shift_mm.norm())});
  }
  return m;
}

/// The reference's path: or-case's (it holds, then tilts with the table) plus `motion`,
/// through keyframes at the breathing's turning points (where a smoothstep move, still at
/// both ends, follows a sine closely), at each bump's start and end and at the ends of
/// or-case's own moves (between which it is or-case's move exactly, plus the offset).
Result<Trajectory> reference_path(const Trajectory& table_borne, double end_s, const ReferenceMotion& motion) {
  if (!motion.breathing && motion.bumps.empty()) return table_borne;
  // Intervals no breathing key may fall in: or-case's moves and the bumps.
  std::vector<std::pair<double, double>> fixed;
  for (const TrajectorySegment& s : table_borne.segments()) {
    if (!std::holds_alternative<Pose>(s.motion)) fixed.emplace_back(s.t_begin_s, s.t_end_s);
  }
  for (const auto& b : motion.bumps) fixed.emplace_back(b.t_s, b.t_s + kBumpS);
  std::vector<double> keys;
  for (const auto& [a, b] : fixed) {
    if (a > 0.0 && a < end_s) keys.push_back(a);
    if (b > 0.0 && b < end_s) keys.push_back(b);
  }
  if (motion.breathing) {
    // sin(2 pi f t + phase) = +-1 at t = (pi/2 + k pi - phase) / (2 pi f).
    const double omega = 2.0 * kPi * motion.frequency_hz;
    for (int k = -1;; ++k) {
      const double t = (0.5 * kPi + k * kPi - motion.phase_rad) / omega;
      if (t >= end_s) break;
      if (t <= 0.0) continue;
      const bool inside = std::any_of(fixed.begin(), fixed.end(), [&](const auto& f) {
        return t > f.first - kMinKeyGapS && t < f.second + kMinKeyGapS;
      });
      if (!inside) keys.push_back(t);
    }
  }
  keys.push_back(end_s);
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end(), [](double a, double b) { return b - a < 1e-6; }), keys.end());
  const auto pose_at_key = [&](double t) {
    const Pose base = table_borne.pose_at(t);
    return *Pose::from_quaternion(base.rotation(), base.translation() + motion.offset_mm(t));
  };
  TrajectoryBuilder b(pose_at_key(0.0));
  for (const double t : keys) {
    const Pose next = pose_at_key(t);
    // Still between the keys (no breathing, no bump, the table level): a hold, so the tool
    // is seen to lie still (the free-hand pairs skip it) as on or-case's own path.
    const bool still = translation_distance_mm(next, b.pose()) == 0.0 && rotation_distance_rad(next, b.pose()) == 0.0;
    if (auto r = still ? b.hold(t - b.time_s()) : b.move_to(next, t - b.time_s()); !r)
      return std::unexpected(r.error());
  }
  return b.build();
}

/// Points of the EM sensors' paths over [0, end_s], world frame (mm), every kPathStepS: of
/// every tool's sensors, or of the tool named `only`'s.
std::vector<Eigen::Vector3d> sensor_path_points(const Scene& scene, double end_s, std::string_view only = {}) {
  std::vector<Eigen::Vector3d> out;
  for (int i = 0;; ++i) {
    const double t = i * kPathStepS;
    if (t > end_s) break;
    for (const ToolSpec& tool : scene.tools) {
      if (tool.em_sensors.empty() || (!only.empty() && tool.name != only)) continue;
      const Pose T_world_tool = tool.T_world_tool.pose_at(t);
      for (const EmSensorSpec& s : tool.em_sensors) out.push_back(T_world_tool * s.T_tool_sensor.translation());
    }
  }
  return out;
}

}  // namespace

double steel_surface_distance_mm(const DistorterSpec& steel, const Eigen::Vector3d& p_world) {
  const Pose T_world_steel = steel.T_world_distorter.pose_at(0.0);
  if (const auto* sphere = std::get_if<InducedSphere>(&steel.shape)) {
    return (p_world - T_world_steel * sphere->center_mm).norm() - sphere->radius_mm;
  }
  const auto& rod = std::get<InducedRod>(steel.shape);
  const Eigen::Vector3d c = T_world_steel * rod.center_mm;
  const Eigen::Vector3d a = (T_world_steel.rotation() * rod.axis).normalized();
  const double s = std::clamp((p_world - c).dot(a), -0.5 * rod.length_mm, 0.5 * rod.length_mm);
  return (p_world - (c + s * a)).norm() - 0.5 * rod.diameter_mm;
}

namespace {

/// Closest approach of `steel` to any of `path` (mm; +inf for no points).
double closest_approach_mm(const DistorterSpec& steel, const std::vector<Eigen::Vector3d>& path) {
  double out = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& p : path) out = std::min(out, steel_surface_distance_mm(steel, p));
  return out;
}

/// Moves the static piece `steel` (as few mm as it takes, by what it lacks each step) until
/// its surface is kMinSteelToPathMm from every point of `path` and kMinSteelToEmitterMm from
/// the emitter at `p_emitter_world`: away from the emitter when it is too near that, else
/// away from the nearest point of the path. False when 50 steps do not clear it.
bool keep_clear(DistorterSpec& steel, const std::vector<Eigen::Vector3d>& path,
                const Eigen::Vector3d& p_emitter_world) {
  for (int step = 0; step < 50; ++step) {
    const Pose T_world_steel = steel.T_world_distorter.pose_at(0.0);
    const double to_emitter = steel_surface_distance_mm(steel, p_emitter_world);
    Eigen::Vector3d from = p_emitter_world;
    double lacking = kMinSteelToEmitterMm - to_emitter;
    if (lacking <= 0.0) {
      double nearest = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector3d& p : path) {
        const double d = steel_surface_distance_mm(steel, p);
        if (d < nearest) {
          nearest = d;
          from = p;
        }
      }
      lacking = kMinSteelToPathMm - nearest;
    }
    if (lacking <= 0.0) return true;
    Eigen::Vector3d away = T_world_steel.translation() - from;
    away = away.norm() > 1e-9 ? Eigen::Vector3d(away.normalized()) : Eigen::Vector3d::UnitZ();
    steel.T_world_distorter =
        Trajectory::constant(at(T_world_steel.translation() + (lacking + 0.5) * away, T_world_steel.rotation()));
  }
  return false;
}

/// Static steel close to the sensors' paths (file comment): a few pieces, each placed from a
/// point of the stylus sensors' path and pushed out until its closest approach to every
/// sensor's path is the drawn one (within kApproachToleranceMm; up to 20 tries of a new
/// point and direction, else the piece is left out).
std::vector<DistorterSpec> close_steel(const Scene& scene, const std::vector<Eigen::Vector3d>& path, double end_s,
                                       Draw& draw) {
  std::vector<DistorterSpec> out;
  const Eigen::Vector3d p_emitter_world = scene.T_world_em.pose_at(0.0).translation();
  // Anchors: the stylus' sensors during the calibration sweep and the first navigation.
  const std::vector<Eigen::Vector3d> anchors = sensor_path_points(scene, std::min(end_s, kAnchorUntilS), "Stylus");
  const int pieces = draw.integer(kCloseSteelPieces.first, kCloseSteelPieces.second);
  for (int k = 0; k < pieces; ++k) {
    const double mu_r = draw.log_uniform(50.0, 1000.0);
    const bool rod_piece = draw.chance(0.6);
    InducedRod rod;
    rod.length_mm = draw.uniform(60.0, 200.0);
    rod.diameter_mm = draw.uniform(3.0, 12.0);
    rod.mu_r = mu_r;
    rod.segments = 12;
    InducedSphere sphere;
    sphere.radius_mm = draw.uniform(5.0, 20.0);
    sphere.mu_r = mu_r;
    DistorterSpec d;
    d.shape =
        rod_piece ? std::variant<InducedSphere, InducedRod>(rod) : std::variant<InducedSphere, InducedRod>(sphere);
    d.name = fmt::format("close {} {}", rod_piece ? "retractor" : "clamp", k + 1);
    const double target_mm = draw.log_uniform(kCloseSteelMm.first, kCloseSteelMm.second);
    for (int attempt = 0; attempt < 20; ++attempt) {
      const Eigen::Vector3d& anchor =
          anchors[static_cast<std::size_t>(draw.integer(0, static_cast<int>(anchors.size()) - 1))];
      const Eigen::Quaterniond rotation = draw.rotation();
      const Eigen::Vector3d u = draw.direction();
      // The centre target_mm plus the piece's radius from the anchor, along u for a sphere
      // and along u's part across the axis for a rod (whose nearest point is then its middle).
      Eigen::Vector3d across = u;
      if (rod_piece) {
        const Eigen::Vector3d axis = rotation * Eigen::Vector3d::UnitX();
        across = u - u.dot(axis) * axis;
        across = across.norm() > 1e-6 ? Eigen::Vector3d(across.normalized()) : axis.unitOrthogonal();
      }
      // Moving the piece out along `across` by x moves it at most x away from any point, so
      // pushing it out by what its closest approach lacks converges from below.
      double offset = target_mm + (rod_piece ? 0.5 * rod.diameter_mm : sphere.radius_mm);
      double approach = 0.0;
      for (int step = 0; step < 12; ++step) {
        d.T_world_distorter = Trajectory::constant(at(anchor + offset * across, rotation));
        approach = closest_approach_mm(d, path);
        if (approach > target_mm - kApproachToleranceMm) break;
        offset += target_mm - approach;
      }
      if (std::abs(approach - target_mm) <= kApproachToleranceMm &&
          steel_surface_distance_mm(d, p_emitter_world) >= kMinSteelToEmitterMm) {
        out.push_back(d);
        break;
      }
    }
  }
  return out;
}

}  // namespace

std::optional<WorldSplit> world_split(std::uint64_t world_seed) {
  if (world_seed >= kTrainWorldFirst && world_seed <= kTrainWorldLast) return WorldSplit::Train;
  if (world_seed >= kTestWorldFirst && world_seed <= kTestWorldLast) return WorldSplit::Test;
  return std::nullopt;
}

std::string_view to_string(WorldSplit split) { return split == WorldSplit::Train ? "train" : "test"; }

Result<std::optional<std::uint64_t>> parse_world_name(std::string_view name) {
  constexpr std::string_view kPrefix = "world:";
  if (!name.starts_with(kPrefix)) return std::optional<std::uint64_t>{};
  const std::string_view digits = name.substr(kPrefix.size());
  std::uint64_t seed = 0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), seed);
  if (digits.empty() || ec != std::errc() || end != digits.data() + digits.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("scenario '{}': a world is 'world:N' with N a seed ({}-{} train, {}-{} test)", name,
                            kTrainWorldFirst, kTrainWorldLast, kTestWorldFirst, kTestWorldLast));
  }
  return std::optional<std::uint64_t>{seed};
}

Result<Scene> generate_world(std::uint64_t world_seed, double duration_s) {
  const std::optional<WorldSplit> split = world_split(world_seed);
  if (!split) {
    return fail(ErrorCode::InvalidArgument, fmt::format("world seed {}: outside the train ({}-{}) and test ({}-{}) ranges",
                                                        world_seed, kTrainWorldFirst, kTrainWorldLast, kTestWorldFirst,
                                                        kTestWorldLast));
  }
  if (!(duration_s >= 120.0) || !std::isfinite(duration_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("world {}: duration {} s: at least 120 s (the calibration sweep ends at 62 s)", world_seed,
                            duration_s));
  }
  auto base = load_scenario("or-case");
  if (!base) return std::unexpected(base.error());
  Scene scene = std::move(*base);
  scene.name = fmt::format("world:{}", world_seed);
  scene.seed = world_seed;
  scene.duration_s = duration_s;
  scene.calibration_until_s = kNavigationStartS;  // the free-hand sweep: the user's calibration
  Draw draw(world_seed);

  const auto find_tool = [&](std::string_view name) {
    return std::find_if(scene.tools.begin(), scene.tools.end(), [&](const ToolSpec& t) { return t.name == name; });
  };
  const auto stylus = find_tool("Stylus");
  const auto forearm = std::find_if(scene.occluders.begin(), scene.occluders.end(),
                                    [](const OccluderSpec& o) { return o.name == "forearm"; });
  const auto instrument = std::find_if(scene.distorters.begin(), scene.distorters.end(),
                                       [](const DistorterSpec& d) { return d.name == "steel rod"; });
  if (stylus == scene.tools.end() || forearm == scene.occluders.end() || instrument == scene.distorters.end()) {
    return fail(ErrorCode::InvalidArgument, "or-case no longer has the Stylus, the forearm and the steel rod");
  }
  auto path = stylus_path(stylus->T_world_tool, duration_s, draw);
  if (!path) return std::unexpected(path.error());
  stylus->T_world_tool = std::move(*path);
  auto arm = forearm_path(forearm->T_world_occluder.pose_at(0.0), duration_s, draw);
  if (!arm) return std::unexpected(arm.error());
  forearm->T_world_occluder = std::move(*arm);
  scene.events.erase(std::remove_if(scene.events.begin(), scene.events.end(),
                                    [](const SceneEvent& e) { return e.what.find("instrument") != std::string::npos; }),
                     scene.events.end());
  std::vector<SceneEvent> events;
  auto visits = instrument_path(duration_s, draw, events);
  if (!visits) return std::unexpected(visits.error());
  instrument->T_world_distorter = std::move(*visits);
  for (DistorterSpec& d : static_steel(draw)) scene.distorters.push_back(std::move(d));

  // Generator 2, from a stream of its own.
  Draw draw2(world_seed, kStreamV2);
  draw_devices(scene, draw2);
  if (auto r = bend_stylus_marker(*stylus, draw2); !r) return std::unexpected(r.error());
  const auto reference = find_tool("Reference");
  if (reference == scene.tools.end()) return fail(ErrorCode::InvalidArgument, "or-case no longer has the Reference");
  const ReferenceMotion motion = draw_reference_motion(reference->T_world_tool, duration_s, draw2, events);
  auto moving =
      reference_path(reference->T_world_tool, std::max(duration_s, reference->T_world_tool.end_time_s()), motion);
  if (!moving) return std::unexpected(moving.error());
  reference->T_world_tool = std::move(*moving);
  // Nobody moves the reference to calibrate: its breathing would pile the free-hand pairs
  // onto one spot (as or-case's still reference gives none).
  reference->freehand_pairs = false;
  // Generator 1's far steel could sit on the emitter (world 25: 5 mm from it, every reading
  // Invalid) or cross a sensor's path (11 mm): such a piece is moved out until it clears.
  const std::vector<Eigen::Vector3d> path_points = sensor_path_points(scene, duration_s);
  const Eigen::Vector3d p_emitter_world = scene.T_world_em.pose_at(0.0).translation();
  for (DistorterSpec& d : scene.distorters) {
    if (!d.name.starts_with("retractor") && !d.name.starts_with("clamp")) continue;
    if (!keep_clear(d, path_points, p_emitter_world)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("world {}: {} cannot be moved clear of the sensors' paths", world_seed, d.name));
    }
  }
  for (DistorterSpec& d : close_steel(scene, path_points, duration_s, draw2)) scene.distorters.push_back(std::move(d));

  scene.events.insert(scene.events.end(), events.begin(), events.end());
  std::sort(scene.events.begin(), scene.events.end(), [](const SceneEvent& a, const SceneEvent& b) { return a.t_s < b.t_s; });
  std::erase_if(scene.events, [&](const SceneEvent& e) { return e.t_s > duration_s; });
  return scene;
}

}  // namespace hybridtrack::sim
