#pragma once
/// One device of a simulated world as an ordinary `devices::Tracker`: the EM tracker or the
/// optical camera bar, each read in its own thread like real hardware. Its frames are the
/// world's (`SimulatedWorld::em_cycle` / `optical_frame`), handed out when the session clock
/// reaches their host time, and stamped with it (the simulator knows when the host receives
/// them; no scheduling jitter is added).
///
/// Both devices of one world share it through a `SharedWorld`, which serialises access (the
/// world is not thread-safe). Each device draws from its own noise generator, so a device's
/// samples are the same whatever the interleaving with the other.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {

/// A simulated world shared by the trackers of its devices.
struct SharedWorld {
  explicit SharedWorld(sim::SimulatedWorld& w) : world(w) {}
  sim::SimulatedWorld& world;
  std::mutex mutex;  ///< held for every call into `world`
};

struct SimulatedTrackerOptions {
  /// `tracker.source` picks the device: Source::Em or Source::Optical. `tracker.clock` is the
  /// session clock (s, the simulation's host time); it must be set.
  devices::TrackerOptions tracker;
  double t_end_s = 0.0;  ///< the device stops (reads time out) at this true time (s, > 0)
  double speed = 1.0;    ///< session seconds per wall-clock second (> 0), for sleeping
};

class SimulatedTracker final : public devices::Tracker {
 public:
  /// Fails (`InvalidArgument`) for a source other than Em or Optical, a missing clock, a
  /// non-positive end or speed, or an optical device in a world without LED tools.
  [[nodiscard]] static Result<std::unique_ptr<SimulatedTracker>> create(std::shared_ptr<SharedWorld> world,
                                                                        SimulatedTrackerOptions options);

  [[nodiscard]] std::span<const std::uint32_t> sensor_ids() const override { return ids_; }

  /// True time (s) of the last frame handed out.
  [[nodiscard]] double frame_true_s() const noexcept { return frame_true_s_; }

 private:
  SimulatedTracker(std::shared_ptr<SharedWorld> world, SimulatedTrackerOptions options);

  Result<void> do_connect() override { return {}; }
  Result<void> do_configure() override { return {}; }
  Result<void> do_start() override;
  Result<void> do_stop() override { return {}; }
  void do_close() override {}
  Result<bool> do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) override;
  [[nodiscard]] bool states_host_time() const noexcept override { return true; }

  /// Loads frame `k_` into the buffers (false past the end).
  bool load();

  std::shared_ptr<SharedWorld> world_;
  SimulatedTrackerOptions sim_options_;
  bool is_em_ = true;
  double period_s_ = 0.0;
  std::vector<std::uint32_t> ids_;
  std::size_t k_ = 0;
  bool loaded_ = false;
  std::vector<sim::EmReading> em_;
  std::vector<sim::OpticalReading> optical_;
  double frame_true_s_ = 0.0;
};

}  // namespace hybridtrack::simdevices
