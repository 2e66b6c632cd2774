#include "hybridtrack/igtl/server.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <optional>
#include <string_view>
#include <system_error>
#include <thread>
#include <utility>

#include "client_connection.hpp"
#include "hybridtrack/core/bounded_queue.hpp"
#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/igtl/wire.hpp"
#include "status_text.hpp"

namespace hybridtrack::igtl {
namespace {

using detail::ClientConnection;
using detail::MessageReader;
using detail::OutputQueue;
using detail::StreamState;
using Clock = std::chrono::steady_clock;

/// Rate limits (max_rate_hz, STT_ resolution) compare pose times within this (s), so a 30 Hz
/// stream capped at 10 Hz sends every third pose despite rounding.
constexpr double kTimeToleranceS = 1e-6;
constexpr std::size_t kRecvChunkBytes = 16384;
constexpr std::size_t kRecvChunksPerClientPerRound = 16;  // 256 KiB: one client cannot hog the thread
constexpr std::uint64_t kMaxFaultsPerClient = 1000;
constexpr auto kShutdownGrace = std::chrono::milliseconds(200);
constexpr auto kAcceptPause = std::chrono::milliseconds(100);  // after accept fails (EMFILE, ...)
constexpr int kPollTimeoutMs = 1000;
constexpr std::size_t kExtendedHeaderBytes = 12;  // protocol v3 (header version 2)

std::string errno_text(int error) {
  return std::system_category().message(error);
}

/// The client messages the server answers.
enum class Request { None, GetStatus, GetTrans, SttTdata, StpTdata, SttQtdata, StpQtdata };

Request request_of(std::string_view type) {
  if (type == "GET_STATUS") return Request::GetStatus;
  if (type == "GET_TRANS") return Request::GetTrans;
  if (type == "STT_TDATA") return Request::SttTdata;
  if (type == "STP_TDATA") return Request::StpTdata;
  if (type == "STT_QTDATA") return Request::SttQtdata;
  if (type == "STP_QTDATA") return Request::StpQtdata;
  return Request::None;
}

/// A type of the OpenIGTLink protocol (v1-v3) that this server does not consume: a well-behaved
/// client may send it (a TRANSFORM, a STATUS, GET_CAPABIL), so it is skipped without a warning.
bool is_protocol_type(std::string_view type) {
  static constexpr std::array<std::string_view, 4> kPrefixes{"GET_", "STT_", "STP_", "RTS_"};
  static constexpr std::array<std::string_view, 21> kTypes{
      "TRANSFORM", "POSITION", "QTRANS",  "IMAGE",  "STATUS",  "CAPABILITY", "TDATA",
      "QTDATA",    "POINT",    "TRAJ",    "STRING", "SENSOR",  "NDARRAY",    "POLYDATA",
      "BIND",      "COLORT",   "IMGMETA", "LBMETA", "COMMAND", "VIDEO",      "VIDEOMETA"};
  for (const std::string_view p : kPrefixes) {
    if (type.starts_with(p)) return true;
  }
  return std::find(kTypes.begin(), kTypes.end(), type) != kTypes.end();
}

/// True when a message for pose time `t` may follow one sent at `last` under a minimum
/// `interval` (s); always after a jump back in time.
bool due(double last, double t, double interval) {
  if (interval <= 0.0 || !(t >= last)) return true;
  return t - last + kTimeToleranceS >= interval;
}

/// The content of a client message's body: for header version 2 (protocol v3) what lies
/// between the extended header and the metadata; nullopt when those do not fit the body.
std::optional<std::span<const std::uint8_t>> content_of(const MessageHeader& header,
                                                        std::span<const std::uint8_t> body) {
  if (header.version < 2) return body;
  if (body.size() < kExtendedHeaderBytes) return std::nullopt;
  const std::size_t ext_bytes = (std::size_t{body[0]} << 8) | body[1];
  const std::size_t meta_header_bytes = (std::size_t{body[2]} << 8) | body[3];
  const std::size_t meta_bytes =
      (std::size_t{body[4]} << 24) | (std::size_t{body[5]} << 16) | (std::size_t{body[6]} << 8) | body[7];
  if (ext_bytes < kExtendedHeaderBytes || ext_bytes + meta_header_bytes + meta_bytes > body.size()) {
    return std::nullopt;
  }
  return body.subspan(ext_bytes, body.size() - ext_bytes - meta_header_bytes - meta_bytes);
}

}  // namespace

// The server's own state types, named outside the anonymous namespace because Server::Impl
// (external linkage) holds them.
namespace server_detail {

/// Lets the first 10 of a kind of server-wide event be logged, then every 100th.
struct LogLimiter {
  std::uint64_t count = 0;
  bool allow() noexcept {
    ++count;
    return count <= 10 || count % 100 == 0;
  }
};

/// `ServerStats` as relaxed atomics: written by the server thread (and `publish`), read by
/// `stats()` from any thread.
struct Counters {
  using Counter = std::atomic<std::uint64_t>;
  Counter clients_connected{0}, clients_accepted{0}, clients_refused{0}, frames_published{0}, messages_queued{0},
      messages_sent{0}, messages_dropped{0}, bytes_sent{0}, requests{0}, bad_crc{0}, unknown_type{0}, bad_header{0},
      oversized{0}, bad_body{0};

