#include "hybridtrack/io/tool_file.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <limits>
#include <set>
#include <utility>

#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/io/toml_reader.hpp"

namespace hybridtrack::io {
namespace {

using detail::Domain;

/// Builds a `ToolDefinition` from a parsed tool file; failures throw `TomlReadError`.
class ToolFileReader : public detail::TomlReader {
 public:
  ToolFileReader(std::string source, std::filesystem::path base_dir)
      : TomlReader(std::move(source)), base_dir_(std::move(base_dir)) {}

  ToolDefinition read(const toml::table& root) const {
    const TomlTable top{&root, "", 0};
    check_keys(top, {"format", "version", "name", "optical", "sensors", "tip", "limits"});
    const toml::node& format = need(top, "format");
    if (string(format, "format") != kToolFileFormat) fail_value(format, "format", fmt::format("\"{}\"", kToolFileFormat));
    const toml::node& version = need(top, "version");
    const auto* v = version.as_integer();
    if (v == nullptr) fail_type(version, "version", "an integer");
    if (v->get() != kToolFileVersion) fail_value(version, "version", fmt::format("{} (this build's)", kToolFileVersion));
    ToolDefinition tool;
    tool.name = non_empty_string(need(top, "name"), "name");
    if (const std::optional<TomlTable> optical = optional_table(top, "optical")) tool.optical = read_optical(*optical);
    if (const toml::node* sensors = find(top, "sensors")) read_sensors(*sensors, tool);
    if (const std::optional<TomlTable> tip = optional_table(top, "tip")) {
      check_keys(*tip, {"position_mm", "provenance"});
      tool.p_tip_in_tool_mm = vec3(need(*tip, "position_mm"), key_path_child(tip->path, "position_mm"));
      read_string(*tip, "provenance", false, tool.tip_provenance);
    }
    if (const std::optional<TomlTable> limits = optional_table(top, "limits")) {
      check_keys(*limits, {"error_limit_mm"});
      tool.limits.error_limit_mm = optional_number(*limits, "error_limit_mm", Domain::Positive);
    }
    if (!tool.optical && tool.sensors.empty()) {
      fail_at(ErrorCode::InvalidArgument, 0, "", "the tool has neither [optical] nor [[sensors]]");
    }
    return tool;
  }

 private:
  std::uint32_t channel(const TomlTable& table) const {
    const std::optional<std::int64_t> c = optional_integer(table, "channel", 0, 4096);
    if (!c) need(table, "channel");
    return static_cast<std::uint32_t>(*c);
  }

  ToolOpticalPart read_optical(const TomlTable& table) const {
    check_keys(table, {"channel", "rom", "markers_mm"});
    ToolOpticalPart part;
    part.channel = channel(table);
    read_string(table, "rom", true, part.rom_file);
    if (!part.rom_file.empty() && std::filesystem::path(part.rom_file).is_relative() && !base_dir_.empty()) {
      part.rom_file = (base_dir_ / part.rom_file).lexically_normal().string();
    }
    if (const toml::node* markers = find(table, "markers_mm")) {
      const std::string path = key_path_child(table.path, "markers_mm");
      const toml::array* a = markers->as_array();
      if (a == nullptr) fail_type(*markers, path, "an array of [x, y, z] positions");
      for (std::size_t i = 0; i < a->size(); ++i) part.markers_mm.push_back(vec3((*a)[i], key_path_element(path, i)));
    }
    return part;
  }

  void read_sensors(const toml::node& node, ToolDefinition& tool) const {
    const toml::array* a = node.as_array();
    if (a == nullptr) fail_type(node, "sensors", "an array of tables ([[sensors]])");
    std::set<std::string> names;
    std::set<std::uint32_t> channels;
    for (std::size_t i = 0; i < a->size(); ++i) {
      const std::string path = key_path_element("sensors", i);
      const TomlTable t = as_table((*a)[i], path);
      check_keys(t, {"name", "channel", "dof", "T_tool_sensor", "measured", "provenance"});
      ToolSensor s;
      s.name = non_empty_string(need(t, "name"), key_path_child(path, "name"));
      if (!names.insert(s.name).second) {
        fail_at(ErrorCode::InvalidArgument, t.line, key_path_child(path, "name"),
                fmt::format("sensor name \"{}\" is used twice", s.name));
      }
      s.channel = channel(t);
      if (!channels.insert(s.channel).second) {
        fail_at(ErrorCode::InvalidArgument, t.line, key_path_child(path, "channel"),
                fmt::format("channel {} is used by two sensors", s.channel));
      }
      if (const std::optional<std::int64_t> dof = optional_integer(t, "dof", 5, 6)) s.dof = static_cast<int>(*dof);
      if (const toml::node* pose_node = find(t, "T_tool_sensor")) {
        s.T_tool_sensor = pose(*pose_node, key_path_child(path, "T_tool_sensor"));
        // A position without quaternion or rotation_deg: the orientation is not known.
        const toml::table* table = pose_node->as_table();
        s.orientation_known = table != nullptr && (table->contains("quaternion") || table->contains("rotation_deg"));
      }
      read_bool(t, "measured", s.measured);
      read_string(t, "provenance", false, s.provenance);
      tool.sensors.push_back(std::move(s));
    }
  }

