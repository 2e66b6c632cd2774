// Reading hybridtrack's session recordings back (read_recording, recording_from_sequence).

#include <fmt/format.h>

#include <charconv>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "hybridtrack/io/recording.hpp"
#include "recording_format.hpp"
#include "sequence_text.hpp"

namespace hybridtrack::io {
namespace {

using detail::frame_context;
using detail::quote;

/// The whole of `text` (trimmed) as a T, or nullopt.
template <class T>
std::optional<T> parse_whole(std::string_view text) {
  text = detail::trim(text);
  T value{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size()) return std::nullopt;
  return value;
}

/// A number as written by `SequenceWriter::add_number`: any double, "inf", "-inf" and "nan"
/// included.
std::optional<double> parse_real(std::string_view text) {
  return parse_whole<double>(text);
}

template <class T>
std::optional<T> parse_unsigned(std::string_view text) {
  return parse_whole<T>(text);
}

std::string_view source_of(const SequenceFile& file) {
  return file.source_name.empty() ? std::string_view("recording") : std::string_view(file.source_name);
}

/// A header value that every recording has.
Result<std::string_view> header_text(const SequenceFile& file, std::string_view key) {
  if (auto value = file.header_value(key)) return *value;
  return fail(ErrorCode::Parse, fmt::format("{}: header key '{}' is missing", source_of(file), key));
}

template <class T>
Result<T> header_unsigned(const SequenceFile& file, std::string_view key) {
  auto text = header_text(file, key);
  if (!text) return std::unexpected(std::move(text.error()));
  if (auto value = parse_unsigned<T>(*text)) return *value;
  return fail(ErrorCode::Parse, fmt::format("{}: header key '{}': '{}' is not an unsigned integer of {} bits",
                                            source_of(file), key, quote(*text), 8 * sizeof(T)));
}

Result<RecordingInfo> parse_info(const SequenceFile& file) {
  RecordingInfo info;
  const auto text = [&](std::string_view key, std::string& out) -> Result<void> {
    auto value = header_text(file, key);
    if (!value) return std::unexpected(std::move(value.error()));
    out = std::string(*value);
    return {};
  };
  if (auto r = text(detail::kScenarioKey, info.scenario); !r) return std::unexpected(std::move(r.error()));
  if (auto r = text(detail::kModeKey, info.mode); !r) return std::unexpected(std::move(r.error()));
  if (auto r = text(detail::kCalibrationKey, info.calibration); !r) return std::unexpected(std::move(r.error()));
  if (auto r = text(detail::kReferenceKey, info.reference); !r) return std::unexpected(std::move(r.error()));
  if (!detail::is_plain_name(info.reference)) {
    return fail(ErrorCode::Parse, fmt::format("{}: header key '{}': '{}' is not a name of letters and digits",
                                              source_of(file), detail::kReferenceKey, quote(info.reference)));
  }
  auto seed = header_unsigned<std::uint64_t>(file, detail::kSeedKey);
  if (!seed) return std::unexpected(std::move(seed.error()));
  info.seed = *seed;
  auto optical = header_unsigned<std::uint32_t>(file, detail::kOpticalDeviceKey);
  if (!optical) return std::unexpected(std::move(optical.error()));
  info.optical_device = *optical;
  auto em = header_unsigned<std::uint32_t>(file, detail::kEmDeviceKey);
  if (!em) return std::unexpected(std::move(em.error()));
  info.em_device = *em;
  auto utc = header_text(file, detail::kUtcStartKey);
  if (!utc) return std::unexpected(std::move(utc.error()));
  const auto utc_s = parse_real(*utc);
  if (!utc_s) {
    return fail(ErrorCode::Parse, fmt::format("{}: header key '{}': '{}' is not a number", source_of(file),
                                              detail::kUtcStartKey, quote(*utc)));
  }
  info.utc_start_s = *utc_s;
  auto tools_text = header_text(file, detail::kToolsKey);
  if (!tools_text) return std::unexpected(std::move(tools_text.error()));
  auto tools = detail::parse_tools(*tools_text);
  if (!tools) {
    return std::unexpected(
        tools.error().with_context(fmt::format("{}: header key '{}'", source_of(file), detail::kToolsKey)));
  }
  info.tools = std::move(*tools);
  return info;
}

/// Where a sample name N points: the device its frame must come from and the sensor.
struct SensorRef {
  std::uint32_t device = 0;
  std::uint32_t sensor = 0;
};

/// Reads the fields of one frame. The first failure is kept (naming the frame and field) and
/// later reads give placeholders, so a caller reads all it needs and checks `error()` once.
class FrameReader {
 public:
  FrameReader(const SequenceFile& file, const SequenceFrame& frame) : file_(file), frame_(frame) {}

