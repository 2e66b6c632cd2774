#pragma once
/// The simulated world as what an emulated device measures (`devices::EmulatorSource`): the
/// world's EM device behind `hybridtrack emulate fob` and `ndi-aurora`, its optical camera
/// behind `ndi-polaris`. Sensor k is EM sensor k of the world (`SimulatedWorld::em_sensors`),
/// or the k-th tool with LEDs (`SimulatedWorld::optical_tools`): the order `hybridtrack run`
/// maps device sensors back to the scenario's tools by.

#include <memory>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/emulators/emulator.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {

class SimEmulatorSource final : public devices::EmulatorSource {
 public:
  /// `source` Em or Optical; fails (`InvalidArgument`) for another, or for Optical in a world
  /// without tools with LEDs, or Em in one without EM sensors.
  [[nodiscard]] static Result<std::unique_ptr<SimEmulatorSource>> create(std::unique_ptr<sim::SimulatedWorld> world,
                                                                         Source source);

  [[nodiscard]] std::size_t sensor_count() const override;
  [[nodiscard]] double period_s() const override;
  void measure(double t_s, std::vector<Sample>& out) override;

  [[nodiscard]] const sim::SimulatedWorld& world() const noexcept { return *world_; }

  /// Scene time (s) at emulator time 0: `measure(t)` measures the world at t + offset. Two
  /// emulators of one world started apart share a scene clock by their offsets.
  void set_time_offset(double offset_s) noexcept { offset_s_ = offset_s; }

 private:
  SimEmulatorSource(std::unique_ptr<sim::SimulatedWorld> world, Source source)
      : world_(std::move(world)), em_(source == Source::Em) {}

  std::unique_ptr<sim::SimulatedWorld> world_;
  bool em_ = true;
  double offset_s_ = 0.0;
  std::vector<sim::EmReading> em_readings_;
  std::vector<sim::OpticalReading> optical_readings_;
};

}  // namespace hybridtrack::simdevices
