#include "hybridtrack/io/plus_sequence.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <set>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {
namespace {

constexpr std::string_view kFramePrefix = "Seq_Frame";
constexpr std::string_view kTransformSuffix = "Transform";
constexpr std::string_view kElementDataFile = "ElementDataFile";
constexpr std::string_view kBlanks = " \t\r\f\v";
constexpr std::size_t kQuoteLength = 60;
/// Stands for "the header" in the key -> first line map; above every accepted frame index.
constexpr std::size_t kHeaderSlot = std::numeric_limits<std::size_t>::max();

std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(kBlanks);
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(kBlanks);
  return s.substr(first, last - first + 1);
}

/// Text for an error message: at most `kQuoteLength` characters, control and non-ASCII
/// bytes as \xNN (the text may be binary), "..." when cut.
std::string quote(std::string_view s) {
  std::string out;
  for (std::size_t i = 0; i < s.size() && i < kQuoteLength; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c >= 0x7f) {
      out += fmt::format("\\x{:02x}", c);
    } else {
      out += s[i];
    }
  }
  if (s.size() > kQuoteLength) out += "...";
  return out;
}

/// The trimmed key of a `Key = Value` line, or an empty view when there is no `=`.
std::string_view key_of(std::string_view line) {
  const auto eq = line.find('=');
  if (eq == std::string_view::npos) return {};
  return trim(line.substr(0, eq));
}

bool is_element_data_file_line(std::string_view line) { return key_of(line) == kElementDataFile; }

/// Calls `on_token(token)` for each blank-separated token until it returns false.
template <class F>
void for_each_token(std::string_view text, F&& on_token) {
  std::size_t pos = 0;
  while (true) {
    pos = text.find_first_not_of(kBlanks, pos);
    if (pos == std::string_view::npos) return;
    const auto end = std::min(text.find_first_of(kBlanks, pos), text.size());
    if (!on_token(text.substr(pos, end - pos))) return;
    pos = end;
  }
}

/// True when `value` is exactly 16 finite numbers.
bool holds_matrix(std::string_view value) {
  std::size_t count = 0;
  bool numbers = true;
  for_each_token(value, [&](std::string_view token) {
    ++count;
    numbers = count <= 16 && parse_number(token).has_value();
    return numbers;
  });
  return numbers && count == 16;
}

/// A row-major 4x4 matrix from 16 blank-separated numbers; the error has no context.
Result<Eigen::Matrix4d> parse_matrix(std::string_view value) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero();
  std::size_t count = 0;
  std::optional<std::string_view> bad;
  for_each_token(value, [&](std::string_view token) {
    if (count < 16) {
      const auto number = parse_number(token);
      if (!number) {
        bad = token;
        return false;
      }
      M(static_cast<Eigen::Index>(count / 4), static_cast<Eigen::Index>(count % 4)) = *number;
    }
    ++count;
    return true;
  });
  if (bad) return fail(ErrorCode::Parse, fmt::format("'{}' is not a finite number", quote(*bad)));
  if (count != 16) {
    return fail(ErrorCode::Parse,
                fmt::format("{} numbers, expected 16 (a row-major 4x4 matrix): '{}'", count, quote(value)));
  }
  return M;
}

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::toupper(static_cast<unsigned char>(x)) == std::toupper(static_cast<unsigned char>(y));
         });
}

/// PLUS status text -> status; unknown text is `Invalid`, never `Ok`.
TrackingStatus status_from_text(std::string_view text) {
  text = trim(text);
  if (iequals(text, "OUT_OF_VIEW")) return TrackingStatus::Missing;
  return parse_tracking_status(text).value_or(TrackingStatus::Invalid);
}

/// "scan.igs.mha: frame 12, field 'X'" (without the file name when it is unknown).
std::string frame_context(const SequenceFile& file, std::size_t frame, std::string_view field) {
  if (file.source_name.empty()) return fmt::format("frame {}, field '{}'", frame, field);
  return fmt::format("{}: frame {}, field '{}'", file.source_name, frame, field);
}

/// A name or value made safe for one `Key = Value` line.
std::string sanitize(std::string_view text, bool is_name) {
  std::string out(text);
  for (char& c : out) {
    if (c == '\n' || c == '\r') c = is_name ? '_' : ' ';
    if (is_name && c == '=') c = '_';
  }
  return out;
}

}  // namespace

std::optional<std::string_view> SequenceFrame::field(std::string_view name) const {
  for (const auto& [key, value] : fields) {
    if (key == name) return std::string_view(value);
  }
  return std::nullopt;
}

std::optional<std::string_view> SequenceFile::header_value(std::string_view key) const {
  for (const auto& [k, value] : header) {
    if (k == key) return std::string_view(value);
  }
  return std::nullopt;
}

std::vector<std::string> SequenceFile::transform_names() const {
  std::set<std::string_view> matrix_fields;
  for (const auto& frame : frames) {
    for (const auto& [name, value] : frame.fields) {
      if (!matrix_fields.contains(name) && holds_matrix(value)) matrix_fields.insert(name);
    }
  }
  std::set<std::string> names;
  for (std::string_view name : matrix_fields) {
    if (name.size() > kTransformSuffix.size() && name.ends_with(kTransformSuffix)) {
      name.remove_suffix(kTransformSuffix.size());
    }
    names.emplace(name);
  }
  return {names.begin(), names.end()};
}

