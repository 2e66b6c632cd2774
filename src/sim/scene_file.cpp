#include "hybridtrack/sim/scene_file.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <exception>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "hybridtrack/io/toml_text.hpp"

namespace hybridtrack::sim {
namespace {

/// Thrown inside this file only, caught in `parse_scene`: a problem with its full message.
struct SceneFileError {
  Error error;
};

/// Which `frame` values a pose may use.
enum class FrameRule {
  ToolLocal,   ///< no `frame` key: the pose is relative to its tool
  WorldOnly,   ///< only "world" (the camera bar pose itself)
  WorldOrOpt,  ///< "world" or "opt" (the emitter's start pose)
  Any,         ///< "world", "em" (T_world_em(0)) or "opt" (T_world_opt)
};

/// Domain of a number.
enum class Domain { Any, Positive, NonNegative };

using io::key_path_child;
using io::key_path_element;
using io::toml_describe;
using io::toml_line;
using io::toml_value_text;
using io::TomlTable;

/// Builds a `Scene` from a parsed document; every failure throws `SceneFileError`.
class SceneReader {
 public:
  explicit SceneReader(std::string source) : source_(std::move(source)) {}

  Scene read(const toml::table& root);

 private:
  // ---- errors --------------------------------------------------------------------------
  [[noreturn]] void fail_at(ErrorCode code, std::uint32_t line, std::string_view path, std::string_view what) const {
    std::string message = source_ + ": ";
    if (line > 0) message += fmt::format("line {}: ", line);
    if (!path.empty()) message += fmt::format("{}: ", path);
    message += what;
    throw SceneFileError{Error{code, std::move(message)}};
  }

  /// A value outside its domain: "path: must be <requirement>, got <value>".
  [[noreturn]] void fail_value(const toml::node& node, std::string_view path, std::string_view requirement) const {
    fail_at(ErrorCode::InvalidArgument, toml_line(node), path,
            fmt::format("must be {}, got {}", requirement, toml_value_text(node)));
  }

  /// A value of the wrong kind: "path: expected <what>, got <type> <value>".
  [[noreturn]] void fail_type(const toml::node& node, std::string_view path, std::string_view expected) const {
    fail_at(ErrorCode::Parse, toml_line(node), path, fmt::format("expected {}, got {}", expected, toml_describe(node)));
  }

  // ---- tables and keys -----------------------------------------------------------------
  TomlTable as_table(const toml::node& node, std::string path) const {
    const toml::table* table = node.as_table();
    if (table == nullptr) fail_type(node, path, "a table");
    return TomlTable{table, std::move(path), toml_line(node)};
  }

  /// Fails on the first key of `table` not in `allowed`, naming it, its line and the allowed keys.
  void check_keys(const TomlTable& table, std::initializer_list<std::string_view> allowed) const {
    for (const auto& [key, value] : *table.table) {
      bool known = false;
      for (const std::string_view name : allowed) known = known || key.str() == name;
      if (known) continue;
      std::string list;
      for (const std::string_view name : allowed) list += (list.empty() ? "" : ", ") + std::string(name);
      std::uint32_t line = key.source().begin.line;
      if (line == 0) line = toml_line(value);
      fail_at(ErrorCode::Parse, line, key_path_child(table.path, key.str()),
              fmt::format("unknown key (allowed here: {})", list));
    }
  }

  static const toml::node* find(const TomlTable& table, std::string_view key) { return table.table->get(key); }

  const toml::node& need(const TomlTable& table, std::string_view key) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) {
      fail_at(ErrorCode::Parse, table.line, table.path, fmt::format("missing required key '{}'", key));
    }
    return *node;
  }

  // ---- scalars -------------------------------------------------------------------------
  double number(const toml::node& node, const std::string& path, Domain domain = Domain::Any) const {
    double value = 0.0;
    if (const auto* i = node.as_integer()) {
      value = static_cast<double>(i->get());
    } else if (const auto* f = node.as_floating_point()) {
      value = f->get();
    } else {
      fail_type(node, path, "a number");
    }
    if (!std::isfinite(value)) fail_value(node, path, "a finite number");
    if (domain == Domain::Positive && !(value > 0.0)) fail_value(node, path, "> 0");
    if (domain == Domain::NonNegative && !(value >= 0.0)) fail_value(node, path, ">= 0");
    return value;
  }

  double number(const TomlTable& table, std::string_view key, Domain domain = Domain::Any) const {
    return number(need(table, key), key_path_child(table.path, key), domain);
  }

