#pragma once
/// The Ascension Flock of Birds driver (RS-232; ../shared/PROTOCOLS.md section 1): one bird
/// standalone, or a flock of N birds in group mode (FBB addresses 1..N on one serial line to
/// the master), as a `Tracker` whose samples are T_transmitter_sensor (mm).
///
///  - connect: open the port, reset the flock (RTS high `reset_hold`, low, wait
///    `reset_settle`), drop what arrived, EXAMINE STATUS, REVISION, MODEL ID; in group mode
///    also FBB ADDR MODE and FBB SYSTEM STATUS (N birds must be on the bus) and the master
///    bit of STATUS.
///  - configure: in group mode AUTOCONFIG N, wait `autoconfig_settle`, and FBB SYSTEM STATUS
///    must show birds 1..N accessible and running. Then per bird (RS232-TO-FBB prefixed in
///    group mode): POSITION SCALING (CHANGE VALUE 3, examined back), HEMISPHERE (examined
///    back), the record format (checked in the STATUS word); in group mode GROUP MODE 1
///    (examined back).
///  - start: STREAM (or nothing with `stream = false`: every read then sends POINT).
///  - stop: POINT (any command stops a stream), then input is dropped until it is quiet.
///  - read: one frame = one record per bird. In group mode the birds report in address
///    order, so a frame ends at bird N's record or at a record whose address is not above the
///    previous one (which starts the next frame); a frame still incomplete when the read's
///    timeout ends is handed out as it is. Every record gives one `Ok` sample (the Bird
///    reports no per-record status) with `error_mm = options.error_mm`; a record whose
///    orientation fails its check (a quaternion far from unit, a matrix far from
///    orthonormal) gives that bird `Invalid`; a bird without a record in the frame is
///    `Invalid` when bytes were lost in that frame (a framer rejection or skipped bytes),
///    else `Missing`. Never a stale or made-up pose.
///
/// Threading: one thread at a time (as every `Tracker`); `counts()` from that thread.

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"
#include "hybridtrack/devices/protocol/fob_command.hpp"
#include "hybridtrack/devices/protocol/fob_examine.hpp"
#include "hybridtrack/devices/protocol/fob_framer.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"
#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::devices {

struct FobTrackerOptions {
  TrackerOptions tracker;  ///< name, device id, source (`Source::Em`), silence limit, clock
  /// Opens the serial port (`serial_port(path, baud)`; the baud rate is the master's DIP
  /// switch setting). Called by every connect.
  TransportFactory transport;
  /// 1: a standalone bird (sensor id 1, no group mode). 2 to 14: a flock in group mode,
  /// FBB addresses 1..N (sensor ids), AUTOCONFIG N.
  std::size_t birds = 1;
  /// Record format of every bird: POSITION/ANGLES, POSITION/MATRIX or POSITION/QUATERNION
  /// (the formats with a whole pose).
  FobRecordFormat format = FobRecordFormat::PositionQuaternion;
  /// Position full scale of every bird (resolution 0.11 mm at 36 in, 0.22 mm at 72 in).
  FobPositionScale scale = FobPositionScale::Inches36;
  /// Operating hemisphere of every bird: positions are reported in this half space.
  FobHemisphere hemisphere = FobHemisphere::Forward;
  /// true: STREAM (the flock sends at its own rate); false: one POINT per read.
  bool stream = true;
  /// `Sample::error_mm` of `Ok` samples (mm, RMS): the Bird's nominal static position
  /// accuracy (1.8 mm RMS in the manual's specification); finite, >= 0.
  double error_mm = 1.8;
  /// RTS held high to reset the flock (the manual: 1 s). >= 0.
  std::chrono::milliseconds reset_hold{1000};
  /// Wait after RTS is lowered before the first command (the flock boots; IGSTK and VRPN
  /// wait 2 s). >= 0.
  std::chrono::milliseconds reset_settle{2000};
  /// Longest wait for the reply to one EXAMINE (its bytes come in a few ms at 9600 baud
  /// and up). > 0.
  std::chrono::milliseconds reply_timeout{500};
  /// Wait after AUTOCONFIG before the next command (the manual asks for 600 ms). >= 0.
  std::chrono::milliseconds autoconfig_settle{600};
  /// Stop: input is dropped until none comes for this long (records already on their way
  /// after POINT). > 0.
  std::chrono::milliseconds stop_quiet{50};
};

