#include <arpa/inet.h>
#include <fmt/format.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <utility>

#include "fd_io.hpp"
#include "hybridtrack/devices/transport/transport.hpp"

namespace hybridtrack::devices {
namespace {

/// "address:port" of a socket address ("127.0.0.1:40312", "[::1]:40312").
std::string address_text(const sockaddr_storage& addr) {
  std::array<char, INET6_ADDRSTRLEN> text{};
  if (addr.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
    ::inet_ntop(AF_INET6, &a->sin6_addr, text.data(), static_cast<socklen_t>(text.size()));
    return fmt::format("[{}]:{}", text.data(), ntohs(a->sin6_port));
  }
  const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
  ::inet_ntop(AF_INET, &a->sin_addr, text.data(), static_cast<socklen_t>(text.size()));
  return fmt::format("{}:{}", text.data(), ntohs(a->sin_port));
}

std::uint16_t port_of(const sockaddr_storage& addr) {
  if (addr.ss_family == AF_INET6) return ntohs(reinterpret_cast<const sockaddr_in6*>(&addr)->sin6_port);
  return ntohs(reinterpret_cast<const sockaddr_in*>(&addr)->sin_port);
}

}  // namespace

Result<TcpListener> TcpListener::listen(const std::string& host, std::uint16_t port) {
  const std::string requested = fmt::format("{}:{}", host, port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = ::getaddrinfo(host.empty() ? nullptr : host.c_str(), service.c_str(), &hints, &found); rc != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot resolve host: {}", requested, ::gai_strerror(rc)));
  }
  int err = EADDRNOTAVAIL;
  int fd = -1;
  for (const addrinfo* ai = found; ai != nullptr && fd < 0; ai = ai->ai_next) {
    fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      err = errno;
      continue;
    }
    const int one = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    if (::bind(fd, ai->ai_addr, ai->ai_addrlen) != 0 || ::listen(fd, 8) != 0) {
      err = errno;
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(found);
  if (fd < 0) return fail(ErrorCode::Io, fmt::format("{}: cannot listen: {}", requested, detail::errno_text(err)));
  sockaddr_storage bound{};
  socklen_t len = sizeof(bound);
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len) != 0) {
    err = errno;
    ::close(fd);
    return fail(ErrorCode::Io, fmt::format("{}: cannot read the bound port: {}", requested, detail::errno_text(err)));
  }
  const std::uint16_t actual = port_of(bound);
  return TcpListener(fmt::format("{}:{}", host, actual), fd, actual);
}

TcpListener::TcpListener(std::string name, int fd, std::uint16_t port) : name_(std::move(name)), fd_(fd), port_(port) {}

TcpListener::TcpListener(TcpListener&& other) noexcept
    : name_(std::move(other.name_)), fd_(std::exchange(other.fd_, -1)), port_(other.port_) {}

TcpListener& TcpListener::operator=(TcpListener&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    name_ = std::move(other.name_);
    fd_ = std::exchange(other.fd_, -1);
    port_ = other.port_;
  }
  return *this;
}

TcpListener::~TcpListener() {
  if (fd_ >= 0) ::close(fd_);
}

Result<std::unique_ptr<TcpTransport>> TcpListener::accept(std::chrono::milliseconds timeout) {
  if (fd_ < 0) return fail(ErrorCode::Io, fmt::format("{}: listener is closed", name_));
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    sockaddr_storage peer{};
    socklen_t len = sizeof(peer);
    const int fd = ::accept4(fd_, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd >= 0) {
      const int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      return std::unique_ptr<TcpTransport>(new TcpTransport(address_text(peer), fd));
    }
    const int err = errno;
    // A connection reset before it was accepted: wait for the next one.
    if (err == EINTR || err == ECONNABORTED) continue;
    if (err != EAGAIN && err != EWOULDBLOCK) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot accept: {}", name_, detail::errno_text(err)));
    }
    const int wait_ms = detail::poll_ms_until(deadline);
    if (wait_ms == 0) return std::unique_ptr<TcpTransport>{};
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, wait_ms);
    if (r < 0 && errno != EINTR) {
      return fail(ErrorCode::Io, fmt::format("{}: cannot wait for a client: {}", name_, detail::errno_text(errno)));
    }
    if (r == 0) return std::unique_ptr<TcpTransport>{};
  }
}

}  // namespace hybridtrack::devices
