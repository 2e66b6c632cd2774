#include "hybridtrack/devices/drivers/tracker_runner.hpp"

#include <spdlog/spdlog.h>

#include <vector>

namespace hybridtrack::devices {

TrackerRunner::TrackerRunner(Tracker& tracker, OnFrame on_frame, TrackerRunnerOptions options)
    : tracker_(tracker), on_frame_(std::move(on_frame)), options_(options) {
  if (options_.read_timeout.count() <= 0) options_.read_timeout = std::chrono::milliseconds(100);
  if (options_.reconnect_interval.count() <= 0) options_.reconnect_interval = std::chrono::milliseconds(1000);
}

TrackerRunner::~TrackerRunner() { stop(); }

Result<void> TrackerRunner::start() {
  if (thread_.joinable()) {
    return fail(ErrorCode::InvalidArgument,
                "tracker '" + tracker_.options().name + "': runner already started");
  }
  if (auto opened = tracker_.open(); !opened) {
    tracker_.close();
    return opened;
  }
  if (auto started = tracker_.start(); !started) {
    tracker_.close();
    return started;
  }
  identity_ = tracker_.identity();
  note_state();
  stop_.store(false);
  thread_ = std::thread([this] { loop(); });
  return {};
}

void TrackerRunner::stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
  if (tracker_.state() == TrackerState::Tracking) (void)tracker_.stop();
  tracker_.close();
  note_state();
}

TrackerRunnerCounts TrackerRunner::counts() const {
  std::lock_guard lock(mutex_);
  return counts_;
}

void TrackerRunner::note_state() {
  std::lock_guard lock(mutex_);
  counts_.state = tracker_.state();
}

void TrackerRunner::publish(std::span<const Sample> frame) {
  if (frame.empty()) return;
  on_frame_(frame);
  std::lock_guard lock(mutex_);
  ++counts_.frames;
  for (const Sample& s : frame) {
    if (s.status == TrackingStatus::Ok) {
      ++counts_.ok_samples;
    } else {
      ++counts_.other_samples;
    }
  }
}

void TrackerRunner::loop() {
  std::vector<Sample> frame;
  auto next_attempt = std::chrono::steady_clock::now();
  bool faulted = false;
  while (!stop_.load()) {
    const Result<void> read = tracker_.read(frame, options_.read_timeout);
    if (stop_.load()) break;  // a frame read while stopping is not handed out
    publish(frame);
    if (read) {
      note_state();
      continue;
    }
    if (!faulted) {
      // Just faulted: report it once, then retry on the interval.
      faulted = true;
      spdlog::warn("{}", read.error().message);
      {
        std::lock_guard lock(mutex_);
        ++counts_.faults;
        counts_.last_error = read.error().message;
        counts_.state = tracker_.state();
      }
      next_attempt = std::chrono::steady_clock::now() + options_.reconnect_interval;
    }
    // Faulted: hand out an Invalid frame every read timeout until a reconnection works.
    std::this_thread::sleep_for(options_.read_timeout);
    if (stop_.load() || std::chrono::steady_clock::now() < next_attempt) continue;
    next_attempt = std::chrono::steady_clock::now() + options_.reconnect_interval;
    if (tracker_.state() != TrackerState::Faulted) continue;
    if (auto opened = tracker_.open(); opened) {
      if (auto started = tracker_.start(); started) {
        faulted = false;
        spdlog::info("tracker '{}': reconnected", tracker_.options().name);
        std::lock_guard lock(mutex_);
        ++counts_.reconnects;
        counts_.state = tracker_.state();
        continue;
      }
    }
    note_state();
  }
}

}  // namespace hybridtrack::devices
