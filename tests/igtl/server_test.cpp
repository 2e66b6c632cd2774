// The OpenIGTLink server with well-behaved clients built on libopenigtlink: STATUS then
// TRANSFORM per tool (CRC checked by the library), the valid-only rule, TDATA / QTDATA
// streaming at the asked resolution, GET_ answers, the rate cap, many clients, and start-up
// errors. Every wait has a timeout of a few seconds; the "last" message of a sequence is a
// marker pose whose TRANSFORM ends it, so nothing relies on sleeping.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "support/allocation_probe.hpp"
#include "test_client.hpp"

namespace hybridtrack::igtl {
namespace {

using namespace testing;

const Eigen::Vector3d kStylusAt(10, 20, 30);
const Eigen::Vector3d kProbeAt(-5, 15, 250);

/// A set of both tools at time t.
std::vector<ToolPose> both(double t, TrackingStatus stylus = TrackingStatus::Ok,
                           TrackingStatus probe = TrackingStatus::Ok) {
  return {tool_pose(0, t, stylus, kStylusAt + Eigen::Vector3d(t, 0, 0)),
          tool_pose(1, t, probe, kProbeAt + Eigen::Vector3d(0, t, 0), -0.8)};
}

bool is_transform_of(const Received& r, const std::string& device, double t) {
  return r.type == "TRANSFORM" && r.device == device && r.timestamp == to_igtl_timestamp(t + kOffset);
}

std::size_t count(const std::vector<Received>& messages, const std::string& type, const std::string& device = "") {
  return static_cast<std::size_t>(std::count_if(messages.begin(), messages.end(), [&](const Received& r) {
    return r.type == type && (device.empty() || r.device == device);
  }));
}

TEST(Server, SendsStatusThenTransformOfEveryTool) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));

  std::vector<ToolPose> set = both(12.25);
  set[0].flags = kFlagOccluded | kFlagHandOver;
  ASSERT_TRUE(server->publish(set));
  auto first = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 12.25); });
  ASSERT_TRUE(first);
  ASSERT_EQ(first->size(), 4u);
  const std::array<std::pair<const char*, const char*>, 4> expected{{{"STATUS", "StylusToReference"},
                                                                     {"TRANSFORM", "StylusToReference"},
                                                                     {"STATUS", "ProbeToReference"},
                                                                     {"TRANSFORM", "ProbeToReference"}}};
  for (std::size_t k = 0; k < 4; ++k) {
    const Received& r = (*first)[k];
    EXPECT_EQ(r.type, expected[k].first) << k;
    EXPECT_EQ(r.device, expected[k].second) << k;
    EXPECT_TRUE(r.crc_ok);
    EXPECT_EQ(r.timestamp, to_igtl_timestamp(12.25 + kOffset));
  }
  const Received& status = (*first)[0];
  EXPECT_EQ(status.code, 1);
  EXPECT_EQ(status.error_name, "OK");
  EXPECT_EQ(status.status_text, "source=fused bound_mm=0.420 flags=occluded,hand_over");
  EXPECT_EQ((*first)[2].status_text, "source=fused bound_mm=0.420 flags=none");
  expect_matrix_is((*first)[1].matrix, set[0].T_ref_tool);
  expect_matrix_is((*first)[3].matrix, set[1].T_ref_tool);

  // Same statuses again: TRANSFORMs only.
  const std::vector<ToolPose> next = both(12.5);
  ASSERT_TRUE(server->publish(next));
  auto second = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 12.5); });
  ASSERT_TRUE(second);
  ASSERT_EQ(second->size(), 2u);
  EXPECT_TRUE(is_transform_of((*second)[0], "StylusToReference", 12.5));
  expect_matrix_is((*second)[0].matrix, next[0].T_ref_tool);

  const ServerStats s = server->stats();
  EXPECT_EQ(s.frames_published, 2u);
  EXPECT_EQ(s.frames_dropped, 0u);
  EXPECT_TRUE(wait_until([&] { return server->stats().messages_sent == 6; }));
  EXPECT_EQ(server->stats().messages_queued, 6u);
  // STATUS bodies: 30 bytes, the text, a NUL.
  EXPECT_EQ(server->stats().bytes_sent, 4u * (58 + 48) + (58 + 30 + 52 + 1) + (58 + 30 + 38 + 1));
}

