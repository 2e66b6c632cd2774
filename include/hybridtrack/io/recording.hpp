#pragma once
/// hybridtrack's session recordings: every device sample the fusion engine consumed, in the
/// order it consumed them, and every pose set it served, in one PLUS sequence metafile
/// (`.igs.mha`) that PLUS and 3D Slicer load (each transform becomes a sequence). Written
/// frame by frame with `SequenceWriter` (loadable after every flush); read back for replay.
/// Format reference: docs/file-formats.md.
///
/// Header keys (besides the sequence file's own): `HybridtrackRecording = 1`,
/// `HybridtrackScenario`, `HybridtrackSeed`, `HybridtrackFusionMode`,
/// `HybridtrackCalibration`, `HybridtrackReference`, `HybridtrackOpticalDevice`,
/// `HybridtrackEmDevice`, `HybridtrackUtcStart`, and `HybridtrackTools` =
/// "Name:optical_id:em_id,em_id;Name2:-:3" (`-`: no LEDs; empty list: no EM sensors).
///
/// One frame per event, `Timestamp` (s, host clock of the session) and `FrameNumber` (the
/// frame index NNNN) first in each, `HybridtrackEvent` (samples | poses) last: a frame without
/// it was cut off by a crash.
///  - device samples: consecutive samples with the same device, source, host time and device
///    time, and each sensor at most once, form one frame: `DeviceId`, `Source` (optical | em |
///    ...), `DeviceTimestamp`, and per sample `<N>Transform` (T_device_sensor),
///    `<N>TransformStatus`, `<N>Error` (mm) and `<N>Quality`. N is `<Tool>ToOptical` for an
///    optical tool's handle, `<Tool>Sensor<j>ToEm` for the j-th EM sensor of a tool, else
///    `Device<d>Sensor<s>`;
///  - served poses: `Timestamp` is the first pose's `t_s`, and per tool
///    `<Tool>To<Reference>Transform` (T_ref_tool), `...TransformStatus`,
///    `<Tool>To<Reference>Source`, `...ErrorBound` (mm), `...Age` (s), `...Flags` (the
///    `ToolPoseFlag` bits), and `...Time` (s) only for a pose whose `t_s` differs from the
///    frame's Timestamp.
/// Every number is written so that it reads back to the same double ("inf", "nan" included);
/// a pose goes through its 4x4 matrix, so it reads back to within 1e-12 (mm, rad). Header
/// values are written as given; `RecordingWriter::create` refuses those that would not read
/// back the same (line breaks, blanks at the ends).
///
/// Size (exact numbers take up to 24 characters): about 1.5 kB per frame of 3 EM samples,
/// 1.1 kB per frame of 2 optical samples or a 2-tool pose set; so about 190 kB/s (0.7 GB an
/// hour) for an EM tracker at 40 Hz, an optical tracker at 60 Hz and poses served at 60 Hz.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_definition.hpp"
#include "hybridtrack/core/tool_pose.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/sequence_writer.hpp"