  static void add(Counter& c, std::uint64_t n = 1) noexcept { c.fetch_add(n, std::memory_order_relaxed); }

  [[nodiscard]] ServerStats snapshot() const {
    const auto get = [](const Counter& c) { return c.load(std::memory_order_relaxed); };
    ServerStats s;
    s.clients_connected = get(clients_connected);
    s.clients_accepted = get(clients_accepted);
    s.clients_refused = get(clients_refused);
    s.frames_published = get(frames_published);
    s.messages_queued = get(messages_queued);
    s.messages_sent = get(messages_sent);
    s.messages_dropped = get(messages_dropped);
    s.bytes_sent = get(bytes_sent);
    s.requests = get(requests);
    s.bad_crc = get(bad_crc);
    s.unknown_type = get(unknown_type);
    s.bad_header = get(bad_header);
    s.oversized = get(oversized);
    s.bad_body = get(bad_body);
    return s;
  }
};

/// What the server knows of one tool.
struct ToolState {
  std::string name;   ///< its device name
  bool seen = false;  ///< a pose of it has been published
  ToolPose last;      ///< its newest pose (default: Invalid)
  bool status_sent = false;
  TrackingStatus status_sent_value = TrackingStatus::Invalid;  ///< the status its last STATUS carried
  double last_transform_t = -kInf;                             ///< pose time of its last TRANSFORM
};

}  // namespace server_detail

using server_detail::Counters;
using server_detail::LogLimiter;
using server_detail::ToolState;

struct Server::Impl {
  explicit Impl(ServerOptions o);
  ~Impl();
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  Result<void> open();
  void stop();
  void wake() noexcept;
  void run();

  // --- server thread only ---
  void shut_down();
  void process_frame(std::span<const ToolPose> poses);
  void stream(bool quaternion, std::span<const ToolPose> poses, double t);
  void accept_clients();
  void greet(ClientConnection& c);
  void read_client(ClientConnection& c);
  void handle(ClientConnection& c, const MessageHeader& header, std::span<const std::uint8_t> body);
  void answer_get_status(ClientConnection& c, const std::string& name);
  void answer_get_trans(ClientConnection& c, const std::string& name);
  void start_stream(ClientConnection& c, const MessageHeader& header, std::span<const std::uint8_t> body,
                    bool quaternion);
  void flush(ClientConnection& c);
  void close_marked();
  void fault(ClientConnection& c);
  template <typename... Args>
  void warn_about(ClientConnection& c, fmt::format_string<Args...> format, Args&&... args);

  // Encoders: each writes one message into `message`.
  void encode_status(const ToolState& tool);
  void encode_transform(const ToolState& tool);
  void encode_not_found(std::string_view name);
  void encode_rts(bool quaternion, std::uint8_t status);
  void queue(ClientConnection& c);  ///< `message` into one client's queue
  void broadcast();                 ///< `message` into every client's queue

  [[nodiscard]] bool may_send_transform(const ToolState& tool) const {
    return tool.seen && (tool.last.status == TrackingStatus::Ok || !options.valid_transforms_only);
  }
  [[nodiscard]] std::uint64_t stamp(double t_s) const { return to_igtl_timestamp(t_s + options.utc_offset_s); }
  /// Timestamp of replies not about one tool: the newest pose time (0 before the first).
  [[nodiscard]] std::uint64_t reply_stamp() const { return any_frame ? stamp(newest_t) : 0; }
  [[nodiscard]] const ToolState* find_tool(std::string_view name) const {
    for (const ToolState& t : tools) {
      if (t.name == name) return &t;
    }
    return nullptr;
  }

