#pragma once
// Clients for the server tests: `LibClient` is built on libopenigtlink's own ClientSocket and
// message classes (every body unpacked with Unpack(1), so its CRC is checked by the library);
// `RawClient` is a plain POSIX socket for sending malformed bytes. Both wait with poll() and
// a timeout, never with a blind sleep.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <igtlClientSocket.h>
#include <igtlMessageHeader.h>
#include <igtlQuaternionTrackingDataMessage.h>
#include <igtlStatusMessage.h>
#include <igtlTrackingDataMessage.h>
#include <igtlTransformMessage.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cstring>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "hybridtrack/core/tool_pose.hpp"
#include "hybridtrack/igtl/server.hpp"
#include "hybridtrack/igtl/wire.hpp"

namespace hybridtrack::igtl::testing {

using namespace std::chrono_literals;
using Bytes = std::vector<std::uint8_t>;
constexpr auto kPatience = 3000ms;  // how long a test waits for something that must happen

/// Polls `done` until it holds or `timeout` passes.
inline bool wait_until(const std::function<bool()>& done, std::chrono::milliseconds timeout = kPatience) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(1ms);
  }
  return true;
}

/// Waits until `fd` is readable (or closed); false on timeout.
inline bool wait_readable(int fd, std::chrono::milliseconds timeout) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, static_cast<int>(timeout.count())) > 0;
}

inline ToolPose tool_pose(std::uint32_t tool, double t_s, TrackingStatus status, const Eigen::Vector3d& p_mm,
                          double angle_rad = 0.3) {
  ToolPose pose;
  pose.tool = tool;
  pose.t_s = t_s;
  pose.T_ref_tool = *Pose::from_quaternion(
      Eigen::Quaterniond(Eigen::AngleAxisd(angle_rad, Eigen::Vector3d(1, 2, 3).normalized())), p_mm);
  pose.source = Source::Fused;
  pose.status = status;
  pose.error_bound_mm = 0.42;
  pose.age_s = 0.01;
  return pose;
}

/// One message as a libopenigtlink client sees it.
struct Received {
  std::string type;
  std::string device;
  std::uint64_t timestamp = 0;
  bool crc_ok = false;                               ///< Unpack(1) accepted the body
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Zero();  ///< TRANSFORM
  int code = -1;                                     ///< STATUS
  long long subcode = 0;
  std::string error_name;
  std::string status_text;
  struct Element {
    std::string name;
    int type = 0;
    Eigen::Matrix4d matrix;
  };
  std::vector<Element> elements;  ///< TDATA / QTDATA (QTDATA turned into matrices)
  int rts_status = -1;            ///< RTS_TDATA / RTS_QTDATA
};

inline Eigen::Matrix4d matrix_of(::igtl::Matrix4x4& m) {
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) T(r, c) = m[r][c];
  }
  return T;
}

