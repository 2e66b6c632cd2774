#pragma once
/// Recordings written by NDI's host programs (NDI Track, NDI ToolBox): tab-separated text,
/// one file per device, no wall-clock time (see docs/file-formats.md and
/// ../shared/PROTOCOLS.md section 5).
///
/// Layout: line 1 is `Tools` then, per tool, 13 column names (`<tool description>`,
/// `Frame`, `Face`, `State`, `Q0`, `Qx`, `Qy`, `Qz`, `Tx`, `Ty`, `Tz`, `Error`, `Markers`);
/// every later line is one frame: the number of tool blocks, then 13 fields per block
/// (description, device frame counter, face, state, unit quaternion scalar first, translation
/// in mm tool-to-tracker, the device's RMS error in mm, the marker count). Bytes are Latin-1;
/// CRLF line ends, one trailing tab and blank lines are accepted.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tracking_status.hpp"

namespace hybridtrack::io {

/// Frame-counter rates seen in recordings examined for this project (Hz, counts per
/// second): a Polaris counted 60/s (every 3rd count written, 20 lines/s), an Aurora 320/s
/// (every 8th written, 40 lines/s). Another device or firmware may count differently:
/// the caller chooses, nothing is guessed.
inline constexpr double kPolarisFrameCounterHz = 60.0;
inline constexpr double kAuroraFrameCounterHz = 320.0;

/// Settings of `read_ndi_track_export`.
struct NdiTrackOptions {
  /// How many counts per second the device's frame counter advances (Hz); required,
  /// finite and > 0 (NaN by default, so a caller that forgets it gets an error).
  double frame_counter_hz = std::numeric_limits<double>::quiet_NaN();
};

/// One frame of one tool.
struct NdiTrackFrame {
  std::uint64_t counter = 0;  ///< the device's frame counter (`Frame`)
  /// (counter - the file's first counter) / frame_counter_hz (s, the device's clock).
  double t_s = 0.0;
  std::string state;  ///< the `State` field as written ("OK", "MISSING", "DISABLED", ...)
  /// `state` mapped: OK -> Ok, MISSING -> Missing, OUT OF VOLUME (also PARTIALLY OUT OF
  /// VOLUME, either with spaces or underscores) -> OutOfVolume, DISABLED and anything
  /// else -> Invalid (case-insensitive).
  TrackingStatus status = TrackingStatus::Invalid;
  /// T_tracker_tool (mm) when the state carries a pose: always for OK, for out-of-volume
  /// states when all seven pose fields are filled; nullopt otherwise.
  std::optional<Pose> T_tracker_tool;
  double error_mm = std::numeric_limits<double>::quiet_NaN();  ///< `Error` (RMS, mm); NaN when empty
  std::optional<std::uint32_t> markers;                        ///< `Markers`; nullopt when empty
  std::size_t line = 0;                                        ///< 1-based source line
};

/// The frames of one tool in file (= counter) order, one per counter value.
struct NdiTrackTool {
  std::string description;  ///< as written in the header, Latin-1 turned into UTF-8
  std::vector<NdiTrackFrame> frames;
  std::size_t duplicates = 0;  ///< frames written again with the same counter, dropped
};

/// A whole file: what was read and what was dropped.
struct NdiTrackRecording {
  std::vector<NdiTrackTool> tools;            ///< in header order; `Sample::sensor_id` is the index
  double frame_counter_hz = 0.0;              ///< the rate the times were computed with (Hz)
  std::uint64_t first_counter = 0;            ///< the counter of the first frame in the file (t = 0)
  std::size_t data_lines = 0;                 ///< frame lines read (duplicates included, the cut line not)
  std::size_t duplicate_frames = 0;           ///< tool frames dropped as repeats, over all tools
  std::optional<std::size_t> truncated_line;  ///< the last line, when it was cut short (dropped)
};

/// Reads an NDI Track / ToolBox export. Times: t_s = (counter - first counter) /
/// options.frame_counter_hz. A tool block whose counter equals that tool's previous one is a
/// repeat: the first is kept, the repeat counted. The last line may be cut short (fewer
/// fields than its count says): it is dropped and its number reported. Fails (`Io`) when the
/// file cannot be read; (`InvalidArgument`) on a rate that is not finite and > 0; (`Parse`)
/// naming the file, the line, the field (1-based, with its column name and tool) and the
/// value on: a header that is not `Tools` + 13 names per tool, a short or long line before
/// the last, a block whose description is not a header tool, a counter that is not an
/// unsigned integer or goes back, a pose field, Error or Markers that is not a number (for
/// Markers: an unsigned integer), a quaternion whose norm is not 1 within
/// kTextRotationTolerance, or a file with no frames.
[[nodiscard]] Result<NdiTrackRecording> read_ndi_track_export(const std::filesystem::path& path,
                                                              const NdiTrackOptions& options);

/// The same from text already in memory; `source_name` prefixes the error messages.
[[nodiscard]] Result<NdiTrackRecording> parse_ndi_track_export(std::string_view text, std::string_view source_name,
                                                               const NdiTrackOptions& options);

/// The frames of every tool as `Sample`s of one device, in time order (ties in tool
/// order): device_id and source as given, sensor_id = tool index, time.device_s =
/// time.host_s = t_s, status as mapped, pose = T_tracker_tool (identity when absent),
/// device_quality = the Error value. error_mm stays +Inf (unknown), as the NDI driver leaves
/// it: the RMS figure is the device's fit residual, not a bound on the position error.
[[nodiscard]] std::vector<Sample> ndi_track_samples(const NdiTrackRecording& recording, std::uint32_t device_id,
                                                    Source source);

}  // namespace hybridtrack::io