TEST(Server, ValidTransformsOnlyOmitsNonOkPosesButStatusReportsTheChange) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  ASSERT_TRUE(server->publish(both(1.0)));
  ASSERT_TRUE(client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 1.0); }));

  std::vector<ToolPose> distorted = both(2.0, TrackingStatus::Distorted);
  distorted[0].flags = kFlagEmDistorted;
  distorted[0].source = Source::Em;
  ASSERT_TRUE(server->publish(distorted));
  ASSERT_TRUE(server->publish(both(3.0, TrackingStatus::Distorted)));
  ASSERT_TRUE(server->publish(both(4.0)));
  auto got = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 4.0); });
  ASSERT_TRUE(got);
  // t=2: STATUS(stylus DISTORTED), TRANSFORM(probe); t=3: TRANSFORM(probe);
  // t=4: STATUS(stylus OK), TRANSFORM(stylus), TRANSFORM(probe).
  ASSERT_EQ(got->size(), 6u);
  EXPECT_EQ((*got)[0].type, "STATUS");
  EXPECT_EQ((*got)[0].device, "StylusToReference");
  EXPECT_EQ((*got)[0].code, static_cast<int>(StatusCode::UnknownError));
  EXPECT_EQ((*got)[0].error_name, "DISTORTED");
  EXPECT_EQ((*got)[0].status_text, "source=em bound_mm=0.420 flags=em_distorted");
  EXPECT_EQ((*got)[0].timestamp, to_igtl_timestamp(2.0 + kOffset));
  EXPECT_TRUE(is_transform_of((*got)[1], "ProbeToReference", 2.0));
  EXPECT_TRUE(is_transform_of((*got)[2], "ProbeToReference", 3.0));
  EXPECT_EQ((*got)[3].type, "STATUS");
  EXPECT_EQ((*got)[3].code, 1);
  EXPECT_TRUE(is_transform_of((*got)[4], "StylusToReference", 4.0));
  EXPECT_EQ(count(*got, "TRANSFORM", "StylusToReference"), 1u);
}

TEST(Server, SendsEveryTransformWhenNotValidOnly) {
  ServerOptions o = test_options();
  o.valid_transforms_only = false;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  const std::vector<ToolPose> set = both(5.0, TrackingStatus::Uncertain, TrackingStatus::OutOfVolume);
  ASSERT_TRUE(server->publish(set));
  auto got = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 5.0); });
  ASSERT_TRUE(got);
  ASSERT_EQ(got->size(), 4u);
  EXPECT_EQ((*got)[0].code, static_cast<int>(StatusCode::NotReady));
  EXPECT_EQ((*got)[0].error_name, "UNCERTAIN");
  expect_matrix_is((*got)[1].matrix, set[0].T_ref_tool);
  EXPECT_EQ((*got)[2].code, static_cast<int>(StatusCode::Overflow));
  EXPECT_EQ((*got)[2].error_name, "OUT_OF_VOLUME");
}

TEST(Server, NewClientGetsTheCurrentStatusOfEveryToolAtOnce) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient first;  // shows when the pose set has been handled
  ASSERT_TRUE(first.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  ASSERT_TRUE(server->publish(both(1.0, TrackingStatus::Ok, TrackingStatus::Missing)));
  ASSERT_TRUE(
      first.receive_until([](const Received& r) { return r.type == "STATUS" && r.device == "ProbeToReference"; }));
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  auto a = client.receive();
  auto b = client.receive();
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->type, "STATUS");
  EXPECT_EQ(a->device, "StylusToReference");
  EXPECT_EQ(a->code, 1);
  EXPECT_EQ(b->type, "STATUS");
  EXPECT_EQ(b->device, "ProbeToReference");
  EXPECT_EQ(b->code, static_cast<int>(StatusCode::NotPresent));
  EXPECT_EQ(b->error_name, "MISSING");
  EXPECT_EQ(b->timestamp, to_igtl_timestamp(1.0 + kOffset));
}

