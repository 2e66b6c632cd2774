#include "hybridtrack/sim/world_family.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <random>

#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// or-case's timeline and places the family keeps (world frame, mm; s).
constexpr double kNavigationStartS = 62.0;  ///< after the free-hand calibration sweep
const Eigen::Vector3d kWorkspaceCentre(-40.0, 0.0, 110.0);  ///< where the stylus navigates
const Eigen::Vector3d kForearmIn(0.0, -305.0, 650.0);       ///< the forearm blocking the camera's view
const Eigen::Vector3d kInstrumentAway(0.0, 1500.0, 0.0);    ///< the steel instrument out of the room

/// Draws of one world, in a fixed order from its seed.
class Draw {
 public:
  explicit Draw(std::uint64_t seed) {
    std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32), 0x6a09e667U};
    rng_.seed(seq);
  }
  double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }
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
  scene.events.insert(scene.events.end(), events.begin(), events.end());
  std::sort(scene.events.begin(), scene.events.end(), [](const SceneEvent& a, const SceneEvent& b) { return a.t_s < b.t_s; });
  std::erase_if(scene.events, [&](const SceneEvent& e) { return e.t_s > duration_s; });
  return scene;
}

}  // namespace hybridtrack::sim
