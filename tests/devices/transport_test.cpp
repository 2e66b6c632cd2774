#include "hybridtrack/devices/transport/transport.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

namespace hybridtrack::devices {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using namespace std::chrono_literals;

/// Reads exactly `n` bytes or fails the test.
std::vector<std::uint8_t> read_n(Transport& t, std::size_t n) {
  std::vector<std::uint8_t> out(n);
  auto ok = t.read_exactly(out, 2000ms);
  EXPECT_TRUE(ok.has_value()) << (ok ? "" : ok.error().message);
  return out;
}

/// Every byte value, with the ones a cooked tty would eat (NUL, CR, LF, XON, XOFF, ^C, ^D)
/// present several times.
std::vector<std::uint8_t> binary_bytes() {
  std::vector<std::uint8_t> bytes{0x00, 0x0D, 0x11, 0x13, 0x0A, 0x0D, 0x0A, 0x03, 0x04, 0x1A, 0x7F, 0xFF, 0x00};
  for (int i = 0; i < 256; ++i) bytes.push_back(static_cast<std::uint8_t>(i));
  return bytes;
}

TEST(PtyPairTransport, RoundTripsBinaryBytesBothWaysUntranslated) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  const auto bytes = binary_bytes();

  ASSERT_TRUE(pair->host().write(bytes));
  EXPECT_EQ(read_n(pair->device(), bytes.size()), bytes);

  ASSERT_TRUE(pair->device().write(bytes));
  EXPECT_EQ(read_n(pair->host(), bytes.size()), bytes);

  // Nothing was echoed or added (no CR -> CR LF): both sides are empty now.
  std::array<std::uint8_t, 16> extra{};
  EXPECT_EQ(pair->host().read(extra, 50ms).value_or(99), 0U);
  EXPECT_EQ(pair->device().read(extra, 50ms).value_or(99), 0U);
}

TEST(PtyPairTransport, ReadTimesOutWithZeroBytes) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  std::array<std::uint8_t, 8> buffer{};
  auto n = pair->host().read(buffer, 30ms);
  ASSERT_TRUE(n) << n.error().message;
  EXPECT_EQ(*n, 0U);

  auto exact = pair->device().read_exactly(buffer, 30ms);
  ASSERT_FALSE(exact);
  EXPECT_EQ(exact.error().code, ErrorCode::Io);
  EXPECT_THAT(exact.error().message, HasSubstr("0 of 8 bytes"));
}

TEST(PtyPairTransport, ReadAfterThePeerClosedIsAnIoError) {
  {
    auto pair = PtyPair::open();
    ASSERT_TRUE(pair) << pair.error().message;
    pair->device().close();
    std::array<std::uint8_t, 8> buffer{};
    auto n = pair->host().read(buffer, 1000ms);
    ASSERT_FALSE(n);
    EXPECT_EQ(n.error().code, ErrorCode::Io);
    EXPECT_THAT(n.error().message, HasSubstr(pair->slave_path()));
  }
  {
    auto pair = PtyPair::open();
    ASSERT_TRUE(pair) << pair.error().message;
    pair->host().close();
    std::array<std::uint8_t, 8> buffer{};
    auto n = pair->device().read(buffer, 1000ms);
    ASSERT_FALSE(n);
    EXPECT_EQ(n.error().code, ErrorCode::Io);
  }
}

TEST(PtyPairTransport, ClosedTransportRefusesCalls) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  pair->host().close();
  pair->host().close();  // idempotent
  const std::array<std::uint8_t, 1> byte{0x42};
  auto w = pair->host().write(byte);
  ASSERT_FALSE(w);
  EXPECT_THAT(w.error().message, HasSubstr("closed"));
}