  std::optional<double> optional_number(const TomlTable& table, std::string_view key,
                                        Domain domain = Domain::Any) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    return number(*node, key_path_child(table.path, key), domain);
  }

  /// An integer in [lo, hi].
  std::int64_t integer(const toml::node& node, const std::string& path, std::int64_t lo, std::int64_t hi) const {
    const auto* i = node.as_integer();
    if (i == nullptr) fail_type(node, path, "an integer");
    const std::int64_t value = i->get();
    if (value < lo || value > hi) {
      if (hi == std::numeric_limits<std::int64_t>::max()) fail_value(node, path, fmt::format(">= {}", lo));
      fail_value(node, path, fmt::format("in [{}, {}]", lo, hi));
    }
    return value;
  }

  std::int64_t integer(const TomlTable& table, std::string_view key, std::int64_t lo, std::int64_t hi) const {
    return integer(need(table, key), key_path_child(table.path, key), lo, hi);
  }

  std::uint64_t seed(const TomlTable& table, std::string_view key) const {
    return static_cast<std::uint64_t>(integer(table, key, 0, std::numeric_limits<std::int64_t>::max()));
  }

  std::string string(const toml::node& node, const std::string& path) const {
    const auto* s = node.as_string();
    if (s == nullptr) fail_type(node, path, "a string");
    return s->get();
  }

  std::string string(const TomlTable& table, std::string_view key) const {
    return string(need(table, key), key_path_child(table.path, key));
  }

  std::string name(const TomlTable& table) const {
    std::string value = string(table, "name");
    if (value.empty()) fail_value(need(table, "name"), key_path_child(table.path, "name"), "a non-empty string");
    return value;
  }

  template <std::size_t N>
  std::array<double, N> numbers(const toml::node& node, const std::string& path, Domain domain = Domain::Any) const {
    const toml::array* array = node.as_array();
    if (array == nullptr) fail_type(node, path, fmt::format("an array of {} numbers", N));
    if (array->size() != N) {
      fail_at(ErrorCode::Parse, toml_line(node), path, fmt::format("expected {} numbers, got {}", N, array->size()));
    }
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i) out[i] = number((*array)[i], key_path_element(path, i), domain);
    return out;
  }

  Eigen::Vector3d vec3(const toml::node& node, const std::string& path, Domain domain = Domain::Any) const {
    const std::array<double, 3> v = numbers<3>(node, path, domain);
    return {v[0], v[1], v[2]};
  }

  Eigen::Vector3d vec3(const TomlTable& table, std::string_view key, Domain domain = Domain::Any) const {
    return vec3(need(table, key), key_path_child(table.path, key), domain);
  }

  std::optional<Eigen::Vector3d> optional_vec3(const TomlTable& table, std::string_view key,
                                               Domain domain = Domain::Any) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    return vec3(*node, key_path_child(table.path, key), domain);
  }

  /// An array of tables (`[[a.b]]` or `b = [{...}, {...}]`); empty when the key is absent.
  std::vector<TomlTable> tables(const TomlTable& table, std::string_view key) const {
    std::vector<TomlTable> out;
    const toml::node* node = find(table, key);
    if (node == nullptr) return out;
    const std::string path = key_path_child(table.path, key);
    const toml::array* array = node->as_array();
    if (array == nullptr) fail_type(*node, path, fmt::format("an array of tables ([[{}]])", path));
    for (std::size_t i = 0; i < array->size(); ++i) out.push_back(as_table((*array)[i], key_path_element(path, i)));
    return out;
  }

  // ---- poses and trajectories ----------------------------------------------------------
  Pose pose(const toml::node& node, const std::string& path, FrameRule rule) const;
  Pose pose(const TomlTable& table, std::string_view key, FrameRule rule) const {
    return pose(need(table, key), key_path_child(table.path, key), rule);
  }
  Trajectory trajectory(const TomlTable& owner, const Pose& start, FrameRule rule) const;
  void append_segment(TrajectoryBuilder& builder, const TomlTable& segment, FrameRule rule) const;

  // ---- sections ------------------------------------------------------------------------
  void read_optical(const TomlTable& table, Scene& scene);
  void read_em(const TomlTable& table, Scene& scene);
  ToolSpec read_tool(const TomlTable& table, std::size_t index, std::set<std::uint32_t>& ids);
  DistorterSpec read_distorter(const TomlTable& table) const;
  OccluderSpec read_occluder(const TomlTable& table) const;
  SceneEvent read_event(const TomlTable& table, double duration_s) const;

  /// Fails when `trajectory` runs past the scene's end.
  void check_end(const Trajectory& trajectory, const TomlTable& owner, double duration_s) const {
    const double end = trajectory.end_time_s();
    if (end > duration_s * (1.0 + 1e-12)) {
      const toml::node* node = find(owner, "trajectory");
      fail_at(ErrorCode::InvalidArgument, node != nullptr ? toml_line(*node) : owner.line,
              key_path_child(owner.path, "trajectory"),
              fmt::format("ends at {} s, after the scene's duration_s = {} s", end, duration_s));
    }
  }

  /// Fails when `name` was already used in `names` (e.g. two tools called "Stylus").
  void check_unique(std::set<std::string>& names, const TomlTable& table, std::string_view what) const {
    const toml::node& node = need(table, "name");
    if (!names.insert(string(node, key_path_child(table.path, "name"))).second) {
      fail_at(ErrorCode::InvalidArgument, toml_line(node), key_path_child(table.path, "name"),
              fmt::format("{} name {} is used twice", what, toml_value_text(node)));
    }
  }

  std::string source_;
  std::optional<Pose> T_world_opt_;
  std::optional<Pose> T_world_em0_;
  std::set<std::string> sensor_names_;
};