TEST(Server, TdataStreamsOkToolsAtTheResolutionUntilStopped) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  ASSERT_TRUE(client.start_tdata(100));
  auto rts = client.receive();
  ASSERT_TRUE(rts);
  EXPECT_EQ(rts->type, "RTS_TDATA");
  EXPECT_EQ(rts->rts_status, 0);

  // 50 ms apart, the probe Missing: TDATA at t = 0, 0.1, 0.2, 0.3, 0.4 with the stylus only.
  for (int k = 0; k < 10; ++k)
    ASSERT_TRUE(server->publish(both(0.05 * k, TrackingStatus::Ok, TrackingStatus::Missing)));
  // No Ok tool: no TDATA at all.
  ASSERT_TRUE(server->publish(both(0.6, TrackingStatus::Missing, TrackingStatus::Missing)));
  ASSERT_TRUE(server->publish(both(9.0, TrackingStatus::Missing, TrackingStatus::Ok)));  // marker
  // A set's TDATA follows its STATUS and TRANSFORM messages.
  auto got = client.receive_until(
      [](const Received& r) { return r.type == "TDATA" && r.timestamp == to_igtl_timestamp(9.0 + kOffset); });
  ASSERT_TRUE(got);
  std::vector<Received> tdata;
  std::copy_if(got->begin(), got->end(), std::back_inserter(tdata),
               [](const Received& r) { return r.type == "TDATA"; });
  ASSERT_EQ(tdata.size(), 6u);  // t = 0, 0.1, 0.2, 0.3, 0.4 and the marker's probe at 9
  for (std::size_t k = 0; k < 5; ++k) {
    const double t = 0.1 * static_cast<double>(k);
    EXPECT_EQ(tdata[k].device, "hybridtrack");
    EXPECT_NEAR(from_igtl_timestamp(tdata[k].timestamp), t + kOffset, 1e-6);
    ASSERT_EQ(tdata[k].elements.size(), 1u);
    EXPECT_EQ(tdata[k].elements[0].name, "StylusToReference");
    EXPECT_EQ(tdata[k].elements[0].type, 2);
    expect_matrix_is(tdata[k].elements[0].matrix,
                     tool_pose(0, t, TrackingStatus::Ok, kStylusAt + Eigen::Vector3d(t, 0, 0)).T_ref_tool);
  }
  ASSERT_EQ(tdata[5].elements.size(), 1u);
  EXPECT_EQ(tdata[5].elements[0].name, "ProbeToReference");

  ASSERT_TRUE(client.stop_tdata());
  auto stopped = client.receive();
  ASSERT_TRUE(stopped);
  EXPECT_EQ(stopped->type, "RTS_TDATA");
  EXPECT_EQ(stopped->rts_status, 0);
  ASSERT_TRUE(wait_until([&] { return server->stats().requests == 2; }));
  for (int k = 0; k < 5; ++k) ASSERT_TRUE(server->publish(both(10.0 + k)));
  auto after = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 14.0); });
  ASSERT_TRUE(after);
  EXPECT_EQ(count(*after, "TDATA"), 0u);
}

