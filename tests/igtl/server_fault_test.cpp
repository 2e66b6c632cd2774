// The server against faulty clients (raw POSIX sockets): a wrong CRC, an unknown type, a
// huge body size, a bad header, half a message, a client that never reads, too many
// clients, a garbage flood, bad STT_ bodies, and protocol-v3 (header version 2) requests.
// After each fault a well-behaved libopenigtlink client must still get its poses.
#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "test_client.hpp"

namespace hybridtrack::igtl {
namespace {

using namespace testing;

std::vector<ToolPose> both_ok(double t) {
  return {tool_pose(0, t, TrackingStatus::Ok, Eigen::Vector3d(t, 1, 2)),
          tool_pose(1, t, TrackingStatus::Ok, Eigen::Vector3d(3, t, 4), -0.5)};
}

/// The well-behaved client gets the poses of a new set at time `t`.
void expect_served(Server& server, LibClient& good, double t) {
  const std::vector<ToolPose> set = both_ok(t);
  ASSERT_TRUE(server.publish(set));
  const std::uint64_t stamp = to_igtl_timestamp(t + kOffset);
  auto got = good.receive_until([&](const Received& r) {
    return r.type == "TRANSFORM" && r.device == "ProbeToReference" && r.timestamp == stamp;
  });
  ASSERT_TRUE(got) << "the well-behaved client did not get the poses of t = " << t;
  expect_matrix_is(got->back().matrix, set[1].T_ref_tool);
  EXPECT_TRUE(got->back().crc_ok);
}

/// "127.0.0.1:<port>" of the local end of `fd`, as the server names that client.
std::string local_address(int fd) {
  sockaddr_in a{};
  socklen_t n = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  return "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
}

std::size_t resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  std::size_t pages_total = 0, pages_resident = 0;
  statm >> pages_total >> pages_resident;
  return pages_resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

class ServerFault : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = start_server(options());
    ASSERT_TRUE(server_);
    ASSERT_TRUE(good_.connect(server_->port()));
    ASSERT_TRUE(wait_connected(*server_, 1));
  }
  virtual ServerOptions options() { return test_options(); }

  std::unique_ptr<Server> server_;
  LibClient good_;
};

TEST_F(ServerFault, WrongCrcIsSkippedAndTheNextRequestAnswered) {
  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  ASSERT_TRUE(raw.send(raw_message("GET_STATUS", "StylusToReference", {}, 1, 0x1234)));
  ASSERT_TRUE(raw.send(raw_message("GET_TRANS", "", {1, 2, 3, 4}, 1, 99)));
  ASSERT_TRUE(raw.send(raw_message("GET_STATUS", "ProbeToReference", {})));
  auto reply = raw.receive();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->header.type, "STATUS");
  EXPECT_EQ(reply->header.device, "ProbeToReference");
  EXPECT_EQ(reply->header.version, 1);
  const ServerStats s = server_->stats();
  EXPECT_EQ(s.bad_crc, 2u);
  EXPECT_EQ(s.requests, 1u);
  EXPECT_EQ(s.clients_connected, 2u);
  expect_served(*server_, good_, 1.0);
}

TEST_F(ServerFault, UnknownTypesAreSkippedWithTheirBodies) {
  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  Bytes body(1000);
  for (std::size_t k = 0; k < body.size(); ++k) body[k] = static_cast<std::uint8_t>(k * 7);
  ASSERT_TRUE(raw.send(raw_message("FOOBAR", "x", body)));
  ASSERT_TRUE(raw.send(raw_message("TRANSFORM", "ClientTool", Bytes(48, 0))));  // a type we do not consume
  ASSERT_TRUE(raw.send(raw_message("GET_STATUS", "StylusToReference", {})));
  auto reply = raw.receive();
  ASSERT_TRUE(reply);
  EXPECT_EQ(reply->header.type, "STATUS");
  EXPECT_EQ(reply->header.device, "StylusToReference");
  EXPECT_EQ(server_->stats().unknown_type, 2u);
  EXPECT_EQ(server_->stats().requests, 1u);
  expect_served(*server_, good_, 2.0);
}