Pose SceneReader::pose(const toml::node& node, const std::string& path, FrameRule rule) const {
  const TomlTable table = as_table(node, path);
  if (rule == FrameRule::ToolLocal) {
    if (const toml::node* frame = find(table, "frame")) {
      fail_at(ErrorCode::Parse, toml_line(*frame), key_path_child(path, "frame"),
              "not allowed here: this pose is relative to its tool");
    }
    check_keys(table, {"position_mm", "rotation_deg", "quaternion"});
  } else {
    check_keys(table, {"position_mm", "rotation_deg", "quaternion", "frame"});
  }
  const Eigen::Vector3d t = vec3(table, "position_mm");
  const toml::node* rotvec_node = find(table, "rotation_deg");
  const toml::node* quat_node = find(table, "quaternion");
  if (rotvec_node != nullptr && quat_node != nullptr) {
    fail_at(ErrorCode::Parse, toml_line(*quat_node), path, "give rotation_deg or quaternion, not both");
  }
  Pose local;
  if (quat_node != nullptr) {
    const std::string qpath = key_path_child(path, "quaternion");
    const std::array<double, 4> q = numbers<4>(*quat_node, qpath);
    Result<Pose> p = Pose::from_quaternion(Eigen::Quaterniond(q[0], q[1], q[2], q[3]), t, kTextRotationTolerance);
    if (!p) {
      fail_value(*quat_node, qpath,
                 fmt::format("a unit quaternion [w, x, y, z] (norm 1 within {})", kTextRotationTolerance));
    }
    local = *p;
  } else {
    Eigen::Vector3d rotvec_deg = Eigen::Vector3d::Zero();
    if (rotvec_node != nullptr) rotvec_deg = vec3(*rotvec_node, key_path_child(path, "rotation_deg"));
    Result<Pose> p = Pose::from_rotation_vector(rotvec_deg * deg_to_rad(1.0), t);
    if (!p) fail_at(ErrorCode::InvalidArgument, table.line, path, p.error().message);
    local = *p;
  }

  const toml::node* frame_node = find(table, "frame");
  if (frame_node == nullptr) return local;
  const std::string fpath = key_path_child(path, "frame");
  const std::string frame = string(*frame_node, fpath);
  if (frame != "world" && frame != "em" && frame != "opt") {
    fail_type(*frame_node, fpath, "\"world\", \"em\" or \"opt\"");
  }
  if (frame == "world") return local;
  if (frame == "opt") {
    if (rule == FrameRule::WorldOnly) {
      fail_at(ErrorCode::InvalidArgument, toml_line(*frame_node), fpath,
              "\"opt\" is not available here: the camera bar pose is given in the world frame");
    }
    return *T_world_opt_ * local;
  }
  if (rule != FrameRule::Any) {
    fail_at(ErrorCode::InvalidArgument, toml_line(*frame_node), fpath,
            "\"em\" is not available here: the emitter's start pose T_world_em(0) is defined by [em].pose, "
            "which may itself be given in \"world\" or \"opt\"");
  }
  return *T_world_em0_ * local;
}