  const ServerOptions options;
  const std::string endpoint;  ///< "host:port" as configured, for messages
  const double transform_interval_s;
  int listen_fd = -1;
  int wake_fd = -1;
  std::uint16_t bound_port = 0;

  BoundedQueue<std::vector<ToolPose>> frames;
  std::mutex publish_mutex;
  std::vector<ToolPose> publish_copy;  ///< guarded by publish_mutex
  Counters counters;
  std::mutex stop_mutex;
  std::atomic<bool> stop_requested{false};
  std::thread thread;

  // Server thread only.
  std::vector<ToolState> tools;
  std::vector<std::unique_ptr<ClientConnection>> clients;
  std::vector<pollfd> fds;
  std::vector<ToolPose> frame;
  std::vector<std::uint8_t> message;
  std::vector<TrackingElement> elements;
  std::vector<std::uint8_t> rx;
  std::array<char, detail::kStatusTextBytes> text{};
  bool any_frame = false;
  double newest_t = 0.0;
  LogLimiter refused_log;
  LogLimiter accept_log;
  Clock::time_point accept_paused_until{};
};

Server::Impl::Impl(ServerOptions o)
    : options(std::move(o)),
      endpoint(fmt::format("{}:{}", options.host, options.port)),
      transform_interval_s(options.max_rate_hz > 0.0 ? 1.0 / options.max_rate_hz : 0.0),
      frames(options.publish_queue_frames),
      rx(kRecvChunkBytes) {
  const std::size_t n = options.device_names.size();
  tools.resize(n);
  for (std::size_t k = 0; k < n; ++k) tools[k].name = options.device_names[k];
  publish_copy.reserve(n);
  frame.reserve(n);
  elements.reserve(n);
  message.reserve(kHeaderBytes + std::max(n * kTdataElementBytes, 30 + detail::kStatusTextBytes + 1));
  clients.reserve(options.max_clients);
  fds.reserve(options.max_clients + 2);
}

Server::Impl::~Impl() {
  stop();
  if (listen_fd >= 0) ::close(listen_fd);
  if (wake_fd >= 0) ::close(wake_fd);
}

Result<void> Server::Impl::open() {
  listen_fd = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd < 0) return fail(ErrorCode::Io, fmt::format("{}: socket: {}", endpoint, errno_text(errno)));
  const int one = 1;
  if (::setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: SO_REUSEADDR: {}", endpoint, errno_text(errno)));
  }
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(options.port);
  if (::inet_pton(AF_INET, options.host.c_str(), &address.sin_addr) != 1) {
    return fail(ErrorCode::Io, fmt::format("{}: not an IPv4 address", endpoint));
  }
  if (::bind(listen_fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: {}", endpoint, errno_text(errno)));
  }
  if (::listen(listen_fd, SOMAXCONN) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: listen: {}", endpoint, errno_text(errno)));
  }
  socklen_t length = sizeof address;
  if (::getsockname(listen_fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
    return fail(ErrorCode::Io, fmt::format("{}: getsockname: {}", endpoint, errno_text(errno)));
  }
  bound_port = ntohs(address.sin_port);
  wake_fd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd < 0) return fail(ErrorCode::Io, fmt::format("{}: eventfd: {}", endpoint, errno_text(errno)));
  spdlog::debug("igtl: serving on {}:{} ({} tools)", options.host, bound_port, tools.size());
  if ((ntohl(address.sin_addr.s_addr) >> 24) != 127) {
    spdlog::warn("igtl: serving on {}:{}, not a loopback address: OpenIGTLink has no authentication or encryption, "
                 "so anyone who can reach it can read every pose and ask for data",
                 options.host, bound_port);
  }
  return {};
}

void Server::Impl::wake() noexcept {
  const std::uint64_t one = 1;
  // A full eventfd counter (EAGAIN) is still readable: the thread wakes either way.
  [[maybe_unused]] const ssize_t n = ::write(wake_fd, &one, sizeof one);
}

void Server::Impl::stop() {
  std::lock_guard lock(stop_mutex);
  if (!thread.joinable()) return;
  frames.close();
  stop_requested.store(true);
  wake();
  thread.join();
}

void Server::Impl::run() {
  while (!stop_requested.load()) {
    fds.clear();
    fds.push_back(pollfd{wake_fd, POLLIN, 0});
    const bool listening = Clock::now() >= accept_paused_until;
    fds.push_back(pollfd{listening ? listen_fd : -1, POLLIN, 0});  // poll skips a negative fd
    const std::size_t polled = clients.size();
    for (const auto& c : clients) {
      const auto events = static_cast<short>(POLLIN | (c->output.empty() ? 0 : POLLOUT));
      fds.push_back(pollfd{c->fd(), events, 0});
    }
    const int ready = ::poll(fds.data(), fds.size(), listening ? kPollTimeoutMs : 10);
    if (ready < 0 && errno != EINTR) {
      spdlog::error("igtl: {}: poll: {}", endpoint, errno_text(errno));
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      continue;
    }
    if (ready <= 0) continue;
    if ((fds[0].revents & POLLIN) != 0) {
      std::uint64_t count = 0;
      [[maybe_unused]] const ssize_t n = ::read(wake_fd, &count, sizeof count);
    }
    for (std::size_t k = 0; k < polled; ++k) {  // POLLOUT: a full socket takes data again
      if ((fds[2 + k].revents & POLLOUT) != 0) clients[k]->writable = true;
    }
    // Bounded, so a publisher faster than this thread cannot starve the sockets. Each set is
    // written out before the next, so a burst of sets does not overflow a reading client's queue.
    for (std::size_t k = 0; k < options.publish_queue_frames && frames.pop(frame, std::chrono::seconds(0)); ++k) {
      process_frame(frame);
      for (const auto& c : clients) flush(*c);
    }
    if ((fds[1].revents & POLLIN) != 0) accept_clients();
    for (std::size_t k = 0; k < polled; ++k) {
      ClientConnection& c = *clients[k];
      if (!c.closing && (fds[2 + k].revents & (POLLIN | POLLHUP | POLLERR)) != 0) read_client(c);
    }
    for (const auto& c : clients) flush(*c);
    close_marked();
  }
  shut_down();
}

void Server::Impl::shut_down() {
  if (listen_fd >= 0) {
    ::close(listen_fd);
    listen_fd = -1;
  }
  while (frames.pop(frame, std::chrono::seconds(0))) process_frame(frame);
  const Clock::time_point deadline = Clock::now() + kShutdownGrace;
  for (;;) {
    for (const auto& c : clients) {
      c->writable = true;  // poll said so, or it is worth one more try
      flush(*c);
    }
    fds.clear();
    for (const auto& c : clients) {
      if (!c->closing && !c->output.empty()) fds.push_back(pollfd{c->fd(), POLLOUT, 0});
    }
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (fds.empty() || left <= 0) break;
    if (::poll(fds.data(), fds.size(), static_cast<int>(left)) < 0 && errno != EINTR) break;
  }
  std::size_t unsent = 0;
  for (const auto& c : clients) unsent += c->closing ? 0 : c->output.size();
  spdlog::debug("igtl: {}:{} stopped: {} clients closed, {} queued messages not sent", options.host, bound_port,
               clients.size(), unsent);
  clients.clear();
  counters.clients_connected.store(0, std::memory_order_relaxed);
}

// --- what is sent per pose set -------------------------------------------------------------

void Server::Impl::process_frame(std::span<const ToolPose> poses) {
  bool any = false;
  double t = -kInf;
  for (const ToolPose& p : poses) {
    if (p.tool >= tools.size()) continue;
    any = true;
    t = std::max(t, p.t_s);
    ToolState& tool = tools[p.tool];
    tool.last = p;
    tool.seen = true;
    if (!tool.status_sent || tool.status_sent_value != p.status) {
      encode_status(tool);
      broadcast();
      tool.status_sent = true;
      tool.status_sent_value = p.status;
    }
    if (may_send_transform(tool) && due(tool.last_transform_t, p.t_s, transform_interval_s)) {
      encode_transform(tool);
      broadcast();
      tool.last_transform_t = p.t_s;
    }
  }
  if (!any) return;
  any_frame = true;
  newest_t = t;
  stream(false, poses, t);
  stream(true, poses, t);
}

void Server::Impl::stream(bool quaternion, std::span<const ToolPose> poses, double t) {
  bool encoded = false;
  for (const auto& c : clients) {
    StreamState& s = quaternion ? c->qtdata : c->tdata;
    if (c->closing || !s.on || !due(s.last_sent_t, t, s.interval_s)) continue;
    if (!encoded) {
      elements.clear();
      for (const ToolPose& p : poses) {
        if (p.tool < tools.size() && p.status == TrackingStatus::Ok) {
          elements.push_back(TrackingElement{tools[p.tool].name, p.T_ref_tool});
        }
      }
      if (elements.empty()) return;  // no Ok tool: nothing to anyone
      message.clear();
      if (quaternion) {
        append_qtdata(message, options.tracker_name, stamp(t), elements);
      } else {
        append_tdata(message, options.tracker_name, stamp(t), elements);
      }
      encoded = true;
    }
    queue(*c);
    s.last_sent_t = t;
  }
}

void Server::Impl::encode_status(const ToolState& tool) {
  const ToolPose& p = tool.last;
  const std::string_view body_text = detail::format_status_text(p, text);
  message.clear();
  append_status(message, tool.name, tool.seen ? stamp(p.t_s) : 0, status_code_of(p.status), 0, to_string(p.status),
                body_text);
}

void Server::Impl::encode_transform(const ToolState& tool) {
  message.clear();
  append_transform(message, tool.name, stamp(tool.last.t_s), tool.last.T_ref_tool);
}

void Server::Impl::encode_not_found(std::string_view name) {
  const int n =
      std::snprintf(text.data(), text.size(), "no tool named '%.*s'", static_cast<int>(name.size()), name.data());
  const std::string_view body_text(text.data(), n > 0 ? std::min(static_cast<std::size_t>(n), text.size() - 1) : 0);
  message.clear();
  append_status(message, name, reply_stamp(), StatusCode::NotFound, 0, "NOT_FOUND", body_text);
}

void Server::Impl::encode_rts(bool quaternion, std::uint8_t status) {
  message.clear();
  append_rts(message, quaternion ? "RTS_QTDATA" : "RTS_TDATA", options.tracker_name, reply_stamp(), status);
}

void Server::Impl::queue(ClientConnection& c) {
  switch (c.output.push(message)) {
    case OutputQueue::PushResult::Queued:
      Counters::add(counters.messages_queued);
      break;
    case OutputQueue::PushResult::ReplacedOldest:
      Counters::add(counters.messages_queued);
      Counters::add(counters.messages_dropped);
      break;
    case OutputQueue::PushResult::DroppedNew:
      Counters::add(counters.messages_dropped);
      break;
  }
}

void Server::Impl::broadcast() {
  for (const auto& c : clients) {
    if (!c->closing) queue(*c);
  }
}

// --- connections -----------------------------------------------------------------------------

void Server::Impl::accept_clients() {
  for (;;) {
    sockaddr_in peer{};
    socklen_t length = sizeof peer;
    const int fd = ::accept4(listen_fd, reinterpret_cast<sockaddr*>(&peer), &length, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      const int error = errno;
      if (error == EINTR || error == ECONNABORTED) continue;
      if (error == EAGAIN || error == EWOULDBLOCK) return;
      if (accept_log.allow()) {
        spdlog::warn("igtl: {}: accept: {}: new connections paused for {} ms", endpoint, errno_text(error),
                     kAcceptPause.count());
      }
      accept_paused_until = Clock::now() + kAcceptPause;
      return;
    }
    std::array<char, INET_ADDRSTRLEN> ip{};
    ::inet_ntop(AF_INET, &peer.sin_addr, ip.data(), ip.size());
    std::string address = fmt::format("{}:{}", ip.data(), ntohs(peer.sin_port));
    if (clients.size() >= options.max_clients) {
      Counters::add(counters.clients_refused);  // before the client can see the close
      ::close(fd);
      if (refused_log.allow()) {
        spdlog::warn("igtl: client {} refused: {} clients already (max_clients)", address, clients.size());
      }
      continue;
    }
    const int one = 1;
    if (::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one) != 0) {
      spdlog::debug("igtl: client {}: TCP_NODELAY: {}", address, errno_text(errno));
    }
    clients.push_back(std::make_unique<ClientConnection>(fd, std::move(address), options.client_queue_messages,
                                                         options.max_body_bytes));
    Counters::add(counters.clients_accepted);
    counters.clients_connected.store(clients.size(), std::memory_order_relaxed);
    spdlog::info("igtl: client {} connected ({} of at most {})", clients.back()->address(), clients.size(),
                 options.max_clients);
    greet(*clients.back());
  }
}

