#include "hybridtrack/sim/scene_file.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <tuple>
#include <variant>

#ifndef HYBRIDTRACK_SOURCE_DIR
#error "HYBRIDTRACK_SOURCE_DIR must name the source tree (for docs/scene-format.md)"
#endif

namespace hybridtrack::sim {
namespace {

// The complete example of docs/scene-format.md (its first ```toml block). The doc's own copy
// is parsed and checked the same way by `DocExample.ParsesToTheDocumentedScene`.
constexpr std::string_view kExample = R"toml(
# The paper's operating room (Birkfellner et al. 1998), simulated.
# World frame: origin at the centre of the table top, x along the table, z up.
name = "paper-or"
seed = 42
duration_s = 320.0

[optical]
# The camera bar 1.5 m above the table, looking straight down: opt z = world -z,
# opt x = world x, so opt y = world -y (a half turn about x).
pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }
device_id = 0
baseline_mm = 800
min_depth_mm = 600
max_depth_mm = 2400
half_angle_x_deg = 30
half_angle_y_deg = 25
angular_sigma_deg = 0.005443
floor_sigma_mm = 0.18
led_slot_s = 0.001
frame_overhead_s = 0.0
latency_s = 0.020
clock_offset_s = 0.0

[em]
# Emitter 150 mm under the table top, z down (Flock of Birds convention): a half turn
# about x. Sensors above the table are then on the emitter's -z side: "upper".
pose = { position_mm = [0, 0, -150], rotation_deg = [180, 0, 0] }
device_id = 1
rate_hz = 144
coil_gain_error = [0.004, -0.003, 0.002]
coil_tilt_deg = [0.2, -0.1, 0.15]
position_noise_mm = 0.5
noise_range_mm = 305
hemisphere = "upper"
earth_field_world = [0.0, 0.02, -0.035]
max_range_mm = 760
latency_s = 0.010
clock_offset_s = 0.0

# The table tilts by 10 degrees about the emitter's own x axis at t = 290 s, which
# invalidates the registration (the paper's "tilting the table" problem).
[[em.trajectory]]
type = "hold"
duration_s = 290
[[em.trajectory]]
type = "move"
to = { position_mm = [0, 0, 0], rotation_deg = [10, 0, 0], frame = "em" }
duration_s = 5
[[em.trajectory]]
type = "hold"
duration_s = 10

# The paper's pointing stylus: 16 LEDs and one EM sensor near the tip.
[[tools]]
name = "Stylus"
leds = "stylus16"
tip_mm = [-120, 0, 0]
start = { position_mm = [0, 0, 200] }   # LEDs (+z) facing up to the camera bar

[[tools.em_sensor]]
name = "stylus.s1"
pose = { position_mm = [-100, 0, 0] }

[[tools.trajectory]]
type = "hold"
duration_s = 2
# The calibration run: 5 x 5 x 5 nodes, 50 mm apart, "in magnetic tracker space". The
# grid axes are the emitter's (z down), so its first node is the top corner and the
# grid goes down towards the table; the extra half turn about x keeps the stylus LEDs
# facing up.
[[tools.trajectory]]
type = "grid"
origin = { position_mm = [-100, -100, -400], frame = "em" }
counts = [5, 5, 5]
spacing_mm = 50
tool_rotation_deg = [180, 0, 0]
move_s = 1.0
dwell_s = 1.0
# Free-hand use after the calibration.
[[tools.trajectory]]
type = "smooth_random"
duration_s = 30
amplitude_mm = [60, 60, 30]
amplitude_deg = 15
min_period_s = 2
max_period_s = 8
seed = 3
return_s = 1.0

# The distortion-detection plate: a 4-LED reference frame with two EM sensors 103 mm apart.
[[tools]]
name = "Plate"
id = 1
leds = "reference4"
led_half_angle_deg = 65
start = { position_mm = [0, 150, 150] }

[[tools.em_sensor]]
name = "plate.s1"
pose = { position_mm = [-10, 0, -5] }
[[tools.em_sensor]]
name = "plate.s2"
pose = { position_mm = [93, 0, -5] }

[[tools.trajectory]]
type = "random_poses"
center = { position_mm = [0, 150, 150] }
half_extent_mm = [100, 100, 50]
max_angle_deg = 20
count = 100
move_s = 1.0
dwell_s = 0.5
seed = 7

# A probe with explicit LEDs (tool frame) and a quaternion start pose (30 deg about z).
[[tools]]
name = "Probe"
led_half_angle_deg = 70
tip_mm = [0, 0, -80]
start = { position_mm = [-250, -200, 120], quaternion = [0.965926, 0, 0, 0.258819] }

[[tools.led]]
position_mm = [0, 0, 0]
normal = [0, 0, 1]
[[tools.led]]
position_mm = [40, 0, 0]
normal = [0, 0, 1]
[[tools.led]]
position_mm = [0, 30, 0]
normal = [0, 0, 1]
[[tools.led]]
position_mm = [35, 35, 5]
normal = [0, 0.2, 1]

[[tools.em_sensor]]
name = "probe.s1"
pose = { position_mm = [0, 0, -70], rotation_deg = [0, 0, 90] }

# Static distortion: steel in the table frame under the top (world frame, never moves).
[[distorters]]
name = "table frame"
type = "sphere"
radius_mm = 40
mu_r = 50
start = { position_mm = [300, 200, -250] }

# The paper's steel rod (150 mm x 10 mm), brought up to the plate and taken away again.
[[distorters]]
name = "steel rod"
type = "rod"
length_mm = 150
diameter_mm = 10
mu_r = 100
segments = 8
axis = [1, 0, 0]
start = { position_mm = [450, 150, 150] }

[[distorters.trajectory]]
type = "hold"
duration_s = 255
[[distorters.trajectory]]
type = "move"
to = { position_mm = [180, 150, 150], rotation_deg = [0, 0, 30] }
duration_s = 5
[[distorters.trajectory]]
type = "hold"
duration_s = 10
[[distorters.trajectory]]
type = "move"
to = { position_mm = [450, 150, 150] }
duration_s = 5

# The surgeon's forearm, 1200 mm in front of the camera bar, sweeping through the line of
# sight after the calibration run.
[[occluders]]
name = "forearm"
type = "capsule"
a_mm = [-150, 0, 0]
b_mm = [150, 0, 0]
radius_mm = 40
start = { position_mm = [0, -600, 1200], frame = "opt" }

[[occluders.trajectory]]
type = "hold"
duration_s = 300
[[occluders.trajectory]]
type = "move"
to = { position_mm = [0, 0, 1200], frame = "opt" }
duration_s = 3
[[occluders.trajectory]]
type = "hold"
duration_s = 5

# A monitor at the side of the room.
[[occluders]]
name = "monitor"
type = "box"
half_extents_mm = [300, 20, 200]
start = { position_mm = [900, 0, 600], rotation_deg = [0, 0, 90] }

[[events]]
t_s = 2
what = "grid calibration starts"
[[events]]
t_s = 255
what = "rod approaches the plate"
[[events]]
t_s = 290
what = "table tilt"
[[events]]
t_s = 300
what = "forearm blocks the line of sight"
)toml";