void SceneReader::append_segment(TrajectoryBuilder& builder, const TomlTable& segment, FrameRule rule) const {
  const std::string type = string(segment, "type");
  Result<void> done;
  if (type == "hold") {
    check_keys(segment, {"type", "duration_s"});
    done = builder.hold(number(segment, "duration_s", Domain::Positive));
  } else if (type == "move") {
    check_keys(segment, {"type", "to", "duration_s"});
    const Pose to = pose(segment, "to", rule);
    done = builder.move_to(to, number(segment, "duration_s", Domain::Positive));
  } else if (type == "grid") {
    check_keys(segment, {"type", "origin", "counts", "spacing_mm", "tool_rotation_deg", "move_s", "dwell_s"});
    const Pose origin = pose(segment, "origin", rule);
    const toml::node& counts_node = need(segment, "counts");
    const std::string cpath = key_path_child(segment.path, "counts");
    const toml::array* counts_array = counts_node.as_array();
    if (counts_array == nullptr) fail_type(counts_node, cpath, "an array of 3 integers [nx, ny, nz]");
    if (counts_array->size() != 3) {
      fail_at(ErrorCode::Parse, toml_line(counts_node), cpath,
              fmt::format("expected 3 integers, got {}", counts_array->size()));
    }
    std::array<int, 3> counts{};
    for (std::size_t a = 0; a < 3; ++a) {
      counts[a] = static_cast<int>(integer((*counts_array)[a], key_path_element(cpath, a), 1, 1'000'000));
    }
    const double spacing_mm = number(segment, "spacing_mm", Domain::Positive);
    const Eigen::Vector3d rotation_deg = optional_vec3(segment, "tool_rotation_deg").value_or(Eigen::Vector3d::Zero());
    const Result<Pose> rotation = Pose::from_rotation_vector(rotation_deg * deg_to_rad(1.0), Eigen::Vector3d::Zero());
    if (!rotation) {
      fail_at(ErrorCode::InvalidArgument, segment.line, key_path_child(segment.path, "tool_rotation_deg"),
              rotation.error().message);
    }
    const double move_s = number(segment, "move_s", Domain::Positive);
    const double dwell_s = number(segment, "dwell_s", Domain::Positive);
    done = builder.grid_visit(origin, counts, spacing_mm, rotation->rotation(), move_s, dwell_s);
  } else if (type == "random_poses") {
    check_keys(segment, {"type", "center", "half_extent_mm", "max_angle_deg", "count", "move_s", "dwell_s", "seed"});
    const Pose center = pose(segment, "center", rule);
    const Eigen::Vector3d half_extent_mm = vec3(segment, "half_extent_mm", Domain::NonNegative);
    const double max_angle_deg = number(segment, "max_angle_deg", Domain::NonNegative);
    if (max_angle_deg > 180.0)
      fail_value(need(segment, "max_angle_deg"), key_path_child(segment.path, "max_angle_deg"), "<= 180");
    const int count = static_cast<int>(integer(segment, "count", 1, 1'000'000));
    const double move_s = number(segment, "move_s", Domain::Positive);
    const double dwell_s = number(segment, "dwell_s", Domain::Positive);
    done = builder.random_poses(center, half_extent_mm, deg_to_rad(max_angle_deg), count, move_s, dwell_s,
                                seed(segment, "seed"));
  } else if (type == "smooth_random") {
    check_keys(segment, {"type", "duration_s", "amplitude_mm", "amplitude_deg", "min_period_s", "max_period_s", "seed",
                         "return_s"});
    const double duration_s = number(segment, "duration_s", Domain::Positive);
    const Eigen::Vector3d amplitude_mm = vec3(segment, "amplitude_mm", Domain::NonNegative);
    const double amplitude_deg = number(segment, "amplitude_deg", Domain::NonNegative);
    const double min_period_s = number(segment, "min_period_s", Domain::Positive);
    const double max_period_s = number(segment, "max_period_s", Domain::Positive);
    if (max_period_s < min_period_s) {
      fail_value(need(segment, "max_period_s"), key_path_child(segment.path, "max_period_s"),
                 fmt::format(">= min_period_s = {}", min_period_s));
    }
    const double return_s = optional_number(segment, "return_s", Domain::Positive).value_or(1.0);
    done = builder.smooth_random(duration_s, amplitude_mm, deg_to_rad(amplitude_deg), min_period_s, max_period_s,
                                 seed(segment, "seed"), return_s);
  } else if (type == "surface_trace") {
    check_keys(segment, {"type", "center_mm", "radius_mm", "pole", "cap_angle_deg", "turns", "duration_s", "move_s"});
    const Eigen::Vector3d center = vec3(segment, "center_mm", Domain::Any);
    const double radius_mm = number(segment, "radius_mm", Domain::Positive);
    const Eigen::Vector3d pole = optional_vec3(segment, "pole").value_or(Eigen::Vector3d::UnitZ());
    const double cap_angle_deg = number(segment, "cap_angle_deg", Domain::Positive);
    if (cap_angle_deg > 180.0)
      fail_value(need(segment, "cap_angle_deg"), key_path_child(segment.path, "cap_angle_deg"), "<= 180");
    const double turns = number(segment, "turns", Domain::Positive);
    const double duration_s = number(segment, "duration_s", Domain::Positive);
    const double move_s = optional_number(segment, "move_s", Domain::Positive).value_or(1.0);
    done = builder.surface_trace(center, radius_mm, pole, deg_to_rad(cap_angle_deg), turns, duration_s, move_s);
  } else {
    fail_type(need(segment, "type"), key_path_child(segment.path, "type"),
              "\"hold\", \"move\", \"grid\", \"random_poses\", \"smooth_random\" or \"surface_trace\"");
  }
  if (!done) {
    fail_at(done.error().code, segment.line, fmt::format("{} ({})", segment.path, type), done.error().message);
  }
}

Trajectory SceneReader::trajectory(const TomlTable& owner, const Pose& start, FrameRule rule) const {
  TrajectoryBuilder builder(start, 0.0);
  for (const TomlTable& segment : tables(owner, "trajectory")) append_segment(builder, segment, rule);
  return builder.build();
}

void SceneReader::read_optical(const TomlTable& table, Scene& scene) {
  check_keys(table, {"pose", "device_id", "baseline_mm", "min_depth_mm", "max_depth_mm", "half_angle_x_deg",
                     "half_angle_y_deg", "angular_sigma_deg", "floor_sigma_mm", "led_slot_s", "frame_overhead_s",
                     "latency_s", "clock_offset_s", "latency_jitter_s", "stated_latency_s",
                     "stated_latency_sd_s"});
  OpticalTrackerConfig& c = scene.optical;
  if (const toml::node* id = find(table, "device_id")) {
    c.device_id = static_cast<std::uint32_t>(
        integer(*id, key_path_child(table.path, "device_id"), 0, std::numeric_limits<std::uint32_t>::max()));
  }
  c.baseline_mm = optional_number(table, "baseline_mm").value_or(c.baseline_mm);
  c.min_depth_mm = optional_number(table, "min_depth_mm").value_or(c.min_depth_mm);
  c.max_depth_mm = optional_number(table, "max_depth_mm").value_or(c.max_depth_mm);
  // The angles are checked here, in the file's degrees; OpticalTracker::create checks the rest.
  const auto read_half_angle = [&](std::string_view key, double& out_rad) {
    const std::optional<double> deg = optional_number(table, key, Domain::Positive);
    if (!deg) return;
    if (*deg >= 90.0) fail_value(need(table, key), key_path_child(table.path, key), "in (0, 90)");
    out_rad = deg_to_rad(*deg);
  };
  read_half_angle("half_angle_x_deg", c.half_angle_x_rad);
  read_half_angle("half_angle_y_deg", c.half_angle_y_rad);
  if (auto v = optional_number(table, "angular_sigma_deg", Domain::NonNegative)) c.angular_sigma_rad = deg_to_rad(*v);
  c.floor_sigma_mm = optional_number(table, "floor_sigma_mm").value_or(c.floor_sigma_mm);
  c.led_slot_s = optional_number(table, "led_slot_s").value_or(c.led_slot_s);
  c.frame_overhead_s = optional_number(table, "frame_overhead_s").value_or(c.frame_overhead_s);
  c.latency_s = optional_number(table, "latency_s").value_or(c.latency_s);
  c.clock_offset_s = optional_number(table, "clock_offset_s").value_or(c.clock_offset_s);
  c.latency_jitter_s = optional_number(table, "latency_jitter_s", Domain::NonNegative).value_or(c.latency_jitter_s);
  if (auto stated = optional_number(table, "stated_latency_s", Domain::NonNegative)) c.stated_latency_s = *stated;
  if (auto sd = optional_number(table, "stated_latency_sd_s", Domain::NonNegative)) c.stated_latency_sd_s = *sd;
  if (Result<OpticalTracker> tracker = OpticalTracker::create(c); !tracker) {
    fail_at(tracker.error().code, table.line, table.path, tracker.error().message);
  }
  scene.T_world_opt = pose(table, "pose", FrameRule::WorldOnly);
  T_world_opt_ = scene.T_world_opt;
}

