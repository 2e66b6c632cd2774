#include "hybridtrack/simdevices/simulated_tracker.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <thread>

namespace hybridtrack::simdevices {

Result<std::unique_ptr<SimulatedTracker>> SimulatedTracker::create(std::shared_ptr<SharedWorld> world,
                                                                   SimulatedTrackerOptions options) {
  const std::string& name = options.tracker.name;
  if (world == nullptr) return fail(ErrorCode::InvalidArgument, fmt::format("simulated tracker '{}': no world", name));
  if (options.tracker.source != Source::Em && options.tracker.source != Source::Optical) {
    return fail(ErrorCode::InvalidArgument, fmt::format("simulated tracker '{}': source must be em or optical, got {}",
                                                        name, to_string(options.tracker.source)));
  }
  if (!options.tracker.clock) {
    return fail(ErrorCode::InvalidArgument, fmt::format("simulated tracker '{}': needs the session clock", name));
  }
  if (!(options.t_end_s > 0.0) || !std::isfinite(options.t_end_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("simulated tracker '{}': end time must be > 0 s, got {}", name, options.t_end_s));
  }
  if (!(options.speed > 0.0) || !std::isfinite(options.speed)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("simulated tracker '{}': speed must be > 0, got {}", name, options.speed));
  }
  if (options.tracker.source == Source::Optical && world->world.optical_tools().empty()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("simulated tracker '{}': the scene has no tool with LEDs", name));
  }
  return std::unique_ptr<SimulatedTracker>(new SimulatedTracker(std::move(world), std::move(options)));
}

SimulatedTracker::SimulatedTracker(std::shared_ptr<SharedWorld> world, SimulatedTrackerOptions options)
    : Tracker(options.tracker), world_(std::move(world)), sim_options_(std::move(options)) {
  const sim::SimulatedWorld& w = world_->world;
  is_em_ = sim_options_.tracker.source == Source::Em;
  period_s_ = is_em_ ? w.em_period_s() : w.optical_period_s();
  if (is_em_) {
    for (std::size_t k = 0; k < w.em_sensors().size(); ++k) ids_.push_back(static_cast<std::uint32_t>(k));
  } else {
    for (const std::size_t tool : w.optical_tools()) ids_.push_back(w.scene().tools[tool].optical->id());
  }
}

Result<void> SimulatedTracker::do_start() {
  k_ = 0;
  loaded_ = false;
  return {};
}

bool SimulatedTracker::load() {
  const double t = static_cast<double>(k_) * period_s_;
  if (t >= sim_options_.t_end_s) return false;
  std::lock_guard lock(world_->mutex);
  if (is_em_) {
    world_->world.em_cycle(t, em_);
  } else {
    world_->world.optical_frame(t, optical_);
  }
  frame_true_s_ = t;
  return true;
}

Result<bool> SimulatedTracker::do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) {
  if (!loaded_) {
    loaded_ = load();
    if (!loaded_) {
      std::this_thread::sleep_for(timeout);  // past the end: the device is silent
      return false;
    }
  }
  const double host_s = is_em_ ? (em_.empty() ? 0.0 : em_[0].sample.time.host_s)
                            : (optical_.empty() ? 0.0 : optical_[0].measurement.sample.time.host_s);
  const auto& clock = sim_options_.tracker.clock;
  const double wait_s = (host_s - clock()) / sim_options_.speed;
  const double timeout_s = std::chrono::duration<double>(timeout).count();
  if (wait_s > timeout_s) {
    // Not due yet (a slow replay speed): the device is running, nothing is missing.
    std::this_thread::sleep_for(timeout);
    return true;
  }
  if (wait_s > 0.0) std::this_thread::sleep_for(std::chrono::duration<double>(wait_s));
  if (is_em_) {
    for (const sim::EmReading& r : em_) out.push_back(r.sample);
  } else {
    for (const sim::OpticalReading& r : optical_) out.push_back(r.measurement.sample);
  }
  ++k_;
  loaded_ = false;
  return true;
}

}  // namespace hybridtrack::simdevices