/// What the driver has seen since it was created (across reconnects).
struct FobTrackerCounts {
  std::size_t records = 0;            ///< whole records framed
  std::size_t rejected = 0;           ///< records the framer rejected (bytes lost inside)
  std::size_t discarded_bytes = 0;    ///< bytes skipped to find a phasing bit (resynchronisation)
  std::size_t invalid_records = 0;    ///< framed records whose orientation failed its check
  std::size_t incomplete_frames = 0;  ///< frames handed out with a bird missing
  std::size_t timeouts = 0;           ///< reads with no record before the timeout
  std::size_t connects = 0;           ///< successful connect + configure (the first and every reconnect)
  /// Reconnections after the first connection.
  [[nodiscard]] std::size_t reconnects() const noexcept { return connects > 0 ? connects - 1 : 0; }
};

/// What connect learned about the flock.
struct FobDeviceInfo {
  FobStatus status;                                      ///< the master's STATUS after configure
  FobRevision revision;                                  ///< REVISION
  std::string model;                                     ///< MODEL ID ("6DFOB")
  std::uint16_t serial_number = 0;                       ///< SERIAL # of the bird on this port (the master)
  FobAddressMode address_mode = FobAddressMode::Normal;  ///< FBB ADDR MODE (group mode only; else Normal)
};

class FobTracker final : public Tracker {
 public:
  /// Checks `options`; `InvalidArgument` naming the value: no transport factory, a bird
  /// count outside 1..14, a record format without a position and an orientation (named),
  /// a negative or non-finite `error_mm`, a negative wait or a reply timeout / quiet time
  /// that is not > 0. Opens nothing.
  [[nodiscard]] static Result<std::unique_ptr<FobTracker>> create(FobTrackerOptions options);

  ~FobTracker() override;

  /// FBB addresses 1..N (1 for a standalone bird), the frame order.
  [[nodiscard]] std::span<const std::uint32_t> sensor_ids() const override { return ids_; }
  /// MODEL ID and the SERIAL # of the bird on this port.
  [[nodiscard]] DeviceIdentity identity() const override;
  [[nodiscard]] const FobTrackerOptions& fob_options() const noexcept { return fob_; }
  [[nodiscard]] FobTrackerCounts counts() const noexcept;
  /// Filled by connect (and configure); empty before the first connect.
  [[nodiscard]] const FobDeviceInfo& device_info() const noexcept { return info_; }

 protected:
  Result<void> do_connect() override;
  Result<void> do_configure() override;
  Result<void> do_start() override;
  Result<void> do_stop() override;
  void do_close() override;
  Result<bool> do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) override;

 private:
  /// One bird's record in the frame being collected.
  struct Slot {
    bool filled = false;
    bool valid = false;  ///< its orientation passed the check
    Pose pose;
  };

  explicit FobTracker(FobTrackerOptions options);

  [[nodiscard]] bool group_mode() const noexcept { return fob_.birds > 1; }
  [[nodiscard]] std::string port() const;
  Result<void> send(const FobCommand& command, std::string_view what);
  Result<void> send_to(std::size_t address, const FobCommand& command, std::string_view what);
  Result<std::span<const std::uint8_t>> examine(std::size_t address, FobParameter parameter);
  Result<void> configure_bird(std::size_t address);
  Result<void> check_system_status(bool running, std::string_view when);
  Result<void> drain_until_quiet();
  /// Feeds buffered bytes to the framer until a frame is complete; true when it is.
  bool collect(bool point);
  /// Puts one framed record into the frame; true when it completes the frame.
  bool take_record(std::span<const std::uint8_t> record, bool point);
  void place(std::size_t address, std::span<const std::uint8_t> record);
  void emit(std::vector<Sample>& out);
  void clear_frame() noexcept;

  FobTrackerOptions fob_;
  std::vector<std::uint32_t> ids_;
  std::unique_ptr<Transport> transport_;
  FobDeviceInfo info_;
  FobFramer framer_;
  FobRecordLayout layout_;
  bool streaming_ = false;

  // The frame being collected and the bytes read but not yet framed (no heap per read).
  std::vector<Slot> slots_;
  std::size_t last_address_ = 0;                            ///< highest address in the frame so far (0: none)
  bool frame_lost_bytes_ = false;                           ///< bytes were lost while collecting this frame
  std::array<std::uint8_t, kFobMaxRecordBytes> pending_{};  ///< a record that starts the next frame
  std::size_t pending_size_ = 0;                            ///< its bytes (0: none)
  std::array<std::uint8_t, 512> rx_{};
  std::size_t rx_begin_ = 0;
  std::size_t rx_end_ = 0;
  std::array<std::uint8_t, 126> reply_{};  ///< the largest EXAMINE reply (FBB SYSTEM STATUS, super-expanded)

  FobTrackerCounts counts_;
};

}  // namespace hybridtrack::devices
