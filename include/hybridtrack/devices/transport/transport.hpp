#pragma once
/// Byte transports between a tracker driver and a tracker: RS-232 serial ports, virtual
/// serial ports (pty pairs, for emulators in tests) and TCP (NDI Vega, port 8765).
///
/// Every transport is non-blocking underneath and waits with poll(); no call raises SIGPIPE.
/// A transport is used by one thread at a time (one object reading in one thread while a
/// different object writes in another is fine).
///
/// A pty has no modem lines and no break, and ignores the baud rate. The Flock of Birds is
/// reset by holding RTS high and an NDI tracker by a serial break, so on a pty these calls
/// are not sent to the kernel: they are delivered as `LineEvent`s to the other end of the
/// `PtyPair`, where an emulator picks them up with `take_line_events()`.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::devices {

namespace detail {
class LineChannel;
struct PtyChannels;
}  // namespace detail

/// True for the baud rates `set_baud` accepts: the standard termios rates from 50 to
/// 4000000 (..., 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, ...).
/// Non-standard rates (NDI's 14400 and 1228739) are not supported.
[[nodiscard]] bool is_supported_baud(int baud) noexcept;

/// A modem-line, break or baud-rate change made on one end of a pty pair, as seen by the
/// other end.
struct LineEvent {
  enum class Kind : std::uint8_t {
    Rts,    ///< `value`: 1 = RTS raised, 0 = lowered
    Dtr,    ///< `value`: 1 = DTR raised, 0 = lowered
    Break,  ///< `value`: duration of the break (ms)
    Baud,   ///< `value`: the new baud rate (bit/s)
  };
  Kind kind = Kind::Rts;
  int value = 0;

  friend bool operator==(const LineEvent&, const LineEvent&) = default;
};

/// A bidirectional byte stream to a device. Public calls check that the transport is open
/// and validate arguments; subclasses implement the protected hooks.
class Transport {
 public:
  virtual ~Transport();
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  /// Writes all of `bytes`, or fails with `Io` (other end gone, or no progress for the
  /// write timeout). A failure may happen after part of the bytes went out.
  [[nodiscard]] Result<void> write(std::span<const std::uint8_t> bytes);

  /// Reads what arrives within `timeout` (at most `buffer.size()` bytes): the count, 0 when
  /// nothing came in time. `Io` when the other end is gone or the transport is closed.
  [[nodiscard]] Result<std::size_t> read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout);

  /// Fills all of `buffer` within `timeout` (total), or fails with `Io` saying how many
  /// bytes came.
  [[nodiscard]] Result<void> read_exactly(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout);

  /// Discards the input that has already arrived (stops after 1 MiB if it keeps coming).
  /// Returns the number of bytes discarded.
  [[nodiscard]] Result<std::size_t> drain_input();

  /// Sets the line speed (bit/s). `InvalidArgument` naming the rate unless
  /// `is_supported_baud(baud)`. A no-op on TCP; on a pty, reported to the peer.
  [[nodiscard]] Result<void> set_baud(int baud);

  /// Raises or lowers RTS. A no-op on TCP; on a pty, reported to the peer.
  [[nodiscard]] Result<void> set_rts(bool high);

  /// Raises or lowers DTR. A no-op on TCP; on a pty, reported to the peer.
  [[nodiscard]] Result<void> set_dtr(bool high);

  /// Holds the line in break for `duration` (> 0 ms; the call blocks that long on a real
  /// port). A no-op on TCP; on a pty, reported to the peer.
  [[nodiscard]] Result<void> send_break(std::chrono::milliseconds duration);

  /// Longest time `write` waits without any byte accepted before failing (default 5 s).
  void set_write_timeout(std::chrono::milliseconds timeout) noexcept { write_timeout_ = timeout; }

  /// Closes the transport; later calls fail with `Io`. Idempotent.
  void close() noexcept;

  /// False after `close()`.
  [[nodiscard]] bool is_open() const noexcept { return open_; }

  /// What the transport talks to: a device path ("/dev/ttyUSB0") or "host:port".
  [[nodiscard]] const std::string& name() const noexcept { return name_; }

 protected:
  explicit Transport(std::string name);

  /// Writes all bytes; `stall_timeout` as in `set_write_timeout`.
  virtual Result<void> do_write(std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout) = 0;
  /// Reads what arrives within `timeout` (buffer not empty).
  virtual Result<std::size_t> do_read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) = 0;
  /// Baud rate already validated. Default: accepted and ignored.
  virtual Result<void> do_set_baud(int baud);
  /// Default: accepted and ignored.
  virtual Result<void> do_set_rts(bool high);
  /// Default: accepted and ignored.
  virtual Result<void> do_set_dtr(bool high);
  /// Duration already validated (> 0). Default: accepted and ignored.
  virtual Result<void> do_send_break(std::chrono::milliseconds duration);
  /// Releases the underlying descriptor; called once by `close()`.
  virtual void do_close() noexcept = 0;

 private:
  [[nodiscard]] Result<void> check_open() const;

  std::string name_;
  bool open_ = true;
  std::chrono::milliseconds write_timeout_{5000};
};

/// A serial port (or one end of a pty) in raw mode, 8N1, no flow control.
class SerialTransport final : public Transport {
 public:
  /// Opens `path` (O_NOCTTY, non-blocking) at `baud`. Fails with `Io` naming the path
  /// ("/dev/ttyUSB0: cannot open: No such file or directory", "...: not a terminal"), or
  /// `InvalidArgument` for an unsupported baud rate. When `path` is a pty (it has no modem
  /// lines), modem-line, break and baud calls are reported as `LineEvent`s to the master
  /// side if the pty belongs to a live `PtyPair` of this process, else accepted and dropped.
  [[nodiscard]] static Result<std::unique_ptr<SerialTransport>> open(const std::string& path, int baud);

