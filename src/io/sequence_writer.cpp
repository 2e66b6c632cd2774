#include "hybridtrack/io/sequence_writer.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/types.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cerrno>
#include <iterator>
#include <system_error>

#include "hybridtrack/io/plus_sequence.hpp"
#include "sequence_text.hpp"

namespace hybridtrack::io {
namespace {

constexpr std::string_view kTrailer = "ElementDataFile = LOCAL\n";
constexpr std::string_view kDimSizeStart = "DimSize = 0 0 ";
/// Characters of N in the DimSize line, right-padded with spaces: room for 10 digits, more
/// than `kMaxSequenceFrameIndex + 1` needs.
constexpr std::size_t kCountWidth = 10;
/// Initial capacity of the frame text buffer (grows to the largest flush, then stays).
constexpr std::size_t kInitialBuffer = std::size_t{64} * 1024;

std::string describe(int err) {
  return std::error_code(err, std::generic_category()).message();
}

/// Writes all of `text` at `offset`, retrying short writes and EINTR; 0 or the errno.
int pwrite_all(int fd, std::string_view text, long long offset) {
  while (!text.empty()) {
    const ssize_t n = ::pwrite(fd, text.data(), text.size(), static_cast<off_t>(offset));
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (n == 0) return EIO;
    text.remove_prefix(static_cast<std::size_t>(n));
    offset += n;
  }
  return 0;
}

/// Why `key` cannot be an extra header key, or an empty view when it can.
std::string_view bad_key_reason(std::string_view key) {
  if (key.empty()) return "is empty";
  if (detail::trim(key) != key) return "has blanks at its ends";
  if (key.find_first_of("=\r\n") != std::string_view::npos) return "contains '=' or a line break";
  if (key.starts_with(detail::kFramePrefix)) return "starts with 'Seq_Frame' (reserved for frame fields)";
  if (detail::is_reserved_header_key(key)) return "is a key the writer sets itself";
  return {};
}

}  // namespace

Result<SequenceWriter> SequenceWriter::create(const std::filesystem::path& path,
                                              std::span<const std::pair<std::string, std::string>> extra_header) {
  for (std::size_t i = 0; i < extra_header.size(); ++i) {
    const std::string& key = extra_header[i].first;
    if (const auto reason = bad_key_reason(key); !reason.empty()) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("{}: extra header key '{}' {}", path.string(), detail::quote(key), reason));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (extra_header[j].first == key) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("{}: extra header key '{}' given twice", path.string(), detail::quote(key)));
      }
    }
  }

  std::string header;
  detail::append_standard_header(header, {});
  for (const auto& [key, value] : extra_header) detail::append_line(header, key, value);
  header += kDimSizeStart;
  const auto dimsize_at = static_cast<long long>(header.size());
  fmt::format_to(std::back_inserter(header), "{:<{}}\n", 0, kCountWidth);
  const auto data_end = static_cast<long long>(header.size());
  header += kTrailer;

  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail(ErrorCode::Io, fmt::format("{}: cannot create: {}", path.string(), describe(errno)));
  SequenceWriter writer;
  writer.path_ = path;
  writer.fd_ = fd;
  writer.dimsize_at_ = dimsize_at;
  writer.data_end_ = data_end;
  if (const int err = pwrite_all(fd, header, 0); err != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot write the header: {}", path.string(), describe(err)));
  }
  if (::fsync(fd) != 0) return fail(ErrorCode::Io, fmt::format("{}: cannot fsync: {}", path.string(), describe(errno)));
  writer.pending_.reserve(kInitialBuffer);
  writer.open_text_.reserve(kInitialBuffer / 16);
  return writer;
}

