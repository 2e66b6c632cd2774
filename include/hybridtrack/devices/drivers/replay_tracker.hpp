#pragma once
/// A recorded device as an ordinary `Tracker`: the samples one device produced in a session
/// recording (`io::read_recording`), handed out frame by frame when the session clock reaches
/// their recorded host time (shifted so the recording's start is session time 0). Frames are
/// the runs of consecutive samples with the same host time, as they were recorded; their
/// statuses, poses and errors are kept as recorded. After the last frame the device is silent.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"

namespace hybridtrack::devices {

struct ReplayTrackerOptions {
  /// `tracker.clock` (the session clock, s) must be set; `device_id` and `source` are the
  /// replayed device's in the session (they may differ from the recorded ones).
  TrackerOptions tracker;
  double t0_s = 0.0;   ///< recorded host time that is session time 0 (s)
  double speed = 1.0;  ///< session seconds per wall-clock second (> 0), for sleeping
};

class ReplayTracker final : public Tracker {
 public:
  /// `samples`: one device's samples in recorded order. Fails (`InvalidArgument`) on no
  /// samples, a missing clock, a speed that is not > 0, or host times that are not finite or
  /// go back (naming the sample).
  [[nodiscard]] static Result<std::unique_ptr<ReplayTracker>> create(std::vector<Sample> samples,
                                                                     ReplayTrackerOptions options);

  [[nodiscard]] std::span<const std::uint32_t> sensor_ids() const override { return ids_; }
  /// Frames handed out since start.
  [[nodiscard]] std::size_t frames_read() const noexcept { return frames_read_; }

 private:
  ReplayTracker(std::vector<Sample> samples, ReplayTrackerOptions options);

  Result<void> do_connect() override { return {}; }
  Result<void> do_configure() override { return {}; }
  Result<void> do_start() override;
  Result<void> do_stop() override { return {}; }
  void do_close() override {}
  Result<bool> do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) override;
  [[nodiscard]] bool states_host_time() const noexcept override { return true; }

  std::vector<Sample> samples_;
  ReplayTrackerOptions replay_options_;
  std::vector<std::uint32_t> ids_;
  std::size_t next_ = 0;
  std::size_t frames_read_ = 0;
};

}  // namespace hybridtrack::devices