  std::filesystem::path base_dir_;
};

/// A TOML string literal with the characters TOML needs escaped.
std::string toml_string(std::string_view text) {
  std::string out = "\"";
  for (const char c : text) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          out += fmt::format("\\u{:04x}", static_cast<unsigned>(c));
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string vector_text(const Eigen::Vector3d& v) { return fmt::format("[{}, {}, {}]", v.x(), v.y(), v.z()); }

}  // namespace

Result<ToolDefinition> parse_tool_file(std::string_view text, std::string_view source,
                                       const std::filesystem::path& base_dir) {
  auto tool = detail::read_toml_document<ToolDefinition>(
      text, source, [&](const toml::table& root) { return ToolFileReader{std::string(source), base_dir}.read(root); });
  if (!tool) return tool;
  if (auto v = validate(*tool); !v) return std::unexpected(v.error().with_context(source));
  return tool;
}

Result<ToolDefinition> read_tool_file(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path)) return fail(ErrorCode::NotFound, fmt::format("{}: no such tool file", path.string()));
  Result<std::string> text = read_text_file(path);
  if (!text) return std::unexpected(text.error());
  return parse_tool_file(*text, path.string(), path.parent_path());
}

std::string format_tool_file(const ToolDefinition& tool) {
  std::string out = "# hybridtrack tool definition (docs/file-formats.md)\n";
  out += fmt::format("format = \"{}\"\nversion = {}\nname = {}\n", kToolFileFormat, kToolFileVersion, toml_string(tool.name));
  if (tool.optical) {
    out += fmt::format("\n[optical]\nchannel = {}\n", tool.optical->channel);
    if (!tool.optical->rom_file.empty()) out += fmt::format("rom = {}\n", toml_string(tool.optical->rom_file));
    if (!tool.optical->markers_mm.empty()) {
      out += "markers_mm = [";
      for (std::size_t i = 0; i < tool.optical->markers_mm.size(); ++i) {
        out += (i ? ", " : "") + vector_text(tool.optical->markers_mm[i]);
      }
      out += "]\n";
    }
  }
  for (const ToolSensor& s : tool.sensors) {
    const Eigen::Quaterniond q = s.T_tool_sensor.rotation();
    out += fmt::format("\n[[sensors]]\nname = {}\nchannel = {}\ndof = {}\n", toml_string(s.name), s.channel, s.dof);
    if (s.orientation_known) {
      out += fmt::format("T_tool_sensor = {{ position_mm = {}, quaternion = [{}, {}, {}, {}] }}\n",
                         vector_text(s.T_tool_sensor.translation()), q.w(), q.x(), q.y(), q.z());
    } else {
      out += fmt::format("T_tool_sensor = {{ position_mm = {} }}\n", vector_text(s.T_tool_sensor.translation()));
    }
    out += fmt::format("measured = {}\n", s.measured ? "true" : "false");
    if (!s.provenance.empty()) out += fmt::format("provenance = {}\n", toml_string(s.provenance));
  }
  if (tool.p_tip_in_tool_mm) {
    out += fmt::format("\n[tip]\nposition_mm = {}\n", vector_text(*tool.p_tip_in_tool_mm));
    if (!tool.tip_provenance.empty()) out += fmt::format("provenance = {}\n", toml_string(tool.tip_provenance));
  }
  if (tool.limits.error_limit_mm) out += fmt::format("\n[limits]\nerror_limit_mm = {}\n", *tool.limits.error_limit_mm);
  return out;
}

Result<void> write_tool_file(const std::filesystem::path& path, const ToolDefinition& tool) {
  if (auto v = validate(tool); !v) return v;
  return write_text_file_atomic(path, format_tool_file(tool));
}

}  // namespace hybridtrack::io