Result<SequenceFile> parse_sequence(std::string_view text, std::string source_name) {
  SequenceFile file;
  file.source_name = std::move(source_name);
  const std::string& src = file.source_name;
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // UTF-8 byte order mark

  std::map<std::size_t, SequenceFrame> frames;
  // (frame index or kHeaderSlot, key or field name) -> line of its first occurrence.
  std::map<std::pair<std::size_t, std::string_view>, std::size_t> first_line;
  std::size_t line_no = 0;
  bool have_element_data_file = false;
  bool ends_mid_line = false;
  bool have_keys = false;
  while (!text.empty()) {
    const auto nl = text.find('\n');
    const std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view{} : text.substr(nl + 1);
    ++line_no;
    if (trim(line).empty()) continue;
    ends_mid_line = nl == std::string_view::npos;

    const auto eq = line.find('=');
    if (eq == std::string_view::npos) {
      const std::string_view hint = ends_mid_line ? " at the end of the text; the file looks truncated" : "";
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: expected 'Key = Value', got '{}'{}", src, line_no,
                                                quote(trim(line)), hint));
    }
    const std::string_view key = trim(line.substr(0, eq));
    const std::string_view value = trim(line.substr(eq + 1));
    if (key.empty()) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}: empty key before '=' in '{}'", src, line_no, quote(trim(line))));
    }
    have_keys = true;

    if (!key.starts_with(kFramePrefix)) {
      const auto [it, inserted] = first_line.try_emplace({kHeaderSlot, key}, line_no);
      if (!inserted) {
        return fail(ErrorCode::Parse, fmt::format("{}: line {}: header key '{}' repeated (first on line {})", src,
                                                  line_no, quote(key), it->second));
      }
      file.header.emplace_back(key, value);
      if (key == kElementDataFile) {
        have_element_data_file = true;
        break;  // pixel data (maybe binary, maybe compressed) follows: never read it
      }
      continue;
    }

    const std::string_view rest = key.substr(kFramePrefix.size());
    const auto underscore = rest.find('_');
    if (underscore == std::string_view::npos) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: key '{}' has no '_<Field>' after the frame index", src,
                                                line_no, quote(key)));
    }
    const std::string_view index_text = rest.substr(0, underscore);
    const std::string_view field = rest.substr(underscore + 1);
    const bool all_digits = !index_text.empty() && std::all_of(index_text.begin(), index_text.end(), [](char c) {
      return std::isdigit(static_cast<unsigned char>(c)) != 0;
    });
    if (!all_digits) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: frame index '{}' in key '{}' is not a number", src,
                                                line_no, quote(index_text), quote(key)));
    }
    std::uint64_t index = 0;
    const auto [end, ec] = std::from_chars(index_text.data(), index_text.data() + index_text.size(), index);
    if (ec != std::errc{} || index > kMaxSequenceFrameIndex) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: frame index {} in key '{}' is above the limit {}", src,
                                                line_no, quote(index_text), quote(key), kMaxSequenceFrameIndex));
    }
    if (field.empty()) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: line {}: key '{}' has an empty field name", src, line_no, quote(key)));
    }
    const auto frame_index = static_cast<std::size_t>(index);
    const auto [it, inserted] = first_line.try_emplace({frame_index, field}, line_no);
    if (!inserted) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: field '{}' of frame {} repeated (first on line {})",
                                                src, line_no, quote(field), frame_index, it->second));
    }
    SequenceFrame& frame = frames[frame_index];
    frame.index = frame_index;
    frame.fields.emplace_back(field, value);
  }

  if (!have_element_data_file) {
    if (!have_keys) return fail(ErrorCode::Parse, fmt::format("{}: no 'Key = Value' lines (the text is empty)", src));
    if (ends_mid_line) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: the text ends in the middle of a line and has no "
                                                "ElementDataFile line; the file looks truncated",
                                                src, line_no));
    }
  }

  file.frames.reserve(frames.size());
  for (auto& [index, frame] : frames) file.frames.push_back(std::move(frame));
  return file;
}

Result<SequenceFile> read_sequence_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    return fail(ErrorCode::Io, fmt::format("{}: is a directory, expected a sequence file", path.string()));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot open for reading: {}", path.string(), std::strerror(errno)));
  }
  // Read line by line up to ElementDataFile so that pixel data is never loaded.
  std::string text;
  std::string line;
  while (std::getline(in, line)) {
    const bool terminated = !in.eof();
    text += line;
    if (terminated) text += '\n';
    if (is_element_data_file_line(line)) break;
  }
  if (in.bad()) return fail(ErrorCode::Io, fmt::format("{}: read error", path.string()));
  return parse_sequence(text, path.string());
}

