#include "hybridtrack/devices/protocol/capture_log.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <system_error>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::devices {
namespace {

constexpr std::string_view kIgstkSerial = "igstk-serial";
constexpr std::string_view kNdiSample = "ndi-sample";
constexpr std::string_view kSentRecv = "sent-recv";

bool is_digit(char c) {
  return c >= '0' && c <= '9';
}

bool is_blank(std::string_view s) {
  return s.find_first_not_of(" \t") == std::string_view::npos;
}

/// Removes HTML tags at the start of a line (`<div ...>`, `</div>`): the wrapper some logs
/// were saved in. A `<` followed by a blank (an NDI reply marker) is not a tag.
std::string_view strip_markup(std::string_view line) {
  while (
      line.size() >= 2 && line[0] == '<' &&
      (line[1] == '/' || line[1] == '!' || (line[1] >= 'a' && line[1] <= 'z') || (line[1] >= 'A' && line[1] <= 'Z'))) {
    const auto close = line.find('>');
    if (close == std::string_view::npos) break;
    line.remove_prefix(close + 1);
  }
  return line;
}

/// Reads an unsigned decimal number at the start of `s`, advancing it.
std::optional<std::size_t> take_number(std::string_view& s) {
  std::size_t value = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc{} || end == s.data()) return std::nullopt;
  s.remove_prefix(static_cast<std::size_t>(end - s.data()));
  return value;
}

bool take(std::string_view& s, std::string_view prefix) {
  if (!s.starts_with(prefix)) return false;
  s.remove_prefix(prefix.size());
  return true;
}

void skip_blanks(std::string_view& s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
}

// --- igstk-serial ----------------------------------------------------------------------

struct IgstkLine {
  double t_s = 0.0;
  Direction direction = Direction::ToDevice;
  std::size_t declared = 0;
  std::string_view payload;
};

/// `<time>  :    (LEVEL) N. command[len] <bytes>`. `nullopt` when the line is no entry
/// (up to `command[` / `receive[`); an error when it is one but malformed after that.
Result<std::optional<IgstkLine>> match_igstk(std::string_view s) {
  IgstkLine out;
  const auto space = s.find_first_of(" \t");
  if (space == std::string_view::npos || space == 0 || !is_digit(s[0])) return std::nullopt;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + space, out.t_s);
  if (ec != std::errc{} || end != s.data() + space) return std::nullopt;
  s.remove_prefix(space);
  skip_blanks(s);
  if (!take(s, ":")) return std::nullopt;
  skip_blanks(s);
  if (!take(s, "(")) return std::nullopt;
  const auto close = s.find(')');
  if (close == std::string_view::npos) return std::nullopt;
  s.remove_prefix(close + 1);
  skip_blanks(s);
  if (!take_number(s) || !take(s, ". ")) return std::nullopt;
  if (take(s, "command[")) {
    out.direction = Direction::ToDevice;
  } else if (take(s, "receive[")) {
    out.direction = Direction::FromDevice;
  } else {
    return std::nullopt;
  }
  const auto declared = take_number(s);
  if (!declared || !take(s, "]")) {
    return fail(ErrorCode::Parse, "entry has no byte count `[len]` after command/receive");
  }
  out.declared = *declared;
  if (!s.empty() && !take(s, " ")) {
    return fail(ErrorCode::Parse, fmt::format("entry has `{}` after `[{}]`, expected a blank", s.front(), *declared));
  }
  out.payload = s;
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/// The bytes of an igstk-serial payload: `\xHH` and `\\` escapes, other characters as is.
Result<std::vector<std::uint8_t>> unescape(std::string_view s) {
  std::vector<std::uint8_t> out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] != '\\') {
      out.push_back(static_cast<std::uint8_t>(s[i]));
      continue;
    }
    if (i + 1 < s.size() && s[i + 1] == '\\') {
      out.push_back('\\');
      ++i;
      continue;
    }
    if (i + 3 < s.size() && s[i + 1] == 'x' && hex_value(s[i + 2]) >= 0 && hex_value(s[i + 3]) >= 0) {
      out.push_back(static_cast<std::uint8_t>(hex_value(s[i + 2]) * 16 + hex_value(s[i + 3])));
      i += 3;
      continue;
    }
    return fail(ErrorCode::Parse, fmt::format("bad escape `{}` (only \\xHH and \\\\ are known)",
                                              s.substr(i, std::min<std::size_t>(4, s.size() - i))));
  }
  return out;
}

// --- ndi-sample and sent-recv ----------------------------------------------------------

struct Marker {
  Direction direction = Direction::ToDevice;
  std::optional<double> t_s;
  std::string_view payload;
};