std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

/// The first ```toml fenced block of `markdown` (empty when there is none).
std::string first_toml_block(const std::string& markdown) {
  const std::string open = "```toml\n";
  const std::size_t begin = markdown.find(open);
  if (begin == std::string::npos) return {};
  const std::size_t body = begin + open.size();
  const std::size_t end = markdown.find("\n```", body);
  if (end == std::string::npos) return {};
  return markdown.substr(body, end - body + 1);
}

/// 1-based line of the first occurrence of `needle` in `text` (0 when absent).
std::uint32_t line_of(std::string_view text, std::string_view needle) {
  const std::size_t at = text.find(needle);
  if (at == std::string_view::npos) return 0;
  std::uint32_t line = 1;
  for (std::size_t i = 0; i < at; ++i) line += text[i] == '\n' ? 1u : 0u;
  return line;
}

/// `text` with the first occurrence of `from` replaced by `to`; fails the test when absent.
std::string mutate(std::string_view text, std::string_view from, std::string_view to) {
  std::string out(text);
  const std::size_t at = out.find(from);
  EXPECT_NE(at, std::string::npos) << "mutation anchor not found: " << from;
  if (at != std::string::npos) out.replace(at, from.size(), to);
  return out;
}

Pose pose(const Eigen::Vector3d& rotvec_deg, const Eigen::Vector3d& t) {
  return *Pose::from_rotation_vector(rotvec_deg * deg_to_rad(1.0), t);
}

void expect_near(const Eigen::Vector3d& actual, const Eigen::Vector3d& expected, double tol = 1e-9) {
  EXPECT_LT((actual - expected).norm(), tol)
      << "actual " << actual.transpose() << ", expected " << expected.transpose();
}

