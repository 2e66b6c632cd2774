#pragma once
/// Decoding of whole captures (what `hybridtrack decode` prints): a capture log
/// (`capture_log.hpp`) walked in the context the host's commands set up, or a raw byte
/// capture (a binary file of what the device sent), into one list of records and one list of
/// problems. Bad records are reported as problems (and, where the record itself could be
/// read, as a record with a status other than Ok), never skipped silently.
///
/// The walkers (`FobCaptureWalker`, `NdiCaptureWalker`) are the one place that knows which
/// reply format is in force at each point of a log; the decoders and the tests build on them
/// by overriding their hooks.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/devices/protocol/capture_log.hpp"
#include "hybridtrack/devices/protocol/fob_examine.hpp"
#include "hybridtrack/devices/protocol/fob_framer.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"
#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices {

// ---------------------------------------------------------------------------------------------
// Decoded captures

/// One decoded measurement: a FOB data record, or one handle of an NDI tracking reply.
struct DecodedRecord {
  std::optional<double> t_s;  ///< the log's time of the entry, if it gives one
  /// 1-based log line of the entry; for raw byte captures the byte offset of the record
  /// (FOB) or reply (NDI) in the file.
  std::size_t line = 0;
  std::uint32_t sensor = 0;  ///< FOB bird (FBB address, 1 without group mode) / NDI port handle
  TrackingStatus status = TrackingStatus::Invalid;
  std::optional<Pose> pose;  ///< T_device_sensor (mm) when the record carries a usable full pose
  /// The position (mm) when the record carries one (also for FOB POSITION records, which
  /// have no orientation and so no `pose`).
  std::optional<Eigen::Vector3d> position_mm;
  /// NDI: the device's error value (when the handle reported a transformation); NaN otherwise
  /// and always for FOB.
  double quality = std::numeric_limits<double>::quiet_NaN();
  std::string note;  ///< what it was: "POSITION/QUATERNION", "BX", "TX", "GX"
};

/// Something in the capture that could not be decoded or was not what the context asked for.
struct CaptureProblem {
  std::size_t line = 0;  ///< as `DecodedRecord::line`
  std::string message;
};

/// A decoded capture.
struct DecodedCapture {
  std::vector<DecodedRecord> records;
  std::vector<CaptureProblem> problems;
};

/// Flock of Birds capture log: commands (record format, button mode, group mode, position
/// scaling, RS232-TO-FBB prefixes, EXAMINE VALUE) followed, receives decoded as the reply
/// the last command asked for. A record whose matrix / quaternion is outside the codec's
/// tolerance is kept with status Invalid and reported.
[[nodiscard]] DecodedCapture decode_fob_capture(const CaptureLog& log);
/// Raw Flock of Birds bytes (what the bird sent) of one record `layout` at `scale`.
[[nodiscard]] DecodedCapture decode_fob_bytes(std::span<const std::uint8_t> bytes, const FobRecordLayout& layout,
                                              FobPositionScale scale = FobPositionScale::Inches36);

/// NDI capture log: each reply decoded in the context of the command before it (TX / BX /
/// GX with their reply option); one record per handle of every tracking reply, status as
/// `ndi_handle_sample`. ERRORxx replies, bad CRCs and undecodable replies are problems.
[[nodiscard]] DecodedCapture decode_ndi_capture(const CaptureLog& log);
/// Raw NDI bytes (what the device sent): cut with `ndi_reply_extent`; BX frames decoded with
/// reply option 0x0001, text replies as TX with 0x0001 (OKAY and RESET skipped, ERRORxx and
/// anything else reported). Unframeable bytes are skipped and reported.
[[nodiscard]] DecodedCapture decode_ndi_bytes(std::span<const std::uint8_t> bytes);

// ---------------------------------------------------------------------------------------------
// Walkers

/// What the host has told one bird so far.
struct FobBirdState {
  FobRecordLayout layout;  ///< group_mode kept false here; the flock-wide flag is the walker's
  FobPositionScale scale = FobPositionScale::Inches36;
};

/// One whole data record found in a FOB capture.
struct FobCaptureRecord {
  std::optional<double> t_s;
  std::size_t line = 0;
  unsigned bird = 1;                    ///< FBB address (group mode) or the addressed bird
  std::span<const std::uint8_t> bytes;  ///< valid only during the hook
  FobRecordLayout layout;
  FobPositionScale scale = FobPositionScale::Inches36;
  Result<FobMeasurement> measurement;  ///< `decode_fob_record` of the bytes
};

