#include "hybridtrack/devices/transport/transport.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>

#include "fd_io.hpp"

namespace hybridtrack::devices {
namespace {

constexpr std::array kSupportedBauds{50,      75,      110,     134,     150,     200,    300,     600,
                                     1200,    1800,    2400,    4800,    9600,    19200,  38400,   57600,
                                     115200,  230400,  460800,  500000,  576000,  921600, 1000000, 1152000,
                                     1500000, 2000000, 2500000, 3000000, 3500000, 4000000};

constexpr std::size_t kDrainLimit = std::size_t{1} << 20;

}  // namespace

bool is_supported_baud(int baud) noexcept {
  return std::find(kSupportedBauds.begin(), kSupportedBauds.end(), baud) != kSupportedBauds.end();
}

Transport::Transport(std::string name) : name_(std::move(name)) {}

Transport::~Transport() = default;

Result<void> Transport::check_open() const {
  if (!open_) return fail(ErrorCode::Io, fmt::format("{}: transport is closed", name_));
  return {};
}

Result<void> Transport::write(std::span<const std::uint8_t> bytes) {
  if (auto ok = check_open(); !ok) return ok;
  if (bytes.empty()) return {};
  return do_write(bytes, write_timeout_);
}

Result<std::size_t> Transport::read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) {
  if (auto ok = check_open(); !ok) return std::unexpected(ok.error());
  if (buffer.empty()) return 0;
  return do_read(buffer, std::max(timeout, std::chrono::milliseconds{0}));
}

Result<void> Transport::read_exactly(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + std::max(timeout, std::chrono::milliseconds{0});
  std::size_t got = 0;
  while (got < buffer.size()) {
    const auto left = std::chrono::milliseconds{detail::poll_ms_until(deadline)};
    auto n = read(buffer.subspan(got), left);
    if (!n) return std::unexpected(n.error());
    got += *n;
    if (*n == 0 && left.count() == 0) break;
  }
  if (got < buffer.size()) {
    return fail(ErrorCode::Io, fmt::format("{}: timed out after {} ms with {} of {} bytes", name_, timeout.count(), got,
                                           buffer.size()));
  }
  return {};
}

Result<std::size_t> Transport::drain_input() {
  std::array<std::uint8_t, 256> scratch{};
  std::size_t dropped = 0;
  while (dropped < kDrainLimit) {
    auto n = read(scratch, std::chrono::milliseconds{0});
    if (!n) return std::unexpected(n.error());
    if (*n == 0) break;
    dropped += *n;
  }
  return dropped;
}

Result<void> Transport::set_baud(int baud) {
  if (auto ok = check_open(); !ok) return ok;
  if (!is_supported_baud(baud)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: unsupported baud rate {}", name_, baud));
  }
  return do_set_baud(baud);
}

Result<void> Transport::set_rts(bool high) {
  if (auto ok = check_open(); !ok) return ok;
  return do_set_rts(high);
}

Result<void> Transport::set_dtr(bool high) {
  if (auto ok = check_open(); !ok) return ok;
  return do_set_dtr(high);
}

Result<void> Transport::send_break(std::chrono::milliseconds duration) {
  if (auto ok = check_open(); !ok) return ok;
  if (duration.count() <= 0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: break duration must be positive: {} ms", name_, duration.count()));
  }
  return do_send_break(duration);
}

void Transport::close() noexcept {
  if (!open_) return;
  do_close();
  open_ = false;
}

Result<void> Transport::do_set_baud(int /*baud*/) {
  return {};
}

Result<void> Transport::do_set_rts(bool /*high*/) {
  return {};
}

Result<void> Transport::do_set_dtr(bool /*high*/) {
  return {};
}

Result<void> Transport::do_send_break(std::chrono::milliseconds /*duration*/) {
  return {};
}

TransportFactory serial_port(std::string path, int baud) {
  return [path = std::move(path), baud]() -> Result<std::unique_ptr<Transport>> {
    auto port = SerialTransport::open(path, baud);
    if (!port) return std::unexpected(port.error());
    return std::unique_ptr<Transport>(std::move(*port));
  };
}

TransportFactory tcp_endpoint(std::string host, std::uint16_t port, std::chrono::milliseconds timeout) {
  return [host = std::move(host), port, timeout]() -> Result<std::unique_ptr<Transport>> {
    auto link = TcpTransport::connect(host, port, timeout);
    if (!link) return std::unexpected(link.error());
    return std::unique_ptr<Transport>(std::move(*link));
  };
}

}  // namespace hybridtrack::devices