/// The documented values of the example scene.
void check_example(const Scene& scene) {
  EXPECT_EQ(scene.name, "paper-or");
  EXPECT_EQ(scene.seed, 42u);
  EXPECT_DOUBLE_EQ(scene.duration_s, 320.0);

  // [optical]: the bar 1.5 m above the table, looking down (opt z = world -z).
  expect_near(scene.T_world_opt.translation(), {0, 0, 1500});
  expect_near(scene.T_world_opt.rotation_matrix() * Eigen::Vector3d::UnitZ(), {0, 0, -1});
  EXPECT_DOUBLE_EQ(scene.optical.half_angle_x_rad, deg_to_rad(30.0));
  EXPECT_DOUBLE_EQ(scene.optical.half_angle_y_rad, deg_to_rad(25.0));
  EXPECT_NEAR(scene.optical.angular_sigma_rad, 9.5e-5, 1e-8);
  EXPECT_DOUBLE_EQ(scene.optical.latency_s, 0.020);
  EXPECT_DOUBLE_EQ(scene.optical.baseline_mm, 800.0);

  // [em]: device fields and the table tilt about the emitter's own x axis.
  EXPECT_EQ(scene.em.device_id, 1u);
  EXPECT_EQ(scene.em.hemisphere, Hemisphere::Upper);
  EXPECT_DOUBLE_EQ(scene.em.rate_hz, 144.0);
  expect_near(scene.em.coil_gain_error, {0.004, -0.003, 0.002});
  expect_near(scene.em.coil_tilt_rad, Eigen::Vector3d(0.2, -0.1, 0.15) * deg_to_rad(1.0));
  expect_near(scene.em.earth_field_world, {0.0, 0.02, -0.035});
  EXPECT_DOUBLE_EQ(scene.em.max_range_mm, 760.0);
  const Pose T_world_em0 = scene.T_world_em.pose_at(0.0);
  expect_near(T_world_em0.translation(), {0, 0, -150});
  EXPECT_LT(rotation_distance_deg(T_world_em0, pose({180, 0, 0}, {0, 0, -150})), 1e-9);
  EXPECT_LT(rotation_distance_deg(scene.T_world_em.pose_at(289.0), T_world_em0), 1e-9);
  const Pose tilted = T_world_em0 * pose({10, 0, 0}, {0, 0, 0});
  const Pose T_world_em_end = scene.T_world_em.pose_at(320.0);
  EXPECT_LT(rotation_distance_deg(T_world_em_end, tilted), 1e-9);
  expect_near(T_world_em_end.translation(), tilted.translation());
  EXPECT_DOUBLE_EQ(scene.T_world_em.end_time_s(), 305.0);

  ASSERT_EQ(scene.tools.size(), 3u);
  // The stylus: preset LEDs, one sensor, a 5 x 5 x 5 grid "in magnetic tracker space".
  const ToolSpec& stylus = scene.tools[0];
  EXPECT_EQ(stylus.name, "Stylus");
  ASSERT_TRUE(stylus.optical.has_value());
  EXPECT_EQ(stylus.optical->led_count(), 16u);
  EXPECT_EQ(stylus.optical->id(), 0u);
  expect_near(stylus.p_tip_in_tool, {-120, 0, 0});
  ASSERT_EQ(stylus.em_sensors.size(), 1u);
  EXPECT_EQ(stylus.em_sensors[0].name, "stylus.s1");
  expect_near(stylus.em_sensors[0].T_tool_sensor.translation(), {-100, 0, 0});
  expect_near(stylus.T_world_tool.pose_at(0.0).translation(), {0, 0, 200});
  ASSERT_EQ(stylus.T_world_tool.dwells().size(), 125u);
  std::set<std::tuple<int, int, int>> nodes;
  for (const Dwell& dwell : stylus.T_world_tool.dwells()) {
    const Pose T_world_tool = stylus.T_world_tool.pose_at(0.5 * (dwell.t_begin_s + dwell.t_end_s));
    // The node in the grid's frame (the emitter's initial frame, origin at the first node).
    const Eigen::Vector3d node =
        (T_world_em0.inverse() * T_world_tool).translation() - Eigen::Vector3d(-100, -100, -400);
    const Eigen::Vector3d ijk = node / 50.0;
    const Eigen::Vector3d rounded = ijk.array().round().matrix();
    EXPECT_LT((ijk - rounded).norm(), 1e-9) << "dwell " << dwell.index << " off the lattice: " << node.transpose();
    EXPECT_TRUE(rounded.minCoeff() >= 0.0 && rounded.maxCoeff() <= 4.0) << node.transpose();
    nodes.emplace(static_cast<int>(rounded.x()), static_cast<int>(rounded.y()), static_cast<int>(rounded.z()));
    // tool_rotation_deg undoes the emitter's half turn: the LEDs face up (world rotation = I).
    EXPECT_LT(rotation_distance_deg(T_world_tool, Pose{}), 1e-9);
  }
  EXPECT_EQ(nodes.size(), 125u);
  const Dwell& first = stylus.T_world_tool.dwells().front();
  EXPECT_DOUBLE_EQ(first.t_begin_s, 3.0);  // hold 2 s, move 1 s
  expect_near(stylus.T_world_tool.pose_at(first.t_begin_s + 0.5).translation(), {-100, 100, 250});
  EXPECT_NEAR(stylus.T_world_tool.end_time_s(), 2.0 + 250.0 + 30.0 + 1.0, 1e-9);

  // The plate: reference LEDs and two sensors 103 mm apart, 100 random poses.
  const ToolSpec& plate = scene.tools[1];
  EXPECT_EQ(plate.name, "Plate");
  ASSERT_TRUE(plate.optical.has_value());
  EXPECT_EQ(plate.optical->led_count(), 4u);
  EXPECT_EQ(plate.optical->id(), 1u);
  EXPECT_DOUBLE_EQ(plate.optical->emission_half_angle_rad(), deg_to_rad(65.0));
  ASSERT_EQ(plate.em_sensors.size(), 2u);
  EXPECT_NEAR(translation_distance_mm(plate.em_sensors[0].T_tool_sensor, plate.em_sensors[1].T_tool_sensor), 103.0,
              1e-12);
  EXPECT_EQ(plate.T_world_tool.dwells().size(), 100u);

  // The probe: explicit LEDs, a quaternion start pose (30 deg about z).
  const ToolSpec& probe = scene.tools[2];
  ASSERT_TRUE(probe.optical.has_value());
  EXPECT_EQ(probe.optical->id(), 2u);
  ASSERT_EQ(probe.optical->led_count(), 4u);
  expect_near(probe.optical->p_leds_in_tool()[3], {35, 35, 5});
  expect_near(probe.optical->n_leds_in_tool()[3], Eigen::Vector3d(0, 0.2, 1).normalized());
  EXPECT_DOUBLE_EQ(probe.optical->emission_half_angle_rad(), deg_to_rad(70.0));
  expect_near(probe.p_tip_in_tool, {0, 0, -80});
  expect_near(probe.optical->p_tip_in_tool(), {0, 0, -80});
  const Pose probe_start = probe.T_world_tool.pose_at(0.0);
  expect_near(probe_start.translation(), {-250, -200, 120});
  EXPECT_LT(rotation_distance_deg(probe_start, pose({0, 0, 30}, {0, 0, 0})), 1e-4);
  ASSERT_EQ(probe.em_sensors.size(), 1u);
  EXPECT_LT(rotation_distance_deg(probe.em_sensors[0].T_tool_sensor, pose({0, 0, 90}, {0, 0, 0})), 1e-9);
  EXPECT_TRUE(probe.T_world_tool.segments().empty() || probe.T_world_tool.end_time_s() == 0.0);

  // Distorters: a static sphere and the moving rod.
  ASSERT_EQ(scene.distorters.size(), 2u);
  const DistorterSpec& table = scene.distorters[0];
  EXPECT_EQ(table.name, "table frame");
  ASSERT_TRUE(std::holds_alternative<InducedSphere>(table.shape));
  EXPECT_DOUBLE_EQ(std::get<InducedSphere>(table.shape).radius_mm, 40.0);
  EXPECT_DOUBLE_EQ(std::get<InducedSphere>(table.shape).mu_r, 50.0);
  expect_near(std::get<InducedSphere>(table.shape).center_mm, {0, 0, 0});
  expect_near(table.T_world_distorter.pose_at(100.0).translation(), {300, 200, -250});
  const DistorterSpec& rod = scene.distorters[1];
  ASSERT_TRUE(std::holds_alternative<InducedRod>(rod.shape));
  const InducedRod& rod_shape = std::get<InducedRod>(rod.shape);
  EXPECT_DOUBLE_EQ(rod_shape.length_mm, 150.0);
  EXPECT_DOUBLE_EQ(rod_shape.diameter_mm, 10.0);
  EXPECT_DOUBLE_EQ(rod_shape.mu_r, 100.0);
  EXPECT_EQ(rod_shape.segments, 8);
  expect_near(rod_shape.axis, {1, 0, 0});
  expect_near(rod.T_world_distorter.pose_at(250.0).translation(), {450, 150, 150});
  expect_near(rod.T_world_distorter.pose_at(265.0).translation(), {180, 150, 150});
  EXPECT_NEAR(rotation_distance_deg(rod.T_world_distorter.pose_at(265.0), Pose{}), 30.0, 1e-9);
  expect_near(rod.T_world_distorter.pose_at(320.0).translation(), {450, 150, 150});

  // Occluders: the forearm placed in the camera frame, the monitor box.
  ASSERT_EQ(scene.occluders.size(), 2u);
  const OccluderSpec& forearm = scene.occluders[0];
  ASSERT_TRUE(std::holds_alternative<Capsule>(forearm.shape));
  expect_near(std::get<Capsule>(forearm.shape).a, {-150, 0, 0});
  expect_near(std::get<Capsule>(forearm.shape).b, {150, 0, 0});
  EXPECT_DOUBLE_EQ(std::get<Capsule>(forearm.shape).radius_mm, 40.0);
  // opt (0, -600, 1200): opt y = world -y, opt z = world -z, bar at world z = 1500.
  expect_near(forearm.T_world_occluder.pose_at(0.0).translation(), {0, 600, 300});
  expect_near(forearm.T_world_occluder.pose_at(320.0).translation(), {0, 0, 300});
  const OccluderSpec& monitor = scene.occluders[1];
  ASSERT_TRUE(std::holds_alternative<Box>(monitor.shape));
  expect_near(std::get<Box>(monitor.shape).half_extents_mm, {300, 20, 200});
  EXPECT_LT(rotation_distance_deg(std::get<Box>(monitor.shape).T_world_box, Pose{}), 1e-12);
  EXPECT_LT(rotation_distance_deg(monitor.T_world_occluder.pose_at(0.0), pose({0, 0, 90}, {0, 0, 0})), 1e-9);

  // Events, in file order.
  ASSERT_EQ(scene.events.size(), 4u);
  EXPECT_DOUBLE_EQ(scene.events[0].t_s, 2.0);
  EXPECT_EQ(scene.events[0].what, "grid calibration starts");
  EXPECT_DOUBLE_EQ(scene.events[2].t_s, 290.0);
  EXPECT_EQ(scene.events[2].what, "table tilt");
}

