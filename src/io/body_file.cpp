#include "hybridtrack/io/body_file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {
namespace {

using nlohmann::json;

constexpr std::array<std::string_view, 3> kTopLevelKeys{"name", "sensors", "pair_distance_mm"};
constexpr std::array<std::string_view, 3> kSensorKeys{"name", "position_mm", "orientation"};

/// "name, sensors, pair_distance_mm".
template <std::size_t N>
std::string key_list(const std::array<std::string_view, N>& keys) {
  std::string out;
  for (std::size_t k = 0; k < N; ++k) out += fmt::format("{}{}", k == 0 ? "" : ", ", keys[k]);
  return out;
}

/// The first key of `obj` that is not one of `keys`, or nullopt.
template <std::size_t N>
std::optional<std::string> unknown_key(const json& obj, const std::array<std::string_view, N>& keys) {
  for (const auto& item : obj.items()) {
    if (std::find(keys.begin(), keys.end(), item.key()) == keys.end()) return item.key();
  }
  return std::nullopt;
}

/// `n` finite numbers at `path`, or a message saying what is wrong.
Result<std::vector<double>> finite_numbers(const json& v, std::size_t n, std::string_view path) {
  if (!v.is_array() || v.size() != n) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected an array of {} numbers, got {}", path, n, v.dump()));
  }
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!v[i].is_number()) {
      return fail(ErrorCode::Parse, fmt::format("{}[{}]: expected a number, got {}", path, i, v[i].dump()));
    }
    out[i] = v[i].get<double>();
    if (!std::isfinite(out[i])) {
      return fail(ErrorCode::Parse, fmt::format("{}[{}]: {} is not finite", path, i, out[i]));
    }
  }
  return out;
}

/// A non-empty string at `path`.
Result<std::string> non_empty_string(const json& v, std::string_view path) {
  if (!v.is_string()) return fail(ErrorCode::Parse, fmt::format("{}: expected a string, got {}", path, v.dump()));
  std::string s = v.get<std::string>();
  if (s.empty()) return fail(ErrorCode::Parse, fmt::format("{}: is empty", path));
  return s;
}

/// One sensor object of the full-layout form: its name, position and optional orientation.
struct SensorEntry {
  std::string name;
  Eigen::Vector3d p_mm = Eigen::Vector3d::Zero();
  std::optional<Eigen::Quaterniond> q;
};

Result<SensorEntry> sensor_entry(const json& s, std::string_view path) {
  if (!s.is_object()) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected a sensor object like {{\"name\": \"s1\", \"position_mm\": "
                                              "[0, 0, 0]}}, got {}",
                                              path, s.dump()));
  }
  if (const auto key = unknown_key(s, kSensorKeys)) {
    return fail(ErrorCode::Parse,
                fmt::format("{}: unknown key \"{}\" (known keys: {})", path, *key, key_list(kSensorKeys)));
  }
  SensorEntry entry;
  const auto name = s.find("name");
  if (name == s.end()) return fail(ErrorCode::Parse, fmt::format("{}.name: missing", path));
  auto n = non_empty_string(*name, fmt::format("{}.name", path));
  if (!n) return std::unexpected(n.error());
  entry.name = std::move(*n);
  const auto position = s.find("position_mm");
  if (position == s.end()) {
    return fail(ErrorCode::Parse, fmt::format("{}.position_mm: missing (sensor \"{}\")", path, entry.name));
  }
  auto p = finite_numbers(*position, 3, fmt::format("{}.position_mm", path));
  if (!p) return std::unexpected(p.error());
  entry.p_mm = Eigen::Vector3d((*p)[0], (*p)[1], (*p)[2]);
  const auto orientation = s.find("orientation");
  if (orientation != s.end()) {
    const std::string where = fmt::format("{}.orientation", path);
    auto v = finite_numbers(*orientation, 4, where);
    if (!v) return std::unexpected(v.error());
    const Eigen::Quaterniond q((*v)[0], (*v)[1], (*v)[2], (*v)[3]);
    if (std::abs(q.norm() - 1.0) > kTextRotationTolerance) {
      return fail(ErrorCode::Parse, fmt::format("{}: quaternion ({}, {}, {}, {}) has norm {:.6g}, not 1 (+- {})", where,
                                                (*v)[0], (*v)[1], (*v)[2], (*v)[3], q.norm(), kTextRotationTolerance));
    }
    entry.q = q.normalized();
  }
  return entry;
}

/// Sensor `index` of a body: channel index + 1 (the recording names sensors, so the channel
/// only keeps the tool valid), its position and, when given, its orientation.
ToolSensor sensor(std::string name, std::size_t index, const Eigen::Vector3d& p_mm,
                  const std::optional<Eigen::Quaterniond>& q) {
  ToolSensor s;
  s.name = std::move(name);
  s.channel = static_cast<std::uint32_t>(index + 1);
  // q is unit (checked and normalised on reading) and p finite: the pose always exists.
  s.T_tool_sensor = *Pose::from_quaternion(q.value_or(Eigen::Quaterniond::Identity()), p_mm);
  s.orientation_known = q.has_value();
  s.provenance = "body file";
  return s;
}

