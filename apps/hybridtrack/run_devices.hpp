#pragma once
// The devices of a `hybridtrack run` as `devices::Tracker`s, from the [devices.optical] and
// [devices.em] sections: the scenario's simulated devices ("sim"), a Flock of Birds ("fob"),
// an NDI Polaris / Aurora / Vega ("ndi"), or a replayed recording ("replay").
//
// Every tracker stamps its samples on one session clock (s from the run's start, times the
// speed for simulated and replayed devices), so the fusion aligns them. A hardware device's
// k-th sensor, in the order it reports them, is channel k + 1 of the tool files
// (`RunDevice::to_engine`); simulated and replayed devices keep their samples' ids.
#include <cstdint>
#include <expected>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/devices/drivers/tracker.hpp"
#include "hybridtrack/simdevices/simulated_tracker.hpp"
#include "run_setup.hpp"

namespace hybridtrack::app {

struct RunDevice {
  std::string role;    ///< "optical" or "em"
  std::string driver;  ///< "sim", "fob", "ndi", "replay"
  std::unique_ptr<devices::Tracker> tracker;
  /// Hardware: the samples' sensor ids become channels, the device's k-th sensor (its
  /// `sensor_ids()` order) channel k + 1.
  bool channels_by_report_order = false;
  /// The sample with its sensor id as the tool files' channel (hardware), or as it is (sim,
  /// replay: their ids are the channels already). A sensor the device does not list gets an
  /// id no tool has.
  [[nodiscard]] Sample to_engine(const Sample& s) const;
  /// A one-line description: "em: fob /dev/pts/3 (3 birds, position/quaternion, 36 in)".
  std::string description;
  /// A line of driver counts for the summary ("records 4321, rejected 2, ..."); may be empty.
  [[nodiscard]] std::string counts_text() const;
};

struct RunDevices {
  std::vector<RunDevice> devices;
  std::shared_ptr<simdevices::SharedWorld> world;  ///< set when a device is simulated
  bool all_simulated = true;                         ///< every device is "sim" (the truth is known)
  bool hardware = false;                             ///< a device is "fob" or "ndi"
  double replay_end_s = 0.0;                         ///< session time of the last replayed sample (0: none)
};

/// Builds the trackers of `setup.config` (not opened). `clock` is the session clock;
/// `speed` the pace of simulated and replayed devices; `t_end_s` the simulated devices' end.
/// Errors are printed naming the configuration key; the caller returns the code.
[[nodiscard]] std::expected<RunDevices, int> make_run_devices(RunSetup& setup, const std::function<double()>& clock,
                                                              double speed, double t_end_s);

}  // namespace hybridtrack::app