TEST(SceneFile, ExampleParsesToTheExpectedScene) {
  const Result<Scene> scene = parse_scene(kExample, "scene.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  check_example(*scene);
}

TEST(DocExample, ParsesToTheDocumentedScene) {
  const std::filesystem::path doc = std::filesystem::path(HYBRIDTRACK_SOURCE_DIR) / "docs" / "scene-format.md";
  const std::string markdown = read_text(doc);
  ASSERT_FALSE(markdown.empty()) << "cannot read " << doc;
  const std::string example = first_toml_block(markdown);
  ASSERT_FALSE(example.empty()) << "no ```toml block in " << doc;
  const Result<Scene> scene = parse_scene(example, "scene-format.md");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  check_example(*scene);
}

TEST(SceneFile, ReadsAFileAndNamesItInErrors) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() / "hybridtrack_scene_file_test.toml";
  {
    std::ofstream out(path, std::ios::binary);
    out << kExample;
  }
  const Result<Scene> scene = read_scene_file(path);
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  EXPECT_EQ(scene->tools.size(), 3u);
  {
    std::ofstream out(path, std::ios::binary);
    out << mutate(kExample, "duration_s = 320.0", "duration_s = 0");
  }
  const Result<Scene> bad = read_scene_file(path);
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().message.rfind(path.string() + ": line ", 0), 0u) << bad.error().message;
  std::filesystem::remove(path);

  const Result<Scene> missing = read_scene_file(path);
  ASSERT_FALSE(missing.has_value());
  EXPECT_EQ(missing.error().code, ErrorCode::Io);
  EXPECT_NE(missing.error().message.find(path.string()), std::string::npos) << missing.error().message;
}

TEST(SceneFile, MinimalSceneUsesTheDefaults) {
  const Result<Scene> scene = parse_scene(R"(
name = "minimal"
seed = 0
duration_s = 1
[optical]
pose = { position_mm = [0, 0, 0] }
[em]
pose = { position_mm = [0, 0, 0] }
)",
                                          "minimal.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  EXPECT_EQ(scene->seed, 0u);
  EXPECT_EQ(scene->em.hemisphere, Hemisphere::Forward);
  EXPECT_DOUBLE_EQ(scene->em.rate_hz, EmDeviceSpec{}.rate_hz);
  EXPECT_DOUBLE_EQ(scene->optical.max_depth_mm, OpticalTrackerConfig{}.max_depth_mm);
  EXPECT_TRUE(scene->tools.empty());
  EXPECT_TRUE(scene->events.empty());
  EXPECT_DOUBLE_EQ(scene->T_world_em.end_time_s(), 0.0);
}

TEST(SceneFile, EmFrameInsideTheEmitterPathIsTheInitialEmitterPose) {
  // A pose with frame = "em" is relative to T_world_em(0), not to the tilted emitter.
  const std::string text = R"(
name = "tilt"
seed = 1
duration_s = 10
[optical]
pose = { position_mm = [0, 0, 2000] }
[em]
pose = { position_mm = [100, 0, 0], rotation_deg = [0, 0, 90] }
[[em.trajectory]]
type = "move"
to = { position_mm = [0, 0, 0], rotation_deg = [20, 0, 0], frame = "em" }
duration_s = 2
[[tools]]
name = "T"
leds = "none"
start = { position_mm = [10, 0, 0], frame = "em" }
[[tools.em_sensor]]
name = "t.s1"
pose = { position_mm = [0, 0, 0] }
[[tools.trajectory]]
type = "hold"
duration_s = 5
)";
  const Result<Scene> scene = parse_scene(text, "tilt.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  // Emitter at (100, 0, 0) turned 90 deg about z: its x axis is world y.
  expect_near(scene->tools[0].T_world_tool.pose_at(0.0).translation(), {100, 10, 0});
  expect_near(scene->tools[0].T_world_tool.pose_at(10.0).translation(), {100, 10, 0});
  EXPECT_FALSE(scene->tools[0].optical.has_value());
  EXPECT_NEAR(rotation_distance_deg(scene->T_world_em.pose_at(10.0), scene->T_world_em.pose_at(0.0)), 20.0, 1e-9);
}

// ---- errors -------------------------------------------------------------------------------

/// Parses `text` and expects a failure of `code` whose message contains `expected`.
void expect_error(std::string_view text, ErrorCode code, const std::string& expected) {
  const Result<Scene> scene = parse_scene(text, "scene.toml");
  ASSERT_FALSE(scene.has_value()) << "parsed, expected: " << expected;
  EXPECT_EQ(scene.error().code, code) << to_string(scene.error().code) << ": " << scene.error().message;
  EXPECT_NE(scene.error().message.find(expected), std::string::npos)
      << "message: " << scene.error().message << "\nexpected to contain: " << expected;
}

/// A mutation of the example: replace `from` by `to`; the error must read
/// "scene.toml: line L: <expected>" where L is the line of `anchor` in the mutated text
/// (`anchor` empty: no line, "scene.toml: <expected>").
struct Mutation {
  const char* label;
  const char* from;
  const char* to;
  const char* anchor;
  const char* expected;
  ErrorCode code;
};

void PrintTo(const Mutation& m, std::ostream* os) {
  *os << m.label;
}

class SceneMutation : public ::testing::TestWithParam<Mutation> {};

TEST_P(SceneMutation, FailsNamingKeyAndLine) {
  const Mutation& m = GetParam();
  const std::string text = mutate(kExample, m.from, m.to);
  const std::string anchor = m.anchor;
  std::string expected;
  if (anchor.empty()) {
    expected = fmt::format("scene.toml: {}", m.expected);
  } else {
    const std::uint32_t line = line_of(text, anchor);
    ASSERT_GT(line, 0u) << "anchor not in the mutated text: " << anchor;
    expected = fmt::format("scene.toml: line {}: {}", line, m.expected);
  }
  const Result<Scene> scene = parse_scene(text, "scene.toml");
  ASSERT_FALSE(scene.has_value()) << "parsed, expected: " << expected;
  EXPECT_EQ(scene.error().code, m.code) << to_string(scene.error().code) << ": " << scene.error().message;
  EXPECT_EQ(scene.error().message.rfind(expected, 0), 0u)
      << "message:  " << scene.error().message << "\nexpected: " << expected << "...";
}

constexpr ErrorCode kParse = ErrorCode::Parse;
constexpr ErrorCode kInvalid = ErrorCode::InvalidArgument;