  /// The field `<base><suffix>`; empty (and an error) when the frame has none.
  std::string_view text(std::string_view base, std::string_view suffix = {}) {
    name_.assign(base);
    name_ += suffix;
    if (auto value = frame_.field(name_)) return *value;
    note(fmt::format("{}: no such field in this frame", context()));
    return {};
  }

  /// Whether the frame has the field `<base><suffix>`.
  [[nodiscard]] bool has(std::string_view base, std::string_view suffix) {
    name_.assign(base);
    name_ += suffix;
    return frame_.field(name_).has_value();
  }

  double real(std::string_view base, std::string_view suffix = {}) {
    const auto value = text(base, suffix);
    if (error_) return 0.0;
    if (auto x = parse_real(value)) return *x;
    note(fmt::format("{}: '{}' is not a number", context(), quote(value)));
    return 0.0;
  }

  std::uint32_t u32(std::string_view base, std::string_view suffix = {}) {
    const auto value = text(base, suffix);
    if (error_) return 0;
    if (auto x = parse_unsigned<std::uint32_t>(value)) return *x;
    note(fmt::format("{}: '{}' is not an unsigned 32-bit integer", context(), quote(value)));
    return 0;
  }

  TrackingStatus status(std::string_view base) {
    const auto value = text(base, detail::kTransformStatusSuffix);
    return error_ ? TrackingStatus::Invalid : detail::status_from_text(value);
  }

  Source source(std::string_view base, std::string_view suffix = {}) {
    const auto value = text(base, suffix);
    if (error_) return Source::None;
    if (auto s = detail::source_from_text(value)) return *s;
    note(fmt::format("{}: '{}' is not a source (none, optical, em, fused)", context(), quote(value)));
    return Source::None;
  }

  /// The pose of the `...Transform` field `name` with text `value`.
  Pose pose(std::string_view name, std::string_view value) {
    if (error_) return Pose{};
    name_.assign(name);
    auto M = detail::parse_matrix(value);
    if (!M) {
      error_ = M.error().with_context(context());
      return Pose{};
    }
    auto T = Pose::from_matrix(*M, kTextRotationTolerance);
    if (!T) {
      note(fmt::format("{}: not a rigid transform: {}", context(), T.error().message));
      return Pose{};
    }
    return *T;
  }

  /// Records a failure about the field `field` unless one is recorded already.
  void fail_at(std::string_view field, std::string_view why) {
    name_.assign(field);
    note(fmt::format("{}: {}", context(), why));
  }

  [[nodiscard]] const std::optional<Error>& error() const { return error_; }

 private:
  void note(std::string message) {
    if (!error_) error_ = Error{ErrorCode::Parse, std::move(message)};
  }
  /// "rec.igs.mha: frame 12, field 'X'" for the field named last.
  [[nodiscard]] std::string context() const { return frame_context(file_, frame_.index, name_); }

  const SequenceFile& file_;
  const SequenceFrame& frame_;
  std::string name_;
  std::optional<Error> error_;
};

class RecordingDecoder {
 public:
  RecordingDecoder(const SequenceFile& file, const RecordingInfo& info) : file_(file), info_(info) {
    for (const RecordingTool& tool : info.tools) {
      if (tool.optical_id) sensors_[tool.name + "ToOptical"] = {info.optical_device, *tool.optical_id};
      for (std::size_t j = 0; j < tool.em_ids.size(); ++j) {
        sensors_.try_emplace(fmt::format("{}Sensor{}ToEm", tool.name, j), SensorRef{info.em_device, tool.em_ids[j]});
      }
    }
    for (std::size_t k = 0; k < info.tools.size(); ++k) tools_[pose_field_name(info, k)] = k;
  }