SequenceWriter::SequenceWriter(SequenceWriter&& other) noexcept
    : path_(std::move(other.path_)),
      fd_(std::exchange(other.fd_, -1)),
      pending_(std::move(other.pending_)),
      open_text_(std::move(other.open_text_)),
      frame_prefix_(std::move(other.frame_prefix_)),
      pending_end_(std::exchange(other.pending_end_, 0)),
      frames_(std::exchange(other.frames_, 0)),
      flushed_frames_(std::exchange(other.flushed_frames_, 0)),
      dimsize_frames_(std::exchange(other.dimsize_frames_, 0)),
      dropped_frames_(std::exchange(other.dropped_frames_, 0)),
      backlog_dropped_(std::exchange(other.backlog_dropped_, 0)),
      backlog_reported_(std::exchange(other.backlog_reported_, 0)),
      backlog_limit_(other.backlog_limit_),
      writes_failing_(std::exchange(other.writes_failing_, false)),
      data_end_(std::exchange(other.data_end_, 0)),
      dimsize_at_(std::exchange(other.dimsize_at_, 0)),
      open_frame_(std::exchange(other.open_frame_, false)) {
  other.pending_.clear();
}

SequenceWriter& SequenceWriter::operator=(SequenceWriter&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) (void)close();
    path_ = std::move(other.path_);
    fd_ = std::exchange(other.fd_, -1);
    pending_ = std::move(other.pending_);
    other.pending_.clear();
    open_text_ = std::move(other.open_text_);
    frame_prefix_ = std::move(other.frame_prefix_);
    pending_end_ = std::exchange(other.pending_end_, 0);
    frames_ = std::exchange(other.frames_, 0);
    flushed_frames_ = std::exchange(other.flushed_frames_, 0);
    dimsize_frames_ = std::exchange(other.dimsize_frames_, 0);
    dropped_frames_ = std::exchange(other.dropped_frames_, 0);
    backlog_dropped_ = std::exchange(other.backlog_dropped_, 0);
    backlog_reported_ = std::exchange(other.backlog_reported_, 0);
    backlog_limit_ = other.backlog_limit_;
    writes_failing_ = std::exchange(other.writes_failing_, false);
    data_end_ = std::exchange(other.data_end_, 0);
    dimsize_at_ = std::exchange(other.dimsize_at_, 0);
    open_frame_ = std::exchange(other.open_frame_, false);
  }
  return *this;
}

SequenceWriter::~SequenceWriter() {
  if (fd_ >= 0) (void)close();
}

void SequenceWriter::begin_frame() {
  if (open_frame_) end_frame();
  frame_prefix_.clear();
  fmt::format_to(std::back_inserter(frame_prefix_), "{}{:04d}_", detail::kFramePrefix, frames_);
  open_frame_ = true;
}

void SequenceWriter::start_line(std::string_view name) {
  if (!open_frame_) begin_frame();
  pending_ += frame_prefix_;
  if (name.empty()) {
    pending_ += '_';  // an empty field name would make the file unreadable
  } else {
    detail::append_sanitized(pending_, name, true);
  }
  pending_ += " = ";
}

void SequenceWriter::add_field(std::string_view name, std::string_view value) {
  start_line(name);
  detail::append_sanitized(pending_, value, false);
  pending_ += '\n';
}

void SequenceWriter::add_number(std::string_view name, double value) {
  start_line(name);
  fmt::format_to(std::back_inserter(pending_), "{}\n", value);
}

void SequenceWriter::add_matrix(std::string_view name, const Pose& T) {
  start_line(name);
  const Eigen::Matrix4d M = T.matrix();
  for (Eigen::Index r = 0; r < 4; ++r) {
    for (Eigen::Index c = 0; c < 4; ++c) {
      if (r + c > 0) pending_ += ' ';
      fmt::format_to(std::back_inserter(pending_), "{}", M(r, c));
    }
  }
  pending_ += '\n';
}