TEST_F(ServerFault, AHugeBodySizeClosesTheClientWithoutAllocating) {
  const std::size_t before = resident_bytes();
  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  ASSERT_TRUE(raw.send(raw_message("GET_STATUS", "", {}, 1, 0, std::uint64_t{1} << 40)));
  EXPECT_TRUE(raw.closed_by_server());
  EXPECT_TRUE(wait_connected(*server_, 1));
  EXPECT_EQ(server_->stats().oversized, 1u);
  EXPECT_LT(resident_bytes(), before + (64u << 20));
  expect_served(*server_, good_, 3.0);
}

TEST_F(ServerFault, BadHeadersCloseTheClient) {
  RawClient version;
  ASSERT_TRUE(version.connect(server_->port()));
  ASSERT_TRUE(version.send(raw_message("GET_STATUS", "", {}, 9)));
  EXPECT_TRUE(version.closed_by_server());
  RawClient control;
  ASSERT_TRUE(control.connect(server_->port()));
  Bytes bad_type = raw_message("GET_STATUS", "", {});
  bad_type[4] = 0x07;
  ASSERT_TRUE(control.send(bad_type));
  EXPECT_TRUE(control.closed_by_server());
  EXPECT_TRUE(wait_connected(*server_, 1));
  EXPECT_EQ(server_->stats().bad_header, 2u);
  expect_served(*server_, good_, 4.0);
}

TEST_F(ServerFault, HalfAMessageThenCloseIsDiscardedQuietly) {
  RawClient half_header;
  ASSERT_TRUE(half_header.connect(server_->port()));
  const Bytes message = raw_message("STT_TDATA", "", stt_body(0));
  ASSERT_TRUE(half_header.send(Bytes(message.begin(), message.begin() + 20)));
  RawClient half_body;
  ASSERT_TRUE(half_body.connect(server_->port()));
  ASSERT_TRUE(half_body.send(Bytes(message.begin(), message.begin() + 70)));
  ASSERT_TRUE(wait_connected(*server_, 3));
  half_header.close();
  half_body.close();
  EXPECT_TRUE(wait_connected(*server_, 1));
  const ServerStats s = server_->stats();
  EXPECT_EQ(s.bad_header + s.bad_crc + s.oversized + s.unknown_type + s.bad_body + s.requests, 0u);
  expect_served(*server_, good_, 5.0);
}

class StuckClient : public ServerFault {
 protected:
  ServerOptions options() override {
    ServerOptions o = test_options();
    o.client_queue_messages = 32;
    return o;
  }
};

TEST_F(StuckClient, LosesItsOldestMessagesWhileOthersGetEverything) {
  RawClient stuck;  // never reads; a small receive window
  ASSERT_TRUE(stuck.connect(server_->port(), 4096));
  ASSERT_TRUE(wait_connected(*server_, 2));

  std::atomic<long> newest{-1};  // the newest stylus x (= set index) the good client got
  std::atomic<bool> gap{false};
  std::atomic<bool> done{false};
  std::thread reader([&] {
    long expected = 0;
    while (!done.load()) {
      auto r = good_.receive(200ms);
      if (!r) continue;
      if (r->type != "TRANSFORM" || r->device != "StylusToReference") continue;
      const auto x = std::lround(r->matrix(0, 3));
      if (x != expected) gap.store(true);
      expected = x + 1;
      newest.store(x);
    }
  });
  // Publish until the stuck client's queue has dropped for a while, letting the good client
  // keep up every 50 sets; publish() returning each time is the point, not its speed.
  constexpr long kMinSets = 1000, kMaxSets = 200000;
  long published = 0;
  bool kept_up = true;
  for (; published < kMaxSets; ++published) {
    const double t = static_cast<double>(published) * 0.001;
    const std::vector<ToolPose> set{
        tool_pose(0, t, TrackingStatus::Ok, Eigen::Vector3d(static_cast<double>(published), 0, 0))};
    EXPECT_TRUE(server_->publish(set));
    if (published % 50 == 49) {
      kept_up = wait_until([&] { return newest.load() >= published; });
      if (!kept_up) break;
      if (published >= kMinSets && server_->stats().messages_dropped > 0) {
        ++published;
        break;
      }
    }
  }
  done.store(true);
  reader.join();
  EXPECT_TRUE(kept_up) << "the good client fell behind at set " << published;
  EXPECT_FALSE(gap.load()) << "the good client missed a TRANSFORM";
  EXPECT_EQ(newest.load(), published - 1);
  const ServerStats s = server_->stats();
  EXPECT_GT(s.messages_dropped, 0u);
  EXPECT_EQ(s.frames_dropped, 0u);
  EXPECT_EQ(s.frames_published, static_cast<std::uint64_t>(published));
  EXPECT_EQ(s.clients_connected, 2u);  // slow is not faulty: the stuck client stays
  server_->stop();
}

