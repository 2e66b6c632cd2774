#include "hybridtrack/io/ndi_track_export.hpp"

#include <fmt/format.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>

#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {
namespace {

constexpr std::size_t kNdiBlockFields = 13;
/// The column names after the description in each header block, in order.
constexpr std::array<std::string_view, kNdiBlockFields - 1> kNdiBlockColumns{
    "Frame", "Face", "State", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error", "Markers"};
// Offsets of the fields read inside a block.
constexpr std::size_t kNdiFrameField = 1;
constexpr std::size_t kNdiStateField = 3;
constexpr std::size_t kNdiPoseField = 4;  // Q0 Qx Qy Qz Tx Ty Tz
constexpr std::size_t kNdiErrorField = 11;
constexpr std::size_t kNdiMarkersField = 12;

/// Latin-1 bytes as UTF-8: every byte >= 0x80 becomes its two-byte sequence.
std::string latin1_to_utf8(std::string_view bytes) {
  std::string out;
  out.reserve(bytes.size());
  for (const char c : bytes) {
    const auto b = static_cast<unsigned char>(c);
    if (b < 0x80) {
      out += c;
    } else {
      out += static_cast<char>(0xC0 | (b >> 6));
      out += static_cast<char>(0x80 | (b & 0x3F));
    }
  }
  return out;
}

std::string_view ndi_trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  return s.substr(first, s.find_last_not_of(" \t\r") - first + 1);
}

std::vector<std::string_view> split_tabs(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const auto tab = line.find('\t', start);
    fields.push_back(line.substr(start, tab == std::string_view::npos ? std::string_view::npos : tab - start));
    if (tab == std::string_view::npos) return fields;
    start = tab + 1;
  }
}

/// Drops one empty last field (a trailing tab) when that gives the expected shape.
void drop_trailing_tab(std::vector<std::string_view>& fields, bool shape_without_it) {
  if (fields.size() > 1 && ndi_trim(fields.back()).empty() && shape_without_it) fields.pop_back();
}

template <class T>
std::optional<T> parse_unsigned_field(std::string_view text) {
  text = ndi_trim(text);
  T value{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size()) return std::nullopt;
  return value;
}

bool iequal_ascii(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::toupper(static_cast<unsigned char>(x)) == std::toupper(static_cast<unsigned char>(y));
         });
}

TrackingStatus ndi_state_status(std::string_view state) {
  std::string key(ndi_trim(state));
  std::replace(key.begin(), key.end(), '_', ' ');
  if (iequal_ascii(key, "OK")) return TrackingStatus::Ok;
  if (iequal_ascii(key, "MISSING")) return TrackingStatus::Missing;
  if (iequal_ascii(key, "OUT OF VOLUME") || iequal_ascii(key, "PARTIALLY OUT OF VOLUME")) {
    return TrackingStatus::OutOfVolume;
  }
  return TrackingStatus::Invalid;  // DISABLED, and states this reader does not know
}

/// Reads the lines of one file; holds what every error message names.
class NdiTrackParser {
 public:
  NdiTrackParser(std::string_view source, double rate_hz) : source_(source) { out_.frame_counter_hz = rate_hz; }