namespace hybridtrack::io {

/// What a recording says about one of its tools: which channels of the devices' samples are
/// its (header `HybridtrackTools`). Not a tool definition: a recording stores no sensor
/// layout, so replaying it takes the `ToolDefinition`s from the scenario or the tool files
/// and checks them against this (`same_channels`).
struct RecordingTool {
  std::string name;                         ///< "Stylus" (letters and digits only)
  std::optional<std::uint32_t> optical_id;  ///< its optical channel (`ToolOpticalPart::channel`)
  std::vector<std::uint32_t> em_ids;        ///< its EM sensors' channels, in sensor order
  friend bool operator==(const RecordingTool&, const RecordingTool&) = default;
};

/// The channels of `tool` as a recording names them.
[[nodiscard]] RecordingTool recording_tool(const ToolDefinition& tool);
/// `recorded` names the tool `tool` with the same channels.
[[nodiscard]] bool same_channels(const RecordingTool& recorded, const ToolDefinition& tool);

/// What a recording says about its session.
struct RecordingInfo {
  std::string scenario;               ///< simulated scenario name or scene file; empty for a real or imported session
  std::uint64_t seed = 0;             ///< noise seed of the simulated run
  std::string mode;                   ///< fusion mode it was run with ("fused", "arbitration")
  std::string calibration;            ///< where its calibration came from (file, cache entry, ...)
  std::string reference = "Tracker";  ///< frame of the served poses: "Tracker" (optical) or a tool's name
  std::uint32_t optical_device = 0;
  std::uint32_t em_device = 1;
  std::vector<RecordingTool> tools;
  double utc_start_s = std::numeric_limits<double>::quiet_NaN();  ///< UTC of host time 0 (s since 1970)
  friend bool operator==(const RecordingInfo&, const RecordingInfo&) = default;
};

/// One recorded event.
struct RecordedEvent {
  enum class Kind : std::uint8_t { Samples, Poses };
  Kind kind = Kind::Samples;
  std::size_t frame_index = 0;  ///< NNNN of its frame
  double t_s = 0.0;             ///< the frame's Timestamp (host clock, s)
  std::vector<Sample> samples;  ///< Kind::Samples, in recorded order
  std::vector<ToolPose> poses;  ///< Kind::Poses, one per tool in tool order
};

/// A whole recording.
struct Recording {
  RecordingInfo info;
  std::vector<RecordedEvent> events;  ///< in frame order
  bool imported = false;              ///< read from a PLUS file not written by hybridtrack (see `import_plus_sequence`)
  /// Frames without a usable event (reported, not fatal): no or an unknown `HybridtrackEvent`;
  /// for an import, frames without Timestamp or without any tool.
  std::size_t skipped_frames = 0;
  /// The file was cut short (no `ElementDataFile` line: a crash or kill while recording).
  /// Then an incomplete last line and a last frame without its `HybridtrackEvent` were
  /// dropped, and `truncation` says what was dropped.
  bool truncated = false;
  /// "rec.igs.mha: cut short (no ElementDataFile line); dropped line 812: ...; dropped frame
  /// 41: incomplete (no HybridtrackEvent); last frame read: 40"; empty unless `truncated`.
  std::string truncation;
  /// Every sample in order, and every pose set in order (views on `events`).
  [[nodiscard]] std::size_t sample_count() const;
  [[nodiscard]] std::size_t pose_set_count() const;
};

/// The sample field name N for a device and sensor (see the file comment).
[[nodiscard]] std::string sample_field_name(const RecordingInfo& info, std::uint32_t device_id,
                                            std::uint32_t sensor_id);
/// The served pose's transform name "<Tool>To<Reference>" (no "Transform" suffix);
/// "<Tool>ToTracker" for the reference tool itself, which is served in the tracker's frame.
[[nodiscard]] std::string pose_field_name(const RecordingInfo& info, std::size_t tool);

/// Writes a recording. Not thread-safe: one writer thread owns it. No heap allocation per
/// sample or pose set once its buffers have grown to the largest flush.
class RecordingWriter {
 public:
  /// Creates the file and writes its header (flushed). `InvalidArgument` for tool names or a
  /// reference that are empty or not letters and digits, repeated tool names, optical handles
  /// or EM sensor ids, and text fields (scenario, mode, calibration) with line breaks or blanks
  /// at their ends; `Io` naming the path.
  [[nodiscard]] static Result<RecordingWriter> create(const std::filesystem::path& path, const RecordingInfo& info);
  RecordingWriter(RecordingWriter&&) noexcept;
  RecordingWriter& operator=(RecordingWriter&&) noexcept;
  ~RecordingWriter();  ///< closes (errors are lost: call `close` to see them)

  /// Adds one consumed sample (grouped into frames as the file comment says).
  void add_sample(const Sample& sample);
  /// Adds one served pose set (poses[k].tool indexes `info.tools`). An empty set is not
  /// written; a pose whose tool index is outside `info.tools` or repeated in the set is not
  /// written and counted in `dropped_poses` (it would make the file unreadable).
  void add_pose_set(std::span<const ToolPose> poses);
  /// Writes what was added (an open sample frame is ended first). `Io` naming the path.
  [[nodiscard]] Result<void> flush();
  /// Ends the open sample frame, flushes, fsyncs and closes. Idempotent.
  [[nodiscard]] Result<void> close();

