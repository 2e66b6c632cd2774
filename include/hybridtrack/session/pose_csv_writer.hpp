#pragma once
/// `--poses-csv`: every served pose as one CSV row,
/// `t,tool,source,status,x,y,z,qw,qx,qy,qz,error_bound_mm,age_s,flags,true_error_mm`
/// (docs/file-formats.md), written by a thread of its own: in real time the fusion thread
/// never waits for the disk (a bounded queue between them; what it cannot take is dropped
/// and reported), faster than real time it waits rather than drop.

#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "hybridtrack/core/bounded_queue.hpp"
#include "hybridtrack/core/error.hpp"
#include "hybridtrack/session/pose_tally.hpp"

namespace hybridtrack::session {

class PoseCsvWriter {
 public:
  /// Opens `path` (the header is written at once) for tools named `tool_names`; `lossless`:
  /// the session is not real-time. Fails naming the path.
  [[nodiscard]] static Result<std::unique_ptr<PoseCsvWriter>> open(const std::string& path,
                                                                   std::vector<std::string> tool_names, bool lossless);
  ~PoseCsvWriter();
  PoseCsvWriter(const PoseCsvWriter&) = delete;
  PoseCsvWriter& operator=(const PoseCsvWriter&) = delete;

  /// From the fusion thread: never blocks unless lossless.
  void push(const JudgedPose& pose);
  /// Writes what is queued and closes the file; fails naming the path when a write failed or
  /// rows were dropped. Idempotent.
  [[nodiscard]] Result<void> close();

 private:
  PoseCsvWriter(std::string path, std::FILE* file, std::vector<std::string> tool_names, bool lossless);
  void write_loop();

  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<std::string> tool_names_;
  BoundedQueue<JudgedPose> queue_;
  std::thread writer_;
  bool lossless_ = false;
  bool closed_ = false;
  bool failed_ = false;
};

}  // namespace hybridtrack::session