const Mutation kMutations[] = {
    // -- missing required keys
    {"MissingName", "name = \"paper-or\"\n", "", "", "missing required key 'name'", kParse},
    {"MissingSeed", "seed = 42\n", "", "", "missing required key 'seed'", kParse},
    {"MisspelledSection", "[optical]\n", "[opticals]\n", "[opticals]", "opticals: unknown key", kParse},
    {"MissingOpticalPose", "pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }\n", "", "[optical]",
     "optical: missing required key 'pose'", kParse},
    {"MissingToolStart", "start = { position_mm = [0, 0, 200] }", "", "[[tools]]\nname = \"Stylus\"",
     "tools[0]: missing required key 'start'", kParse},
    {"MissingPosition", "pose = { position_mm = [-100, 0, 0] }", "pose = { rotation_deg = [0, 0, 1] }",
     "pose = { rotation_deg = [0, 0, 1] }", "tools[0].em_sensor[0].pose: missing required key 'position_mm'", kParse},
    {"MissingSegmentKey", "spacing_mm = 50\n", "", "[[tools.trajectory]]\ntype = \"grid\"",
     "tools[0].trajectory[1]: missing required key 'spacing_mm'", kParse},
    {"MissingLeds", "leds = \"stylus16\"\n", "", "[[tools]]\nname = \"Stylus\"",
     "tools[0]: missing required key 'leds'", kParse},
    {"MissingRodLength", "length_mm = 150\n", "", "[[distorters]]\nname = \"steel rod\"",
     "distorters[1]: missing required key 'length_mm'", kParse},
    {"MissingEventWhat", "what = \"table tilt\"\n", "", "[[events]]\nt_s = 290",
     "events[2]: missing required key 'what'", kParse},
    // -- misspelled / unknown keys
    {"MisspelledTopLevel", "duration_s = 320.0", "duraton_s = 320.0", "duraton_s", "duraton_s: unknown key", kParse},
    {"MisspelledToolKey", "tip_mm = [-120, 0, 0]", "tip = [-120, 0, 0]",
     "tip = ", "tools[0].tip: unknown key (allowed here: name, id, leds", kParse},
    {"MisspelledPoseKey", "pose = { position_mm = [93, 0, -5] }", "pose = { positon_mm = [93, 0, -5] }", "positon_mm",
     "tools[1].em_sensor[1].pose.positon_mm: unknown key", kParse},
    {"MisspelledEmKey", "rate_hz = 144", "rate = 144", "rate = 144", "em.rate: unknown key", kParse},
    {"MisspelledOpticalKey", "half_angle_x_deg = 30", "half_angle_x_rad = 0.5", "half_angle_x_rad",
     "optical.half_angle_x_rad: unknown key", kParse},
    {"KeyOfAnotherSegmentType", "type = \"hold\"\nduration_s = 290", "type = \"hold\"\nduration_s = 290\ndwell_s = 1",
     "dwell_s = 1", "em.trajectory[0].dwell_s: unknown key", kParse},
    {"SphereKeyOnRod", "segments = 8", "segments = 8\nradius_mm = 5", "radius_mm = 5",
     "distorters[1].radius_mm: unknown key", kParse},
    // -- wrong types
    {"StringForNumber", "duration_s = 320.0", "duration_s = \"320\"", "duration_s",
     "duration_s: expected a number, got string \"320\"", kParse},
    {"FloatForInteger", "seed = 42", "seed = 4.5", "seed = 4.5",
     "seed: expected an integer, got floating-point number 4.5", kParse},
    {"TwoNumbersForThree", "pose = { position_mm = [93, 0, -5] }", "pose = { position_mm = [93, 0] }",
     "pose = { position_mm = [93, 0] }", "tools[1].em_sensor[1].pose.position_mm: expected 3 numbers, got 2", kParse},
    {"StringInVector", "tip_mm = [-120, 0, 0]", "tip_mm = [-120, \"0\", 0]", "tip_mm",
     "tools[0].tip_mm[1]: expected a number, got string \"0\"", kParse},
    {"PoseAsArray", "start = { position_mm = [0, 0, 200] }", "start = [0, 0, 200]", "start = [0, 0, 200]",
     "tools[0].start: expected a table, got array [0, 0, 200]", kParse},
    {"QuaternionOfThree", "quaternion = [0.965926, 0, 0, 0.258819]", "quaternion = [0.965926, 0, 0.258819]",
     "quaternion = [0.965926, 0, 0.258819]", "tools[2].start.quaternion: expected 4 numbers, got 3", kParse},
    {"CountsAsFloats", "counts = [5, 5, 5]", "counts = [5, 5.0, 5]", "counts",
     "tools[0].trajectory[1].counts[1]: expected an integer, got floating-point number 5.0", kParse},
    {"NameAsNumber", "name = \"Plate\"", "name = 7", "name = 7", "tools[1].name: expected a string, got integer 7",
     kParse},
    // -- unknown enum strings
    {"UnknownHemisphere", "hemisphere = \"upper\"", "hemisphere = \"up\"", "hemisphere",
     "em.hemisphere: expected \"forward\", \"aft\", \"upper\", \"lower\", \"left\" or \"right\", got string \"up\"",
     kParse},
    {"UnknownLeds", "leds = \"stylus16\"", "leds = \"stylus17\"", "stylus17", "tools[0].leds: expected \"stylus16\"",
     kParse},
    {"UnknownDistorterType", "type = \"sphere\"", "type = \"cube\"", "cube",
     "distorters[0].type: expected \"sphere\" or \"rod\", got string \"cube\"", kParse},
    {"UnknownOccluderType", "type = \"box\"", "type = \"cylinder\"", "cylinder",
     "occluders[1].type: expected \"capsule\" or \"box\"", kParse},
    {"UnknownSegmentType", "type = \"smooth_random\"", "type = \"wander\"", "wander",
     "tools[0].trajectory[2].type: expected \"hold\", \"move\", \"grid\"", kParse},
    {"UnknownFrame", "frame = \"opt\" }\n\n[[occluders.trajectory]]",
     "frame = \"camera\" }\n\n[[occluders.trajectory]]", "frame = \"camera\"",
     "occluders[0].start.frame: expected \"world\", \"em\" or \"opt\", got string \"camera\"", kParse},
    // -- values out of range
    {"NegativeDuration", "duration_s = 320.0", "duration_s = -5", "duration_s", "duration_s: must be > 0, got -5",
     kInvalid},
    {"NaNDuration", "duration_s = 320.0", "duration_s = nan", "duration_s",
     "duration_s: must be a finite number, got nan", kInvalid},
    {"InfinitePosition", "start = { position_mm = [0, 150, 150] }", "start = { position_mm = [0, inf, 150] }",
     "[0, inf, 150]", "tools[1].start.position_mm[1]: must be a finite number, got inf", kInvalid},
    {"NegativeSeed", "seed = 42", "seed = -1", "seed", "seed: must be >= 0, got -1", kInvalid},
    {"ZeroRadius", "radius_mm = 40\nmu_r = 50", "radius_mm = 0\nmu_r = 50", "radius_mm = 0",
     "distorters[0].radius_mm: must be > 0, got 0", kInvalid},
    {"NegativeMu", "mu_r = 100", "mu_r = -3", "mu_r = -3", "distorters[1].mu_r: must be > 0, got -3", kInvalid},
    {"ZeroRodSegments", "segments = 8", "segments = 0", "segments",
     "distorters[1].segments: must be in [1, 10000], got 0", kInvalid},
    {"NonUnitRodAxis", "axis = [1, 0, 0]", "axis = [1, 1, 0]", "axis = [1, 1, 0]",
     "distorters[1].axis: must be a unit vector", kInvalid},
    {"ZeroGridCount", "counts = [5, 5, 5]", "counts = [5, 0, 5]", "counts",
     "tools[0].trajectory[1].counts[1]: must be in [1, 1000000], got 0", kInvalid},
    {"ZeroDwell", "dwell_s = 1.0", "dwell_s = 0", "dwell_s = 0", "tools[0].trajectory[1].dwell_s: must be > 0, got 0",
     kInvalid},
    {"PeriodsReversed", "max_period_s = 8", "max_period_s = 1", "max_period_s",
     "tools[0].trajectory[2].max_period_s: must be >= min_period_s = 2, got 1", kInvalid},
    {"AngleTooLarge", "max_angle_deg = 20", "max_angle_deg = 200", "max_angle_deg",
     "tools[1].trajectory[0].max_angle_deg: must be <= 180, got 200", kInvalid},
    {"HalfAngleTooLarge", "led_half_angle_deg = 65", "led_half_angle_deg = 95", "led_half_angle_deg",
     "tools[1].led_half_angle_deg: must be in (0, 90], got 95", kInvalid},
    {"ZeroLedNormal", "normal = [0, 0.2, 1]", "normal = [0, 0, 0]", "normal = [0, 0, 0]",
     "tools[2].led[3].normal: must be a non-zero direction, got [0, 0, 0]", kInvalid},
    {"NegativeBoxExtent", "half_extents_mm = [300, 20, 200]", "half_extents_mm = [300, -20, 200]", "half_extents_mm",
     "occluders[1].half_extents_mm[1]: must be > 0, got -20", kInvalid},
    {"NonUnitQuaternion", "quaternion = [0.965926, 0, 0, 0.258819]", "quaternion = [0.5, 0, 0, 0.258819]",
     "quaternion = [0.5", "tools[2].start.quaternion: must be a unit quaternion", kInvalid},
    {"EventAfterTheEnd", "t_s = 300", "t_s = 400", "t_s = 400", "events[3].t_s: must be <= duration_s = 320, got 400",
     kInvalid},
    {"TrajectoryPastTheEnd", "duration_s = 320.0", "duration_s = 300.0", "[[em.trajectory]]",
     "em.trajectory: ends at 305 s, after the scene's duration_s = 300 s", kInvalid},
    {"EmRateZero", "rate_hz = 144", "rate_hz = 0", "rate_hz", "em.rate_hz: must be > 0, got 0", kInvalid},
    {"FreehandPairsNotABool", "leds = \"reference4\"", "leds = \"reference4\"\nfreehand_pairs = 1", "freehand_pairs",
     "tools[1].freehand_pairs: expected true or false, got integer 1", kParse},
    // -- the devices' imperfections
    {"NoiseTailDofTwo", "rate_hz = 144", "rate_hz = 144\nnoise_tail_dof = 2", "noise_tail_dof",
     "em.noise_tail_dof: must be 0 (Gaussian) or > 2 (a Student-t with a finite sigma), got 2", kInvalid},
    {"NoiseTailDofNegative", "rate_hz = 144", "rate_hz = 144\nnoise_tail_dof = -4", "noise_tail_dof",
     "em.noise_tail_dof: must be >= 0, got -4", kInvalid},
    {"BurstRateNegative", "rate_hz = 144", "rate_hz = 144\nburst_rate_per_min = -1", "burst_rate_per_min",
     "em.burst_rate_per_min: must be >= 0, got -1", kInvalid},
    {"BurstDurationZero", "rate_hz = 144", "rate_hz = 144\nburst_duration_s = 0", "burst_duration_s",
     "em.burst_duration_s: must be > 0, got 0", kInvalid},
    {"BurstFactorBelowOne", "rate_hz = 144", "rate_hz = 144\nburst_noise_factor = 0.5", "burst_noise_factor",
     "em.burst_noise_factor: must be >= 1, got 0.5", kInvalid},
    {"EmJitterNegative", "rate_hz = 144", "rate_hz = 144\nlatency_jitter_s = -0.001", "latency_jitter_s",
     "em.latency_jitter_s: must be >= 0, got -0.001", kInvalid},
    {"GainDriftTooLarge", "rate_hz = 144", "rate_hz = 144\ngain_drift_per_hour = [0, 0, -12]", "gain_drift_per_hour",
     "em.gain_drift_per_hour: must be small enough that every coil gain 1 + coil_gain_error + drift * t / 3600 s stays "
     "positive up to duration_s = 320 s (coil 2 reaches -0.0646667), got [0, 0, -12]",
     kInvalid},
    {"GainDriftOfTwo", "rate_hz = 144", "rate_hz = 144\ngain_drift_per_hour = [0, 0]", "gain_drift_per_hour",
     "em.gain_drift_per_hour: expected 3 numbers, got 2", kParse},
    {"OpticalJitterNegative", "latency_s = 0.020", "latency_s = 0.020\nlatency_jitter_s = -1", "latency_jitter_s",
     "optical.latency_jitter_s: must be >= 0, got -1", kInvalid},
    {"StatedLatencyNegative", "latency_s = 0.020", "latency_s = 0.020\nstated_latency_s = -0.02", "stated_latency_s",
     "optical.stated_latency_s: must be >= 0, got -0.02", kInvalid},
    {"StatedLatencyOnTheEm", "rate_hz = 144", "rate_hz = 144\nstated_latency_s = 0.01", "stated_latency_s",
     "em.stated_latency_s: unknown key", kParse},
    {"LedDisplacementCount", "leds = \"stylus16\"", "leds = \"stylus16\"\nled_displacement_mm = [[0, 0, 1]]",
     "led_displacement_mm",
     "tools[0].led_displacement_mm: expected one [x, y, z] per LED: the tool has 16 LEDs, got 1 displacements",
     kInvalid},
    {"LedDisplacementNotAnArray", "leds = \"reference4\"", "leds = \"reference4\"\nled_displacement_mm = 1.5",
     "led_displacement_mm", "tools[1].led_displacement_mm: expected an array of [x, y, z] displacements, one per LED",
     kParse},
    {"LedDisplacementInfinite", "leds = \"reference4\"",
     "leds = \"reference4\"\nled_displacement_mm = [[0, 0, 0], [0, inf, 0], [0, 0, 0], [0, 0, 0]]",
     "led_displacement_mm", "tools[1].led_displacement_mm[1][1]: must be a finite number, got inf", kInvalid},
    // -- validators of the physics library
    {"OpticalVolumeInverted", "min_depth_mm = 600", "min_depth_mm = 3000", "[optical]",
     "optical: optical tracker max_depth_mm = 2400 must be > min_depth_mm", kInvalid},
    {"OpticalHalfAngle", "half_angle_x_deg = 30", "half_angle_x_deg = 95", "half_angle_x_deg",
     "optical.half_angle_x_deg: must be in (0, 90), got 95", kInvalid},
    {"TooFewExplicitLeds",
     "[[tools.led]]\nposition_mm = [0, 30, 0]\nnormal = [0, 0, 1]\n[[tools.led]]\nposition_mm = [35, 35, 5]\nnormal = "
     "[0, 0.2, 1]\n",
     "", "[[tools.led]]\nposition_mm = [0, 0, 0]", "tools[2].led: tool 2", kInvalid},
    // -- duplicates
    {"DuplicateToolName", "name = \"Probe\"", "name = \"Plate\"", "name = \"Plate\"\nled_half_angle_deg = 70",
     "tools[2].name: tool name \"Plate\" is used twice", kInvalid},
    {"DuplicateSensorAcrossTools", "name = \"probe.s1\"", "name = \"stylus.s1\"",
     "name = \"stylus.s1\"\npose = { position_mm = [0, 0, -70]",
     "tools[2].em_sensor[0].name: EM sensor name \"stylus.s1\" is used twice", kInvalid},
    {"DuplicateSensorOnOneTool", "name = \"plate.s2\"", "name = \"plate.s1\"",
     "name = \"plate.s1\"\npose = { position_mm = [93",
     "tools[1].em_sensor[1].name: EM sensor name \"plate.s1\" is used twice", kInvalid},
    {"DuplicateDistorterName", "name = \"steel rod\"", "name = \"table frame\"",
     "name = \"table frame\"\ntype = \"rod\"", "distorters[1].name: distorter name \"table frame\" is used twice",
     kInvalid},
    {"DuplicateOccluderName", "name = \"monitor\"", "name = \"forearm\"", "name = \"forearm\"\ntype = \"box\"",
     "occluders[1].name: occluder name \"forearm\" is used twice", kInvalid},
    {"DuplicateToolId", "name = \"Plate\"\nid = 1", "name = \"Plate\"\nid = 0  # as the stylus", "id = 0  # as",
     "tools[1].id: tool id 0 is used twice", kInvalid},
    // -- conflicting or misplaced keys
    {"RotationAndQuaternion", "quaternion = [0.965926, 0, 0, 0.258819]",
     "quaternion = [1, 0, 0, 0], rotation_deg = [0, 0, 1]", "quaternion = [1",
     "tools[2].start: give rotation_deg or quaternion, not both", kParse},
    {"LedsAndLedTables", "name = \"Probe\"\n", "name = \"Probe\"\nleds = \"reference4\"\n",
     "[[tools.led]]\nposition_mm = [0, 0, 0]", "tools[2].led: give either leds", kParse},
    {"FrameOnSensorPose", "pose = { position_mm = [-100, 0, 0] }",
     "pose = { position_mm = [-100, 0, 0], frame = \"em\" }", "[-100, 0, 0], frame = \"em\"",
     "tools[0].em_sensor[0].pose.frame: not allowed here", kParse},
    {"EmFrameForEmitterPose", "pose = { position_mm = [0, 0, -150], rotation_deg = [180, 0, 0] }",
     "pose = { position_mm = [0, 0, -150], frame = \"em\" }", "frame = \"em\" }",
     "em.pose.frame: \"em\" is not available here", kInvalid},
    {"OptFrameForCameraPose", "pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }",
     "pose = { position_mm = [0, 0, 1500], frame = \"opt\" }", "frame = \"opt\" }",
     "optical.pose.frame: \"opt\" is not available here", kInvalid},
    // -- errors of the trajectory builder, with the segment's path and line
    {"GridTooLarge", "counts = [5, 5, 5]", "counts = [1000, 1000, 1000]", "[[tools.trajectory]]\ntype = \"grid\"",
     "tools[0].trajectory[1] (grid): ", kInvalid},
};

