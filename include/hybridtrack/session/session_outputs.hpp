#pragma once
/// Where a tracking session's output goes besides the terminal: the OpenIGTLink server and
/// the session recording, shared by `run` and `replay`. Both are fed from the fusion thread
/// and never block it in real time: the server copies each pose set into its own queue; the
/// recorder's writer thread takes samples and pose sets from a bounded queue (lossless,
/// waiting, when the session runs as fast as possible; drop-oldest and counted in real time)
/// and flushes the file at least every 0.5 s (and every 4,096 entries), so a killed process
/// loses at most the last second. When writes fail (a full disk) tracking and serving go on:
/// the failure is logged at once (spdlog), the unwritten frames wait in memory (up to the
/// writer's backlog limit, then new ones are dropped and counted), every flush retries, and
/// the figures say how many frames the file holds.

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "hybridtrack/core/bounded_queue.hpp"
#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/core/tool_pose.hpp"
#include "hybridtrack/igtl/server.hpp"
#include "hybridtrack/io/recording.hpp"
#include "hybridtrack/session/run_config.hpp"

namespace hybridtrack::session {

/// What the outputs did (for the summary).
struct OutputFigures {
  std::optional<igtl::ServerStats> server;
  std::uint16_t port = 0;
  std::string record_path;
  std::size_t recorded_frames = 0;  ///< frames in the file (written by a successful flush)
  std::size_t record_unwritten = 0;  ///< frames recorded but not in the file (writes failed)
  std::uint64_t record_dropped = 0;  ///< entries lost because the recorder fell behind (real time only)
};

/// "recorded N frames to FILE" (and how many are not in it when writes failed).
[[nodiscard]] std::string recorded_text(const OutputFigures& figures);

class SessionOutputs {
 public:
  /// Starts the server (when `server.enabled`) and the recorder (when `record_path` is not
  /// empty). `device_names` per tool; `lossless`: the session is not real-time, so the
  /// recorder may slow the fusion thread down rather than drop. Errors name the setting
  /// ("output.record: ...", "server: ...").
  [[nodiscard]] static Result<std::unique_ptr<SessionOutputs>> start(const ServerConfig& server,
                                                                     std::vector<std::string> device_names,
                                                                     double utc_offset_s,
                                                                     const std::string& record_path,
                                                                     const io::RecordingInfo& info, bool lossless);
  ~SessionOutputs();

  /// From the fusion thread: a sample the engine is about to consume.
  void on_sample(const Sample& sample);
  /// From the fusion thread: a served pose set.
  void on_poses(std::span<const ToolPose> poses);
  /// Ends the recording (flushed and closed) and the server. Fails ("output.record: ...") when
  /// the recording could not be written completely. Idempotent.
  [[nodiscard]] Result<void> stop();

  [[nodiscard]] OutputFigures figures() const;
  [[nodiscard]] std::uint16_t port() const;  ///< 0 without a server

 private:
  struct Entry {
    enum class Kind : std::uint8_t { Sample, Pose, LastPose } kind = Kind::Sample;
    Sample sample;
    ToolPose pose;
  };
  SessionOutputs() = default;
  void write_loop();
  void push(const Entry& entry);

  std::unique_ptr<igtl::Server> server_;
  std::optional<io::RecordingWriter> recorder_;
  std::string record_path_;
  bool lossless_ = false;
  std::unique_ptr<BoundedQueue<Entry>> queue_;
  std::thread writer_;
  std::atomic<std::size_t> recorded_frames_{0}, record_unwritten_{0};
  std::atomic<bool> write_failed_{false};
  std::string write_error_;  ///< set by the writer thread before it ends
  bool stopped_ = false;
};

}  // namespace hybridtrack::session