void Server::Impl::greet(ClientConnection& c) {
  for (const ToolState& tool : tools) {
    if (!tool.seen) continue;  // its first pose set sends its STATUS to everyone
    encode_status(tool);
    queue(c);
  }
}

void Server::Impl::flush(ClientConnection& c) {
  if (c.closing || !c.writable || c.output.empty()) return;
  const OutputQueue::WriteResult r = c.output.write_to(c.fd());
  Counters::add(counters.messages_sent, r.messages);
  Counters::add(counters.bytes_sent, r.bytes);
  if (r.error != 0) {
    spdlog::info("igtl: client {}: connection lost ({}): closed", c.address(), errno_text(r.error));
    c.closing = true;
    return;
  }
  c.writable = c.output.empty();  // something is left: the socket is full until POLLOUT
}

void Server::Impl::close_marked() {
  const auto end = std::remove_if(clients.begin(), clients.end(), [](const auto& c) { return c->closing; });
  if (end == clients.end()) return;
  clients.erase(end, clients.end());  // the destructors close the sockets
  counters.clients_connected.store(clients.size(), std::memory_order_relaxed);
}

void Server::Impl::fault(ClientConnection& c) {
  ++c.faults;
  if (c.faults >= kMaxFaultsPerClient && !c.closing) {
    spdlog::warn("igtl: client {}: {} faulty messages: closing", c.address(), c.faults);
    c.closing = true;
  }
}

