#include <fcntl.h>
#include <fmt/format.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <array>
#include <cerrno>

#include "fd_io.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "line_channel.hpp"

namespace hybridtrack::devices {
namespace {

/// Raw, non-blocking, close-on-exec; VMIN 1 so that "no data" is EAGAIN, not EOF.
Result<void> make_raw(int fd, const char* side) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    return fail(ErrorCode::Io,
                fmt::format("pty {}: cannot read terminal settings: {}", side, detail::errno_text(errno)));
  }
  ::cfmakeraw(&tio);
  tio.c_cflag |= static_cast<tcflag_t>(CLOCAL | CREAD);
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) {
    return fail(ErrorCode::Io, fmt::format("pty {}: cannot set raw mode: {}", side, detail::errno_text(errno)));
  }
  const int flags = ::fcntl(fd, F_GETFL);
  if (flags < 0 || ::fcntl(fd, F_SETFL, flags | O_NONBLOCK) != 0 || ::fcntl(fd, F_SETFD, FD_CLOEXEC) != 0) {
    return fail(ErrorCode::Io, fmt::format("pty {}: cannot make non-blocking: {}", side, detail::errno_text(errno)));
  }
  return {};
}

}  // namespace

Result<PtyPair> PtyPair::open() {
  int master = -1;
  int slave = -1;
  std::array<char, 256> path{};
  if (::openpty(&master, &slave, path.data(), nullptr, nullptr) != 0) {
    return fail(ErrorCode::Io, fmt::format("cannot open a pty pair: {}", detail::errno_text(errno)));
  }
  // Raw at once: with the default line discipline echo and CR translation corrupt the stream.
  auto raw = make_raw(slave, "slave");
  if (raw) raw = make_raw(master, "master");
  if (!raw) {
    ::close(master);
    ::close(slave);
    return std::unexpected(raw.error());
  }
  PtyPair pair;
  pair.slave_path_ = path.data();
  pair.channels_ = std::make_shared<detail::PtyChannels>();
  pair.host_.reset(
      new SerialTransport(pair.slave_path_, slave, true, pair.channels_->to_device, pair.channels_->to_host));
  pair.device_.reset(new SerialTransport(pair.slave_path_ + " (master)", master, true, pair.channels_->to_host,
                                         pair.channels_->to_device));
  detail::register_pty(pair.slave_path_, pair.channels_);
  return pair;
}

PtyPair::PtyPair(PtyPair&&) noexcept = default;

PtyPair& PtyPair::operator=(PtyPair&& other) noexcept {
  if (this != &other) {
    unregister();
    slave_path_ = std::move(other.slave_path_);
    host_ = std::move(other.host_);
    device_ = std::move(other.device_);
    channels_ = std::move(other.channels_);
  }
  return *this;
}

PtyPair::~PtyPair() {
  unregister();
}

void PtyPair::unregister() noexcept {
  if (channels_ != nullptr) detail::unregister_pty(slave_path_, channels_.get());
}

}  // namespace hybridtrack::devices