  Result<RecordedEvent> samples(const SequenceFrame& frame) const {
    FrameReader in(file_, frame);
    RecordedEvent event;
    event.kind = RecordedEvent::Kind::Samples;
    event.frame_index = frame.index;
    event.t_s = in.real(detail::kTimestamp);
    const std::uint32_t device = in.u32(detail::kDeviceIdField);
    const Source source = in.source(detail::kSourceField);
    const double device_s = in.real(detail::kDeviceTimestampField);
    for (const auto& [name, value] : frame.fields) {
      if (in.error()) break;
      if (!name.ends_with(detail::kTransformSuffix)) continue;
      const std::string_view base = std::string_view(name).substr(0, name.size() - detail::kTransformSuffix.size());
      Sample s;
      s.device_id = device;
      s.sensor_id = sensor_of(in, name, base, device);
      s.source = source;
      s.time = {device_s, event.t_s};
      s.pose = in.pose(name, value);
      s.status = in.status(base);
      s.error_mm = in.real(base, detail::kErrorSuffix);
      s.device_quality = in.real(base, detail::kQualitySuffix);
      event.samples.push_back(s);
    }
    if (const auto& e = in.error()) return std::unexpected(*e);
    return event;
  }

  Result<RecordedEvent> poses(const SequenceFrame& frame) const {
    FrameReader in(file_, frame);
    RecordedEvent event;
    event.kind = RecordedEvent::Kind::Poses;
    event.frame_index = frame.index;
    event.t_s = in.real(detail::kTimestamp);
    for (const auto& [name, value] : frame.fields) {
      if (in.error()) break;
      if (!name.ends_with(detail::kTransformSuffix)) continue;
      const std::string_view base = std::string_view(name).substr(0, name.size() - detail::kTransformSuffix.size());
      const auto tool = tools_.find(base);
      if (tool == tools_.end()) {
        in.fail_at(name, fmt::format("'{}' is not the pose of a tool of this recording (tools: {})", quote(base),
                                     detail::format_tools(info_.tools)));
        break;
      }
      ToolPose p;
      p.tool = static_cast<std::uint32_t>(tool->second);
      p.T_ref_tool = in.pose(name, value);
      p.status = in.status(base);
      p.source = in.source(base, detail::kPoseSourceSuffix);
      p.error_bound_mm = in.real(base, detail::kErrorBoundSuffix);
      p.age_s = in.real(base, detail::kAgeSuffix);
      p.flags = in.u32(base, detail::kFlagsSuffix);
      p.t_s = in.has(base, detail::kTimeSuffix) ? in.real(base, detail::kTimeSuffix) : event.t_s;
      event.poses.push_back(p);
    }
    if (const auto& e = in.error()) return std::unexpected(*e);
    return event;
  }

 private:
  /// The sensor id of sample name `base` (of the field `field`) in a frame of `device`.
  std::uint32_t sensor_of(FrameReader& in, std::string_view field, std::string_view base, std::uint32_t device) const {
    if (const auto it = sensors_.find(base); it != sensors_.end()) {
      if (it->second.device == device) return it->second.sensor;
      in.fail_at(field, fmt::format("'{}' is a sensor of device {}, but the frame is from device {}", quote(base),
                                    it->second.device, device));
      return 0;
    }
    // "Device<d>Sensor<s>"
    constexpr std::string_view kDevice = "Device";
    constexpr std::string_view kSensor = "Sensor";
    if (base.starts_with(kDevice)) {
      const std::string_view rest = base.substr(kDevice.size());
      const auto at = rest.find(kSensor);
      const auto d = at == std::string_view::npos ? std::nullopt : parse_unsigned<std::uint32_t>(rest.substr(0, at));
      const auto s = d ? parse_unsigned<std::uint32_t>(rest.substr(at + kSensor.size())) : std::nullopt;
      if (d && s && *d == device) return *s;
      if (d && s) {
        in.fail_at(field,
                   fmt::format("'{}' names device {}, but the frame is from device {}", quote(base), *d, device));
        return 0;
      }
    }
    in.fail_at(field, fmt::format("'{}' is neither a sensor of a tool of this recording (tools: {}) nor "
                                  "'Device<d>Sensor<s>'",
                                  quote(base), detail::format_tools(info_.tools)));
    return 0;
  }