  /// Frames so far, the open sample frame included.
  [[nodiscard]] std::size_t frames() const noexcept;
  /// Frames in the file as of the last successful flush.
  [[nodiscard]] std::size_t written_frames() const noexcept { return writer_.flushed_frames(); }
  /// Frames not kept (see `SequenceWriter::end_frame`: a full disk for minutes).
  [[nodiscard]] std::size_t lost_frames() const noexcept { return writer_.lost_frames(); }
  /// See `SequenceWriter::set_backlog_limit`.
  void set_backlog_limit(std::size_t bytes) noexcept { writer_.set_backlog_limit(bytes); }
  [[nodiscard]] std::size_t backlog_limit() const noexcept { return writer_.backlog_limit(); }
  /// Poses not written (see `add_pose_set`).
  [[nodiscard]] std::size_t dropped_poses() const noexcept { return dropped_poses_; }
  [[nodiscard]] const RecordingInfo& info() const noexcept { return info_; }

 private:
  RecordingWriter(SequenceWriter writer, RecordingInfo info);
  void end_sample_frame();
  /// Adds the field `<base><suffix>` (through the reused `field_` buffer).
  void add_named(std::string_view base, std::string_view suffix, std::string_view value);
  void add_named(std::string_view base, std::string_view suffix, double value);
  void add_integer(std::string_view name, std::uint64_t value);
  SequenceWriter writer_;
  RecordingInfo info_;
  std::vector<std::string> pose_names_;      ///< per tool, "<Tool>To<Reference>"
  std::vector<std::uint32_t> open_sensors_;  ///< sensors in the open sample frame
  std::vector<std::uint8_t> tool_written_;   ///< per tool: in the pose set being written
  std::string name_, field_;                 ///< reused buffers for field names
  std::size_t dropped_poses_ = 0;
  bool sample_frame_open_ = false;
  std::uint32_t open_device_ = 0;
  Source open_source_ = Source::None;
  double open_host_s_ = 0.0, open_device_s_ = 0.0;
};

/// Reads a recording written by `RecordingWriter` (header key `HybridtrackRecording`); a
/// PLUS file without that key is imported with `import_plus_sequence`. A file cut short by
/// a crash reads up to its last complete frame (`parse_sequence_recovering`; `truncated`
/// and `truncation` report what was dropped). `Parse` errors name the frame and field
/// ("rec.igs.mha: frame 12, field 'StylusToOpticalError': ..."); a `HybridtrackRecording`
/// other than 1 is a `Parse` error.
[[nodiscard]] Result<Recording> read_recording(const std::filesystem::path& path);
/// `read_recording` of an already parsed file. A file without its `ElementDataFile` line
/// counts as cut short: a last frame without `HybridtrackEvent` is dropped and reported.
[[nodiscard]] Result<Recording> recording_from_sequence(const SequenceFile& file);

/// Imports a PLUS tracking recording made by other software as optical samples: the
/// transforms `<Tool>To<Tracker>` with the most common `<Tracker>` (ties: the first in name
/// order; the name is split at the first "To" after its first character that is followed by
/// a capital letter) become tools with optical handles 0, 1, ... in name order, and
/// `<Tracker>` becomes `info.reference`. A transform name without such a "To" (a field
/// without the `Transform` suffix, such as `Stylus`) counts as a tool of that name; other
/// transforms (e.g. `StylusTipToStylus`) are not imported. Each frame becomes one samples
/// event at its `Timestamp` (host and device time) from `info.optical_device`, with a sample
/// per tool present: status from its status field (`extract_transform`'s mapping; absent:
/// OK), a matrix that is not rigid gives the identity pose and an `Invalid` sample (unless
/// its status already says why, e.g. MISSING); error +inf, quality NaN. Frames without a
/// Timestamp, or without any tool, are skipped and counted. Pixel data is never read.
/// `NotFound` naming the file when it has no transform; `Parse` errors as
/// `extract_transform`'s. A tool whose PLUS name is not letters and digits keeps it, so such
/// an import cannot be written again with `RecordingWriter`.
[[nodiscard]] Result<Recording> import_plus_sequence(const SequenceFile& file);

}  // namespace hybridtrack::io