/// `HH:MM:SS> CMD`, `HH:MM:SS< REPLY`, `> CMD`, `< REPLY`.
std::optional<Marker> match_ndi_sample(std::string_view s) {
  Marker out;
  if (s.size() >= 9 && is_digit(s[0]) && is_digit(s[1]) && s[2] == ':' && is_digit(s[3]) && is_digit(s[4]) &&
      s[5] == ':' && is_digit(s[6]) && is_digit(s[7]) && (s[8] == '>' || s[8] == '<')) {
    const auto two = [&](std::size_t i) { return (s[i] - '0') * 10 + (s[i + 1] - '0'); };
    out.t_s = two(0) * 3600.0 + two(3) * 60.0 + two(6);
    s.remove_prefix(8);
  }
  if (s.empty() || (s[0] != '>' && s[0] != '<')) return std::nullopt;
  out.direction = s[0] == '>' ? Direction::ToDevice : Direction::FromDevice;
  s.remove_prefix(1);
  if (!s.empty() && !take(s, " ")) return std::nullopt;
  out.payload = s;
  return out;
}

/// `sent:NNNN = TEXT`, `recv:NNNN = TEXT`.
std::optional<Marker> match_sent_recv(std::string_view s) {
  Marker out;
  if (take(s, "sent:")) {
    out.direction = Direction::ToDevice;
  } else if (take(s, "recv:")) {
    out.direction = Direction::FromDevice;
  } else {
    return std::nullopt;
  }
  if (!take_number(s) || !take(s, " =")) return std::nullopt;
  if (!s.empty() && !take(s, " ")) return std::nullopt;
  out.payload = s;
  return out;
}

/// Text bytes with `^M` turned into CR.
void append_text(std::vector<std::uint8_t>& out, std::string_view s) {
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '^' && i + 1 < s.size() && s[i + 1] == 'M') {
      out.push_back('\r');
      ++i;
    } else {
      out.push_back(static_cast<std::uint8_t>(s[i]));
    }
  }
}

/// The lines of `text` (LF separated, one trailing CR removed from each).
std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t start = 0;
  while (start < text.size()) {
    auto end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (line.ends_with('\r')) line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

Result<CaptureLog> parse_igstk(const std::vector<std::string_view>& lines, std::string_view source) {
  CaptureLog log;
  log.format = std::string(kIgstkSerial);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string_view line = strip_markup(lines[i]);
    const auto where = [&] { return fmt::format("{}: line {}", source, i + 1); };
    auto matched = match_igstk(line);
    if (!matched) return std::unexpected(matched.error().with_context(where()));
    if (!*matched) {
      if (!is_blank(lines[i])) ++log.skipped_lines;
      continue;
    }
    const IgstkLine& entry = **matched;
    auto bytes = unescape(entry.payload);
    if (!bytes) return std::unexpected(bytes.error().with_context(where()));
    if (bytes->size() != entry.declared) {
      return fail(ErrorCode::Parse, fmt::format("{}: `[{}]` declares {} bytes, the entry holds {} once unescaped",
                                                where(), entry.declared, entry.declared, bytes->size()));
    }
    log.entries.push_back(CaptureEntry{entry.direction, std::move(*bytes), entry.t_s, i + 1});
  }
  return log;
}

/// ndi-sample and sent-recv: an entry starts at a marker line and runs over the following
/// non-blank lines (joined with LF) until the next marker or a blank line.
template <class Match>
CaptureLog parse_multiline(const std::vector<std::string_view>& lines, std::string_view format, Match match) {
  CaptureLog log;
  log.format = std::string(format);
  bool open = false;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string_view raw = lines[i];
    const std::string_view line = strip_markup(raw);
    if (is_blank(line)) {
      if (!is_blank(raw)) ++log.skipped_lines;  // markup only
      open = false;
      continue;
    }
    if (const auto marker = match(line)) {
      CaptureEntry entry{marker->direction, {}, marker->t_s, i + 1};
      append_text(entry.bytes, marker->payload);
      log.entries.push_back(std::move(entry));
      open = true;
    } else if (open) {
      auto& bytes = log.entries.back().bytes;
      bytes.push_back('\n');
      append_text(bytes, line);
    } else {
      ++log.skipped_lines;
    }
  }
  return log;
}

}  // namespace

Result<CaptureLog> parse_capture_log(std::string_view text, std::string_view source) {
  const std::vector<std::string_view> lines = split_lines(text);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string_view line = strip_markup(lines[i]);
    if (is_blank(line)) continue;
    const auto igstk = match_igstk(line);
    if (!igstk || *igstk) return parse_igstk(lines, source);
    if (match_sent_recv(line)) return parse_multiline(lines, kSentRecv, match_sent_recv);
    if (match_ndi_sample(line)) return parse_multiline(lines, kNdiSample, match_ndi_sample);
  }
  return fail(ErrorCode::Parse,
              fmt::format("{}: no line is an entry of an igstk-serial, ndi-sample or sent-recv log ({} lines)", source,
                          lines.size()));
}

Result<CaptureLog> read_capture_log(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return fail(ErrorCode::NotFound, fmt::format("{}: no such capture log", path.string()));
  }
  Result<std::string> text = io::read_text_file(path);
  if (!text) return std::unexpected(text.error());
  return parse_capture_log(*text, path.string());
}

}  // namespace hybridtrack::devices
