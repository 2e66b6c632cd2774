#pragma once
/// An emulated Ascension Flock of Birds on a `Transport` (a pty's device side): it answers a
/// driver byte for byte with the codec of `fob_command.hpp`, `fob_examine.hpp` and
/// `fob_record.hpp`, from the poses of an `EmulatorSource` (bird k + 1 = sensor k).
///
/// What it models (../shared/PROTOCOLS.md section 1):
///  - Power-up (after `serve` starts, an RTS pulse or an unplug): every bird in
///    POSITION/ANGLES, 36 in, forward hemisphere, no button byte, report every cycle; group
///    mode off; the flock not initialised. A single bird runs at once; a flock of several
///    birds runs only after AUTOCONFIG (before it, POINT and STREAM send nothing).
///  - RTS high holds the flock in reset: silent, input ignored; RTS low is power-up.
///  - Commands go to the master (address 1) unless prefixed by RS232-TO-FBB `0xF0 + addr`,
///    which sends the next command to bird `addr` (no reply when no bird has that address).
///    Every bird keeps its own format, scale, hemisphere and button mode; GROUP MODE,
///    AUTOCONFIG, FBB RESET, SLEEP/RUN and the report rate are the flock's.
///  - Any command but STREAM stops streaming. STREAM sends one set of records per report
///    period (source period times 1, 2, 8 or 32), at emulator times k * period counted from
///    the start of `serve`; periods the emulator could not keep up with are skipped, never
///    sent late in a burst. POINT sends one set at once.
///  - A set is one record per bird: in group mode every configured bird's (addresses 1..N in
///    order), each with its address byte; otherwise the addressed bird's only.
///  - A bird reports the position in its hemisphere: a source position p with
///    dot(p, axis) < 0 is sent as -p (the Bird cannot tell p from -p). Axes, in the
///    transmitter frame (x forward, y right, z down): forward +x, aft -x, right +y, left -y,
///    lower +z, upper -z.
///  - No record is sent for a bird whose sample is `Missing` or `Invalid` (the source says
///    nothing was measured: sending a pose would let a driver report it `Ok`), whose pose is
///    not finite, or whose position lies beyond the full scale (the real Bird saturates;
///    a clamped pose would be a wrong one). `OutOfVolume` samples are sent: the Bird still
///    measures there. Skipped records are counted (`FobEmulatorCounts::skipped_records`).
///  - EXAMINE STATUS bit 0 (STREAM) tells whether the flock was streaming when the EXAMINE
///    arrived (the EXAMINE itself then stops the stream).
///  - ERROR CODE is 0 except after a refused AUTOCONFIG (a count outside 1..birds), which
///    sets the STATUS error bit and ERROR CODE 1 until the next power-up or good AUTOCONFIG
///    (the code is this emulator's; the manual's table is not reproduced).
///
/// Faults (`inject`):
///  - DropBytes: the next data record's first (phasing) byte is sent, then `count` bytes
///    after it are not (they may reach into later records): a loss inside a record, as a
///    UART overrun makes it, which a framer must reject. (Losing the phasing byte itself only
///    makes a framer skip the rest, which it does anyway after any loss.)
///  - BadCrc: refused (the FOB protocol has no CRC).
///  - Garbage: `count` bytes of line noise go out before the next data record (bytes with
///    the phasing bit set among them look like the start of a record).
///  - Stall: silent for `duration`; commands and line events (RTS) are ignored.
///  - Unplug: as Stall, then power-up defaults.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/protocol/fob_command.hpp"
#include "hybridtrack/devices/protocol/fob_examine.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "hybridtrack/emulators/emulator.hpp"

namespace hybridtrack::devices {

/// One set of records the emulator sent, as the source measured it.
struct FobEmulatorFrame {
  double t_s = 0.0;                     ///< emulator time of the measurement (s since `serve` started)
  std::span<const Sample> measurement;  ///< the source's samples: entry k is bird k + 1 (valid during the call)
  std::span<const std::uint8_t> sent;   ///< FBB addresses whose record went out, in order (valid during the call)
  bool streaming = false;               ///< sent by STREAM (else by POINT)
};

struct FobEmulatorOptions {
  /// FBB ADDR MODE (the master's DIP switches); sets the FBB SYSTEM STATUS length (14, 30, 126).
  FobAddressMode address_mode = FobAddressMode::Normal;
  /// MODEL ID text: at most 10 printable ASCII characters (blank padded on the wire).
  std::string model = "6DFOB";
  /// REVISION: integer part and hundredths (3.67).
  FobRevision revision{3, 67};
  /// SERIAL # of bird 1; bird k reports `serial_number + k - 1`.
  std::uint16_t serial_number = 1001;
  /// CRYSTAL SPEED (MHz) at power-up.
  std::uint16_t crystal_speed_mhz = 25;
  /// Called from the serving thread after every set of records is written (also when
  /// DropBytes then loses some of its bytes); not called for a set with no record.
  std::function<void(const FobEmulatorFrame&)> on_frame;
};

/// Counts of the FOB emulator beyond the shared ones.
struct FobEmulatorCounts {
  EmulatorCounts common;
  std::size_t skipped_records = 0;  ///< records not sent (Missing/Invalid sample, non-finite pose, beyond full scale)
  std::size_t lost_bytes = 0;       ///< bytes the host side did not take within the write timeout (10 ms)
};

/// A Flock of Birds of `source.sensor_count()` birds (1 to the address mode's highest address).
class FobEmulator {
 public:
  /// `source` must outlive the emulator; it is used by the serving thread only.
  FobEmulator(EmulatorSource& source, FobEmulatorOptions options = {});
  FobEmulator(const FobEmulator&) = delete;
  FobEmulator& operator=(const FobEmulator&) = delete;

