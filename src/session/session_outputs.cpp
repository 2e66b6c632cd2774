#include "hybridtrack/session/session_outputs.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <utility>

namespace hybridtrack::session {
namespace {
/// Entries (samples, poses) after which the recorder flushes even within 0.5 s: about 4 s of
/// the or-case, 2 MB of text.
constexpr std::size_t kFlushEntries = 4096;
}  // namespace

Result<std::unique_ptr<SessionOutputs>> SessionOutputs::start(const ServerConfig& server,
                                                              std::vector<std::string> device_names,
                                                              double utc_offset_s, const std::string& record_path,
                                                              const io::RecordingInfo& info, bool lossless) {
  std::unique_ptr<SessionOutputs> out(new SessionOutputs());
  out->lossless_ = lossless;
  if (!record_path.empty()) {
    auto writer = io::RecordingWriter::create(record_path, info);
    if (!writer) return std::unexpected(writer.error().with_context("output.record"));
    out->recorder_.emplace(std::move(*writer));
    out->record_path_ = record_path;
    out->queue_ = std::make_unique<BoundedQueue<Entry>>(1 << 16);
    out->writer_ = std::thread([p = out.get()] { p->write_loop(); });
  }
  if (server.enabled) {
    igtl::ServerOptions o;
    o.host = server.host;
    o.port = server.port;
    o.device_names = std::move(device_names);
    o.max_rate_hz = server.max_rate_hz;
    o.valid_transforms_only = server.valid_transforms_only;
    o.client_queue_messages = server.client_queue_messages;
    o.max_clients = server.max_clients;
    o.utc_offset_s = utc_offset_s;
    auto started = igtl::Server::start(std::move(o));
    if (!started) {
      (void)out->stop();
      return fail(started.error().code,
                  fmt::format("server: {} (choose another with --igtl-port or server.port, or --no-server)",
                              started.error().message));
    }
    out->server_ = std::move(*started);
  }
  return out;
}

SessionOutputs::~SessionOutputs() {
  (void)stop();
}

void SessionOutputs::push(const Entry& entry) {
  if (lossless_) {
    (void)queue_->push_wait(entry);
  } else {
    (void)queue_->push(entry);
  }
}

void SessionOutputs::on_sample(const Sample& sample) {
  if (!queue_) return;
  Entry e;
  e.kind = Entry::Kind::Sample;
  e.sample = sample;
  push(e);
}

void SessionOutputs::on_poses(std::span<const ToolPose> poses) {
  if (server_) (void)server_->publish(poses);
  if (!queue_) return;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    Entry e;
    e.kind = k + 1 == poses.size() ? Entry::Kind::LastPose : Entry::Kind::Pose;
    e.pose = poses[k];
    push(e);
  }
}

void SessionOutputs::write_loop() {
  using clock = std::chrono::steady_clock;
  std::vector<ToolPose> set;
  set.reserve(recorder_->info().tools.size());
  Entry e;
  auto last_flush = clock::now();
  bool failing = false;  // the last flush failed
  std::size_t since_flush = 0;  // entries taken since the last flush
  const auto count = [&] {
    recorded_frames_.store(recorder_->written_frames());
    record_unwritten_.store(recorder_->frames() - recorder_->written_frames() + recorder_->lost_frames());
  };
  const auto flush = [&] {
    auto f = recorder_->flush();
    if (!f) {
      if (!write_failed_.exchange(true)) write_error_ = f.error().message;
      if (!failing) {
        spdlog::error("output.record: {}; tracking goes on, unwritten frames wait in memory (up to {} MiB) and "
                      "writing is retried every 0.5 s",
                      f.error().message, recorder_->backlog_limit() >> 20);
      }
    } else if (failing) {
      spdlog::info("output.record: {}: writing again ({} frames in the file)", record_path_,
                   recorder_->written_frames());
    }
    failing = !f;
    count();
    last_flush = clock::now();
  };
  for (;;) {
    const bool got = queue_->pop(e, std::chrono::milliseconds(100));
    if (got) {
      if (e.kind == Entry::Kind::Sample) {
        recorder_->add_sample(e.sample);
      } else {
        set.push_back(e.pose);
        if (e.kind == Entry::Kind::LastPose) {
          recorder_->add_pose_set(set);
          set.clear();
        }
      }
    } else if (queue_->closed()) {
      break;
    }
    // At least every 0.5 s, and every kFlushEntries entries (faster than real time), so that
    // the unwritten text (and the buffer that holds it) stays about 2 MB.
    if (got) ++since_flush;
    if (since_flush >= kFlushEntries || clock::now() - last_flush >= std::chrono::milliseconds(500)) {
      flush();
      since_flush = 0;
    }
  }
  if (!set.empty()) recorder_->add_pose_set(set);  // a set cut by a drop: keep what came
  if (auto c = recorder_->close(); !c && !write_failed_.exchange(true)) write_error_ = c.error().message;
  count();
}

Result<void> SessionOutputs::stop() {
  if (!stopped_) {
    stopped_ = true;
    if (queue_) queue_->close();
    if (writer_.joinable()) writer_.join();
    if (server_) server_->stop();
  }
  if (write_failed_.load()) {
    return fail(ErrorCode::Io, fmt::format("output.record: {} frames of {} are not in the file; the first failure: {}",
                                           record_unwritten_.load(), record_path_, write_error_));
  }
  if (queue_ && queue_->dropped() > 0) {
    return fail(ErrorCode::Io, fmt::format("output.record: the recorder fell behind and lost {} entries of {}",
                                           queue_->dropped(), record_path_));
  }
  return {};
}

OutputFigures SessionOutputs::figures() const {
  OutputFigures f;
  if (server_) {
    f.server = server_->stats();
    f.port = server_->port();
  }
  f.record_path = record_path_;
  f.recorded_frames = recorded_frames_.load();
  f.record_unwritten = record_unwritten_.load();
  f.record_dropped = queue_ ? queue_->dropped() : 0;
  return f;
}

std::string recorded_text(const OutputFigures& figures) {
  if (figures.record_unwritten == 0) {
    return fmt::format("recorded {} frames to {}", figures.recorded_frames, figures.record_path);
  }
  return fmt::format("recorded {} frames to {}; {} more are not in the file (writes failed)", figures.recorded_frames,
                     figures.record_path, figures.record_unwritten);
}

std::uint16_t SessionOutputs::port() const {
  return server_ ? server_->port() : 0;
}

}  // namespace hybridtrack::session
