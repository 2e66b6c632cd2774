#pragma once
/// poll()-based reads and writes on non-blocking descriptors, shared by the transports.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::devices::detail {

/// Text of an errno value ("No such file or directory").
[[nodiscard]] std::string errno_text(int err);

/// Reads what arrives on `fd` within `timeout` (0 on timeout). `Io` naming `name` when the
/// other end is gone (EOF, EIO, reset) or the read fails.
[[nodiscard]] Result<std::size_t> read_some(int fd, std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout,
                                            const std::string& name);

/// Writes all of `bytes` to `fd` (send with MSG_NOSIGNAL when `socket`), waiting with poll
/// when the descriptor is full. `Io` when no byte is accepted for `stall_timeout` or the
/// other end is gone.
[[nodiscard]] Result<void> write_all(int fd, std::span<const std::uint8_t> bytes,
                                     std::chrono::milliseconds stall_timeout, bool socket, const std::string& name);

/// Milliseconds left until `deadline`, clamped to [0, INT_MAX] for poll().
[[nodiscard]] int poll_ms_until(std::chrono::steady_clock::time_point deadline);

}  // namespace hybridtrack::devices::detail