  /// Serves `transport` from power-up until `stop` is set (checked at least every 20 ms):
  /// returns Ok then. Fails at once with `InvalidArgument` for a source of no birds or more
  /// than the address mode allows, a period that is not > 0, or a model text that is not 1 to
  /// 10 printable characters; with `Io` when `transport` fails (e.g. it was closed). A pty
  /// whose host side nobody holds open reads EIO: that is a host unplugged, not an emulator
  /// failure, so the emulator keeps waiting for it. Sets the transport's write timeout to
  /// 10 ms: like a UART, the emulator does not wait for a host that does not read (the bytes
  /// are lost and counted). One `serve` at a time.
  [[nodiscard]] Result<void> serve(Transport& transport, const std::atomic<bool>& stop);

  /// Injects a fault (thread-safe; see the file comment). `InvalidArgument` for BadCrc (the
  /// FOB protocol has no CRC), a DropBytes count of 0, and a Stall or Unplug of no duration.
  /// Faults add up: two stalls end at the later end, two drops lose both counts.
  [[nodiscard]] Result<void> inject(const EmulatorFault& fault);

  /// The shared counts (thread-safe).
  [[nodiscard]] EmulatorCounts counts() const;
  /// All counts (thread-safe).
  [[nodiscard]] FobEmulatorCounts fob_counts() const;

 private:
  /// One bird's settings.
  struct Bird {
    FobRecordFormat format = FobRecordFormat::PositionAngles;
    FobPositionScale scale = FobPositionScale::Inches36;
    FobHemisphere hemisphere = FobHemisphere::Forward;
    bool button_mode = false;
  };

  using Clock = std::chrono::steady_clock;

  void power_up();
  [[nodiscard]] double elapsed_s() const;
  void handle_input(Transport& transport, std::span<const std::uint8_t> bytes);
  void execute(Transport& transport, const FobDecodedCommand& command);
  void examine(Transport& transport, std::uint8_t parameter, std::size_t bird, bool was_streaming);
  bool change(std::uint8_t parameter, std::uint16_t value, std::size_t bird);
  void send_set(Transport& transport, double t_s, bool streaming);
  void send(Transport& transport, std::span<const std::uint8_t> bytes, bool record);
  void stream_tick(Transport& transport);
  [[nodiscard]] std::uint16_t status_word(std::size_t bird, bool was_streaming) const;
  [[nodiscard]] bool flock_running() const;
  void start_stream();
  void count_command(bool good);

  EmulatorSource& source_;
  FobEmulatorOptions options_;

  // Serving-thread state.
  Clock::time_point start_{};
  std::vector<Bird> birds_;
  std::vector<Sample> measurement_;
  std::vector<std::uint8_t> command_bytes_;  ///< host bytes not yet making a whole command
  std::vector<std::uint8_t> out_;            ///< the set being sent
  std::vector<std::uint8_t> sent_;           ///< addresses in the set being sent
  std::size_t target_ = 0;                   ///< bird index of the next command (RS232-TO-FBB), else 0
  std::size_t flock_size_ = 0;               ///< birds running after AUTOCONFIG (1 for a single bird)
  bool initialized_ = false;                 ///< AUTOCONFIG done
  bool group_mode_ = false;
  bool sleeping_ = false;
  bool streaming_ = false;
  bool in_reset_ = false;        ///< RTS high
  std::size_t stream_bird_ = 0;  ///< the bird that streams outside group mode
  std::uint8_t error_code_ = 0;
  std::uint16_t crystal_speed_mhz_ = 0;  ///< CRYSTAL SPEED as examined (options at power-up)
  std::uint16_t filter_ = 0;             ///< FILTER as last changed (0 at power-up; not modelled)
  std::uint16_t rate_count_ = 0;         ///< RATE COUNT as last changed (0 at power-up; not modelled)
  unsigned report_every_ = 1;            ///< report rate: a set every 1, 2, 8, 32 periods
  long next_tick_ = 0;                   ///< the next stream period index to send
  double last_t_s_ = 0.0;                ///< the last measurement time (non-decreasing)

  // Shared with `inject` and `counts` (under `mutex_`).
  mutable std::mutex mutex_;
  FobEmulatorCounts counts_;
  std::size_t drop_pending_ = 0;  ///< bytes still to drop (DropBytes)
  bool drop_armed_ = false;       ///< DropBytes waits for the next record's phasing byte
  std::size_t garbage_pending_ = 0;  ///< noise bytes to send before the next record (Garbage)
  std::uint64_t noise_state_ = 0;
  std::string noise_;                ///< reused buffer for the noise
  Clock::time_point silent_until_{};
  bool unplug_pending_ = false;  ///< power up when the silence ends
};

}  // namespace hybridtrack::devices
