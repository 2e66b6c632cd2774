#include <fcntl.h>
#include <fmt/format.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <thread>

#include "fd_io.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "line_channel.hpp"

namespace hybridtrack::devices {
namespace {

speed_t speed_of(int baud) {
  switch (baud) {
    case 50:
      return B50;
    case 75:
      return B75;
    case 110:
      return B110;
    case 134:
      return B134;
    case 150:
      return B150;
    case 200:
      return B200;
    case 300:
      return B300;
    case 600:
      return B600;
    case 1200:
      return B1200;
    case 1800:
      return B1800;
    case 2400:
      return B2400;
    case 4800:
      return B4800;
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 576000:
      return B576000;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 1152000:
      return B1152000;
    case 1500000:
      return B1500000;
    case 2000000:
      return B2000000;
    case 2500000:
      return B2500000;
    case 3000000:
      return B3000000;
    case 3500000:
      return B3500000;
    case 4000000:
      return B4000000;
    default:
      return B0;
  }
}

/// Raw 8N1, no flow control, reads return as soon as one byte is there (VMIN 1, so that a
/// non-blocking read without data gives EAGAIN rather than 0, which would look like EOF).
Result<void> configure(int fd, int baud, const std::string& name) {
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot read terminal settings: {}", name, detail::errno_text(errno)));
  }
  ::cfmakeraw(&tio);
  tio.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS);
  tio.c_cflag |= static_cast<tcflag_t>(CS8 | CLOCAL | CREAD);
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  const speed_t speed = speed_of(baud);
  if (::cfsetispeed(&tio, speed) != 0 || ::cfsetospeed(&tio, speed) != 0 || ::tcsetattr(fd, TCSANOW, &tio) != 0) {
    return fail(ErrorCode::Io,
                fmt::format("{}: cannot set raw mode at {} baud: {}", name, baud, detail::errno_text(errno)));
  }
  return {};
}

}  // namespace

Result<std::unique_ptr<SerialTransport>> SerialTransport::open(const std::string& path, int baud) {
  if (!is_supported_baud(baud)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: unsupported baud rate {}", path, baud));
  }
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return fail(ErrorCode::Io, fmt::format("{}: cannot open: {}", path, detail::errno_text(errno)));
  if (::isatty(fd) == 0) {
    ::close(fd);
    return fail(ErrorCode::Io, fmt::format("{}: cannot open: not a terminal", path));
  }
  if (auto ok = configure(fd, baud, path); !ok) {
    ::close(fd);
    return std::unexpected(ok.error());
  }
  // A pty has no modem lines: the kernel rejects TIOCMGET on it.
  int bits = 0;
  const bool pty = ::ioctl(fd, TIOCMGET, &bits) != 0;
  std::shared_ptr<detail::LineChannel> outgoing;
  std::shared_ptr<detail::LineChannel> incoming;
  if (pty) {
    if (auto channels = detail::find_pty(path)) {
      outgoing = channels->to_device;
      incoming = channels->to_host;
    }
  }
  return std::unique_ptr<SerialTransport>(new SerialTransport(path, fd, pty, std::move(outgoing), std::move(incoming)));
}

SerialTransport::SerialTransport(std::string name, int fd, bool pty, std::shared_ptr<detail::LineChannel> outgoing,
                                 std::shared_ptr<detail::LineChannel> incoming)
    : Transport(std::move(name)), fd_(fd), pty_(pty), outgoing_(std::move(outgoing)), incoming_(std::move(incoming)) {}

SerialTransport::~SerialTransport() {
  close();
}

std::vector<LineEvent> SerialTransport::take_line_events() {
  if (incoming_ == nullptr) return {};
  return incoming_->take_all();
}

void SerialTransport::report(LineEvent event) {
  if (outgoing_ != nullptr) outgoing_->push(event);
}

Result<void> SerialTransport::do_write(std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout) {
  return detail::write_all(fd_, bytes, stall_timeout, false, name());
}

Result<std::size_t> SerialTransport::do_read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) {
  return detail::read_some(fd_, buffer, timeout, name());
}

Result<void> SerialTransport::do_set_baud(int baud) {
  termios tio{};
  const speed_t speed = speed_of(baud);
  if (::tcgetattr(fd_, &tio) != 0 || ::cfsetispeed(&tio, speed) != 0 || ::cfsetospeed(&tio, speed) != 0 ||
      ::tcsetattr(fd_, TCSANOW, &tio) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot set {} baud: {}", name(), baud, detail::errno_text(errno)));
  }
  if (pty_) report({LineEvent::Kind::Baud, baud});
  return {};
}

Result<void> SerialTransport::set_modem_bit(int bit, bool high, const char* line) {
  if (::ioctl(fd_, high ? TIOCMBIS : TIOCMBIC, &bit) != 0) {
    return fail(ErrorCode::Io,
                fmt::format("{}: cannot {} {}: {}", name(), high ? "raise" : "lower", line, detail::errno_text(errno)));
  }
  return {};
}

Result<void> SerialTransport::do_set_rts(bool high) {
  if (pty_) {
    report({LineEvent::Kind::Rts, high ? 1 : 0});
    return {};
  }
  return set_modem_bit(TIOCM_RTS, high, "RTS");
}

Result<void> SerialTransport::do_set_dtr(bool high) {
  if (pty_) {
    report({LineEvent::Kind::Dtr, high ? 1 : 0});
    return {};
  }
  return set_modem_bit(TIOCM_DTR, high, "DTR");
}

Result<void> SerialTransport::do_send_break(std::chrono::milliseconds duration) {
  if (pty_) {
    report({LineEvent::Kind::Break, static_cast<int>(duration.count())});
    return {};
  }
  if (::ioctl(fd_, TIOCSBRK) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot send a break: {}", name(), detail::errno_text(errno)));
  }
  std::this_thread::sleep_for(duration);
  if (::ioctl(fd_, TIOCCBRK) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: cannot end the break: {}", name(), detail::errno_text(errno)));
  }
  return {};
}

void SerialTransport::do_close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

}  // namespace hybridtrack::devices
