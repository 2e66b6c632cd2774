#include "hybridtrack/session/pose_csv_writer.hpp"

#include <fmt/format.h>

#include <chrono>

#include "hybridtrack/core/tracking_status.hpp"

namespace hybridtrack::session {

Result<std::unique_ptr<PoseCsvWriter>> PoseCsvWriter::open(const std::string& path,
                                                           std::vector<std::string> tool_names, bool lossless) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (file == nullptr) return fail(ErrorCode::Io, fmt::format("cannot open {} for writing", path));
  fmt::print(file, "t,tool,source,status,x,y,z,qw,qx,qy,qz,error_bound_mm,age_s,flags,true_error_mm\n");
  return std::unique_ptr<PoseCsvWriter>(new PoseCsvWriter(path, file, std::move(tool_names), lossless));
}

PoseCsvWriter::PoseCsvWriter(std::string path, std::FILE* file, std::vector<std::string> tool_names, bool lossless)
    : path_(std::move(path)), file_(file), tool_names_(std::move(tool_names)), queue_(1 << 16), lossless_(lossless) {
  writer_ = std::thread([this] { write_loop(); });
}

PoseCsvWriter::~PoseCsvWriter() { (void)close(); }

void PoseCsvWriter::push(const JudgedPose& pose) {
  if (lossless_) {
    (void)queue_.push_wait(pose);
  } else {
    (void)queue_.push(pose);
  }
}

void PoseCsvWriter::write_loop() {
  JudgedPose j;
  for (;;) {
    if (!queue_.pop(j, std::chrono::milliseconds(100))) {
      if (queue_.closed()) break;
      continue;
    }
    const Eigen::Vector3d& x = j.pose.T_ref_tool.translation();
    const Eigen::Quaterniond q = j.pose.T_ref_tool.rotation();
    const std::string& name = j.pose.tool < tool_names_.size() ? tool_names_[j.pose.tool] : std::string();
    fmt::print(file_, "{:.6f},{},{},{},{:.4f},{:.4f},{:.4f},{:.7f},{:.7f},{:.7f},{:.7f},{:.4f},{:.4f},{},{:.4f}\n",
               j.pose.t_s, name, to_string(j.pose.source), to_string(j.pose.status), x.x(), x.y(), x.z(), q.w(),
               q.x(), q.y(), q.z(), j.pose.error_bound_mm, j.pose.age_s, j.pose.flags, j.error_mm);
  }
}

Result<void> PoseCsvWriter::close() {
  if (!closed_) {
    closed_ = true;
    queue_.close();
    if (writer_.joinable()) writer_.join();
    failed_ = std::ferror(file_) != 0;
    if (std::fclose(file_) != 0) failed_ = true;
    file_ = nullptr;
  }
  if (failed_) return fail(ErrorCode::Io, fmt::format("writing {} failed", path_));
  if (queue_.dropped() > 0) {
    return fail(ErrorCode::Io, fmt::format("{}: {} rows were dropped (the writer fell behind)", path_, queue_.dropped()));
  }
  return {};
}

}  // namespace hybridtrack::session