class MaxClients : public ServerFault {
 protected:
  ServerOptions options() override {
    ServerOptions o = test_options();
    o.max_clients = 3;
    return o;
  }
};

TEST_F(MaxClients, ConnectionsBeyondTheLimitAreClosedAtOnce) {
  RawClient a, b;
  ASSERT_TRUE(a.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  ASSERT_TRUE(b.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 3));
  std::array<RawClient, 4> extra;
  for (RawClient& c : extra) {
    ASSERT_TRUE(c.connect(server_->port()));  // the kernel completes the handshake ...
    EXPECT_TRUE(c.closed_by_server());        // ... then the server closes it
  }
  EXPECT_EQ(server_->stats().clients_refused, 4u);
  EXPECT_EQ(server_->stats().clients_connected, 3u);
  expect_served(*server_, good_, 6.0);
  a.close();
  ASSERT_TRUE(wait_connected(*server_, 2));
  RawClient late;
  ASSERT_TRUE(late.connect(server_->port()));
  EXPECT_TRUE(wait_connected(*server_, 3));
  EXPECT_EQ(server_->stats().clients_accepted, 4u);
}

TEST_F(MaxClients, HundredsOfConnectionsAreRefusedWhileTheClientsInKeepBeingServed) {
  std::vector<RawClient> crowd(300);
  std::size_t connected = 0;
  for (RawClient& c : crowd) connected += c.connect(server_->port()) ? 1 : 0;
  EXPECT_EQ(connected, crowd.size());
  ASSERT_TRUE(wait_connected(*server_, 3));
  // The good client (in from the start) still gets every pose set.
  expect_served(*server_, good_, 7.0);
  EXPECT_EQ(server_->stats().clients_connected, 3u);
  // Every connection beyond the limit is accepted and closed, as the server gets to it.
  EXPECT_TRUE(wait_until([&] { return server_->stats().clients_refused >= crowd.size() - 2; }))
      << server_->stats().clients_refused << " refused";
  for (RawClient& c : crowd) c.close();
  ASSERT_TRUE(wait_connected(*server_, 1));
  expect_served(*server_, good_, 8.0);
}

TEST_F(ServerFault, GarbageFloodIsClosedAndItsWarningsAreLimited) {
  const auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(5000);
  sink->set_pattern("%v");
  const std::shared_ptr<spdlog::logger> previous = spdlog::default_logger();
  // The default logger is swapped only while no server thread runs (spdlog does not guard
  // the swap against a thread logging through it): a server of its own for this test.
  server_.reset();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("igtl_test", sink));
  server_ = start_server(options());
  ASSERT_TRUE(server_);
  LibClient good;
  ASSERT_TRUE(good.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 1));

  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  const std::string address = local_address(raw.fd());
  Bytes flood;
  const Bytes bad = raw_message("GET_STATUS", "", {}, 1, 0xBAD);
  for (int k = 0; k < 1500; ++k) flood.insert(flood.end(), bad.begin(), bad.end());
  (void)raw.send(flood);  // the server may close before taking all of it
  EXPECT_TRUE(raw.closed_by_server());
  EXPECT_TRUE(wait_connected(*server_, 1));
  expect_served(*server_, good, 7.0);
  EXPECT_EQ(server_->stats().bad_crc, 1000u);  // closed at the 1000th faulty message
  server_.reset();
  spdlog::set_default_logger(previous);

  std::vector<std::string> lines;
  for (std::string line : sink->last_formatted()) {
    while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
    if (line.find(address) != std::string::npos) lines.push_back(line);
  }
  std::vector<std::string> crc_lines;
  for (const std::string& line : lines) {
    if (line.find("wrong CRC") != std::string::npos) crc_lines.push_back(line);
  }
  ASSERT_FALSE(crc_lines.empty());
  EXPECT_EQ(crc_lines.front(), "igtl: client " + address + ": wrong CRC in GET_STATUS (body 0 bytes): message skipped");
  // The first 10, then every 100th (100 ... 1000); besides them only "connected" and "closing".
  EXPECT_EQ(crc_lines.size(), 10u + 10u);
  EXPECT_LE(lines.size(), crc_lines.size() + 2);
  EXPECT_NE(lines.back().find("1000 faulty messages: closing"), std::string::npos) << lines.back();
}