TEST(Server, QtdataStreamsEverySetAtResolutionZero) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  ASSERT_TRUE(client.start_qtdata(0));
  auto rts = client.receive();
  ASSERT_TRUE(rts);
  EXPECT_EQ(rts->type, "RTS_QTDATA");
  EXPECT_EQ(rts->rts_status, 0);
  for (int k = 0; k < 4; ++k) ASSERT_TRUE(server->publish(both(1.0 + 0.001 * k)));
  const double t_last = 1.0 + 0.001 * 3;
  auto got = client.receive_until(
      [&](const Received& r) { return r.type == "QTDATA" && r.timestamp == to_igtl_timestamp(t_last + kOffset); });
  ASSERT_TRUE(got);
  EXPECT_EQ(count(*got, "QTDATA"), 4u);
  const Received& last = got->back();
  ASSERT_EQ(last.elements.size(), 2u);
  EXPECT_EQ(last.elements[0].name, "StylusToReference");
  EXPECT_EQ(last.elements[1].name, "ProbeToReference");
  const std::vector<ToolPose> expected = both(t_last);
  expect_matrix_is(last.elements[0].matrix, expected[0].T_ref_tool);
  expect_matrix_is(last.elements[1].matrix, expected[1].T_ref_tool);
  EXPECT_EQ(count(*got, "TDATA"), 0u);  // only what was asked for

  ASSERT_TRUE(client.stop_qtdata());
  auto stopped = client.receive_until([](const Received& r) { return r.type == "RTS_QTDATA"; });
  ASSERT_TRUE(stopped);
  ASSERT_TRUE(server->publish(both(2.0)));
  auto after = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 2.0); });
  ASSERT_TRUE(after);
  EXPECT_EQ(count(*after, "QTDATA"), 0u);
}

TEST(Server, AnswersGetTransAndGetStatus) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));

  // Before any pose: the tools are Invalid.
  ASSERT_TRUE(client.get_status("StylusToReference"));
  auto early = client.receive();
  ASSERT_TRUE(early);
  EXPECT_EQ(early->type, "STATUS");
  EXPECT_EQ(early->error_name, "INVALID");
  EXPECT_EQ(early->timestamp, 0u);

  const std::vector<ToolPose> set = both(7.0, TrackingStatus::Ok, TrackingStatus::Stale);
  ASSERT_TRUE(server->publish(set));
  ASSERT_TRUE(
      client.receive_until([](const Received& r) { return r.type == "STATUS" && r.device == "ProbeToReference"; }));

  ASSERT_TRUE(client.get_trans("StylusToReference"));
  auto trans = client.receive();
  ASSERT_TRUE(trans);
  EXPECT_TRUE(is_transform_of(*trans, "StylusToReference", 7.0));
  expect_matrix_is(trans->matrix, set[0].T_ref_tool);

  ASSERT_TRUE(client.get_trans("ProbeToReference"));  // Stale: its STATUS instead
  auto stale = client.receive();
  ASSERT_TRUE(stale);
  EXPECT_EQ(stale->type, "STATUS");
  EXPECT_EQ(stale->code, static_cast<int>(StatusCode::TimeOut));
  EXPECT_EQ(stale->error_name, "STALE");

  ASSERT_TRUE(client.get_trans(""));  // every tool
  auto all_trans = client.receive_until([](const Received& r) { return r.device == "ProbeToReference"; });
  ASSERT_TRUE(all_trans);
  ASSERT_EQ(all_trans->size(), 2u);
  EXPECT_EQ((*all_trans)[0].type, "TRANSFORM");
  EXPECT_EQ((*all_trans)[1].type, "STATUS");

  ASSERT_TRUE(client.get_trans("NoSuchTool"));
  auto missing = client.receive();
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->type, "STATUS");
  EXPECT_EQ(missing->device, "NoSuchTool");
  EXPECT_EQ(missing->code, static_cast<int>(StatusCode::NotFound));
  EXPECT_EQ(missing->error_name, "NOT_FOUND");
  EXPECT_EQ(missing->status_text, "no tool named 'NoSuchTool'");
  EXPECT_EQ(missing->timestamp, to_igtl_timestamp(7.0 + kOffset));

  for (const char* everyone : {"", "hybridtrack"}) {
    ASSERT_TRUE(client.get_status(everyone));
    auto all = client.receive_until([](const Received& r) { return r.device == "ProbeToReference"; });
    ASSERT_TRUE(all) << everyone;
    ASSERT_EQ(all->size(), 2u);
    EXPECT_EQ((*all)[0].device, "StylusToReference");
    EXPECT_EQ((*all)[0].code, 1);
    EXPECT_EQ((*all)[1].code, static_cast<int>(StatusCode::TimeOut));
  }
  ASSERT_TRUE(client.get_status("ProbeToReference"));
  auto one = client.receive();
  ASSERT_TRUE(one);
  EXPECT_EQ(one->device, "ProbeToReference");
  ASSERT_TRUE(client.get_status("Nobody"));
  auto nobody = client.receive();
  ASSERT_TRUE(nobody);
  EXPECT_EQ(nobody->code, static_cast<int>(StatusCode::NotFound));
  EXPECT_EQ(nobody->device, "Nobody");
  EXPECT_EQ(server->stats().requests, 9u);
}

