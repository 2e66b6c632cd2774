#include "hybridtrack/devices/drivers/replay_tracker.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

namespace hybridtrack::devices {

Result<std::unique_ptr<ReplayTracker>> ReplayTracker::create(std::vector<Sample> samples,
                                                             ReplayTrackerOptions options) {
  const std::string& name = options.tracker.name;
  if (samples.empty()) return fail(ErrorCode::InvalidArgument, fmt::format("replay tracker '{}': no samples", name));
  if (!options.tracker.clock) {
    return fail(ErrorCode::InvalidArgument, fmt::format("replay tracker '{}': needs the session clock", name));
  }
  if (!(options.speed > 0.0) || !std::isfinite(options.speed)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("replay tracker '{}': speed must be > 0, got {}", name, options.speed));
  }
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const double h = samples[k].time.host_s;
    if (!std::isfinite(h) || (k > 0 && h < samples[k - 1].time.host_s)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("replay tracker '{}': sample {} has host time {} (must be finite and not before {})",
                              name, k, h, k > 0 ? samples[k - 1].time.host_s : -INFINITY));
    }
  }
  return std::unique_ptr<ReplayTracker>(new ReplayTracker(std::move(samples), std::move(options)));
}

ReplayTracker::ReplayTracker(std::vector<Sample> samples, ReplayTrackerOptions options)
    : Tracker(options.tracker), samples_(std::move(samples)), replay_options_(std::move(options)) {
  for (const Sample& s : samples_) ids_.push_back(s.sensor_id);
  std::sort(ids_.begin(), ids_.end());
  ids_.erase(std::unique(ids_.begin(), ids_.end()), ids_.end());
}

Result<void> ReplayTracker::do_start() {
  next_ = 0;
  frames_read_ = 0;
  return {};
}

Result<bool> ReplayTracker::do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) {
  if (next_ >= samples_.size()) {
    std::this_thread::sleep_for(timeout);  // the recording is over: the device is silent
    return false;
  }
  const double host_s = samples_[next_].time.host_s - replay_options_.t0_s;
  const double wait_s = (host_s - replay_options_.tracker.clock()) / replay_options_.speed;
  if (wait_s > std::chrono::duration<double>(timeout).count()) {
    std::this_thread::sleep_for(timeout);  // not due yet: nothing is missing
    return true;
  }
  if (wait_s > 0.0) std::this_thread::sleep_for(std::chrono::duration<double>(wait_s));
  const double recorded = samples_[next_].time.host_s;
  while (next_ < samples_.size() && samples_[next_].time.host_s == recorded) {
    Sample s = samples_[next_++];
    s.time.host_s = host_s;
    s.time.device_s -= replay_options_.t0_s;
    out.push_back(s);
  }
  ++frames_read_;
  return true;
}

}  // namespace hybridtrack::devices