  Result<void> header(std::vector<std::string_view> f, std::size_t line) {
    drop_trailing_tab(f, f.size() >= 2 && (f.size() - 2) % kNdiBlockFields == 0);
    if (ndi_trim(f[0]) != "Tools") {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}, field 1: '{}' is not 'Tools' (not an NDI Track export)",
                                                source_, line, ndi_trim(f[0])));
    }
    if ((f.size() - 1) % kNdiBlockFields != 0 || f.size() == 1) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: {} header fields, not 'Tools' and {} per tool", source_,
                                                line, f.size(), kNdiBlockFields));
    }
    for (std::size_t b = 1; b < f.size(); b += kNdiBlockFields) {
      for (std::size_t k = 0; k + 1 < kNdiBlockFields; ++k) {
        const std::string_view name = ndi_trim(f[b + 1 + k]);
        if (name != kNdiBlockColumns[k]) {
          return fail(ErrorCode::Parse, fmt::format("{}: line {}, field {}: '{}' where the header has '{}'", source_,
                                                    line, b + 2 + k, name, kNdiBlockColumns[k]));
        }
      }
      NdiTrackTool tool;
      tool.description = std::string(f[b]);
      out_.tools.push_back(std::move(tool));
    }
    return {};
  }

  /// One frame line; `last` when no line follows it (a short last line is cut, not bad).
  Result<void> frame_line(std::vector<std::string_view> f, std::size_t line, bool last) {
    const auto count = parse_unsigned_field<std::size_t>(f[0]);
    if (!count) {
      if (last && f.size() == 1) return cut(line);
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}, field 1 ('Tools'): '{}' is not a tool count", source_, line, f[0]));
    }
    if (*count > out_.tools.size()) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}, field 1 ('Tools'): {} tool blocks, but the header has {}",
                                                source_, line, *count, out_.tools.size()));
    }
    const std::size_t expected = 1 + *count * kNdiBlockFields;
    drop_trailing_tab(f, f.size() == expected + 1);
    if (f.size() < expected) {
      if (last) return cut(line);
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}: {} fields, but its count {} needs {} (a short line before "
                              "the end of the file)",
                              source_, line, f.size(), *count, expected));
    }
    if (f.size() > expected) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: {} fields, but its count {} needs {}", source_, line,
                                                f.size(), *count, expected));
    }
    ++out_.data_lines;
    for (std::size_t b = 0; b < *count; ++b) {
      if (auto r = block(f, 1 + b * kNdiBlockFields, line); !r) return r;
    }
    return {};
  }

  Result<NdiTrackRecording> finish() {
    std::optional<std::uint64_t> first;
    for (const NdiTrackTool& tool : out_.tools) {
      if (!tool.frames.empty())
        first = std::min(first.value_or(tool.frames.front().counter), tool.frames.front().counter);
    }
    if (!first) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: no frames (a header and {} complete frame lines)", source_, out_.data_lines));
    }
    out_.first_counter = *first;
    for (NdiTrackTool& tool : out_.tools) {
      for (NdiTrackFrame& frame : tool.frames) {
        frame.t_s = static_cast<double>(frame.counter - *first) / out_.frame_counter_hz;
      }
      out_.duplicate_frames += tool.duplicates;
    }
    return std::move(out_);
  }

 private:
  Result<void> cut(std::size_t line) {
    out_.truncated_line = line;
    return {};
  }

  /// "line 2, field 7 ('Qx' of tool 1 'Port 1: sensor A')".
  std::string where(std::size_t line, std::size_t field, std::size_t offset, std::string_view tool) const {
    const std::string_view column = offset == 0 ? std::string_view("description") : kNdiBlockColumns[offset - 1];
    return fmt::format("{}: line {}, field {} ('{}' of tool '{}')", source_, line, field + 1, column, tool);
  }

  Result<double> number(const std::vector<std::string_view>& f, std::size_t start, std::size_t offset, std::size_t line,
                        std::string_view tool) const {
    if (const auto v = parse_number(f[start + offset])) return *v;
    return fail(ErrorCode::Parse, fmt::format("{}: '{}' is not a number", where(line, start + offset, offset, tool),
                                              ndi_trim(f[start + offset])));
  }

  Result<void> block(const std::vector<std::string_view>& f, std::size_t start, std::size_t line) {
    const std::string_view description = ndi_trim(f[start]);
    const auto tool_it = std::find_if(out_.tools.begin(), out_.tools.end(),
                                      [&](const NdiTrackTool& t) { return ndi_trim(t.description) == description; });
    if (tool_it == out_.tools.end()) {
      return fail(ErrorCode::Parse, fmt::format("{}: tool '{}' is not one of the header's {} tools",
                                                where(line, start, 0, description), description, out_.tools.size()));
    }
    NdiTrackTool& tool = *tool_it;
    NdiTrackFrame frame;
    frame.line = line;
    const std::string_view counter_text = ndi_trim(f[start + kNdiFrameField]);
    const auto counter = parse_unsigned_field<std::uint64_t>(counter_text);
    if (!counter) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: '{}' is not a frame counter (an unsigned integer)",
                              where(line, start + kNdiFrameField, kNdiFrameField, description), counter_text));
    }
    frame.counter = *counter;
    if (!tool.frames.empty()) {
      const NdiTrackFrame& previous = tool.frames.back();
      if (frame.counter == previous.counter) {
        ++tool.duplicates;  // the same frame written again: the first is kept
        return {};
      }
      if (frame.counter < previous.counter) {
        return fail(ErrorCode::Parse, fmt::format("{}: counter {} goes back from {} (line {})",
                                                  where(line, start + kNdiFrameField, kNdiFrameField, description),
                                                  frame.counter, previous.counter, previous.line));
      }
    }
    frame.state = std::string(ndi_trim(f[start + kNdiStateField]));
    frame.status = ndi_state_status(frame.state);

    bool pose_filled = true;
    for (std::size_t k = 0; k < 7; ++k) pose_filled = pose_filled && !ndi_trim(f[start + kNdiPoseField + k]).empty();
    if (frame.status == TrackingStatus::Ok || (frame.status == TrackingStatus::OutOfVolume && pose_filled)) {
      std::array<double, 7> v{};
      for (std::size_t k = 0; k < 7; ++k) {
        auto x = number(f, start, kNdiPoseField + k, line, description);
        if (!x) return std::unexpected(x.error());
        v[k] = *x;
      }
      const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
      auto pose = Pose::from_quaternion(q, Eigen::Vector3d(v[4], v[5], v[6]), kTextRotationTolerance);
      if (!pose) {
        return fail(ErrorCode::Parse,
                    fmt::format("{}: line {}, fields {}..{} ('Q0'..'Qz' of tool '{}'): quaternion ({}, {}, {}, {}) "
                                "has norm {:.6g}, not 1 (+- {})",
                                source_, line, start + kNdiPoseField + 1, start + kNdiPoseField + 4, description, v[0],
                                v[1], v[2], v[3], q.norm(), kTextRotationTolerance));
      }
      frame.T_tracker_tool = *pose;
    }
    if (!ndi_trim(f[start + kNdiErrorField]).empty()) {
      auto e = number(f, start, kNdiErrorField, line, description);
      if (!e) return std::unexpected(e.error());
      frame.error_mm = *e;
    }
    if (const std::string_view m = ndi_trim(f[start + kNdiMarkersField]); !m.empty()) {
      frame.markers = parse_unsigned_field<std::uint32_t>(m);
      if (!frame.markers) {
        return fail(ErrorCode::Parse,
                    fmt::format("{}: '{}' is not a marker count (an unsigned integer)",
                                where(line, start + kNdiMarkersField, kNdiMarkersField, description), m));
      }
    }
    tool.frames.push_back(std::move(frame));
    return {};
  }

  std::string_view source_;
  NdiTrackRecording out_;
};

}  // namespace