TEST_F(ServerFault, BadSttBodiesAreAnsweredWithStatusOne) {
  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  ASSERT_TRUE(raw.send(raw_message("STT_TDATA", "", Bytes(10, 0))));
  Bytes v3 = Bytes{0, 12, 0, 0, 0, 0, 0x10, 0, 0, 0, 0, 0};  // claims 4096 bytes of metadata
  ASSERT_TRUE(raw.send(raw_message("STT_QTDATA", "", v3, 2)));
  auto first = raw.receive();
  auto second = raw.receive();
  ASSERT_TRUE(first && second);
  EXPECT_EQ(first->header.type, "RTS_TDATA");
  ASSERT_EQ(first->body.size(), 1u);
  EXPECT_EQ(first->body[0], 1);
  EXPECT_EQ(second->header.type, "RTS_QTDATA");
  EXPECT_EQ(second->body[0], 1);
  EXPECT_EQ(server_->stats().bad_body, 2u);
  // Streaming did not start: the next set brings TRANSFORMs only.
  ASSERT_TRUE(server_->publish(both_ok(8.0)));
  for (int k = 0; k < 4; ++k) {  // STATUS, TRANSFORM per tool
    auto m = raw.receive();
    ASSERT_TRUE(m);
    EXPECT_TRUE(m->header.type == "STATUS" || m->header.type == "TRANSFORM") << m->header.type;
  }
  expect_served(*server_, good_, 9.0);
}

TEST_F(ServerFault, Version2RequestsAreAnsweredWithVersion1) {
  RawClient raw;
  ASSERT_TRUE(raw.connect(server_->port()));
  ASSERT_TRUE(wait_connected(*server_, 2));
  // Protocol v3 body: extended header (size 12, no metadata, message id 7), content.
  Bytes body{0, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 7};
  const Bytes stt = stt_body(0);
  body.insert(body.end(), stt.begin(), stt.end());
  ASSERT_TRUE(raw.send(raw_message("STT_TDATA", "", body, 2)));
  ASSERT_TRUE(raw.send(raw_message("GET_STATUS", "StylusToReference", Bytes{0, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 8}, 2)));
  auto rts = raw.receive();
  ASSERT_TRUE(rts);
  EXPECT_EQ(rts->header.type, "RTS_TDATA");
  EXPECT_EQ(rts->header.version, 1);
  EXPECT_EQ(rts->body.at(0), 0);
  auto status = raw.receive();
  ASSERT_TRUE(status);
  EXPECT_EQ(status->header.type, "STATUS");
  EXPECT_EQ(status->header.version, 1);
  ASSERT_TRUE(server_->publish(both_ok(10.0)));
  std::optional<RawClient::Message> tdata;
  for (int k = 0; k < 5 && !tdata; ++k) {
    auto m = raw.receive();
    ASSERT_TRUE(m);
    EXPECT_EQ(m->header.version, 1);
    if (m->header.type == "TDATA") tdata = std::move(m);
  }
  ASSERT_TRUE(tdata);
  auto elements = decode_tdata(tdata->body);
  ASSERT_TRUE(elements) << elements.error().message;
  ASSERT_EQ(elements->size(), 2u);
  EXPECT_EQ((*elements)[1].name, "ProbeToReference");
  EXPECT_EQ(server_->stats().requests, 2u);
  expect_served(*server_, good_, 11.0);
}

}  // namespace
}  // namespace hybridtrack::igtl