template <typename... Args>
void Server::Impl::warn_about(ClientConnection& c, fmt::format_string<Args...> format, Args&&... args) {
  if (!c.warn_allowed()) return;
  const std::string what = fmt::format(format, std::forward<Args>(args)...);
  if (c.warnings < 10) {
    spdlog::warn("igtl: client {}: {}", c.address(), what);
  } else if (c.warnings == 10) {
    spdlog::warn("igtl: client {}: {} (10 warnings: from now on only every 100th is logged)", c.address(), what);
  } else {
    spdlog::warn("igtl: client {}: {} ({} warnings so far)", c.address(), what, c.warnings);
  }
}

// --- what clients send -----------------------------------------------------------------------

void Server::Impl::read_client(ClientConnection& c) {
  for (std::size_t chunk = 0; chunk < kRecvChunksPerClientPerRound && !c.closing; ++chunk) {
    const ssize_t n = ::recv(c.fd(), rx.data(), rx.size(), MSG_DONTWAIT);
    if (n == 0) {
      if (c.reader.held_bytes() > 0) {
        spdlog::info("igtl: client {} disconnected mid-message ({} bytes of it discarded)", c.address(),
                     c.reader.held_bytes());
      } else {
        spdlog::info("igtl: client {} disconnected", c.address());
      }
      c.closing = true;
      return;
    }
    if (n < 0) {
      const int error = errno;
      if (error == EINTR) continue;
      if (error == EAGAIN || error == EWOULDBLOCK) return;
      spdlog::info("igtl: client {}: connection lost ({}): closed", c.address(), errno_text(error));
      c.closing = true;
      return;
    }
    std::span<const std::uint8_t> in(rx.data(), static_cast<std::size_t>(n));
    while (!in.empty() && !c.closing) {
      switch (c.reader.consume(in)) {
        case MessageReader::Event::NeedMore:
          break;
        case MessageReader::Event::Message:
          handle(c, c.reader.header(), c.reader.body());
          break;
        case MessageReader::Event::BadHeader:
          Counters::add(counters.bad_header);
          warn_about(c, "bad header ({}): closing", c.reader.header_error().message);
          c.closing = true;
          break;
        case MessageReader::Event::Oversized:
          Counters::add(counters.oversized);
          warn_about(c, "{} with a body of {} bytes, above max_body_bytes {}: closing", c.reader.header().type,
                     c.reader.header().body_size, options.max_body_bytes);
          c.closing = true;
          break;
      }
    }
    if (static_cast<std::size_t>(n) < rx.size()) return;  // drained
  }
}