void SceneReader::read_em(const TomlTable& table, Scene& scene) {
  check_keys(table, {"pose", "trajectory", "device_id", "rate_hz", "coil_gain_error", "coil_tilt_deg",
                     "position_noise_mm", "noise_range_mm", "hemisphere", "earth_field_world", "max_range_mm",
                     "latency_s", "clock_offset_s", "noise_tail_dof", "burst_rate_per_min", "burst_duration_s",
                     "burst_noise_factor", "latency_jitter_s", "gain_drift_per_hour"});
  EmDeviceSpec& em = scene.em;
  if (const toml::node* id = find(table, "device_id")) {
    em.device_id = static_cast<std::uint32_t>(
        integer(*id, key_path_child(table.path, "device_id"), 0, std::numeric_limits<std::uint32_t>::max()));
  }
  em.rate_hz = optional_number(table, "rate_hz", Domain::Positive).value_or(em.rate_hz);
  if (auto gain = optional_vec3(table, "coil_gain_error")) {
    for (int k = 0; k < 3; ++k) {
      if ((*gain)(k) <= -1.0) {
        fail_value(need(table, "coil_gain_error"), key_path_child(table.path, "coil_gain_error"),
                   "> -1 in every entry (coil gain 1 + error must stay positive)");
      }
    }
    em.coil_gain_error = *gain;
  }
  if (auto tilt_deg = optional_vec3(table, "coil_tilt_deg")) {
    if (tilt_deg->cwiseAbs().maxCoeff() >= 45.0) {
      fail_value(need(table, "coil_tilt_deg"), key_path_child(table.path, "coil_tilt_deg"),
                 "less than 45 deg in magnitude");
    }
    em.coil_tilt_rad = *tilt_deg * deg_to_rad(1.0);
  }
  em.position_noise_mm =
      optional_number(table, "position_noise_mm", Domain::NonNegative).value_or(em.position_noise_mm);
  em.noise_range_mm = optional_number(table, "noise_range_mm", Domain::Positive).value_or(em.noise_range_mm);
  if (const toml::node* h = find(table, "hemisphere")) {
    const std::string hpath = key_path_child(table.path, "hemisphere");
    const std::string value = string(*h, hpath);
    bool found = false;
    for (const Hemisphere candidate : {Hemisphere::Forward, Hemisphere::Aft, Hemisphere::Upper, Hemisphere::Lower,
                                       Hemisphere::Left, Hemisphere::Right}) {
      if (to_string(candidate) == value) {
        em.hemisphere = candidate;
        found = true;
      }
    }
    if (!found) fail_type(*h, hpath, "\"forward\", \"aft\", \"upper\", \"lower\", \"left\" or \"right\"");
  }
  em.earth_field_world = optional_vec3(table, "earth_field_world").value_or(em.earth_field_world);
  em.max_range_mm = optional_number(table, "max_range_mm", Domain::Positive).value_or(em.max_range_mm);
  em.latency_s = optional_number(table, "latency_s", Domain::NonNegative).value_or(em.latency_s);
  em.clock_offset_s = optional_number(table, "clock_offset_s").value_or(em.clock_offset_s);

  // The device's imperfections (scene.hpp; all off when absent).
  if (auto dof = optional_number(table, "noise_tail_dof", Domain::NonNegative)) {
    if (!valid_noise_tail_dof(*dof)) {
      fail_value(need(table, "noise_tail_dof"), key_path_child(table.path, "noise_tail_dof"),
                 "0 (Gaussian) or > 2 (a Student-t with a finite sigma)");
    }
    em.noise_tail_dof = *dof;
  }
  em.burst_rate_per_min =
      optional_number(table, "burst_rate_per_min", Domain::NonNegative).value_or(em.burst_rate_per_min);
  em.burst_duration_s = optional_number(table, "burst_duration_s", Domain::Positive).value_or(em.burst_duration_s);
  if (auto factor = optional_number(table, "burst_noise_factor")) {
    if (!(*factor >= 1.0)) {
      fail_value(need(table, "burst_noise_factor"), key_path_child(table.path, "burst_noise_factor"), ">= 1");
    }
    em.burst_noise_factor = *factor;
  }
  em.latency_jitter_s = optional_number(table, "latency_jitter_s", Domain::NonNegative).value_or(em.latency_jitter_s);
  if (auto drift = optional_vec3(table, "gain_drift_per_hour")) {
    for (int k = 0; k < 3; ++k) {
      const double drift_k = (*drift)(k);
      const double end_gain = 1.0 + em.coil_gain_error(k) + drift_k * scene.duration_s / 3600.0;
      if (!(end_gain > 0.0)) {
        fail_value(need(table, "gain_drift_per_hour"), key_path_child(table.path, "gain_drift_per_hour"),
                   fmt::format("small enough that every coil gain 1 + coil_gain_error + drift * t / 3600 s stays "
                               "positive up to duration_s = {} s (coil {} reaches {:.6g})",
                               scene.duration_s, k, end_gain));
      }
    }
    em.gain_drift_per_hour = *drift;
  }

  const Pose start = pose(table, "pose", FrameRule::WorldOrOpt);
  T_world_em0_ = start;
  scene.T_world_em = trajectory(table, start, FrameRule::Any);
}

