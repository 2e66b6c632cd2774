#pragma once
/// Writes a PLUS sequence metafile (`.igs.mha`, header only, no pixel data) frame by frame,
/// so that the file on disk is complete and loadable after every `flush`: a crash or a
/// killed process loses only what was appended since the last flush.
///
/// Layout: the fixed header of `format_sequence` (ObjectType ... Kinds), the caller's extra
/// header keys, `DimSize = 0 0 N` with N right-padded with spaces to 10 characters, the
/// frames (`Seq_Frame%04d_<Field> = value`), and last `ElementDataFile = LOCAL`. A flush
/// writes the new frames over the old `ElementDataFile` line, then a new one, then N in place
/// (frames first, so N never exceeds the frames present; readers here and Slicer's read the
/// frames themselves, not N). Writes are positioned (`pwrite`), no file is rewritten.
///
/// Killed during a flush: Linux may stop a write to a regular file part-way when the process
/// gets SIGKILL (with one write per flush, about 7% of randomly timed kills left a line cut
/// in two, which strict readers refuse). So frames and trailer go in two writes: first all but
/// their first 24 bytes (the length of the `ElementDataFile` line) behind the old trailer,
/// where readers do not look, then those 24 bytes over the old trailer. The file holds the
/// old frames or the new ones, short of a kill between two pages of the 24-byte write. A file
/// cut anyway (a copy that stopped, a full disk) reads with `parse_sequence_recovering`.
///
/// Not thread-safe: one writer thread owns it.

#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::io {

class SequenceWriter {
 public:
  /// Creates (or truncates) `path` and writes the header with N = 0, fsynced. `extra_header`
  /// keys (not `Seq_Frame...`, not one of the fixed keys nor `DimSize`, `CompressedDataSize`,
  /// `ElementDataFile`, no `=`, no line breaks, no blanks at their ends, each once) follow the
  /// fixed ones; line breaks in their values become spaces. `Io` error naming the path;
  /// `InvalidArgument` naming a bad key (then no file is created).
  [[nodiscard]] static Result<SequenceWriter> create(const std::filesystem::path& path,
                                                     std::span<const std::pair<std::string, std::string>> extra_header);
  SequenceWriter(SequenceWriter&&) noexcept;
  SequenceWriter& operator=(SequenceWriter&&) noexcept;
  ~SequenceWriter();  ///< closes (flushing; errors are lost: call `close` to see them)

  /// Starts frame number `frames()` (index NNNN); the fields that follow belong to it. An
  /// open frame is ended first.
  void begin_frame();
  /// Adds `Seq_FrameNNNN_<name> = <value>` to the open frame, opening one if none is. Line
  /// breaks become spaces in the value, line breaks and `=` become `_` in the name, and an
  /// empty name is written `_`. Precondition: the name is not used twice in the frame (a
  /// repeated field makes `parse_sequence` refuse the file) and has no blanks at its ends;
  /// blanks at the ends of the value are lost on reading.
  void add_field(std::string_view name, std::string_view value);
  /// Adds a number as the shortest text that reads back to the same double ("inf", "nan"
  /// for those).
  void add_number(std::string_view name, double value);
  /// Adds a pose as PLUS's 16 numbers, the row-major 4x4 matrix (mm), each exact.
  void add_matrix(std::string_view name, const Pose& T);
  /// Ends the open frame (it is written at the next flush). A frame without fields is
  /// dropped (a file cannot hold it) and takes no index; a frame beyond index
  /// `kMaxSequenceFrameIndex` is dropped too (readers refuse such indices) and reported by
  /// `flush`, and so is a frame ended after a failed flush while more than `backlog_limit()`
  /// bytes of ended frames wait unwritten (writes keep failing: a full disk), so that memory
  /// stays bounded. Without an open frame, nothing happens.
  void end_frame();

  /// Writes the frames ended since the last flush to the file (no fsync); an open frame stays
  /// open. `Io` error naming the path and frames; after an error the writer keeps the frames
  /// (up to `backlog_limit()` bytes) and a later flush retries. `Io` too, once, when frames
  /// were dropped over the backlog limit since the last flush (the others are written).
  /// `InvalidArgument` once frames were dropped beyond `kMaxSequenceFrameIndex`.
  [[nodiscard]] Result<void> flush();
  /// Ends an open frame, flushes, fsyncs and closes. Idempotent. The writer is closed even
  /// when this fails; frames not written then are lost.
  [[nodiscard]] Result<void> close();

  [[nodiscard]] std::size_t frames() const noexcept { return frames_; }  ///< frames ended
  [[nodiscard]] std::size_t flushed_frames() const noexcept { return flushed_frames_; }
  /// Frames ended but not kept: beyond the index limit or over the backlog limit.
  [[nodiscard]] std::size_t lost_frames() const noexcept { return dropped_frames_ + backlog_dropped_; }
  /// Bytes of ended, unwritten frames beyond which new frames are dropped while writes fail
  /// (default 64 MiB, about two minutes of a fused or-case run).
  [[nodiscard]] std::size_t backlog_limit() const noexcept { return backlog_limit_; }
  void set_backlog_limit(std::size_t bytes) noexcept { backlog_limit_ = bytes; }
  [[nodiscard]] const std::filesystem::path& path() const noexcept { return path_; }

 private:
  SequenceWriter() = default;
  /// Appends "Seq_FrameNNNN_<name> = " to `pending_` (opening a frame when none is).
  void start_line(std::string_view name);
  std::filesystem::path path_;
  int fd_ = -1;
  std::string pending_;          ///< text of the ended frames not yet written, then of the open frame
  std::string open_text_;        ///< scratch: the open frame's text while a flush writes the ended ones
  std::string frame_prefix_;     ///< "Seq_FrameNNNN_" of the open frame
  std::size_t pending_end_ = 0;  ///< length of `pending_` up to the last ended frame
  std::size_t frames_ = 0, flushed_frames_ = 0;
  std::size_t dimsize_frames_ = 0;  ///< the N last written into the DimSize line
  std::size_t dropped_frames_ = 0;  ///< frames ended beyond `kMaxSequenceFrameIndex`, not kept
  std::size_t backlog_dropped_ = 0, backlog_reported_ = 0;  ///< frames dropped over the backlog limit
  std::size_t backlog_limit_ = std::size_t{64} << 20;
  bool writes_failing_ = false;  ///< the last flush could not write its frames
  long long data_end_ = 0;          ///< file offset where the next frames go (the trailer's start)
  long long dimsize_at_ = 0;        ///< file offset of N in the DimSize line
  bool open_frame_ = false;
};

}  // namespace hybridtrack::io
