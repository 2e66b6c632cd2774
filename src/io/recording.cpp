#include "hybridtrack/io/recording.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <charconv>
#include <iterator>
#include <utility>

#include "recording_format.hpp"
#include "sequence_text.hpp"

namespace hybridtrack::io {
namespace detail {
namespace {

constexpr std::array<Source, 4> kSources{Source::None, Source::Optical, Source::Em, Source::Fused};

Result<std::uint32_t> parse_id(std::string_view text, std::string_view entry) {
  std::uint32_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size()) {
    return fail(ErrorCode::Parse,
                fmt::format("tool '{}': '{}' is not an id (an unsigned 32-bit integer)", quote(entry), quote(text)));
  }
  return value;
}

}  // namespace

bool is_plain_name(std::string_view name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u < 0x80 && std::isalnum(u) != 0;
  });
}

void append_sample_field_name(std::string& out, const RecordingInfo& info, std::uint32_t device_id,
                              std::uint32_t sensor_id) {
  if (device_id == info.optical_device) {
    for (const RecordingTool& tool : info.tools) {
      if (tool.optical_id == sensor_id) {
        out += tool.name;
        out += "ToOptical";
        return;
      }
    }
  }
  if (device_id == info.em_device) {
    for (const RecordingTool& tool : info.tools) {
      const auto it = std::find(tool.em_ids.begin(), tool.em_ids.end(), sensor_id);
      if (it != tool.em_ids.end()) {
        fmt::format_to(std::back_inserter(out), "{}Sensor{}ToEm", tool.name, it - tool.em_ids.begin());
        return;
      }
    }
  }
  fmt::format_to(std::back_inserter(out), "Device{}Sensor{}", device_id, sensor_id);
}

std::string format_tools(const std::vector<RecordingTool>& tools) {
  std::string out;
  for (const RecordingTool& tool : tools) {
    if (!out.empty()) out += ';';
    out += tool.name;
    out += ':';
    out += tool.optical_id ? std::to_string(*tool.optical_id) : std::string("-");
    out += ':';
    for (std::size_t j = 0; j < tool.em_ids.size(); ++j) {
      if (j > 0) out += ',';
      out += std::to_string(tool.em_ids[j]);
    }
  }
  return out;
}

Result<std::vector<RecordingTool>> parse_tools(std::string_view text) {
  std::vector<RecordingTool> tools;
  text = trim(text);
  while (!text.empty()) {
    const auto semicolon = text.find(';');
    const std::string_view entry = trim(text.substr(0, semicolon));
    text = semicolon == std::string_view::npos ? std::string_view{} : text.substr(semicolon + 1);
    const auto first = entry.find(':');
    const auto second = first == std::string_view::npos ? first : entry.find(':', first + 1);
    if (second == std::string_view::npos || entry.find(':', second + 1) != std::string_view::npos) {
      return fail(ErrorCode::Parse,
                  fmt::format("tool '{}': expected 'Name:optical_id:em_id,em_id' (two ':')", quote(entry)));
    }
    RecordingTool tool;
    tool.name = std::string(entry.substr(0, first));
    if (!is_plain_name(tool.name)) {
      return fail(ErrorCode::Parse,
                  fmt::format("tool '{}': name '{}' is not letters and digits", quote(entry), quote(tool.name)));
    }
    for (const RecordingTool& earlier : tools) {
      if (earlier.name == tool.name) {
        return fail(ErrorCode::Parse, fmt::format("tool '{}' is listed twice", tool.name));
      }
    }
    const std::string_view optical = entry.substr(first + 1, second - first - 1);
    if (optical != "-") {
      auto id = parse_id(optical, entry);
      if (!id) return std::unexpected(std::move(id.error()));
      tool.optical_id = *id;
    }
    std::string_view ems = entry.substr(second + 1);
    while (!ems.empty()) {
      const auto comma = ems.find(',');
      auto id = parse_id(ems.substr(0, comma), entry);
      if (!id) return std::unexpected(std::move(id.error()));
      tool.em_ids.push_back(*id);
      if (comma == std::string_view::npos) break;
      ems = ems.substr(comma + 1);
      if (ems.empty()) return fail(ErrorCode::Parse, fmt::format("tool '{}': empty EM sensor id", quote(entry)));
    }
    tools.push_back(std::move(tool));
  }
  return tools;
}