/// The body without the "body file <source>: " prefix.
Result<ToolDefinition> parse_body(const json& j) {
  if (!j.is_object()) {
    return fail(ErrorCode::Parse, fmt::format("expected a JSON object at the top level, got {}", j.type_name()));
  }
  if (const auto key = unknown_key(j, kTopLevelKeys)) {
    return fail(ErrorCode::Parse, fmt::format("unknown key \"{}\" (known keys: {})", *key, key_list(kTopLevelKeys)));
  }
  ToolDefinition body;
  body.name = "body";
  if (const auto name = j.find("name"); name != j.end()) {
    auto n = non_empty_string(*name, "name");
    if (!n) return std::unexpected(n.error());
    body.name = std::move(*n);
  }
  const auto sensors = j.find("sensors");
  if (sensors == j.end()) return fail(ErrorCode::Parse, "sensors: missing");
  if (!sensors->is_array()) {
    return fail(ErrorCode::Parse, fmt::format("sensors: expected an array, got {}", sensors->dump()));
  }
  if (sensors->empty()) return fail(ErrorCode::Parse, "sensors: is empty");
  if (sensors->size() < 2) {
    return fail(ErrorCode::Parse, fmt::format("sensors: a body needs at least 2 sensors, got {}", sensors->size()));
  }
  const auto distance = j.find("pair_distance_mm");
  const bool names_only = (*sensors)[0].is_string();

  if (names_only) {
    for (std::size_t i = 0; i < sensors->size(); ++i) {
      auto n = non_empty_string((*sensors)[i], fmt::format("sensors[{}]", i));
      if (!n) return std::unexpected(n.error());
      body.sensors.push_back(sensor(std::move(*n), i, Eigen::Vector3d::Zero(), std::nullopt));
    }
    if (body.sensors.size() != 2) {
      return fail(ErrorCode::Parse,
                  fmt::format("sensors: a body given by sensor names and pair_distance_mm has exactly 2 sensors, "
                              "got {}; give a position_mm for each sensor instead",
                              body.sensors.size()));
    }
    if (distance == j.end()) {
      return fail(ErrorCode::Parse, "pair_distance_mm: missing (needed when sensors are given by name only)");
    }
    if (!distance->is_number()) {
      return fail(ErrorCode::Parse, fmt::format("pair_distance_mm: expected a number, got {}", distance->dump()));
    }
    const double d = distance->get<double>();
    if (!std::isfinite(d) || d <= 0.0) {
      return fail(ErrorCode::Parse, fmt::format("pair_distance_mm: {} is not a finite distance > 0", distance->dump()));
    }
    body.sensors[1].T_tool_sensor = *Pose::from_quaternion(Eigen::Quaterniond::Identity(), Eigen::Vector3d(d, 0.0, 0.0));
  } else {
    if (distance != j.end()) {
      return fail(ErrorCode::Parse,
                  "pair_distance_mm: only used when sensors are given by name only "
                  "([\"s1\", \"s2\"]); this body gives each sensor's position_mm");
    }
    std::vector<std::optional<Eigen::Quaterniond>> orientations;
    for (std::size_t i = 0; i < sensors->size(); ++i) {
      auto entry = sensor_entry((*sensors)[i], fmt::format("sensors[{}]", i));
      if (!entry) return std::unexpected(entry.error());
      body.sensors.push_back(sensor(std::move(entry->name), i, entry->p_mm, entry->q));
      orientations.push_back(entry->q);
    }
    const auto with =
        std::find_if(orientations.begin(), orientations.end(), [](const auto& q) { return q.has_value(); });
    const auto without = std::find_if(orientations.begin(), orientations.end(), [](const auto& q) { return !q; });
    if (with != orientations.end() && without != orientations.end()) {
      const auto i = static_cast<std::size_t>(with - orientations.begin());
      const auto k = static_cast<std::size_t>(without - orientations.begin());
      return fail(ErrorCode::Parse, fmt::format("sensors[{}] (\"{}\") has an orientation but sensors[{}] (\"{}\") has "
                                                "none: give an orientation for every sensor or for none",
                                                i, body.sensors[i].name, k, body.sensors[k].name));
    }
  }
  for (std::size_t i = 1; i < body.sensors.size(); ++i) {
    for (std::size_t k = 0; k < i; ++k) {
      if (body.sensors[k].name == body.sensors[i].name) {
        return fail(ErrorCode::Parse, fmt::format("sensors[{}]: name \"{}\" is used twice (also sensors[{}])", i,
                                                  body.sensors[i].name, k));
      }
    }
  }
  return body;
}

}  // namespace

Result<ToolDefinition> parse_body_json(std::string_view text, std::string_view source_name) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    // A syntax error (parse_error) or a number too large for a double (out_of_range). what() is
    // "[json.exception.parse_error.101] parse error at line 1, column 2: ..."; keep the part after "] ".
    const std::string_view what = e.what();
    const auto bracket = what.find("] ");
    return fail(ErrorCode::Parse, fmt::format("body file {}: is not valid JSON: {}", source_name,
                                              bracket == std::string_view::npos ? what : what.substr(bracket + 2)));
  }
  auto body = parse_body(j);
  if (!body) return std::unexpected(body.error().with_context(fmt::format("body file {}", source_name)));
  return body;
}

Result<ToolDefinition> read_body_file(const std::filesystem::path& path) {
  auto text = read_text_file(path);
  if (!text) return std::unexpected(text.error());
  return parse_body_json(*text, path.string());
}

}  // namespace hybridtrack::io