Result<NdiTrackRecording> parse_ndi_track_export(std::string_view bytes, std::string_view source_name,
                                                 const NdiTrackOptions& options) {
  if (!std::isfinite(options.frame_counter_hz) || !(options.frame_counter_hz > 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: frame_counter_hz {} is not finite and > 0 (give the device's counter rate, e.g. {} "
                            "for a Polaris, {} for an Aurora)",
                            source_name, options.frame_counter_hz, kPolarisFrameCounterHz, kAuroraFrameCounterHz));
  }
  const std::string text = latin1_to_utf8(bytes);
  struct NumberedLine {
    std::string_view text;
    std::size_t number = 0;
  };
  std::vector<NumberedLine> lines;
  std::string_view rest = text;
  for (std::size_t number = 1; !rest.empty(); ++number) {
    const auto nl = rest.find('\n');
    std::string_view line = rest.substr(0, nl);
    rest = nl == std::string_view::npos ? std::string_view{} : rest.substr(nl + 1);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (!ndi_trim(line).empty()) lines.push_back({line, number});
  }
  if (lines.empty()) return fail(ErrorCode::Parse, fmt::format("{}: empty (no header line)", source_name));

  NdiTrackParser parser(source_name, options.frame_counter_hz);
  if (auto r = parser.header(split_tabs(lines.front().text), lines.front().number); !r) {
    return std::unexpected(r.error());
  }
  for (std::size_t i = 1; i < lines.size(); ++i) {
    if (auto r = parser.frame_line(split_tabs(lines[i].text), lines[i].number, i + 1 == lines.size()); !r) {
      return std::unexpected(r.error());
    }
  }
  return parser.finish();
}

Result<NdiTrackRecording> read_ndi_track_export(const std::filesystem::path& path, const NdiTrackOptions& options) {
  auto bytes = read_text_file(path);
  if (!bytes) return std::unexpected(bytes.error());
  return parse_ndi_track_export(*bytes, path.string(), options);
}

std::vector<Sample> ndi_track_samples(const NdiTrackRecording& recording, std::uint32_t device_id, Source source) {
  std::vector<Sample> out;
  for (std::size_t i = 0; i < recording.tools.size(); ++i) {
    for (const NdiTrackFrame& frame : recording.tools[i].frames) {
      Sample s;
      s.device_id = device_id;
      s.sensor_id = static_cast<std::uint32_t>(i);
      s.source = source;
      s.status = frame.status;
      if (frame.T_tracker_tool) s.pose = *frame.T_tracker_tool;
      if (frame.status != TrackingStatus::Missing && frame.status != TrackingStatus::Invalid && !frame.T_tracker_tool) {
        s.status = TrackingStatus::Invalid;  // a usable status never travels without its pose
      }
      s.time.device_s = frame.t_s;
      s.time.host_s = frame.t_s;
      s.device_quality = frame.error_mm;
      out.push_back(s);
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Sample& a, const Sample& b) { return a.time.device_s < b.time.device_s; });
  return out;
}

}  // namespace hybridtrack::io