TEST(Server, CapsTheTransformRatePerTool) {
  ServerOptions o = test_options();
  o.max_rate_hz = 10.0;
  auto server = start_server(o);
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  for (int k = 0; k < 30; ++k) ASSERT_TRUE(server->publish(both(0.01 * k)));  // 100 Hz for 0.3 s
  ASSERT_TRUE(server->publish(both(5.0)));
  auto got = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 5.0); });
  ASSERT_TRUE(got);
  std::vector<double> times;
  for (const Received& r : *got) {
    if (r.type == "TRANSFORM" && r.device == "StylusToReference")
      times.push_back(from_igtl_timestamp(r.timestamp) - kOffset);
  }
  ASSERT_EQ(times.size(), 4u);  // 0, 0.1, 0.2 and 5
  EXPECT_NEAR(times[0], 0.0, 1e-6);
  EXPECT_NEAR(times[1], 0.1, 1e-6);
  EXPECT_NEAR(times[2], 0.2, 1e-6);
  EXPECT_EQ(count(*got, "TRANSFORM", "ProbeToReference"), 4u);
}

TEST(Server, EightClientsAllGetEveryMessage) {
  auto server = start_server();
  ASSERT_TRUE(server);
  std::vector<std::unique_ptr<LibClient>> clients;
  for (int k = 0; k < 8; ++k) {
    clients.push_back(std::make_unique<LibClient>());
    ASSERT_TRUE(clients.back()->connect(server->port()));
  }
  ASSERT_TRUE(wait_connected(*server, 8));
  constexpr int kSets = 50;
  for (int k = 0; k < kSets; ++k) ASSERT_TRUE(server->publish(both(1.0 + k)));
  for (auto& client : clients) {
    auto got = client->receive_until(
        [](const Received& r) { return is_transform_of(r, "ProbeToReference", 1.0 + kSets - 1); });
    ASSERT_TRUE(got);
    ASSERT_EQ(got->size(), 2u + 2u * kSets);
    int k = 0;
    for (const Received& r : *got) {
      if (r.type != "TRANSFORM" || r.device != "StylusToReference") continue;
      EXPECT_TRUE(is_transform_of(r, "StylusToReference", 1.0 + k)) << k;
      ++k;
    }
    EXPECT_EQ(k, kSets);
  }
  EXPECT_EQ(server->stats().messages_dropped, 0u);
  EXPECT_EQ(server->stats().clients_accepted, 8u);
}

TEST(Server, PortInUseIsAnIoErrorNamingHostAndPort) {
  auto first = start_server();
  ASSERT_TRUE(first);
  ServerOptions o = test_options();
  o.port = first->port();
  auto second = Server::start(o);
  ASSERT_FALSE(second);
  EXPECT_EQ(second.error().code, ErrorCode::Io);
  EXPECT_NE(second.error().message.find("127.0.0.1:" + std::to_string(first->port())), std::string::npos)
      << second.error().message;
  EXPECT_NE(second.error().message.find("in use"), std::string::npos) << second.error().message;
}