ToolSpec SceneReader::read_tool(const TomlTable& table, std::size_t index, std::set<std::uint32_t>& ids) {
  check_keys(table, {"name", "id", "leds", "led", "led_half_angle_deg", "tip_mm", "led_displacement_mm", "em_sensor",
                     "freehand_pairs", "start", "trajectory"});
  ToolSpec tool;
  tool.name = name(table);

  std::uint32_t id = static_cast<std::uint32_t>(index);
  if (const toml::node* id_node = find(table, "id")) {
    id = static_cast<std::uint32_t>(
        integer(*id_node, key_path_child(table.path, "id"), 0, std::numeric_limits<std::uint32_t>::max()));
  }
  if (!ids.insert(id).second) {
    const toml::node* id_node = find(table, "id");
    fail_at(ErrorCode::InvalidArgument, id_node != nullptr ? toml_line(*id_node) : table.line,
            key_path_child(table.path, "id"),
            fmt::format("tool id {} is used twice (the default id is the tool's index in [[tools]])", id));
  }

  // LEDs: a preset or explicit [[tools.led]] tables.
  const toml::node* leds_node = find(table, "leds");
  const std::vector<TomlTable> led_tables = tables(table, "led");
  const std::optional<double> half_angle_deg = optional_number(table, "led_half_angle_deg");
  const std::optional<Eigen::Vector3d> tip = optional_vec3(table, "tip_mm");
  if (half_angle_deg && !(*half_angle_deg > 0.0 && *half_angle_deg <= 90.0)) {
    fail_value(need(table, "led_half_angle_deg"), key_path_child(table.path, "led_half_angle_deg"), "in (0, 90]");
  }
  std::optional<OpticalTool> preset;
  std::vector<Eigen::Vector3d> p_leds;
  std::vector<Eigen::Vector3d> n_leds;
  bool has_leds = true;
  if (leds_node != nullptr) {
    const std::string lpath = key_path_child(table.path, "leds");
    if (!led_tables.empty()) {
      fail_at(ErrorCode::Parse, toml_line(*find(table, "led")), key_path_child(table.path, "led"),
              "give either leds = \"...\" or [[tools.led]] tables, not both");
    }
    const std::string leds = string(*leds_node, lpath);
    if (leds == "stylus16") {
      preset = make_stylus_tool(id);
    } else if (leds == "reference4") {
      preset = make_reference_tool(id);
    } else if (leds == "none") {
      has_leds = false;
      if (half_angle_deg) {
        fail_at(ErrorCode::InvalidArgument, toml_line(*find(table, "led_half_angle_deg")),
                key_path_child(table.path, "led_half_angle_deg"), "has no meaning with leds = \"none\"");
      }
    } else {
      fail_type(*leds_node, lpath, "\"stylus16\", \"reference4\" or \"none\" (or [[tools.led]] tables)");
    }
  } else if (led_tables.empty()) {
    fail_at(ErrorCode::Parse, table.line, table.path,
            "missing required key 'leds' (\"stylus16\", \"reference4\" or \"none\") or [[tools.led]] tables");
  }
  for (const TomlTable& led : led_tables) {
    check_keys(led, {"position_mm", "normal"});
    p_leds.push_back(vec3(led, "position_mm"));
    const Eigen::Vector3d normal = vec3(led, "normal");
    if (normal.norm() == 0.0)
      fail_value(need(led, "normal"), key_path_child(led.path, "normal"), "a non-zero direction");
    n_leds.push_back(normal);
  }
  if (preset) {
    p_leds.assign(preset->p_leds_in_tool().begin(), preset->p_leds_in_tool().end());
    n_leds.assign(preset->n_leds_in_tool().begin(), preset->n_leds_in_tool().end());
  }
  tool.p_tip_in_tool = tip.value_or(preset ? preset->p_tip_in_tool() : Eigen::Vector3d::Zero());
  if (has_leds) {
    const double half_angle_rad =
        half_angle_deg ? deg_to_rad(*half_angle_deg) : (preset ? preset->emission_half_angle_rad() : deg_to_rad(60.0));
    Result<OpticalTool> optical = OpticalTool::create(id, p_leds, n_leds, half_angle_rad, tool.p_tip_in_tool);
    if (!optical) {
      const toml::node* where = led_tables.empty() ? leds_node : find(table, "led");
      fail_at(optical.error().code, toml_line(*where), key_path_child(table.path, led_tables.empty() ? "leds" : "led"),
              optical.error().message);
    }
    tool.optical = std::move(*optical);
  }
  if (const toml::node* bent = find(table, "led_displacement_mm")) {
    const std::string bpath = key_path_child(table.path, "led_displacement_mm");
    if (!tool.optical) {
      fail_at(ErrorCode::InvalidArgument, toml_line(*bent), bpath, "has no meaning for a tool without LEDs");
    }
    const toml::array* array = bent->as_array();
    if (array == nullptr) fail_type(*bent, bpath, "an array of [x, y, z] displacements, one per LED");
    if (array->size() != tool.optical->led_count()) {
      fail_at(ErrorCode::InvalidArgument, toml_line(*bent), bpath,
              fmt::format("expected one [x, y, z] per LED: the tool has {} LEDs, got {} displacements",
                          tool.optical->led_count(), array->size()));
    }
    std::vector<Eigen::Vector3d> d_leds;
    for (std::size_t i = 0; i < array->size(); ++i) d_leds.push_back(vec3((*array)[i], key_path_element(bpath, i)));
    Result<OpticalTool> bent_tool = tool.optical->with_led_displacement(d_leds);
    if (!bent_tool) fail_at(bent_tool.error().code, toml_line(*bent), bpath, bent_tool.error().message);
    tool.optical = std::move(*bent_tool);
  }

  for (const TomlTable& sensor : tables(table, "em_sensor")) {
    check_keys(sensor, {"name", "pose"});
    EmSensorSpec spec;
    spec.name = name(sensor);
    check_unique(sensor_names_, sensor, "EM sensor");
    spec.T_tool_sensor = pose(sensor, "pose", FrameRule::ToolLocal);
    tool.em_sensors.push_back(std::move(spec));
  }
  if (!tool.optical && tool.em_sensors.empty()) {
    fail_at(ErrorCode::InvalidArgument, table.line, table.path,
            fmt::format("tool \"{}\" has no LEDs and no [[tools.em_sensor]]: nothing can track it", tool.name));
  }

  if (const toml::node* freehand = find(table, "freehand_pairs")) {
    const auto* flag = freehand->as_boolean();
    if (flag == nullptr) fail_type(*freehand, key_path_child(table.path, "freehand_pairs"), "true or false");
    tool.freehand_pairs = flag->get();
  }

  const Pose start = pose(table, "start", FrameRule::Any);
  tool.T_world_tool = trajectory(table, start, FrameRule::Any);
  return tool;
}

