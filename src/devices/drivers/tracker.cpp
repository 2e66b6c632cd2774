#include "hybridtrack/devices/drivers/tracker.hpp"

#include <fmt/format.h>

#include <cmath>

namespace hybridtrack::devices {

std::string_view to_string(TrackerState state) noexcept {
  switch (state) {
    case TrackerState::Closed:
      return "closed";
    case TrackerState::Connecting:
      return "connecting";
    case TrackerState::Configured:
      return "configured";
    case TrackerState::Tracking:
      return "tracking";
    case TrackerState::Faulted:
      return "faulted";
  }
  return "unknown";
}

Tracker::Tracker(TrackerOptions options) : options_(std::move(options)) {
  if (options_.fault_after_silent_reads == 0) options_.fault_after_silent_reads = 1;
}

double Tracker::now() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Result<void> Tracker::refuse(std::string_view request, std::string_view allowed) const {
  return fail(ErrorCode::InvalidArgument, fmt::format("tracker '{}': {}: not allowed while {} ({})", options_.name,
                                                      request, to_string(state_), allowed));
}

Error Tracker::enter_fault(std::string_view request, const Error& error) {
  state_ = TrackerState::Faulted;
  fault_ = Error{error.code, fmt::format("tracker '{}': {}: {}", options_.name, request, error.message)};
  return *fault_;
}

void Tracker::fill(std::vector<Sample>& out, TrackingStatus status, double host_s) const {
  out.clear();
  for (const std::uint32_t id : sensor_ids()) {
    Sample s;
    s.device_id = options_.device_id;
    s.sensor_id = id;
    s.source = options_.source;
    s.status = status;
    s.time = {host_s, host_s};
    out.push_back(s);
  }
}

Result<void> Tracker::open() {
  if (state_ != TrackerState::Closed && state_ != TrackerState::Faulted) {
    return refuse("open", "close it first");
  }
  if (state_ == TrackerState::Faulted) do_close();
  state_ = TrackerState::Connecting;
  if (auto c = do_connect(); !c) return std::unexpected(enter_fault("connect", c.error()));
  if (auto c = do_configure(); !c) return std::unexpected(enter_fault("configure", c.error()));
  state_ = TrackerState::Configured;
  fault_.reset();
  silent_reads_ = 0;
  return {};
}

Result<void> Tracker::start() {
  if (state_ != TrackerState::Configured) return refuse("start", "open it first; start once");
  if (auto s = do_start(); !s) return std::unexpected(enter_fault("start", s.error()));
  state_ = TrackerState::Tracking;
  silent_reads_ = 0;
  return {};
}

Result<void> Tracker::stop() {
  if (state_ != TrackerState::Tracking) return refuse("stop", "only while tracking");
  if (auto s = do_stop(); !s) return std::unexpected(enter_fault("stop", s.error()));
  state_ = TrackerState::Configured;
  return {};
}

void Tracker::close() {
  if (state_ != TrackerState::Closed) do_close();
  state_ = TrackerState::Closed;
}

Result<void> Tracker::read(std::vector<Sample>& out, std::chrono::milliseconds timeout) {
  out.clear();
  if (state_ == TrackerState::Faulted) {
    fill(out, TrackingStatus::Invalid, now());
    return std::unexpected(fault_ ? *fault_ : Error{ErrorCode::Io, fmt::format("tracker '{}': faulted", options_.name)});
  }
  if (state_ != TrackerState::Tracking) return refuse("read", "start it first");
  Result<bool> got = do_read(out, timeout);
  const double host_s = now();
  if (!got) {
    const Error e = enter_fault("read", got.error());
    fill(out, TrackingStatus::Invalid, host_s);
    return std::unexpected(e);
  }
  if (!*got) {
    fill(out, TrackingStatus::Missing, host_s);
    if (++silent_reads_ >= options_.fault_after_silent_reads) {
      const Error e = enter_fault("read", Error{ErrorCode::Io, fmt::format("no data in {} reads of {} ms in a row",
                                                                           silent_reads_, timeout.count())});
      fill(out, TrackingStatus::Invalid, host_s);
      return std::unexpected(e);
    }
    return {};
  }
  silent_reads_ = 0;
  for (Sample& s : out) {
    s.device_id = options_.device_id;
    s.source = options_.source;
    if (!states_host_time()) {
      s.time.host_s = host_s;
      if (s.time.device_s == 0.0) s.time.device_s = host_s;
    }
    const bool finite = s.pose.translation().allFinite() && s.pose.rotation().coeffs().allFinite() &&
                        std::isfinite(s.time.device_s) && std::isfinite(s.time.host_s) && !std::isnan(s.error_mm);
    if (!finite) s.status = TrackingStatus::Invalid;
  }
  return {};
}

}  // namespace hybridtrack::devices