/// Expects `T` (floats off the wire) to be `pose` within float precision.
inline void expect_matrix_is(const Eigen::Matrix4d& T, const Pose& pose) {
  const Eigen::Matrix4d expected = pose.matrix();
  EXPECT_LT((T.topLeftCorner<3, 3>() - expected.topLeftCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((T.topRightCorner<3, 1>() - expected.topRightCorner<3, 1>()).cwiseAbs().maxCoeff(), 1e-3);
}

/// A libopenigtlink ClientSocket whose descriptor can be polled.
class PollableSocket : public ::igtl::ClientSocket {
 public:
  using Pointer = ::igtl::SmartPointer<PollableSocket>;
  static Pointer make() {
    Pointer p = new PollableSocket;
    p->UnRegister();  // what igtlNewMacro does: the smart pointer holds the only reference
    return p;
  }
  [[nodiscard]] int fd() const { return m_SocketDescriptor; }
};

class LibClient {
 public:
  LibClient() : socket_(PollableSocket::make()) {}
  bool connect(std::uint16_t port) { return socket_->ConnectToServer("127.0.0.1", port) == 0; }
  void close() { socket_->CloseSocket(); }

  /// The next message, or nullopt when none starts within `timeout` or the server closed.
  std::optional<Received> receive(std::chrono::milliseconds timeout = kPatience) {
    if (!socket_->GetConnected() || !wait_readable(socket_->fd(), timeout)) return std::nullopt;
    socket_->SetReceiveTimeout(static_cast<int>(kPatience.count()));  // the rest of a message is on its way
    ::igtl::MessageHeader::Pointer header = ::igtl::MessageHeader::New();
    header->InitPack();
    if (!receive_fully(header->GetPackPointer(), header->GetPackSize())) return std::nullopt;
    header->Unpack();
    Received r;
    r.type = header->GetDeviceType();
    r.device = header->GetDeviceName();
    unsigned int sec = 0, frac = 0;
    header->GetTimeStamp(&sec, &frac);
    r.timestamp = (std::uint64_t{sec} << 32) | frac;
    if (r.type == "TRANSFORM") {
      auto m = unpack<::igtl::TransformMessage>(header, r);
      if (!m) return std::nullopt;
      ::igtl::Matrix4x4 matrix;
      m->GetMatrix(matrix);
      r.matrix = matrix_of(matrix);
    } else if (r.type == "STATUS") {
      auto m = unpack<::igtl::StatusMessage>(header, r);
      if (!m) return std::nullopt;
      r.code = m->GetCode();
      r.subcode = m->GetSubCode();
      r.error_name = m->GetErrorName();
      r.status_text = m->GetStatusString();
    } else if (r.type == "TDATA") {
      auto m = unpack<::igtl::TrackingDataMessage>(header, r);
      if (!m) return std::nullopt;
      for (int k = 0; k < m->GetNumberOfTrackingDataElements(); ++k) {
        ::igtl::TrackingDataElement::Pointer e;
        m->GetTrackingDataElement(k, e);
        ::igtl::Matrix4x4 matrix;
        e->GetMatrix(matrix);
        r.elements.push_back({e->GetName(), e->GetType(), matrix_of(matrix)});
      }
    } else if (r.type == "QTDATA") {
      auto m = unpack<::igtl::QuaternionTrackingDataMessage>(header, r);
      if (!m) return std::nullopt;
      for (int k = 0; k < m->GetNumberOfQuaternionTrackingDataElements(); ++k) {
        ::igtl::QuaternionTrackingDataElement::Pointer e;
        m->GetQuaternionTrackingDataElement(k, e);
        float p[3], q[4];
        e->GetPosition(p);
        e->GetQuaternion(q);
        Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
        T.topLeftCorner<3, 3>() = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).toRotationMatrix();
        T.topRightCorner<3, 1>() = Eigen::Vector3d(p[0], p[1], p[2]);
        r.elements.push_back({e->GetName(), e->GetType(), T});
      }
    } else if (r.type == "RTS_TDATA") {
      auto m = unpack<::igtl::RTSTrackingDataMessage>(header, r);
      if (!m) return std::nullopt;
      r.rts_status = m->GetStatus();
    } else if (r.type == "RTS_QTDATA") {
      auto m = unpack<::igtl::RTSQuaternionTrackingDataMessage>(header, r);
      if (!m) return std::nullopt;
      r.rts_status = m->GetStatus();
    } else {
      ADD_FAILURE() << "unexpected message type " << r.type;
      socket_->Skip(header->GetBodySizeToRead());
    }
    return r;
  }

  /// Messages until one for which `last` holds (included), or nullopt when a message fails to
  /// come in time.
  std::optional<std::vector<Received>> receive_until(const std::function<bool(const Received&)>& last,
                                                     std::size_t max_messages = 100000) {
    std::vector<Received> out;
    while (out.size() < max_messages) {
      auto r = receive();
      if (!r) return std::nullopt;
      out.push_back(std::move(*r));
      if (last(out.back())) return out;
    }
    return std::nullopt;
  }

  /// True when nothing arrives within `window` (for "nothing more is sent" checks).
  bool silent_for(std::chrono::milliseconds window) { return !wait_readable(socket_->fd(), window); }

  bool send(::igtl::MessageBase& message) {
    message.Pack();
    return socket_->Send(message.GetPackPointer(), message.GetPackSize()) == 1;
  }
  bool get_status(const char* device) {
    auto m = ::igtl::GetStatusMessage::New();
    m->SetDeviceName(device);
    return send(*m);
  }
  bool get_trans(const char* device) {
    auto m = ::igtl::GetTransformMessage::New();
    m->SetDeviceName(device);
    return send(*m);
  }
  bool start_tdata(int resolution_ms) {
    auto m = ::igtl::StartTrackingDataMessage::New();
    m->SetDeviceName("Client");
    m->SetResolution(resolution_ms);
    m->SetCoordinateName("Reference");
    return send(*m);
  }
  bool stop_tdata() {
    auto m = ::igtl::StopTrackingDataMessage::New();
    m->SetDeviceName("Client");
    return send(*m);
  }
  bool start_qtdata(int resolution_ms) {
    auto m = ::igtl::StartQuaternionTrackingDataMessage::New();
    m->SetDeviceName("Client");
    m->SetResolution(resolution_ms);
    m->SetCoordinateName("Reference");
    return send(*m);
  }
  bool stop_qtdata() {
    auto m = ::igtl::StopQuaternionTrackingDataMessage::New();
    m->SetDeviceName("Client");
    return send(*m);
  }

 private:
  bool receive_fully(void* data, int length) {
    auto* bytes = static_cast<char*>(data);
    int total = 0;
    while (total < length) {
      const int n = socket_->Receive(bytes + total, length - total);
      if (n <= 0) return false;
      total += n;
    }
    return true;
  }

  template <class M>
  typename M::Pointer unpack(::igtl::MessageHeader::Pointer& header, Received& r) {
    typename M::Pointer m = M::New();
    m->SetMessageHeader(header);
    m->AllocatePack();
    if (!receive_fully(m->GetPackBodyPointer(), m->GetPackBodySize())) return nullptr;
    r.crc_ok = (m->Unpack(1) & ::igtl::MessageBase::UNPACK_BODY) != 0;
    EXPECT_TRUE(r.crc_ok) << r.type << " from " << r.device << ": libopenigtlink rejected the body (CRC)";
    return m;
  }

  PollableSocket::Pointer socket_;
};

/// A raw message: header fields as given, body as given, CRC right unless `crc` is set.
inline Bytes raw_message(std::string_view type, std::string_view device, const Bytes& body, std::uint16_t version = 1,
                         std::optional<std::uint64_t> crc = std::nullopt,
                         std::optional<std::uint64_t> body_size = std::nullopt) {
  Bytes out(kHeaderBytes, 0);
  const auto put = [&](std::size_t at, std::uint64_t v, std::size_t n) {
    for (std::size_t k = 0; k < n; ++k) out[at + k] = static_cast<std::uint8_t>(v >> (8 * (n - 1 - k)));
  };
  put(0, version, 2);
  std::memcpy(out.data() + 2, type.data(), std::min(type.size(), kTypeBytes));
  std::memcpy(out.data() + 14, device.data(), std::min(device.size(), kNameBytes));
  put(34, 0, 8);
  put(42, body_size.value_or(body.size()), 8);
  put(50, crc.value_or(body_crc(body)), 8);
  out.insert(out.end(), body.begin(), body.end());
  return out;
}

/// The 36-byte STT_ body: resolution (ms), coordinate name.
inline Bytes stt_body(std::int32_t resolution_ms, std::string_view coordinates = "Reference") {
  Bytes body(kSttBodyBytes, 0);
  const auto r = static_cast<std::uint32_t>(resolution_ms);
  for (std::size_t k = 0; k < 4; ++k) body[k] = static_cast<std::uint8_t>(r >> (8 * (3 - k)));
  std::memcpy(body.data() + 4, coordinates.data(), std::min<std::size_t>(coordinates.size(), 32));
  return body;
}

/// A plain TCP client for malformed input.
class RawClient {
 public:
  RawClient() = default;
  RawClient(const RawClient&) = delete;
  RawClient& operator=(const RawClient&) = delete;
  ~RawClient() { close(); }

  /// Connects to 127.0.0.1:port; `receive_buffer` > 0 sets SO_RCVBUF first (a small window).
  bool connect(std::uint16_t port, int receive_buffer = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) return false;
    if (receive_buffer > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof receive_buffer);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    return ::connect(fd_, reinterpret_cast<const sockaddr*>(&a), sizeof a) == 0;
  }
  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  bool send(const Bytes& bytes) {
    std::size_t sent = 0;
    while (sent < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }

  /// True when the server closes the connection within `timeout` (what arrives first is read
  /// and dropped).
  bool closed_by_server(std::chrono::milliseconds timeout = kPatience) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    std::vector<std::uint8_t> sink(65536);
    for (;;) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || !wait_readable(fd_, left)) return false;
      const ssize_t n = ::recv(fd_, sink.data(), sink.size(), 0);
      if (n <= 0) return true;  // EOF or reset
    }
  }

  struct Message {
    MessageHeader header;
    Bytes body;
  };
  /// The next whole message (its CRC checked by the test), or nullopt.
  std::optional<Message> receive(std::chrono::milliseconds timeout = kPatience) {
    std::array<std::uint8_t, kHeaderBytes> h{};
    if (!read_exactly(h.data(), h.size(), timeout)) return std::nullopt;
    auto header = decode_header(std::span<const std::uint8_t, kHeaderBytes>(h));
    if (!header) return std::nullopt;
    Message m{*header, Bytes(static_cast<std::size_t>(header->body_size))};
    if (!read_exactly(m.body.data(), m.body.size(), kPatience)) return std::nullopt;
    EXPECT_EQ(body_crc(m.body), m.header.crc) << m.header.type;
    return m;
  }

  [[nodiscard]] int fd() const { return fd_; }

 private:
  bool read_exactly(std::uint8_t* data, std::size_t n, std::chrono::milliseconds timeout) {
    std::size_t have = 0;
    while (have < n) {
      if (!wait_readable(fd_, timeout)) return false;
      const ssize_t got = ::recv(fd_, data + have, n - have, 0);
      if (got <= 0) return false;
      have += static_cast<std::size_t>(got);
    }
    return true;
  }

  int fd_ = -1;
};

/// The test server's UTC offset (s): pose time t goes on the wire as t + kOffset.
inline constexpr double kOffset = 1700000000.0;

/// Options of a test server: two tools, an ephemeral port, a UTC offset.
inline ServerOptions test_options() {
  ServerOptions o;
  o.host = "127.0.0.1";
  o.port = 0;
  o.device_names = {"StylusToReference", "ProbeToReference"};
  o.tracker_name = "hybridtrack";
  o.utc_offset_s = kOffset;
  return o;
}

inline std::unique_ptr<Server> start_server(ServerOptions o = test_options()) {
  auto server = Server::start(std::move(o));
  EXPECT_TRUE(server) << server.error().message;
  return server ? std::move(*server) : nullptr;
}

/// Waits until the server counts `n` connected clients.
inline bool wait_connected(const Server& server, std::uint64_t n) {
  return wait_until([&] { return server.stats().clients_connected == n; });
}

}  // namespace hybridtrack::igtl::testing
