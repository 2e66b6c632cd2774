#include "hybridtrack/session/run_config.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <cmath>
#include <cstdint>
#include <exception>
#include <initializer_list>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>

#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/io/toml_text.hpp"
#include "hybridtrack/io/toml_reader.hpp"

namespace hybridtrack::session {
namespace {

using io::TomlTable;
using io::detail::Domain;
using io::key_path_child;
using io::key_path_element;
using io::toml_line;
using io::toml_value_text;
using io::read_text_file;

/// Builds a `RunConfig` from a parsed document; every failure throws `TomlReadError`.
class RunConfigReader : public io::detail::TomlReader {
 public:
  using TomlReader::TomlReader;

  RunConfig read(const toml::table& root) const;

 private:
  // ---- sections ------------------------------------------------------------------------
  void read_run(const TomlTable& table, RunConfig& config) const;
  void read_simulation(const TomlTable& table, SimulationConfig& config) const;
  void read_calibration(const TomlTable& table, CalibrationConfig& config) const;
  void read_devices(const TomlTable& table, RunConfig& config) const;
  void read_device(const TomlTable& table, DeviceConfig& config) const;
  void read_fusion(const TomlTable& table, FusionConfig& config) const;
  void read_tools(const TomlTable& table, ToolsConfig& config) const;
  /// The array of non-empty, distinct strings `key` (empty when absent).
  std::vector<std::string> unique_strings(const TomlTable& table, std::string_view key, std::string_view what) const;
  void read_output(const TomlTable& table, OutputConfig& config) const;
  void read_server(const TomlTable& table, ServerConfig& config) const;
};

void RunConfigReader::read_run(const TomlTable& table, RunConfig& config) const {
  check_keys(table, {"duration_s"});
  config.duration_s = optional_number(table, "duration_s", Domain::Positive);
}

void RunConfigReader::read_simulation(const TomlTable& table, SimulationConfig& config) const {
  check_keys(table, {"scenario", "seed", "speed"});
  read_string(table, "scenario", true, config.scenario);
  config.seed = optional_seed(table, "seed");
  read_number(table, "speed", Domain::NonNegative, config.speed);
}

void RunConfigReader::read_calibration(const TomlTable& table, CalibrationConfig& config) const {
  check_keys(table, {"file", "method", "cache_dir"});
  read_string(table, "file", false, config.file);
  read_choice(table, "method", {"nearest", "trilinear", "poly", "rbf"}, config.method);
  read_string(table, "cache_dir", false, config.cache_dir);
}

void RunConfigReader::read_devices(const TomlTable& table, RunConfig& config) const {
  check_keys(table, {"optical", "em"});
  if (const std::optional<TomlTable> optical = optional_table(table, "optical")) read_device(*optical, config.optical);
  if (const std::optional<TomlTable> em = optional_table(table, "em")) read_device(*em, config.em);
}

void RunConfigReader::read_device(const TomlTable& table, DeviceConfig& config) const {
  check_keys(table, {"driver", "latency_s", "latency_sd_s", "port", "tcp", "baud", "error_mm", "birds", "format", "scale_in",
                     "hemisphere", "acquisition", "tool_files", "reply", "file", "file_format", "counter_rate_hz",
                     "time_offset_s", "plus_frame", "plus_transforms"});
  read_choice(table, "driver", {"sim", "fob", "ndi", "replay"}, config.driver);
  config.latency_s = optional_number(table, "latency_s", Domain::NonNegative);
  config.latency_sd_s = optional_number(table, "latency_sd_s", Domain::NonNegative);
  config.error_mm = optional_number(table, "error_mm", Domain::Positive);
  read_string(table, "port", true, config.port);
  read_string(table, "tcp", true, config.tcp);
  read_string(table, "file", true, config.file);
  read_choice(table, "file_format", {"recording", "device-csv", "ndi-track", "plus"}, config.file_format);
  read_string(table, "plus_frame", true, config.plus_frame);
  config.counter_rate_hz = optional_number(table, "counter_rate_hz", Domain::Positive);
  read_number(table, "time_offset_s", Domain::Any, config.time_offset_s);
  if (const std::optional<std::int64_t> baud = optional_integer(table, "baud", 50, 4'000'000)) {
    config.baud = static_cast<int>(*baud);
  }
  if (const std::optional<std::int64_t> birds = optional_integer(table, "birds", 1, 14)) {
    config.birds = static_cast<std::size_t>(*birds);
  }
  if (const toml::node* node = find(table, "scale_in")) {
    const std::int64_t scale = *optional_integer(table, "scale_in", 36, 72);
    if (scale != 36 && scale != 72) fail_value(*node, key_path_child(table.path, "scale_in"), "36 or 72");
    config.scale_in = static_cast<int>(scale);
  }
  read_choice(table, "format", {"position/angles", "position/matrix", "position/quaternion"}, config.format);
  read_choice(table, "hemisphere", {"forward", "aft", "upper", "lower", "left", "right"}, config.hemisphere);
  read_choice(table, "acquisition", {"stream", "point"}, config.acquisition);
  read_choice(table, "reply", {"bx", "tx"}, config.reply);
  if (find(table, "plus_transforms") != nullptr) {
    config.plus_transforms = unique_strings(table, "plus_transforms", "transform names (\"StylusToTracker\")");
  }
  if (find(table, "tool_files") != nullptr) config.tool_files = unique_strings(table, "tool_files", "file paths");

  // Each key belongs to a driver; a required one must be there.
  const auto only_for = [&](std::string_view key, std::initializer_list<std::string_view> drivers) {
    const toml::node* node = find(table, key);
    if (node == nullptr) return;
    for (const std::string_view d : drivers) {
      if (config.driver == d) return;
    }
    std::string list;
    for (const std::string_view d : drivers) list += (list.empty() ? "" : " or ") + std::string(d);
    fail_at(ErrorCode::InvalidArgument, toml_line(*node), key_path_child(table.path, key),
            fmt::format("only for driver {}, but driver is \"{}\"", list, config.driver));
  };
  only_for("port", {"fob", "ndi"});
  only_for("baud", {"fob", "ndi"});
  only_for("error_mm", {"fob", "ndi", "replay"});
  only_for("tcp", {"ndi"});
  for (const std::string_view key : {"birds", "format", "scale_in", "hemisphere", "acquisition"}) only_for(key, {"fob"});
  only_for("tool_files", {"ndi"});
  only_for("reply", {"ndi"});
  only_for("file", {"replay"});
  only_for("file_format", {"replay"});
  only_for("counter_rate_hz", {"replay"});
  only_for("time_offset_s", {"replay"});
  only_for("plus_frame", {"replay"});
  only_for("plus_transforms", {"replay"});
  const auto missing = [&](std::string_view what) {
    fail_at(ErrorCode::InvalidArgument, table.line, table.path, fmt::format("driver \"{}\" needs {}", config.driver, what));
  };
  if (config.driver == "fob" && config.port.empty()) missing("port (the serial port)");
  if (config.driver == "ndi" && config.port.empty() == config.tcp.empty()) missing("either port (serial) or tcp (\"host:port\")");
  if (config.driver == "replay" && config.file.empty()) missing("file (a recording)");
  if (config.driver == "replay" && config.file_format == "ndi-track" && !config.counter_rate_hz) {
    missing("counter_rate_hz for an ndi-track file (the export has no clock: Polaris 60, Aurora 320)");
  }
  if (config.driver == "replay" && config.file_format == "plus" && config.plus_frame.empty()) {
    missing("plus_frame for a plus file (the device's ToolReferenceFrame: its transforms are <Tool>To<plus_frame>)");
  }
  if (config.file_format != "plus") {
    for (const std::string_view key : {"plus_frame", "plus_transforms"}) {
      if (const toml::node* node = find(table, key)) {
        fail_at(ErrorCode::InvalidArgument, toml_line(*node), key_path_child(table.path, key),
                fmt::format("only for file_format \"plus\", but file_format is \"{}\"", config.file_format));
      }
    }
  }
}

void RunConfigReader::read_fusion(const TomlTable& table, FusionConfig& config) const {
  check_keys(table, {"mode", "reference", "error_limit_mm", "max_optical_age_s", "max_em_age_s", "missing_after_s",
                     "handover_s", "bias_time_constant_s", "calibrate_latency"});
  read_choice(table, "mode", {"fused", "arbitration"}, config.mode);
  read_string(table, "reference", true, config.reference);
  config.error_limit_mm = optional_number(table, "error_limit_mm", Domain::Positive);
  config.max_optical_age_s = optional_number(table, "max_optical_age_s", Domain::Positive);
  config.max_em_age_s = optional_number(table, "max_em_age_s", Domain::Positive);
  config.missing_after_s = optional_number(table, "missing_after_s", Domain::Positive);
  config.handover_s = optional_number(table, "handover_s", Domain::NonNegative);
  config.bias_time_constant_s = optional_number(table, "bias_time_constant_s", Domain::Positive);
  read_bool(table, "calibrate_latency", config.calibrate_latency);

  // A measurement goes Stale before it goes Missing, never the other way round.
  if (config.missing_after_s) {
    const toml::node& missing = *find(table, "missing_after_s");
    const std::string path = key_path_child(table.path, "missing_after_s");
    for (const auto& [key, age] : {std::pair{std::string_view("max_optical_age_s"), config.max_optical_age_s},
                                   std::pair{std::string_view("max_em_age_s"), config.max_em_age_s}}) {
      if (age && *config.missing_after_s < *age) {
        fail_value(missing, path, fmt::format(">= {} = {}", key_path_child(table.path, key), *age));
      }
    }
  }
}

void RunConfigReader::read_tools(const TomlTable& table, ToolsConfig& config) const {
  check_keys(table, {"track", "files"});
  config.track = unique_strings(table, "track", "tool names");
  config.files = unique_strings(table, "files", "tool file paths");
}

std::vector<std::string> RunConfigReader::unique_strings(const TomlTable& table, std::string_view key,
                                                         std::string_view what) const {
  const toml::node* node = find(table, key);
  if (node == nullptr) return {};
  const std::string path = key_path_child(table.path, key);
  const toml::array* array = node->as_array();
  if (array == nullptr) fail_type(*node, path, fmt::format("an array of {}", what));
  std::set<std::string> seen;
  std::vector<std::string> out;
  for (std::size_t i = 0; i < array->size(); ++i) {
    const toml::node& item = (*array)[i];
    std::string value = non_empty_string(item, key_path_element(path, i));
    if (!seen.insert(value).second) {
      fail_at(ErrorCode::InvalidArgument, toml_line(item), key_path_element(path, i),
              fmt::format("{} is listed twice", toml_value_text(item)));
    }
    out.push_back(std::move(value));
  }
  return out;
}

void RunConfigReader::read_output(const TomlTable& table, OutputConfig& config) const {
  check_keys(table, {"view", "poses_csv", "summary_json", "record"});
  read_choice(table, "view", {"auto", "live", "lines", "none"}, config.view);
  read_string(table, "poses_csv", false, config.poses_csv);
  read_string(table, "summary_json", false, config.summary_json);
  read_string(table, "record", false, config.record);
}

void RunConfigReader::read_server(const TomlTable& table, ServerConfig& config) const {
  check_keys(table,
             {"enabled", "host", "port", "max_rate_hz", "valid_transforms_only", "client_queue_messages", "max_clients"});
  read_bool(table, "enabled", config.enabled);
  read_string(table, "host", true, config.host);
  if (const toml::node* node = find(table, "port")) {
    const std::string path = key_path_child(table.path, "port");
    const auto* i = node->as_integer();
    if (i == nullptr) fail_type(*node, path, "an integer");
    if (i->get() < 0 || i->get() > 65535) fail_value(*node, path, "a port number from 0 to 65535");
    config.port = static_cast<std::uint16_t>(i->get());
  }
  read_number(table, "max_rate_hz", Domain::NonNegative, config.max_rate_hz);
  read_bool(table, "valid_transforms_only", config.valid_transforms_only);
  if (const auto n = optional_integer(table, "client_queue_messages", 1, 1'000'000)) {
    config.client_queue_messages = static_cast<std::size_t>(*n);
  }
  if (const auto n = optional_integer(table, "max_clients", 1, 1024)) config.max_clients = static_cast<std::size_t>(*n);
}

RunConfig RunConfigReader::read(const toml::table& root) const {
  const TomlTable top{&root, "", 0};
  check_keys(top, {"run", "simulation", "calibration", "devices", "fusion", "tools", "output", "server"});
  RunConfig config;
  if (const std::optional<TomlTable> t = optional_table(top, "run")) read_run(*t, config);
  if (const std::optional<TomlTable> t = optional_table(top, "simulation")) read_simulation(*t, config.simulation);
  if (const std::optional<TomlTable> t = optional_table(top, "calibration")) read_calibration(*t, config.calibration);
  if (const std::optional<TomlTable> t = optional_table(top, "devices")) read_devices(*t, config);
  if (const std::optional<TomlTable> t = optional_table(top, "fusion")) read_fusion(*t, config.fusion);
  if (const std::optional<TomlTable> t = optional_table(top, "tools")) read_tools(*t, config.tools);
  if (const std::optional<TomlTable> t = optional_table(top, "output")) read_output(*t, config.output);
  if (const std::optional<TomlTable> t = optional_table(top, "server")) read_server(*t, config.server);
  return config;
}

}  // namespace

Result<RunConfig> parse_run_config(std::string_view text, std::string_view source) {
  return io::detail::read_toml_document<RunConfig>(text, source, [&](const toml::table& root) {
    return RunConfigReader{std::string(source)}.read(root);
  });
}

Result<RunConfig> read_run_config(const std::filesystem::path& path) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (status.type() == std::filesystem::file_type::not_found) {
    return fail(ErrorCode::NotFound, fmt::format("{}: no such configuration file", path.string()));
  }
  Result<std::string> text = read_text_file(path);
  if (!text) return std::unexpected(text.error());
  Result<RunConfig> config = parse_run_config(*text, path.string());
  if (config) resolve_input_paths(*config, path.parent_path());
  return config;
}

void resolve_input_paths(RunConfig& config, const std::filesystem::path& base) {
  const auto resolve = [&base](std::string& p) {
    if (!p.empty() && std::filesystem::path(p).is_relative()) p = (base / p).lexically_normal().string();
  };
  resolve(config.calibration.file);
  for (std::string& f : config.tools.files) resolve(f);
  for (DeviceConfig* d : {&config.optical, &config.em}) {
    for (std::string& f : d->tool_files) resolve(f);
    resolve(d->file);
  }
}

}  // namespace hybridtrack::session
