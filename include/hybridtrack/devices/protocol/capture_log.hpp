#pragma once
/// Logs of the bytes exchanged between a host program and a tracker, as recorded by other
/// projects (the IGSTK captures in ../shared/realdata/igstk/Input), read into one list of
/// exchanges for the protocol decoders and `hybridtrack decode`.
///
/// Formats (detected per file from its first line that is an entry of one of them):
///  - IGSTK serial-communication logs: `<time>  :    (INFO) N. command[len] <bytes>` and
///    `... N. receive[len] <bytes>` (time in s; any log level in the parentheses; bytes with
///    `\xHH` escapes and `\\`, everything after the one blank behind `]` is payload,
///    trailing blanks included; `len` is the byte count after unescaping, checked). Other
///    lines (the `(DEBUG) # recorded ...` header) are skipped. Used by the three Flock of
///    Birds logs, `aurora_stream_09_28_2005.txt`, `aurora_stream_multichan_11_11_2005.txt`
///    and `polaris_stream_08_31_2005_NDICommandInterpreter.txt`; the NDI ones show the CR
///    terminator as `\x0D` and line breaks inside replies as `\x0A`.
///  - NDI sample-program logs: `HH:MM:SS> COMMAND` and `HH:MM:SS< REPLY` blocks, a reply
///    running over the following non-blank lines until the next `>`/`<` marker or a blank
///    line (the log puts one after every entry); the marker possibly without the time
///    (`> CMD` / `< REPLY`, the second half of `aurora_stream_03_30_2005_1.txt`).
///  - "sent"/"recv" logs: `sent:NNNN = TEXT` / `recv:NNNN = TEXT` (%04d numbering, no time),
///    continued the same way (`aurora_stream_03_30_2005_2`, `polaris_stream_03_31_2005_*`).
///    Their README.txt says CR is shown as `^M`; the copies here show no CR at all.
/// HTML tags at the start of a line are removed: two of the files were saved inside
/// `<div class="moz-text-flowed" ...>`, which shares the first line with the first entry,
/// and end with a `</div>` line (counted as skipped).
/// An exchange's bytes are what the log shows of the wire: CR where the log shows `^M` or
/// `\x0D`, line breaks of multi-line replies as LF. The ndi-sample and sent-recv logs do
/// not show the CR that ends every NDI command and reply, so their entries end without
/// one (a decoder must not require it there).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::devices {

/// Which way the bytes went.
enum class Direction : std::uint8_t { ToDevice, FromDevice };

/// One logged transfer.
struct CaptureEntry {
  Direction direction = Direction::ToDevice;
  std::vector<std::uint8_t> bytes;
  std::optional<double> t_s;  ///< time the log gives (s; seconds of the day for HH:MM:SS), if any
                              ///< (igstk-serial times near 2.4e10 s keep ~4 us resolution)
  std::size_t line = 0;       ///< 1-based line of the log where the entry starts
};

/// A whole log.
struct CaptureLog {
  std::string format;                 ///< "igstk-serial", "ndi-sample", "sent-recv"
  std::vector<CaptureEntry> entries;  ///< in log order
  std::size_t skipped_lines = 0;      ///< non-blank lines that are not part of an entry (headers, markup)
};

/// Parses a log's text; `source` names it in errors. `Parse` errors name the line: a bad
/// escape, a `[len]` that does not match the bytes, a text in none of the formats.
[[nodiscard]] Result<CaptureLog> parse_capture_log(std::string_view text, std::string_view source);
/// Reads and parses a log file (`Io` / `NotFound` naming the path).
[[nodiscard]] Result<CaptureLog> read_capture_log(const std::filesystem::path& path);

}  // namespace hybridtrack::devices
