#include "fd_io.hpp"

#include <fmt/format.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <system_error>

namespace hybridtrack::devices::detail {

std::string errno_text(int err) {
  return std::system_category().message(err);
}

int poll_ms_until(std::chrono::steady_clock::time_point deadline) {
  const auto left = deadline - std::chrono::steady_clock::now();
  if (left <= std::chrono::steady_clock::duration::zero()) return 0;
  // Round up so that a wait never ends before the deadline.
  const auto ms = std::chrono::ceil<std::chrono::milliseconds>(left).count();
  return static_cast<int>(std::min<std::chrono::milliseconds::rep>(ms, INT_MAX));
}

namespace {

bool peer_gone(int err) {
  return err == EIO || err == EPIPE || err == ECONNRESET || err == ENOTCONN || err == ESHUTDOWN;
}

}  // namespace

Result<std::size_t> read_some(int fd, std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout,
                              const std::string& name) {
  if (buffer.empty()) return 0;
  const auto deadline = std::chrono::steady_clock::now() + std::max(timeout, std::chrono::milliseconds{0});
  for (;;) {
    const ssize_t n = ::read(fd, buffer.data(), buffer.size());
    if (n > 0) return static_cast<std::size_t>(n);
    if (n == 0) return fail(ErrorCode::Io, fmt::format("{}: cannot read: the other end closed the connection", name));
    const int err = errno;
    if (err == EINTR) continue;
    if (peer_gone(err)) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot read: the other end is gone ({})", name, errno_text(err)));
    }
    if (err != EAGAIN && err != EWOULDBLOCK) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot read: {}", name, errno_text(err)));
    }
    const int wait_ms = poll_ms_until(deadline);
    if (wait_ms == 0) return 0;
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, wait_ms);
    if (r < 0) {
      if (errno == EINTR) continue;
      return fail(ErrorCode::Io, fmt::format("{}: cannot wait for input: {}", name, errno_text(errno)));
    }
    if (r == 0) return 0;
    if ((p.revents & POLLNVAL) != 0)
      return fail(ErrorCode::Io, fmt::format("{}: cannot read: descriptor closed", name));
    // POLLIN, POLLHUP or POLLERR: the next read() says which.
  }
}

Result<void> write_all(int fd, std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout,
                       bool socket, const std::string& name) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const std::uint8_t* p = bytes.data() + done;
    const std::size_t left = bytes.size() - done;
    const ssize_t n = socket ? ::send(fd, p, left, MSG_NOSIGNAL) : ::write(fd, p, left);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    const int err = n < 0 ? errno : EAGAIN;
    if (err == EINTR) continue;
    if (peer_gone(err)) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot write: the other end is gone ({}; {} of {} bytes written)",
                                             name, errno_text(err), done, bytes.size()));
    }
    if (err != EAGAIN && err != EWOULDBLOCK) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot write: {} ({} of {} bytes written)", name, errno_text(err),
                                             done, bytes.size()));
    }
    const auto deadline = std::chrono::steady_clock::now() + std::max(stall_timeout, std::chrono::milliseconds{0});
    for (;;) {
      pollfd pfd{fd, POLLOUT, 0};
      const int r = ::poll(&pfd, 1, poll_ms_until(deadline));
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) return fail(ErrorCode::Io, fmt::format("{}: cannot wait to write: {}", name, errno_text(errno)));
      if (r == 0) {
        return fail(ErrorCode::Io, fmt::format("{}: cannot write: no room for {} ms ({} of {} bytes written)", name,
                                               stall_timeout.count(), done, bytes.size()));
      }
      if ((pfd.revents & POLLOUT) == 0 && (pfd.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) {
        return fail(ErrorCode::Io, fmt::format("{}: cannot write: the other end is gone ({} of {} bytes written)", name,
                                               done, bytes.size()));
      }
      break;
    }
  }
  return {};
}

}  // namespace hybridtrack::devices::detail
