#include <fmt/format.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>

#include "fd_io.hpp"
#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::devices {
namespace {

/// Connects one resolved address within `deadline`; the socket, or -1 with `err` set.
int connect_one(const addrinfo& ai, std::chrono::steady_clock::time_point deadline, int& err) {
  const int fd = ::socket(ai.ai_family, ai.ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, ai.ai_protocol);
  if (fd < 0) {
    err = errno;
    return -1;
  }
  if (::connect(fd, ai.ai_addr, ai.ai_addrlen) != 0) {
    if (errno != EINPROGRESS) {
      err = errno;
      ::close(fd);
      return -1;
    }
    for (;;) {
      pollfd p{fd, POLLOUT, 0};
      const int r = ::poll(&p, 1, detail::poll_ms_until(deadline));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        err = r == 0 ? ETIMEDOUT : errno;
        ::close(fd);
        return -1;
      }
      break;
    }
    int so_error = 0;
    socklen_t len = sizeof(so_error);
    if (::getsockopt(fd, SOL_SOCKET, SO_ERROR, &so_error, &len) != 0) so_error = errno;
    if (so_error != 0) {
      err = so_error;
      ::close(fd);
      return -1;
    }
  }
  return fd;
}

}  // namespace

Result<std::unique_ptr<TcpTransport>> TcpTransport::connect(const std::string& host, std::uint16_t port,
                                                            std::chrono::milliseconds timeout) {
  const std::string name = fmt::format("{}:{}", host, port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &found); rc != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot resolve host: {}", name, ::gai_strerror(rc)));
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int err = EADDRNOTAVAIL;
  int fd = -1;
  for (const addrinfo* ai = found; ai != nullptr && fd < 0; ai = ai->ai_next) fd = connect_one(*ai, deadline, err);
  ::freeaddrinfo(found);
  if (fd < 0) return fail(ErrorCode::Io, fmt::format("{}: cannot connect: {}", name, detail::errno_text(err)));
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  return std::unique_ptr<TcpTransport>(new TcpTransport(name, fd));
}

TcpTransport::TcpTransport(std::string name, int fd) : Transport(std::move(name)), fd_(fd) {}

TcpTransport::~TcpTransport() {
  close();
}

Result<void> TcpTransport::do_write(std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout) {
  return detail::write_all(fd_, bytes, stall_timeout, true, name());
}

Result<std::size_t> TcpTransport::do_read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) {
  return detail::read_some(fd_, buffer, timeout, name());
}

void TcpTransport::do_close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

}  // namespace hybridtrack::devices