void Server::Impl::handle(ClientConnection& c, const MessageHeader& header, std::span<const std::uint8_t> body) {
  const Request request = request_of(header.type);
  if (request == Request::None) {
    Counters::add(counters.unknown_type);
    if (is_protocol_type(header.type)) {
      spdlog::debug("igtl: client {}: {} (body {} bytes) is not served: skipped", c.address(), header.type,
                    body.size());
    } else {
      warn_about(c, "unknown message type '{}' (body {} bytes): skipped", header.type, body.size());
      fault(c);
    }
    return;
  }
  if (body_crc(body) != header.crc) {
    Counters::add(counters.bad_crc);
    warn_about(c, "wrong CRC in {} (body {} bytes): message skipped", header.type, body.size());
    fault(c);
    return;
  }
  switch (request) {
    case Request::GetStatus:
      answer_get_status(c, header.device);
      break;
    case Request::GetTrans:
      answer_get_trans(c, header.device);
      break;
    case Request::SttTdata:
      start_stream(c, header, body, false);
      return;  // counts itself
    case Request::SttQtdata:
      start_stream(c, header, body, true);
      return;
    case Request::StpTdata:
    case Request::StpQtdata: {
      const bool quaternion = request == Request::StpQtdata;
      (quaternion ? c.qtdata : c.tdata).on = false;
      encode_rts(quaternion, 0);
      queue(c);
      break;
    }
    case Request::None:
      break;
  }
  Counters::add(counters.requests);
}