  ~SerialTransport() override;

  /// True when this is one end of a pty (modem lines and break are reported, not sent).
  [[nodiscard]] bool is_pty() const noexcept { return pty_; }

  /// The line events the other end of the pty pair made since the last call, oldest first
  /// (at most the latest 4096 are kept). Empty on a real serial port.
  [[nodiscard]] std::vector<LineEvent> take_line_events();

 private:
  friend class PtyPair;
  SerialTransport(std::string name, int fd, bool pty, std::shared_ptr<detail::LineChannel> outgoing,
                  std::shared_ptr<detail::LineChannel> incoming);

  Result<void> do_write(std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout) override;
  Result<std::size_t> do_read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) override;
  Result<void> do_set_baud(int baud) override;
  Result<void> do_set_rts(bool high) override;
  Result<void> do_set_dtr(bool high) override;
  Result<void> do_send_break(std::chrono::milliseconds duration) override;
  void do_close() noexcept override;

  Result<void> set_modem_bit(int bit, bool high, const char* line);
  void report(LineEvent event);

  int fd_ = -1;
  bool pty_ = false;
  std::shared_ptr<detail::LineChannel> outgoing_;  ///< events this end makes (pty only)
  std::shared_ptr<detail::LineChannel> incoming_;  ///< events the other end makes (pty only)
};

/// A pseudo-terminal pair for testing drivers against emulators: the slave side is what a
/// driver opens (`host()`, or `SerialTransport::open(slave_path(), baud)`), the master side
/// is what the emulator uses (`device()`). Both ends are raw from the start.
/// Modem-line, break and baud calls on the host side arrive as `device().take_line_events()`
/// (and those on the device side as `host().take_line_events()`).
class PtyPair {
 public:
  /// Opens a new pair. `Io` when no pty is available.
  [[nodiscard]] static Result<PtyPair> open();

  PtyPair(PtyPair&&) noexcept;
  PtyPair& operator=(PtyPair&&) noexcept;
  ~PtyPair();

  /// Path of the slave side ("/dev/pts/3").
  [[nodiscard]] const std::string& slave_path() const noexcept { return slave_path_; }
  /// The slave side: what a driver talks to.
  [[nodiscard]] SerialTransport& host() noexcept { return *host_; }
  /// The master side: what an emulator talks to.
  [[nodiscard]] SerialTransport& device() noexcept { return *device_; }

 private:
  PtyPair() = default;
  void unregister() noexcept;

  std::string slave_path_;
  std::unique_ptr<SerialTransport> host_;
  std::unique_ptr<SerialTransport> device_;
  std::shared_ptr<detail::PtyChannels> channels_;
};

/// A TCP connection (TCP_NODELAY). Baud, modem-line and break calls are no-ops.
class TcpTransport final : public Transport {
 public:
  /// Connects to `host`:`port` within `timeout`. `Io` naming "host:port" when it cannot be
  /// resolved, refuses, or does not answer in time.
  [[nodiscard]] static Result<std::unique_ptr<TcpTransport>> connect(const std::string& host, std::uint16_t port,
                                                                     std::chrono::milliseconds timeout);

  ~TcpTransport() override;

 private:
  friend class TcpListener;
  TcpTransport(std::string name, int fd);

  Result<void> do_write(std::span<const std::uint8_t> bytes, std::chrono::milliseconds stall_timeout) override;
  Result<std::size_t> do_read(std::span<std::uint8_t> buffer, std::chrono::milliseconds timeout) override;
  void do_close() noexcept override;

  int fd_ = -1;
};

/// A listening TCP socket, for emulators that serve a TCP tracker (SO_REUSEADDR).
class TcpListener {
 public:
  /// Listens on `host`:`port` (port 0: an ephemeral port, see `port()`). `Io` naming
  /// "host:port" on failure.
  [[nodiscard]] static Result<TcpListener> listen(const std::string& host, std::uint16_t port);

  TcpListener(TcpListener&& other) noexcept;
  TcpListener& operator=(TcpListener&& other) noexcept;
  TcpListener(const TcpListener&) = delete;
  TcpListener& operator=(const TcpListener&) = delete;
  ~TcpListener();

  /// Waits up to `timeout` for a client: its connection (named by the client's
  /// "address:port"), or null when none came in time. `Io` when the socket fails.
  [[nodiscard]] Result<std::unique_ptr<TcpTransport>> accept(std::chrono::milliseconds timeout);

  /// The port actually listened on.
  [[nodiscard]] std::uint16_t port() const noexcept { return port_; }
  /// "host:port" as listened on.
  [[nodiscard]] const std::string& name() const noexcept { return name_; }

 private:
  TcpListener(std::string name, int fd, std::uint16_t port);

  std::string name_;
  int fd_ = -1;
  std::uint16_t port_ = 0;
};

/// How a driver (re)opens its link: called by every connect, so a driver can reconnect
/// after a fault or an unplugged cable.
using TransportFactory = std::function<Result<std::unique_ptr<Transport>>()>;

/// Opens the serial port `path` at `baud` (`SerialTransport::open`).
[[nodiscard]] TransportFactory serial_port(std::string path, int baud);

/// Connects to `host`:`port` within `timeout` (`TcpTransport::connect`).
[[nodiscard]] TransportFactory tcp_endpoint(std::string host, std::uint16_t port,
                                            std::chrono::milliseconds timeout = std::chrono::milliseconds(3000));

}  // namespace hybridtrack::devices