/// Follows a FOB log: the commands set the state, each receive is decoded as the reply the
/// last command asked for (an EXAMINE value or data records). Override the hooks.
class FobCaptureWalker {
 public:
  virtual ~FobCaptureWalker() = default;

  /// Walks a capture log.
  void walk(const CaptureLog& log);
  /// Walks raw bytes of records of `layout` (group mode: bird = the address byte).
  void walk_bytes(std::span<const std::uint8_t> bytes, const FobRecordLayout& layout, FobPositionScale scale);

  /// State of the bird at `address` (1..14).
  [[nodiscard]] const FobBirdState& bird(unsigned address) const { return birds_.at(address); }
  [[nodiscard]] bool group_mode() const noexcept { return group_mode_; }
  [[nodiscard]] unsigned flock_size() const noexcept { return flock_size_; }

 protected:
  /// Every whole record (decoded or not).
  virtual void on_record(const FobCaptureRecord& /*record*/) {}
  /// Every EXAMINE VALUE reply that decoded (for `bird`).
  virtual void on_examine(FobParameter /*parameter*/, unsigned /*bird*/, const FobExamineValue& /*value*/,
                          const CaptureEntry& /*entry*/) {}
  // By value: overrides keep the message (moved). NOLINTNEXTLINE(performance-unnecessary-value-param)
  virtual void on_problem(std::size_t /*line*/, std::string /*message*/) {}

 private:
  void handle_command(const CaptureEntry& entry);
  void feed_records(std::span<const std::uint8_t> bytes, std::size_t line, std::optional<double> t_s,
                    std::size_t offset_base, bool raw);
  void check_framer(std::size_t line, bool raw);

  enum class Expect : std::uint8_t { Nothing, Examine, Records };
  std::array<FobBirdState, 15> birds_{};
  bool group_mode_ = false;
  unsigned flock_size_ = 1;
  Expect expect_ = Expect::Nothing;
  unsigned prefix_ = 0;  // RS232-TO-FBB address for the next command, 0 for none
  unsigned target_ = 1;
  FobParameter asked_ = FobParameter::Status;
  FobFramer framer_;
  FobFramerCounts seen_;  // framer counts already reported
  std::size_t record_start_ = 0;
};

/// One complete reply found in an NDI capture.
struct NdiCaptureReply {
  std::optional<double> t_s;
  std::size_t line = 0;
  std::span<const std::uint8_t> bytes;  ///< as on the wire (CR restored); valid only during the hook
  bool binary = false;                  ///< a BX frame
  const NdiCommand* command = nullptr;  ///< the command it answers; null before any command
  const NdiReply* text = nullptr;       ///< the framed text reply (CRC checked); null for a BX frame
  std::uint16_t option = 0;             ///< reply option of a tracking command
  /// The decoded TX / BX / GX reply; null unless the reply is one and decoded.
  const NdiTrackingReply* tracking = nullptr;
};

/// Follows an NDI log: commands parsed (CRC checked) and kept as the context of the replies
/// after them; received bytes framed with `ndi_reply_extent` (a BX frame may span entries;
/// the CR the ndi-sample and sent-recv logs drop is put back); tracking replies decoded with
/// the option of their command. Problems: commands that do not parse, bad frames and CRCs,
/// replies before any command, tracking replies that do not decode or come in the wrong form,
/// incomplete replies. ERRORxx / RESET replies reach `on_reply` with `text` set.
class NdiCaptureWalker {
 public:
  virtual ~NdiCaptureWalker() = default;

  void walk(const CaptureLog& log);
  /// Raw received bytes, no commands: BX frames as BX 0x0001, text as TX 0x0001.
  void walk_bytes(std::span<const std::uint8_t> bytes);

 protected:
  /// Every command that parsed.
  virtual void on_command(const NdiCommand& /*command*/, const CaptureEntry& /*entry*/) {}
  /// Every complete reply whose frame (and CRC) is good.
  virtual void on_reply(const NdiCaptureReply& /*reply*/) {}
  // By value: overrides keep the message (moved). NOLINTNEXTLINE(performance-unnecessary-value-param)
  virtual void on_problem(std::size_t /*line*/, std::string /*message*/) {}

 private:
  void reply(std::span<const std::uint8_t> bytes, const NdiCommand* command, std::size_t line,
             std::optional<double> t_s);

  NdiTrackingReply tracking_;
  bool raw_ = false;  // walking raw bytes: the context is synthesised per reply
};

}  // namespace hybridtrack::devices
