#include "hybridtrack/simdevices/emulator_source.hpp"

#include <fmt/format.h>

namespace hybridtrack::simdevices {

Result<std::unique_ptr<SimEmulatorSource>> SimEmulatorSource::create(std::unique_ptr<sim::SimulatedWorld> world,
                                                                     Source source) {
  if (world == nullptr) return fail(ErrorCode::InvalidArgument, "emulator source: no world");
  if (source != Source::Em && source != Source::Optical) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("emulator source: device must be em or optical, got {}", to_string(source)));
  }
  if (source == Source::Optical && world->optical_tools().empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("emulator source: scene '{}' has no tool with LEDs", world->scene().name));
  }
  if (source == Source::Em && world->em_sensors().empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("emulator source: scene '{}' has no EM sensor", world->scene().name));
  }
  return std::unique_ptr<SimEmulatorSource>(new SimEmulatorSource(std::move(world), source));
}

std::size_t SimEmulatorSource::sensor_count() const {
  return em_ ? world_->em_sensors().size() : world_->optical_tools().size();
}

double SimEmulatorSource::period_s() const { return em_ ? world_->em_period_s() : world_->optical_period_s(); }

void SimEmulatorSource::measure(double t_s, std::vector<Sample>& out) {
  t_s += offset_s_;
  if (em_) {
    world_->em_cycle(t_s, em_readings_);
    out.resize(em_readings_.size());
    for (std::size_t k = 0; k < em_readings_.size(); ++k) out[k] = em_readings_[k].sample;
  } else {
    world_->optical_frame(t_s, optical_readings_);
    out.resize(optical_readings_.size());
    for (std::size_t k = 0; k < optical_readings_.size(); ++k) out[k] = optical_readings_[k].measurement.sample;
  }
}

}  // namespace hybridtrack::simdevices