void SequenceWriter::end_frame() {
  if (!open_frame_) return;
  open_frame_ = false;
  if (pending_.size() == pending_end_) return;  // no fields: nothing a file could hold
  if (frames_ > kMaxSequenceFrameIndex) {
    pending_.resize(pending_end_);  // its index would make the file unreadable
    ++dropped_frames_;
    return;
  }
  if (writes_failing_ && pending_end_ > backlog_limit_) {
    pending_.resize(pending_end_);  // writes keep failing: memory stays bounded
    ++backlog_dropped_;
    return;
  }
  pending_end_ = pending_.size();
  ++frames_;
}

Result<void> SequenceWriter::flush() {
  if (fd_ < 0) return fail(ErrorCode::Io, fmt::format("{}: the writer is closed", path_.string()));
  if (pending_end_ > 0) {
    // Frames and trailer must be contiguous: the open frame's text moves aside meanwhile
    // (into reused capacity).
    open_text_.assign(pending_, pending_end_);
    pending_.resize(pending_end_);
    pending_ += kTrailer;
    // Two writes, so that a process killed during the flush leaves a loadable file (Linux
    // stops a write to a regular file part-way when the process gets SIGKILL): first all but
    // the first kTrailer.size() bytes, behind the old trailer, where readers do not look;
    // then those bytes over the old trailer. Only a kill between two pages of the second,
    // tiny write could leave a mix.
    const std::string_view text(pending_);
    int err = pwrite_all(fd_, text.substr(kTrailer.size()), data_end_ + static_cast<long long>(kTrailer.size()));
    if (err == 0) err = pwrite_all(fd_, text.substr(0, kTrailer.size()), data_end_);
    pending_.resize(pending_end_);
    writes_failing_ = err != 0;
    if (err != 0) {
      pending_ += open_text_;
      return fail(ErrorCode::Io, fmt::format("{}: cannot write frames {}..{}: {}", path_.string(), flushed_frames_,
                                             frames_ - 1, describe(err)));
    }
    data_end_ += static_cast<long long>(pending_end_);
    flushed_frames_ = frames_;
    pending_.clear();
    pending_ += open_text_;
    pending_end_ = 0;
  }
  if (dimsize_frames_ != flushed_frames_) {
    std::array<char, kCountWidth + 1> digits{};
    const auto n = fmt::format_to_n(digits.data(), kCountWidth, "{:<{}}", flushed_frames_, kCountWidth).size;
    const int err = pwrite_all(fd_, std::string_view(digits.data(), std::min(n, kCountWidth)), dimsize_at_);
    if (err != 0) {
      return fail(ErrorCode::Io, fmt::format("{}: frames written, but cannot update DimSize to {}: {}", path_.string(),
                                             flushed_frames_, describe(err)));
    }
    dimsize_frames_ = flushed_frames_;
  }
  if (backlog_dropped_ > backlog_reported_) {
    const std::size_t n = backlog_dropped_ - backlog_reported_;
    backlog_reported_ = backlog_dropped_;
    return fail(ErrorCode::Io, fmt::format("{}: {} frames were not kept while writes failed (more than {} bytes "
                                           "waited unwritten)",
                                           path_.string(), n, backlog_limit_));
  }
  if (dropped_frames_ > 0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: {} frames not written: a sequence file holds frame indices up to {}", path_.string(),
                            dropped_frames_, kMaxSequenceFrameIndex));
  }
  return {};
}

Result<void> SequenceWriter::close() {
  if (fd_ < 0) return {};
  end_frame();
  auto flushed = flush();
  const int sync_err = ::fsync(fd_) == 0 ? 0 : errno;
  const int close_err = ::close(fd_) == 0 ? 0 : errno;
  fd_ = -1;
  if (!flushed) return flushed;
  if (sync_err != 0)
    return fail(ErrorCode::Io, fmt::format("{}: cannot fsync: {}", path_.string(), describe(sync_err)));
  if (close_err != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot close: {}", path_.string(), describe(close_err)));
  }
  return {};
}

}  // namespace hybridtrack::io