TEST(PtyPairTransport, ModemLinesBreakAndBaudArriveAsEventsOnTheDeviceSide) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  SerialTransport& host = pair->host();
  EXPECT_TRUE(host.is_pty());
  EXPECT_TRUE(pair->device().take_line_events().empty());

  ASSERT_TRUE(host.set_rts(true));
  ASSERT_TRUE(host.set_rts(false));
  ASSERT_TRUE(host.set_dtr(true));
  ASSERT_TRUE(host.send_break(250ms));
  ASSERT_TRUE(host.set_baud(921600));
  ASSERT_TRUE(host.set_baud(230400));
  using K = LineEvent::Kind;
  EXPECT_THAT(pair->device().take_line_events(),
              ElementsAre(LineEvent{K::Rts, 1}, LineEvent{K::Rts, 0}, LineEvent{K::Dtr, 1}, LineEvent{K::Break, 250},
                          LineEvent{K::Baud, 921600}, LineEvent{K::Baud, 230400}));
  EXPECT_TRUE(pair->device().take_line_events().empty());
  EXPECT_TRUE(host.take_line_events().empty());  // nothing went the other way

  // Bytes still flow after a baud change (a pty ignores the rate).
  const std::array<std::uint8_t, 3> bytes{0x52, 0x0D, 0x00};
  ASSERT_TRUE(host.write(bytes));
  EXPECT_THAT(read_n(pair->device(), 3), ElementsAre(0x52, 0x0D, 0x00));
}

TEST(PtyPairTransport, SlaveOpenedByPathReportsToTheSamePair) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  auto driver = SerialTransport::open(pair->slave_path(), 9600);
  ASSERT_TRUE(driver) << driver.error().message;
  EXPECT_TRUE((*driver)->is_pty());
  EXPECT_EQ((*driver)->name(), pair->slave_path());

  ASSERT_TRUE((*driver)->send_break(100ms));
  ASSERT_TRUE((*driver)->set_baud(115200));
  EXPECT_THAT(pair->device().take_line_events(),
              ElementsAre(LineEvent{LineEvent::Kind::Break, 100}, LineEvent{LineEvent::Kind::Baud, 115200}));

  const std::vector<std::uint8_t> cmd{'I', 'N', 'I', 'T', ':', 'E', '3', 'A', '5', 0x0D};
  ASSERT_TRUE((*driver)->write(cmd));
  EXPECT_EQ(read_n(pair->device(), cmd.size()), cmd);
}

TEST(PtyPairTransport, UnsupportedBaudIsRejectedNamingIt) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  auto r = pair->host().set_baud(14400);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(r.error().message, HasSubstr("14400"));
  EXPECT_TRUE(pair->device().take_line_events().empty());

  auto opened = SerialTransport::open(pair->slave_path(), 12345);
  ASSERT_FALSE(opened);
  EXPECT_THAT(opened.error().message, HasSubstr("12345"));

  auto b = pair->host().send_break(0ms);
  ASSERT_FALSE(b);
  EXPECT_EQ(b.error().code, ErrorCode::InvalidArgument);
}

TEST(PtyPairTransport, WritesOneMebibyteWhileThePeerReadsInAThread) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair) << pair.error().message;
  std::vector<std::uint8_t> bytes(std::size_t{1} << 20);
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<std::uint8_t>((i * 131U + i / 256U) & 0xFFU);

  std::vector<std::uint8_t> received;
  std::string reader_error;
  std::thread reader([&] {
    std::array<std::uint8_t, 4096> buffer{};
    while (received.size() < bytes.size()) {
      auto n = pair->host().read(buffer, 5000ms);
      if (!n || *n == 0) {
        reader_error = n ? "timeout" : n.error().message;
        return;
      }
      received.insert(received.end(), buffer.begin(), buffer.begin() + static_cast<std::ptrdiff_t>(*n));
    }
  });
  auto w = pair->device().write(bytes);
  reader.join();
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_EQ(reader_error, "");
  EXPECT_TRUE(received == bytes) << "received " << received.size() << " bytes, differing from what was sent";
}

TEST(SerialTransport, MissingPathIsAnErrorNamingIt) {
  auto t = SerialTransport::open("/dev/hybridtrack-no-such-tty", 9600);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, ErrorCode::Io);
  EXPECT_THAT(t.error().message, HasSubstr("/dev/hybridtrack-no-such-tty: cannot open: No such file or directory"));
}