DistorterSpec SceneReader::read_distorter(const TomlTable& table) const {
  DistorterSpec spec;
  spec.name = name(table);
  const std::string type = string(table, "type");
  if (type == "sphere") {
    check_keys(table, {"name", "type", "radius_mm", "mu_r", "start", "trajectory"});
    InducedSphere sphere;
    sphere.radius_mm = number(table, "radius_mm", Domain::Positive);
    sphere.mu_r = number(table, "mu_r", Domain::Positive);
    spec.shape = sphere;
  } else if (type == "rod") {
    check_keys(table, {"name", "type", "length_mm", "diameter_mm", "mu_r", "segments", "axis", "start", "trajectory"});
    InducedRod rod;
    rod.length_mm = number(table, "length_mm", Domain::Positive);
    rod.diameter_mm = number(table, "diameter_mm", Domain::Positive);
    rod.mu_r = number(table, "mu_r", Domain::Positive);
    if (find(table, "segments") != nullptr) rod.segments = static_cast<int>(integer(table, "segments", 1, 10'000));
    if (auto axis = optional_vec3(table, "axis")) {
      if (std::abs(axis->norm() - 1.0) > 1e-6) {
        fail_value(need(table, "axis"), key_path_child(table.path, "axis"),
                   fmt::format("a unit vector (norm 1 within 1e-6; this one has norm {:.6g})", axis->norm()));
      }
      rod.axis = *axis;
    }
    spec.shape = rod;
  } else {
    fail_type(need(table, "type"), key_path_child(table.path, "type"), "\"sphere\" or \"rod\"");
  }
  // The physics library's own domain checks, as a backstop for the ones above.
  EmEnvironment environment;
  if (const auto* sphere = std::get_if<InducedSphere>(&spec.shape)) environment.spheres.push_back(*sphere);
  if (const auto* rod = std::get_if<InducedRod>(&spec.shape)) environment.rods.push_back(*rod);
  if (Result<void> valid = validate(environment); !valid) {
    fail_at(valid.error().code, table.line, table.path, valid.error().message);
  }
  const Pose start = pose(table, "start", FrameRule::Any);
  spec.T_world_distorter = trajectory(table, start, FrameRule::Any);
  return spec;
}

OccluderSpec SceneReader::read_occluder(const TomlTable& table) const {
  OccluderSpec spec;
  spec.name = name(table);
  const std::string type = string(table, "type");
  if (type == "capsule") {
    check_keys(table, {"name", "type", "a_mm", "b_mm", "radius_mm", "start", "trajectory"});
    spec.shape = Capsule{vec3(table, "a_mm"), vec3(table, "b_mm"), number(table, "radius_mm", Domain::Positive)};
  } else if (type == "box") {
    check_keys(table, {"name", "type", "half_extents_mm", "start", "trajectory"});
    spec.shape = Box{Pose{}, vec3(table, "half_extents_mm", Domain::Positive)};
  } else {
    fail_type(need(table, "type"), key_path_child(table.path, "type"), "\"capsule\" or \"box\"");
  }
  const Pose start = pose(table, "start", FrameRule::Any);
  spec.T_world_occluder = trajectory(table, start, FrameRule::Any);
  return spec;
}

SceneEvent SceneReader::read_event(const TomlTable& table, double duration_s) const {
  check_keys(table, {"t_s", "what"});
  SceneEvent event;
  event.t_s = number(table, "t_s", Domain::NonNegative);
  if (event.t_s > duration_s) {
    fail_value(need(table, "t_s"), key_path_child(table.path, "t_s"), fmt::format("<= duration_s = {}", duration_s));
  }
  event.what = string(table, "what");
  if (event.what.empty()) fail_value(need(table, "what"), key_path_child(table.path, "what"), "a non-empty string");
  return event;
}

Scene SceneReader::read(const toml::table& root) {
  const TomlTable top{&root, "", 0};
  check_keys(top, {"name", "seed", "duration_s", "calibration_until_s", "optical", "em", "tools", "distorters",
                   "occluders", "events"});
  Scene scene;
  scene.name = string(top, "name");
  scene.seed = seed(top, "seed");
  scene.duration_s = number(top, "duration_s", Domain::Positive);
  scene.calibration_until_s = optional_number(top, "calibration_until_s", Domain::Positive);
  if (scene.calibration_until_s && *scene.calibration_until_s > scene.duration_s) {
    fail_value(need(top, "calibration_until_s"), "calibration_until_s",
               fmt::format("<= duration_s = {}", scene.duration_s));
  }

  read_optical(as_table(need(top, "optical"), "optical"), scene);
  read_em(as_table(need(top, "em"), "em"), scene);
  check_end(scene.T_world_em, as_table(need(top, "em"), "em"), scene.duration_s);

  std::set<std::string> tool_names;
  std::set<std::uint32_t> tool_ids;
  const std::vector<TomlTable> tool_tables = tables(top, "tools");
  for (std::size_t i = 0; i < tool_tables.size(); ++i) {
    const TomlTable& t = tool_tables[i];
    ToolSpec tool = read_tool(t, i, tool_ids);
    check_unique(tool_names, t, "tool");
    check_end(tool.T_world_tool, t, scene.duration_s);
    scene.tools.push_back(std::move(tool));
  }
  std::set<std::string> distorter_names;
  for (const TomlTable& t : tables(top, "distorters")) {
    DistorterSpec distorter = read_distorter(t);
    check_unique(distorter_names, t, "distorter");
    check_end(distorter.T_world_distorter, t, scene.duration_s);
    scene.distorters.push_back(std::move(distorter));
  }
  std::set<std::string> occluder_names;
  for (const TomlTable& t : tables(top, "occluders")) {
    OccluderSpec occluder = read_occluder(t);
    check_unique(occluder_names, t, "occluder");
    check_end(occluder.T_world_occluder, t, scene.duration_s);
    scene.occluders.push_back(std::move(occluder));
  }
  for (const TomlTable& t : tables(top, "events")) scene.events.push_back(read_event(t, scene.duration_s));
  return scene;
}

}  // namespace

Result<Scene> parse_scene(std::string_view toml_text, std::string source_name) {
  try {
    const toml::table root = toml::parse(toml_text, std::string_view(source_name));
    SceneReader reader(source_name);
    return reader.read(root);
  } catch (const toml::parse_error& e) {
    return fail(ErrorCode::Parse, fmt::format("{}: line {}, column {}: {}", source_name, e.source().begin.line,
                                              e.source().begin.column, e.description()));
  } catch (const SceneFileError& e) {
    return std::unexpected(e.error);
  } catch (const std::exception& e) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: {}", source_name, e.what()));
  } catch (...) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: unexpected failure while reading the scene", source_name));
  }
}

Result<Scene> read_scene_file(const std::filesystem::path& path) {
  std::string text;
  try {
    std::ifstream in(path, std::ios::binary);
    if (!in) return fail(ErrorCode::Io, fmt::format("{}: cannot open the scene file", path.string()));
    std::ostringstream buffer;
    buffer << in.rdbuf();
    if (in.bad()) return fail(ErrorCode::Io, fmt::format("{}: cannot read the scene file", path.string()));
    text = std::move(buffer).str();
  } catch (const std::exception& e) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot read the scene file: {}", path.string(), e.what()));
  }
  return parse_scene(text, path.string());
}

}  // namespace hybridtrack::sim
