#pragma once
/// The device lifecycle every tracker shares, as one explicit state machine owned by this base
/// class (IGSTK's lesson): drivers implement small protected hooks, the base decides what is
/// allowed when, stamps the samples and makes sure no error path ever yields a pose marked
/// `Ok`.
///
///   Closed --open()--> Connecting --(connected, configured)--> Configured
///   Configured --start()--> Tracking --stop()--> Configured
///   any --close()--> Closed;  a failed hook --> Faulted;  Faulted --open()--> (reconnect)
///
/// A request that is not allowed in the current state is refused with an `InvalidArgument`
/// error naming the tracker, the request and the state; no hook runs and the state stays.
/// While tracking, `read` hands out one frame of samples per call:
///  - the driver's samples are checked: a sample with a non-finite time, pose, or error is
///    made `Invalid`; each gets the tracker's device id, its source and the host time of the
///    read (the clock is injectable; see `states_host_time`), and the device time when the
///    driver gives none;
///  - no frame within the timeout: one `Missing` sample per sensor (nothing stale is
///    repeated); after `fault_after_silent_reads` such reads in a row the tracker is Faulted;
///  - a failing read: the tracker is Faulted and the frame is one `Invalid` sample per sensor.
/// In Faulted, `read` keeps giving `Invalid` samples with the error until `open()` reconnects.

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"

namespace hybridtrack::devices {

enum class TrackerState : std::uint8_t { Closed, Connecting, Configured, Tracking, Faulted };

/// What a device says it is, where its protocol tells (empty strings where it does not).
struct DeviceIdentity {
  std::string model;   ///< "6DFOB", "Polaris Control Firmware"
  std::string serial;  ///< "1001" (a Flock of Birds' master bird), "P4-00148" (NDI `VER 0`)
};

/// Lower-case name ("closed", "connecting", "configured", "tracking", "faulted").
[[nodiscard]] std::string_view to_string(TrackerState state) noexcept;

/// Settings every tracker has.
struct TrackerOptions {
  std::string name;                           ///< for messages ("fob /dev/ttyUSB0")
  std::uint32_t device_id = 0;                ///< `Sample::device_id` of its samples
  Source source = Source::None;               ///< `Sample::source` of its samples (Optical, Em)
  std::size_t fault_after_silent_reads = 10;  ///< reads without a frame in a row before Faulted (>= 1)
  /// Host clock (s, monotonic); empty: std::chrono::steady_clock.
  std::function<double()> clock;
};

class Tracker {
 public:
  virtual ~Tracker() = default;
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// Closed or Faulted -> Connecting -> Configured (`do_connect`, then `do_configure`); a
  /// failing hook leaves the tracker Faulted with that error. From Faulted the connection is
  /// closed first.
  [[nodiscard]] Result<void> open();
  /// Configured -> Tracking (`do_start`); a failing hook: Faulted.
  [[nodiscard]] Result<void> start();
  /// Tracking -> Configured (`do_stop`); a failing hook: Faulted.
  [[nodiscard]] Result<void> stop();
  /// Any state -> Closed (`do_close` unless already closed). Never fails.
  void close();
  /// One frame into `out` (cleared first; see the file comment). Allowed while Tracking or
  /// Faulted; the error is returned when the tracker is (or becomes) Faulted, with `out`
  /// holding the `Invalid` samples.
  [[nodiscard]] Result<void> read(std::vector<Sample>& out, std::chrono::milliseconds timeout);

  [[nodiscard]] TrackerState state() const noexcept { return state_; }
  [[nodiscard]] const TrackerOptions& options() const noexcept { return options_; }
  /// The error that made the tracker Faulted (kept until `open` succeeds).
  [[nodiscard]] const std::optional<Error>& fault() const noexcept { return fault_; }
  /// The sensor ids of a frame, in frame order (FOB: FBB addresses; NDI: port handles in tool
  /// order); known once Configured (may be empty before).
  [[nodiscard]] virtual std::span<const std::uint32_t> sensor_ids() const = 0;
  /// The device's model and serial number as it reported them on connecting; empty before and
  /// for devices that do not report them. Not for a thread other than the one opening it.
  [[nodiscard]] virtual DeviceIdentity identity() const { return {}; }

 protected:
  explicit Tracker(TrackerOptions options);

  virtual Result<void> do_connect() = 0;    ///< open the transport, probe, reset
  virtual Result<void> do_configure() = 0;  ///< formats, tools, rates
  virtual Result<void> do_start() = 0;
  virtual Result<void> do_stop() = 0;
  virtual void do_close() = 0;
  /// Reads one frame into `out` (empty on entry): true with the frame, false when none came
  /// within `timeout`, an error when the device or link failed. `Sample::time.device_s` may
  /// be left 0 (the host time is used). True with `out` left empty: the device is fine but
  /// had no frame due yet (a simulated device at a slow speed); nothing is reported.
  virtual Result<bool> do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) = 0;
  /// True for a driver whose samples carry their own times (a simulated or replayed device,
  /// whose host times are part of its data): `do_read` sets `time.host_s` and `device_s` and
  /// the base keeps both. False (default): the base stamps the host time of the read.
  [[nodiscard]] virtual bool states_host_time() const noexcept { return false; }

 private:
  Result<void> refuse(std::string_view request, std::string_view allowed) const;
  Error enter_fault(std::string_view request, const Error& error);
  void fill(std::vector<Sample>& out, TrackingStatus status, double host_s) const;
  double now() const;

  TrackerOptions options_;
  TrackerState state_ = TrackerState::Closed;
  std::optional<Error> fault_;
  std::size_t silent_reads_ = 0;
};

}  // namespace hybridtrack::devices