TEST(Server, StartRejectsBadOptions) {
  const auto rejected = [](ServerOptions o, const std::string& word) {
    auto r = Server::start(std::move(o));
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
    EXPECT_NE(r.error().message.find(word), std::string::npos) << r.error().message;
  };
  ServerOptions o = test_options();
  o.host = "localhost";
  rejected(o, "localhost");
  o = test_options();
  o.device_names = {"A", "A"};
  rejected(o, "twice");
  o.device_names = {"ABCDEFGHIJKLMNOPQRSTU"};
  rejected(o, "21 characters");
  o.device_names = {"ABCDEFGHIJKLMNOPQRS1", "ABCDEFGHIJKLMNOPQRS2"};
  rejected(o, "first 19");
  o.device_names = {"hybridtrack"};
  rejected(o, "tracker_name");
  o = test_options();
  o.max_rate_hz = -1.0;
  rejected(o, "max_rate_hz");
  o = test_options();
  o.client_queue_messages = 0;
  rejected(o, "client_queue_messages");
  o = test_options();
  o.max_body_bytes = 10;
  rejected(o, "max_body_bytes");
}

TEST(Server, StopIsIdempotentAndDeliversWhatWasQueued) {
  auto server = start_server();
  ASSERT_TRUE(server);
  LibClient client;
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  for (int k = 0; k < 20; ++k) (void)server->publish(both(1.0 + k));
  server->stop();
  server->stop();
  EXPECT_FALSE(server->publish(both(100.0)));
  auto got = client.receive_until([](const Received& r) { return is_transform_of(r, "ProbeToReference", 20.0); });
  ASSERT_TRUE(got);
  EXPECT_EQ(got->size(), 2u + 40u);
  EXPECT_FALSE(client.receive(500ms));  // then the server closed the connection
  EXPECT_EQ(server->stats().clients_connected, 0u);
}

TEST(Server, SteadyStateDoesNotAllocatePerPoseSet) {
  auto server = start_server();
  ASSERT_TRUE(server);
  RawClient client;  // drained with plain recv(): no allocation on this thread either
  ASSERT_TRUE(client.connect(server->port()));
  ASSERT_TRUE(wait_connected(*server, 1));
  ASSERT_TRUE(client.send(raw_message("STT_TDATA", "", stt_body(0))));
  ASSERT_TRUE(client.send(raw_message("STT_QTDATA", "", stt_body(0))));
  ASSERT_TRUE(wait_until([&] { return server->stats().requests == 2; }));

  std::vector<ToolPose> set = both(0.0);
  std::vector<std::uint8_t> sink(1 << 20);
  std::uint64_t published = 0;
  // Publishes `n` sets (a status change every 10th) and reads until all is sent; false on a
  // timeout. Per set: TRANSFORM x2, TDATA, QTDATA, and a STATUS on each change.
  const auto run = [&](int n) {
    for (int k = 0; k < n; ++k) {
      ++published;
      const double t = static_cast<double>(published) * 0.01;
      for (ToolPose& p : set) p.t_s = t;
      set[1].status = published % 10 == 0 ? TrackingStatus::Uncertain : TrackingStatus::Ok;
      (void)server->publish(set);
      while (::recv(client.fd(), sink.data(), sink.size(), MSG_DONTWAIT) > 0) {
      }
    }
    const auto deadline = std::chrono::steady_clock::now() + kPatience;
    for (;;) {
      const ServerStats s = server->stats();
      const std::uint64_t handled = published - s.frames_dropped;  // pose sets the server thread saw
      if (s.messages_sent == s.messages_queued && s.messages_queued + s.messages_dropped >= 4 * handled) return true;
      if (std::chrono::steady_clock::now() > deadline) return false;
      if (wait_readable(client.fd(), 1ms)) (void)::recv(client.fd(), sink.data(), sink.size(), MSG_DONTWAIT);
    }
  };
  const long at_start = ::hybridtrack::testing::allocations.load();
  ASSERT_TRUE(run(1000));  // warm-up: every ring slot has held its largest message
  const long before = ::hybridtrack::testing::allocations.load();
  EXPECT_GT(before, at_start);  // the probe counts: filling the rings allocated
  const bool done = run(1000);
  const long allocated = ::hybridtrack::testing::allocations.load() - before;
  ASSERT_TRUE(done);
  EXPECT_EQ(allocated, 0);
  EXPECT_EQ(server->stats().frames_published, 2000u);
}

}  // namespace
}  // namespace hybridtrack::igtl