Result<std::vector<SequenceTransform>> extract_transform(const SequenceFile& file, std::string_view name) {
  const std::string_view src = file.source_name.empty() ? std::string_view("sequence") : file.source_name;
  if (name.empty()) return fail(ErrorCode::InvalidArgument, fmt::format("{}: empty transform name", src));
  const auto has_field = [&](std::string_view field) {
    return std::any_of(file.frames.begin(), file.frames.end(),
                       [&](const SequenceFrame& frame) { return frame.field(field).has_value(); });
  };
  std::string field_name = std::string(name) + std::string(kTransformSuffix);
  if (!has_field(field_name)) {
    field_name = std::string(name);
    if (!has_field(field_name)) {
      return fail(ErrorCode::NotFound,
                  fmt::format("{}: no transform named '{}' (no frame has a field '{}Transform' or '{}'; "
                              "transforms: {})",
                              src, name, name, name, fmt::join(file.transform_names(), ", ")));
    }
  }
  const std::string status_name = field_name + "Status";

  std::vector<SequenceTransform> out;
  for (const auto& frame : file.frames) {
    const auto value = frame.field(field_name);
    if (!value) continue;
    SequenceTransform sample;
    sample.frame_index = frame.index;

    auto matrix = parse_matrix(*value);
    if (!matrix) return std::unexpected(matrix.error().with_context(frame_context(file, frame.index, field_name)));
    if (auto pose = Pose::from_matrix(*matrix, kTextRotationTolerance)) sample.T_to_from = *pose;

    sample.timestamp_s = std::numeric_limits<double>::quiet_NaN();
    if (const auto stamp = frame.field("Timestamp")) {
      const auto seconds = parse_number(*stamp);
      if (!seconds) {
        return fail(ErrorCode::Parse, fmt::format("{}: '{}' is not a finite number",
                                                  frame_context(file, frame.index, "Timestamp"), quote(*stamp)));
      }
      sample.timestamp_s = *seconds;
    }

    const auto status_text = frame.field(status_name);
    sample.status_present = status_text.has_value();
    sample.status = status_text ? status_from_text(*status_text) : TrackingStatus::Ok;
    if (!sample.T_to_from && sample.status == TrackingStatus::Ok) sample.status = TrackingStatus::Invalid;
    out.push_back(sample);
  }
  return out;
}

std::string format_sequence(const SequenceFile& file) {
  std::string out;
  const auto write = [&out](std::string_view key, std::string_view value) {
    out += sanitize(key, true);
    out += " = ";
    out += sanitize(value, false);
    out += '\n';
  };

  // Written with these values whatever the file says: there is no pixel data.
  constexpr std::array<std::pair<std::string_view, std::string_view>, 4> kForced{{
      {"ObjectType", "Image"},
      {"NDims", "3"},
      {"BinaryData", "True"},
      {"CompressedData", "False"},
  }};
  // Written with the file's value, or PLUS's default.
  constexpr std::array<std::pair<std::string_view, std::string_view>, 8> kDefaulted{{
      {"BinaryDataByteOrderMSB", "False"},
      {"AnatomicalOrientation", "RAI"},
      {"CenterOfRotation", "0 0 0"},
      {"ElementSpacing", "1 1 1"},
      {"ElementType", "MET_UCHAR"},
      {"Offset", "0 0 0"},
      {"TransformMatrix", "1 0 0 0 1 0 0 0 1"},
      {"Kinds", "domain domain list"},
  }};
  // Describe the pixel data of the source; replaced or dropped.
  constexpr std::array<std::string_view, 3> kDropped{"DimSize", "CompressedDataSize", kElementDataFile};

  for (const auto& [key, value] : kForced) write(key, value);
  for (const auto& [key, value] : kDefaulted) write(key, file.header_value(key).value_or(value));
  const auto is_known = [&](std::string_view key) {
    const auto named = [&](const auto& entry) { return entry.first == key; };
    return std::any_of(kForced.begin(), kForced.end(), named) ||
           std::any_of(kDefaulted.begin(), kDefaulted.end(), named) ||
           std::find(kDropped.begin(), kDropped.end(), key) != kDropped.end();
  };
  for (const auto& [key, value] : file.header) {
    if (!is_known(key)) write(key, value);
  }

  std::vector<const SequenceFrame*> frames;
  frames.reserve(file.frames.size());
  for (const auto& frame : file.frames) frames.push_back(&frame);
  std::stable_sort(frames.begin(), frames.end(),
                   [](const SequenceFrame* a, const SequenceFrame* b) { return a->index < b->index; });
  const std::size_t frame_count = frames.empty() ? 0 : frames.back()->index + 1;
  write("DimSize", fmt::format("0 0 {}", frame_count));

  for (const SequenceFrame* frame : frames) {
    const std::string prefix = fmt::format("{}{:04d}_", kFramePrefix, frame->index);
    for (const auto& [field, value] : frame->fields) write(prefix + field, value);
  }
  write(kElementDataFile, "LOCAL");
  return out;
}

Result<void> write_sequence_file(const std::filesystem::path& path, const SequenceFile& file) {
  return write_text_file_atomic(path, format_sequence(file));
}

}  // namespace hybridtrack::io