INSTANTIATE_TEST_SUITE_P(Mutations, SceneMutation, ::testing::ValuesIn(kMutations),
                         [](const ::testing::TestParamInfo<Mutation>& param) {
                           return std::string(param.param.label);
                         });

TEST(SceneFile, FreehandPairsIsTrueUnlessATableSaysFalse) {
  const Result<Scene> plain = parse_scene(kExample, "example.toml");
  ASSERT_TRUE(plain.has_value()) << plain.error().message;
  for (const ToolSpec& tool : plain->tools) EXPECT_TRUE(tool.freehand_pairs) << tool.name;
  const Result<Scene> scene =
      parse_scene(mutate(kExample, "leds = \"reference4\"", "leds = \"reference4\"\nfreehand_pairs = false"), "x.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  EXPECT_TRUE(scene->tools[0].freehand_pairs);
  EXPECT_FALSE(scene->tools[1].freehand_pairs);
}

// ---- the devices' imperfections ----------------------------------------------------------

TEST(SceneFile, WithoutImperfectionKeysTheDevicesArePerfect) {
  const Result<Scene> scene = parse_scene(kExample, "example.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  EXPECT_EQ(scene->em.noise_tail_dof, 0.0);
  EXPECT_EQ(scene->em.burst_rate_per_min, 0.0);
  EXPECT_EQ(scene->em.latency_jitter_s, 0.0);
  EXPECT_EQ(scene->em.gain_drift_per_hour, Eigen::Vector3d::Zero());
  EXPECT_EQ(scene->optical.latency_jitter_s, 0.0);
  EXPECT_FALSE(scene->optical.stated_latency_s.has_value());
  EXPECT_EQ(scene->optical.stated_latency(), scene->optical.latency_s);
  for (const ToolSpec& tool : scene->tools) {
    if (!tool.optical) continue;
    for (const Eigen::Vector3d& d : tool.optical->led_displacement_mm()) EXPECT_EQ(d, Eigen::Vector3d::Zero());
  }
}

TEST(SceneFile, ImperfectionKeysAreRead) {
  std::string text = mutate(kExample, "rate_hz = 144",
                            "rate_hz = 144\nnoise_tail_dof = 4.5\nburst_rate_per_min = 0.8\nburst_duration_s = 1.2\n"
                            "burst_noise_factor = 12\nlatency_jitter_s = 0.004\n"
                            "gain_drift_per_hour = [0.002, -0.001, 0.0005]");
  text = mutate(text, "latency_s = 0.020", "latency_s = 0.024\nlatency_jitter_s = 0.002\nstated_latency_s = 0.020");
  text = mutate(text, "leds = \"reference4\"",
                "leds = \"reference4\"\nled_displacement_mm = [[0, 0, 0], [0.5, -0.25, 1], [0, 0, 0], [0, 0, 0]]");
  const Result<Scene> scene = parse_scene(text, "imperfect.toml");
  ASSERT_TRUE(scene.has_value()) << scene.error().message;
  EXPECT_EQ(scene->em.noise_tail_dof, 4.5);
  EXPECT_EQ(scene->em.burst_rate_per_min, 0.8);
  EXPECT_EQ(scene->em.burst_duration_s, 1.2);
  EXPECT_EQ(scene->em.burst_noise_factor, 12.0);
  EXPECT_EQ(scene->em.latency_jitter_s, 0.004);
  EXPECT_EQ(scene->em.gain_drift_per_hour, Eigen::Vector3d(0.002, -0.001, 0.0005));
  EXPECT_EQ(scene->optical.latency_s, 0.024);
  EXPECT_EQ(scene->optical.latency_jitter_s, 0.002);
  ASSERT_TRUE(scene->optical.stated_latency_s.has_value());
  EXPECT_EQ(scene->optical.stated_latency(), 0.020);
  const ToolSpec& plate = scene->tools[1];
  ASSERT_TRUE(plate.optical.has_value());
  EXPECT_EQ(plate.optical->led_displacement_mm()[1], Eigen::Vector3d(0.5, -0.25, 1.0));
  EXPECT_EQ(plate.optical->led_displacement_mm()[0], Eigen::Vector3d::Zero());
  // The fitted geometry stays the design one; only where the LED is changes.
  EXPECT_EQ(plate.optical->p_leds_in_tool()[1], make_reference_tool().p_leds_in_tool()[1]);
  EXPECT_EQ(plate.optical->p_led_actual_in_tool(1), Eigen::Vector3d(70.5, -0.25, 1.0));
}

TEST(SceneFileErrors, LedDisplacementOfAToolWithoutLedsIsRefused) {
  const std::string text =
      mutate(mutate(kExample, "leds = \"reference4\"", "leds = \"none\"\nled_displacement_mm = []"),
             "led_half_angle_deg = 65\n", "");
  expect_error(text, ErrorCode::InvalidArgument,
               "tools[1].led_displacement_mm: has no meaning for a tool without LEDs");
}

TEST(SceneFileErrors, UntrackableToolSaysWhy) {
  const std::string text =
      mutate(mutate(kExample, "leds = \"reference4\"", "leds = \"none\""), "led_half_angle_deg = 65\n", "");
  // The plate keeps its two sensors, so it stays trackable; remove them too.
  const std::string no_sensors =
      mutate(mutate(text, "[[tools.em_sensor]]\nname = \"plate.s1\"\npose = { position_mm = [-10, 0, -5] }\n", ""),
             "[[tools.em_sensor]]\nname = \"plate.s2\"\npose = { position_mm = [93, 0, -5] }\n", "");
  expect_error(no_sensors, ErrorCode::InvalidArgument,
               fmt::format("line {}: tools[1]: tool \"Plate\" has no LEDs and no [[tools.em_sensor]]",
                           line_of(no_sensors, "[[tools]]\nname = \"Plate\"")));
}

TEST(SceneFileErrors, SyntaxErrorGivesTheTomlMessageWithLineAndColumn) {
  const Result<Scene> scene = parse_scene("name = \"x\"\nseed = 1\nduration_s = \n", "scene.toml");
  ASSERT_FALSE(scene.has_value());
  EXPECT_EQ(scene.error().code, ErrorCode::Parse);
  EXPECT_EQ(scene.error().message.rfind("scene.toml: line 3, column ", 0), 0u) << scene.error().message;

  const Result<Scene> duplicate = parse_scene("name = \"x\"\nname = \"y\"\n", "scene.toml");
  ASSERT_FALSE(duplicate.has_value());
  EXPECT_EQ(duplicate.error().code, ErrorCode::Parse);
  EXPECT_EQ(duplicate.error().message.rfind("scene.toml: line 2, column ", 0), 0u) << duplicate.error().message;
}

TEST(SceneFileErrors, GarbageAndEmptyInputFailWithoutThrowing) {
  const Result<Scene> empty = parse_scene("", "scene.toml");
  ASSERT_FALSE(empty.has_value());
  EXPECT_EQ(empty.error().message, "scene.toml: missing required key 'name'");

  const std::string garbage("\x01\xff[[[\0= ]]\"\n", 12);
  const Result<Scene> bad = parse_scene(garbage, "scene.toml");
  ASSERT_FALSE(bad.has_value());
  EXPECT_EQ(bad.error().code, ErrorCode::Parse);
}

TEST(SceneFileErrors, ArrayOfTablesMustBeTables) {
  const std::string devices = R"(
[optical]
pose = { position_mm = [0, 0, 0] }
[em]
pose = { position_mm = [0, 0, 0] }
)";
  expect_error("name = \"x\"\nseed = 1\nduration_s = 1\ntools = 5\n" + devices, ErrorCode::Parse,
               "scene.toml: line 4: tools: expected an array of tables ([[tools]]), got integer 5");
  expect_error("name = \"x\"\nseed = 1\nduration_s = 1\nevents = [{ t_s = 0, what = \"a\" }, 2]\n" + devices,
               ErrorCode::Parse, "scene.toml: line 4: events[1]: expected a table, got integer 2");
}

TEST(SceneFileErrors, EveryMessageStartsWithTheSourceName) {
  for (const Mutation& m : kMutations) {
    const Result<Scene> scene = parse_scene(mutate(kExample, m.from, m.to), "my scene.toml");
    ASSERT_FALSE(scene.has_value()) << m.label;
    EXPECT_EQ(scene.error().message.rfind("my scene.toml: ", 0), 0u) << m.label << ": " << scene.error().message;
  }
}

}  // namespace
}  // namespace hybridtrack::sim