  const SequenceFile& file_;
  const RecordingInfo& info_;
  std::map<std::string, SensorRef, std::less<>> sensors_;
  std::map<std::string, std::size_t, std::less<>> tools_;
};

/// A recording written by RecordingWriter. `dropped_frame`: set to the index of a last frame
/// without its HybridtrackEvent when the file was cut short.
Result<Recording> decode_recording(const SequenceFile& file, bool complete, std::optional<std::size_t>& dropped_frame) {
  const auto version = file.header_value(detail::kRecordingKey);
  if (version != detail::kRecordingVersion) {
    return fail(ErrorCode::Parse,
                fmt::format("{}: {} = '{}': not a version this reader knows (it reads {})", source_of(file),
                            detail::kRecordingKey, quote(version.value_or("")), detail::kRecordingVersion));
  }
  auto info = parse_info(file);
  if (!info) return std::unexpected(std::move(info.error()));
  Recording recording;
  recording.info = std::move(*info);
  const RecordingDecoder decoder(file, recording.info);
  recording.events.reserve(file.frames.size());
  for (std::size_t i = 0; i < file.frames.size(); ++i) {
    const SequenceFrame& frame = file.frames[i];
    const auto kind = frame.field(detail::kEventField);
    if (!kind) {
      if (!complete && i + 1 == file.frames.size()) {
        dropped_frame = frame.index;  // cut off before its last field
      } else {
        ++recording.skipped_frames;
      }
      continue;
    }
    Result<RecordedEvent> event = fail(ErrorCode::Parse, "");
    if (*kind == detail::kSamplesEvent) {
      event = decoder.samples(frame);
    } else if (*kind == detail::kPosesEvent) {
      event = decoder.poses(frame);
    } else {
      ++recording.skipped_frames;  // an event kind of a later version
      continue;
    }
    if (!event) return std::unexpected(std::move(event.error()));
    recording.events.push_back(std::move(*event));
  }
  return recording;
}

/// `recording_from_sequence`, with what `parse_sequence_recovering` dropped when known.
Result<Recording> decode(const SequenceFile& file, const RecoveredSequence* recovered) {
  const bool complete = file.header_value(detail::kElementDataFile).has_value();
  std::optional<std::size_t> dropped_frame;
  auto recording = file.header_value(detail::kRecordingKey).has_value()
                       ? decode_recording(file, complete, dropped_frame)
                       : import_plus_sequence(file);
  if (!recording || complete) return recording;
  recording->truncated = true;
  std::string& note = recording->truncation;
  note = fmt::format("{}: cut short (no ElementDataFile line)", source_of(file));
  if (recovered != nullptr && recovered->dropped_line != 0) {
    note += fmt::format("; dropped line {}: {}", recovered->dropped_line, recovered->dropped_reason);
  }
  if (dropped_frame) note += fmt::format("; dropped frame {}: incomplete (no {})", *dropped_frame, detail::kEventField);
  if (recording->events.empty()) {
    note += "; no complete frame";
  } else {
    note += fmt::format("; last frame read: {}", recording->events.back().frame_index);
  }
  return recording;
}

}  // namespace

Result<Recording> recording_from_sequence(const SequenceFile& file) {
  return decode(file, nullptr);
}

Result<Recording> read_recording(const std::filesystem::path& path) {
  auto recovered = read_sequence_file_recovering(path);
  if (!recovered) return std::unexpected(std::move(recovered.error()));
  return decode(recovered->file, &*recovered);
}

}  // namespace hybridtrack::io