void Server::Impl::answer_get_status(ClientConnection& c, const std::string& name) {
  if (name.empty() || name == options.tracker_name) {
    for (const ToolState& tool : tools) {
      encode_status(tool);
      queue(c);
    }
    return;
  }
  if (const ToolState* tool = find_tool(name)) {
    encode_status(*tool);
  } else {
    encode_not_found(name);
  }
  queue(c);
}

void Server::Impl::answer_get_trans(ClientConnection& c, const std::string& name) {
  const auto answer = [&](const ToolState& tool) {
    if (may_send_transform(tool)) {
      encode_transform(tool);
    } else {
      encode_status(tool);
    }
    queue(c);
  };
  if (name.empty()) {
    for (const ToolState& tool : tools) answer(tool);
    return;
  }
  if (const ToolState* tool = find_tool(name)) {
    answer(*tool);
    return;
  }
  encode_not_found(name);
  queue(c);
}

void Server::Impl::start_stream(ClientConnection& c, const MessageHeader& header, std::span<const std::uint8_t> body,
                                bool quaternion) {
  const auto content = content_of(header, body);
  Result<StartStreaming> start =
      content ? decode_start_streaming(*content)
              : Result<StartStreaming>(fail(ErrorCode::Parse, fmt::format("extended header does not fit the "
                                                                          "body of {} bytes",
                                                                          body.size())));
  if (!start) {
    Counters::add(counters.bad_body);
    warn_about(c, "{}: {}: answered with status 1", header.type, start.error().message);
    fault(c);
    encode_rts(quaternion, 1);
    queue(c);
    return;
  }
  StreamState& s = quaternion ? c.qtdata : c.tdata;
  s.on = true;
  s.interval_s = start->resolution_ms / 1000.0;
  s.last_sent_t = -kInf;
  encode_rts(quaternion, 0);
  queue(c);
  Counters::add(counters.requests);
  spdlog::info("igtl: client {}: {} every {} ms (coordinates '{}')", c.address(), quaternion ? "QTDATA" : "TDATA",
               start->resolution_ms, start->coordinate_name);
}

// --- Server ----------------------------------------------------------------------------------

Result<std::unique_ptr<Server>> Server::start(ServerOptions options) {
  if (auto valid = validate(options); !valid) return std::unexpected(valid.error());
  auto impl = std::make_unique<Impl>(std::move(options));
  if (auto opened = impl->open(); !opened) return std::unexpected(opened.error());
  impl->thread = std::thread([p = impl.get()] { p->run(); });
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Server::~Server() = default;  // ~Impl stops

bool Server::publish(std::span<const ToolPose> poses) {
  Impl& m = *impl_;
  Counters::add(m.counters.frames_published);
  bool kept = false;
  {
    std::lock_guard lock(m.publish_mutex);
    m.publish_copy.assign(poses.begin(), poses.end());
    kept = m.frames.push(m.publish_copy);
  }
  m.wake();
  return kept;
}

void Server::stop() {
  impl_->stop();
}

std::uint16_t Server::port() const noexcept {
  return impl_->bound_port;
}

ServerStats Server::stats() const {
  ServerStats s = impl_->counters.snapshot();
  s.frames_dropped = impl_->frames.dropped();
  return s;
}

const ServerOptions& Server::options() const noexcept {
  return impl_->options;
}

}  // namespace hybridtrack::igtl
