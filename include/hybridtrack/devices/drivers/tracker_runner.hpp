#pragma once
/// Keeps one `Tracker` tracking in a thread of its own and hands every frame it reads to a
/// callback: the device side of a live session (`hybridtrack run` with real or emulated
/// hardware). When the tracker faults (a cable pulled, a device that stopped answering) the
/// runner keeps handing out its `Invalid` frames, so the fusion sees the device is gone and no
/// pose it made stays `Ok`, and reconnects (`open`, `start`) every `reconnect_interval` until
/// the device answers again.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <string>
#include <thread>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"

namespace hybridtrack::devices {

struct TrackerRunnerOptions {
  std::chrono::milliseconds read_timeout{100};         ///< longest wait for one frame (> 0)
  std::chrono::milliseconds reconnect_interval{1000};  ///< time between reconnection attempts (> 0)
};

/// What a runner has seen so far.
struct TrackerRunnerCounts {
  std::uint64_t frames = 0;         ///< frames handed to the callback (any status)
  std::uint64_t ok_samples = 0;     ///< samples with status Ok
  std::uint64_t other_samples = 0;  ///< Missing, Invalid, OutOfVolume ... samples
  std::uint64_t faults = 0;         ///< times the tracker became Faulted
  std::uint64_t reconnects = 0;     ///< successful reconnections after a fault
  TrackerState state = TrackerState::Closed;
  std::string last_error;           ///< the latest fault's message (empty: none)
};

/// Runs a tracker until `stop`. The callback runs in the runner's thread.
class TrackerRunner {
 public:
  using OnFrame = std::function<void(std::span<const Sample>)>;

  TrackerRunner(Tracker& tracker, OnFrame on_frame, TrackerRunnerOptions options = {});
  ~TrackerRunner();
  TrackerRunner(const TrackerRunner&) = delete;
  TrackerRunner& operator=(const TrackerRunner&) = delete;

  /// Opens and starts the tracker in the calling thread (so a wrong port or a device that
  /// does not answer is reported at once, with the tracker's error), then runs it in a thread.
  [[nodiscard]] Result<void> start();
  /// Asks the thread to end, joins it, stops and closes the tracker. Idempotent.
  void stop();
  /// A snapshot of the counts (thread-safe).
  [[nodiscard]] TrackerRunnerCounts counts() const;
  /// The tracker's identity as it first opened (`Tracker::identity`, taken in `start` before
  /// the thread runs; a reconnect does not change it here).
  [[nodiscard]] const DeviceIdentity& identity() const noexcept { return identity_; }

 private:
  void loop();
  void publish(std::span<const Sample> frame);
  void note_state();

  Tracker& tracker_;
  OnFrame on_frame_;
  TrackerRunnerOptions options_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  mutable std::mutex mutex_;
  TrackerRunnerCounts counts_;
  DeviceIdentity identity_;
};

}  // namespace hybridtrack::devices