TEST(SerialTransport, NonTerminalIsRefused) {
  auto t = SerialTransport::open("/dev/null", 9600);
  ASSERT_FALSE(t);
  EXPECT_THAT(t.error().message, HasSubstr("/dev/null: cannot open: not a terminal"));
}

TEST(TcpTransport, LoopbackRoundTripBothWays) {
  auto listener = TcpListener::listen("127.0.0.1", 0);
  ASSERT_TRUE(listener) << listener.error().message;
  ASSERT_NE(listener->port(), 0);

  auto client = TcpTransport::connect("127.0.0.1", listener->port(), 2000ms);
  ASSERT_TRUE(client) << client.error().message;
  EXPECT_EQ((*client)->name(), "127.0.0.1:" + std::to_string(listener->port()));
  auto server = listener->accept(2000ms);
  ASSERT_TRUE(server) << server.error().message;
  ASSERT_NE(*server, nullptr);

  const auto bytes = binary_bytes();
  ASSERT_TRUE((*client)->write(bytes));
  EXPECT_EQ(read_n(**server, bytes.size()), bytes);
  ASSERT_TRUE((*server)->write(bytes));
  EXPECT_EQ(read_n(**client, bytes.size()), bytes);

  // Serial-only calls are accepted and do nothing; an unsupported rate is still refused.
  EXPECT_TRUE((*client)->set_baud(115200));
  EXPECT_TRUE((*client)->set_rts(true));
  EXPECT_TRUE((*client)->send_break(10ms));
  EXPECT_FALSE((*client)->set_baud(14400));

  // The other end gone: the read says so.
  (*server)->close();
  std::array<std::uint8_t, 4> buffer{};
  auto n = (*client)->read(buffer, 2000ms);
  ASSERT_FALSE(n);
  EXPECT_EQ(n.error().code, ErrorCode::Io);
}

TEST(TcpTransport, WriteToAClosedPeerFailsWithoutSigpipe) {
  auto listener = TcpListener::listen("127.0.0.1", 0);
  ASSERT_TRUE(listener) << listener.error().message;
  auto client = TcpTransport::connect("127.0.0.1", listener->port(), 2000ms);
  ASSERT_TRUE(client) << client.error().message;
  auto server = listener->accept(2000ms);
  ASSERT_TRUE(server && *server != nullptr);
  (*server)->close();

  const std::vector<std::uint8_t> chunk(std::size_t{64} * 1024, 0x5A);
  Result<void> w;
  for (int i = 0; i < 100 && w; ++i) w = (*client)->write(chunk);  // the reset arrives after a write or two
  ASSERT_FALSE(w);
  EXPECT_EQ(w.error().code, ErrorCode::Io);
}

TEST(TcpTransport, ConnectToAClosedPortIsAnIoErrorNamingHostAndPort) {
  std::uint16_t port = 0;
  {
    auto listener = TcpListener::listen("127.0.0.1", 0);
    ASSERT_TRUE(listener) << listener.error().message;
    port = listener->port();
  }  // closed again: nobody listens there now
  auto client = TcpTransport::connect("127.0.0.1", port, 2000ms);
  ASSERT_FALSE(client);
  EXPECT_EQ(client.error().code, ErrorCode::Io);
  EXPECT_THAT(client.error().message, HasSubstr("127.0.0.1:" + std::to_string(port) + ": cannot connect"));
}

TEST(TcpTransport, AcceptWithoutClientReturnsNullAfterTimeout) {
  auto listener = TcpListener::listen("127.0.0.1", 0);
  ASSERT_TRUE(listener) << listener.error().message;
  auto none = listener->accept(20ms);
  ASSERT_TRUE(none) << none.error().message;
  EXPECT_EQ(*none, nullptr);
}

}  // namespace
}  // namespace hybridtrack::devices