namespace hybridtrack::sim {
namespace {

TEST(SceneFileSurfaceTrace, ParsesIntoASphericalSpiral) {
  const char* text = R"(name = "trace"
seed = 3
duration_s = 30
[optical]
pose = { position_mm = [0, 0, 1500], rotation_deg = [180, 0, 0] }
[em]
pose = { position_mm = [0, 0, -200], rotation_deg = [180, 0, 0] }
hemisphere = "upper"
[[tools]]
name = "Stylus"
leds = "stylus16"
start = { position_mm = [0, 0, 300] }
[[tools.trajectory]]
type = "surface_trace"
center_mm = [0, 0, 100]
radius_mm = 80
cap_angle_deg = 70
turns = 3
duration_s = 20
move_s = 2
)";
  auto scene = parse_scene(text, "trace.toml");
  ASSERT_TRUE(scene) << scene.error().message;
  const Trajectory& t = scene->tools[0].T_world_tool;
  EXPECT_DOUBLE_EQ(t.end_time_s(), 22.0);
  for (double s = 2.0; s <= 22.0; s += 0.5) {
    EXPECT_NEAR((t.pose_at(s).translation() - Eigen::Vector3d(0, 0, 100)).norm(), 80.0, 1e-9) << s;
  }
  const std::string bad = std::string(text).replace(std::string(text).find("cap_angle_deg = 70"), 18, "cap_angle_deg = 270");
  auto rejected = parse_scene(bad, "trace.toml");
  ASSERT_FALSE(rejected);
  EXPECT_NE(rejected.error().message.find("cap_angle_deg"), std::string::npos) << rejected.error().message;
}

}  // namespace
}  // namespace hybridtrack::sim