std::optional<Source> source_from_text(std::string_view text) {
  for (const Source source : kSources) {
    if (to_string(source) == text) return source;
  }
  return std::nullopt;
}

}  // namespace detail

namespace {

/// The same double, bit for bit (so NaN joins NaN and -0 does not join 0).
bool same_time(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

/// Why `text` (the value of header key `key`) cannot be written so that it reads back the
/// same, or an empty string.
std::string bad_text(std::string_view key, std::string_view text) {
  if (text.find_first_of("\r\n") != std::string_view::npos) {
    return fmt::format("{} '{}' contains a line break", key, detail::quote(text));
  }
  if (detail::trim(text) != text) return fmt::format("{} '{}' has blanks at its ends", key, detail::quote(text));
  return {};
}

/// Why `info` cannot be recorded, or an empty string.
std::string bad_info(const RecordingInfo& info) {
  for (const auto& [key, text] : {std::pair<std::string_view, std::string_view>{"scenario", info.scenario},
                                  {"mode", info.mode},
                                  {"calibration", info.calibration}}) {
    if (auto why = bad_text(key, text); !why.empty()) return why;
  }
  if (!detail::is_plain_name(info.reference)) {
    return fmt::format("reference '{}' is not a name of letters and digits", detail::quote(info.reference));
  }
  for (std::size_t i = 0; i < info.tools.size(); ++i) {
    const RecordingTool& tool = info.tools[i];
    if (!detail::is_plain_name(tool.name)) {
      return fmt::format("tool {}: name '{}' is not letters and digits (and not empty)", i, detail::quote(tool.name));
    }
    for (std::size_t j = 0; j < i; ++j) {
      const RecordingTool& other = info.tools[j];
      if (other.name == tool.name) return fmt::format("tool name '{}' is repeated (tools {} and {})", tool.name, j, i);
      if (tool.optical_id && other.optical_id == tool.optical_id) {
        return fmt::format("optical handle {} belongs to two tools ('{}' and '{}')", *tool.optical_id, other.name,
                           tool.name);
      }
    }
    for (std::size_t k = 0; k < tool.em_ids.size(); ++k) {
      const std::uint32_t id = tool.em_ids[k];
      for (std::size_t j = 0; j <= i; ++j) {
        const auto& ids = info.tools[j].em_ids;
        const auto end = j == i ? ids.begin() + static_cast<std::ptrdiff_t>(k) : ids.end();
        if (std::find(ids.begin(), end, id) != end) {
          return fmt::format("EM sensor {} is listed twice ('{}' and '{}')", id, info.tools[j].name, tool.name);
        }
      }
    }
  }
  return {};
}

}  // namespace

std::size_t Recording::sample_count() const {
  std::size_t n = 0;
  for (const RecordedEvent& event : events) {
    if (event.kind == RecordedEvent::Kind::Samples) n += event.samples.size();
  }
  return n;
}

std::size_t Recording::pose_set_count() const {
  return static_cast<std::size_t>(std::count_if(events.begin(), events.end(), [](const RecordedEvent& event) {
    return event.kind == RecordedEvent::Kind::Poses;
  }));
}

std::string sample_field_name(const RecordingInfo& info, std::uint32_t device_id, std::uint32_t sensor_id) {
  std::string out;
  detail::append_sample_field_name(out, info, device_id, sensor_id);
  return out;
}

std::string pose_field_name(const RecordingInfo& info, std::size_t tool) {
  if (tool >= info.tools.size()) return fmt::format("Tool{}To{}", tool, info.reference);
  // The reference tool itself is served in the tracker's frame.
  const std::string& name = info.tools[tool].name;
  return name + "To" + (name == info.reference ? std::string("Tracker") : info.reference);
}

Result<RecordingWriter> RecordingWriter::create(const std::filesystem::path& path, const RecordingInfo& info) {
  if (auto why = bad_info(info); !why.empty()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: cannot record: {}", path.string(), why));
  }
  const std::vector<std::pair<std::string, std::string>> header{
      {std::string(detail::kRecordingKey), std::string(detail::kRecordingVersion)},
      {std::string(detail::kScenarioKey), info.scenario},
      {std::string(detail::kSeedKey), std::to_string(info.seed)},
      {std::string(detail::kModeKey), info.mode},
      {std::string(detail::kCalibrationKey), info.calibration},
      {std::string(detail::kReferenceKey), info.reference},
      {std::string(detail::kOpticalDeviceKey), std::to_string(info.optical_device)},
      {std::string(detail::kEmDeviceKey), std::to_string(info.em_device)},
      {std::string(detail::kUtcStartKey), fmt::format("{}", info.utc_start_s)},
      {std::string(detail::kToolsKey), detail::format_tools(info.tools)},
  };
  auto writer = SequenceWriter::create(path, header);
  if (!writer) return std::unexpected(std::move(writer.error()));
  return RecordingWriter(std::move(*writer), info);
}

RecordingWriter::RecordingWriter(SequenceWriter writer, RecordingInfo info)
    : writer_(std::move(writer)), info_(std::move(info)) {
  pose_names_.reserve(info_.tools.size());
  for (std::size_t k = 0; k < info_.tools.size(); ++k) pose_names_.push_back(pose_field_name(info_, k));
  tool_written_.assign(info_.tools.size(), 0);
  open_sensors_.reserve(64);
  name_.reserve(128);
  field_.reserve(160);
}

RecordingWriter::RecordingWriter(RecordingWriter&& other) noexcept
    : writer_(std::move(other.writer_)),
      info_(std::move(other.info_)),
      pose_names_(std::move(other.pose_names_)),
      open_sensors_(std::move(other.open_sensors_)),
      tool_written_(std::move(other.tool_written_)),
      name_(std::move(other.name_)),
      field_(std::move(other.field_)),
      dropped_poses_(std::exchange(other.dropped_poses_, 0)),
      sample_frame_open_(std::exchange(other.sample_frame_open_, false)),
      open_device_(other.open_device_),
      open_source_(other.open_source_),
      open_host_s_(other.open_host_s_),
      open_device_s_(other.open_device_s_) {}

RecordingWriter& RecordingWriter::operator=(RecordingWriter&& other) noexcept {
  if (this != &other) {
    (void)close();
    writer_ = std::move(other.writer_);
    info_ = std::move(other.info_);
    pose_names_ = std::move(other.pose_names_);
    open_sensors_ = std::move(other.open_sensors_);
    tool_written_ = std::move(other.tool_written_);
    name_ = std::move(other.name_);
    field_ = std::move(other.field_);
    dropped_poses_ = std::exchange(other.dropped_poses_, 0);
    sample_frame_open_ = std::exchange(other.sample_frame_open_, false);
    open_device_ = other.open_device_;
    open_source_ = other.open_source_;
    open_host_s_ = other.open_host_s_;
    open_device_s_ = other.open_device_s_;
  }
  return *this;
}

RecordingWriter::~RecordingWriter() {
  (void)close();
}

void RecordingWriter::add_named(std::string_view base, std::string_view suffix, std::string_view value) {
  field_.assign(base);
  field_ += suffix;
  writer_.add_field(field_, value);
}

void RecordingWriter::add_named(std::string_view base, std::string_view suffix, double value) {
  field_.assign(base);
  field_ += suffix;
  writer_.add_number(field_, value);
}

void RecordingWriter::add_integer(std::string_view name, std::uint64_t value) {
  std::array<char, 24> digits{};
  const auto end = fmt::format_to_n(digits.data(), digits.size(), "{}", value).out;
  writer_.add_field(name, std::string_view(digits.data(), static_cast<std::size_t>(end - digits.data())));
}

void RecordingWriter::add_sample(const Sample& sample) {
  const bool joins = sample_frame_open_ && sample.device_id == open_device_ && sample.source == open_source_ &&
                     same_time(sample.time.host_s, open_host_s_) && same_time(sample.time.device_s, open_device_s_) &&
                     std::find(open_sensors_.begin(), open_sensors_.end(), sample.sensor_id) == open_sensors_.end();
  if (!joins) {
    end_sample_frame();
    writer_.begin_frame();
    writer_.add_number(detail::kTimestamp, sample.time.host_s);
    add_integer(detail::kFrameNumberField, writer_.frames());
    add_integer(detail::kDeviceIdField, sample.device_id);
    writer_.add_field(detail::kSourceField, to_string(sample.source));
    writer_.add_number(detail::kDeviceTimestampField, sample.time.device_s);
    sample_frame_open_ = true;
    open_device_ = sample.device_id;
    open_source_ = sample.source;
    open_host_s_ = sample.time.host_s;
    open_device_s_ = sample.time.device_s;
    open_sensors_.clear();
  }
  open_sensors_.push_back(sample.sensor_id);
  name_.clear();
  detail::append_sample_field_name(name_, info_, sample.device_id, sample.sensor_id);
  field_.assign(name_);
  field_ += detail::kTransformSuffix;
  writer_.add_matrix(field_, sample.pose);
  add_named(name_, detail::kTransformStatusSuffix, to_string(sample.status));
  add_named(name_, detail::kErrorSuffix, sample.error_mm);
  add_named(name_, detail::kQualitySuffix, sample.device_quality);
}

void RecordingWriter::end_sample_frame() {
  if (!sample_frame_open_) return;
  writer_.add_field(detail::kEventField, detail::kSamplesEvent);
  writer_.end_frame();
  sample_frame_open_ = false;
}

void RecordingWriter::add_pose_set(std::span<const ToolPose> poses) {
  end_sample_frame();
  if (poses.empty()) return;
  const double t_s = poses.front().t_s;
  writer_.begin_frame();
  writer_.add_number(detail::kTimestamp, t_s);
  add_integer(detail::kFrameNumberField, writer_.frames());
  std::fill(tool_written_.begin(), tool_written_.end(), std::uint8_t{0});
  for (const ToolPose& pose : poses) {
    if (pose.tool >= tool_written_.size() || tool_written_[pose.tool] != 0) {
      ++dropped_poses_;
      continue;
    }
    tool_written_[pose.tool] = 1;
    const std::string& name = pose_names_[pose.tool];
    field_.assign(name);
    field_ += detail::kTransformSuffix;
    writer_.add_matrix(field_, pose.T_ref_tool);
    add_named(name, detail::kTransformStatusSuffix, to_string(pose.status));
    add_named(name, detail::kPoseSourceSuffix, to_string(pose.source));
    add_named(name, detail::kErrorBoundSuffix, pose.error_bound_mm);
    add_named(name, detail::kAgeSuffix, pose.age_s);
    field_.assign(name);
    field_ += detail::kFlagsSuffix;
    add_integer(field_, pose.flags);
    if (!same_time(pose.t_s, t_s)) add_named(name, detail::kTimeSuffix, pose.t_s);
  }
  writer_.add_field(detail::kEventField, detail::kPosesEvent);
  writer_.end_frame();
}

Result<void> RecordingWriter::flush() {
  end_sample_frame();
  return writer_.flush();
}

Result<void> RecordingWriter::close() {
  end_sample_frame();
  return writer_.close();
}

std::size_t RecordingWriter::frames() const noexcept {
  return writer_.frames() + (sample_frame_open_ ? 1 : 0);
}

RecordingTool recording_tool(const ToolDefinition& tool) {
  return RecordingTool{tool.name, optical_channel(tool), em_channels(tool)};
}

bool same_channels(const RecordingTool& recorded, const ToolDefinition& tool) {
  return recording_tool(tool) == recorded;
}

}  // namespace hybridtrack::io
