// The NDI emulator on its own: exact reply bytes for golden commands of PROTOCOLS.md §2 (INIT,
// RESET after a break, the golden BX frame), the PHSR listing per option, the Polaris PHRQ +
// PVWR handle model and the Aurora wired ports, tracking replies equal to the shared encoder's
// bytes for the expected handle reports, the device's error codes, and serving over a pty (break
// and baud line events, faults) and over TCP.
#include "hybridtrack/emulators/ndi_emulator.hpp"
#include "support/hex_bytes.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <string>
#include <thread>
#include <vector>

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::from_hex;
using hybridtrack::testing::bytes_of;

using std::chrono::milliseconds;
using Bytes = std::vector<std::uint8_t>;

/// A source with fixed samples that records the times it was asked for.
class FixedSource final : public EmulatorSource {
 public:
  explicit FixedSource(std::vector<Sample> s, double period_s = 0.01) : samples(std::move(s)), period(period_s) {}
  [[nodiscard]] std::size_t sensor_count() const override { return samples.size(); }
  [[nodiscard]] double period_s() const override { return period; }
  void measure(double t_s, std::vector<Sample>& out) override {
    times.push_back(t_s);
    out = samples;
  }
  std::vector<Sample> samples;
  double period;
  std::vector<double> times;
};

Sample sample(TrackingStatus status, const Eigen::Quaterniond& q, const Eigen::Vector3d& t, double quality) {
  Sample s;
  s.status = status;
  s.pose = Pose::from_quaternion(q.normalized(), t).value();
  s.device_quality = quality;
  return s;
}

Sample ok_sample(double x) {
  return sample(TrackingStatus::Ok, Eigen::Quaterniond(0.9, 0.1, -0.2, 0.3), Eigen::Vector3d(x, -20.0, -1500.0), 0.1);
}

std::string cmd(std::string_view name, std::string_view parameters = {}) {
  return format_ndi_command(name, parameters);
}

/// A small fake tool definition of `size` bytes.
Bytes rom(std::size_t size, std::uint8_t seed) {
  Bytes out(size);
  for (std::size_t k = 0; k < size; ++k) out[k] = static_cast<std::uint8_t>(seed + 7 * k);
  return out;
}

/// Loads one ROM through PHRQ + PVWR; returns the handle.
std::uint8_t load_tool(NdiEmulator& emulator, const Bytes& definition) {
  const std::string phrq = emulator.respond(ndi_phrq_command(NdiPhrqRequest{}).value());
  const std::uint8_t handle = decode_phrq_reply(phrq).value();
  const std::vector<std::string> chunks = ndi_pvwr_commands(handle, definition).value();
  for (const std::string& chunk : chunks) {
    EXPECT_EQ(emulator.respond(chunk), "OKAYA896\r");
  }
  return handle;
}

void start_tracking(NdiEmulator& emulator, std::size_t handles) {
  for (std::size_t h = 1; h <= handles; ++h) {
    ASSERT_EQ(emulator.respond(ndi_pinit_command(static_cast<std::uint8_t>(h))), "OKAYA896\r");
    ASSERT_EQ(emulator.respond(ndi_pena_command(static_cast<std::uint8_t>(h), NdiToolPriority::Dynamic)), "OKAYA896\r");
  }
  ASSERT_EQ(emulator.respond(cmd("TSTART")), "OKAYA896\r");
}

TEST(NdiEmulator, AnswersInitVerAndBreakWithTheGoldenBytes) {
  FixedSource source({ok_sample(1.0)});
  NdiEmulator emulator(source, {NdiDeviceKind::Polaris, "Polaris test 001", {}, {}});
  ASSERT_EQ(cmd("INIT"), "INIT:E3A5\r");
  EXPECT_EQ(emulator.respond("INIT:E3A5\r"), "OKAYA896\r");
  ASSERT_EQ(cmd("VER", "0"), "VER:065EE\r");
  EXPECT_EQ(emulator.respond("VER:065EE\r"), format_ndi_reply("Polaris test 001"));
  EXPECT_EQ(emulator.respond(cmd("BEEP", "1").substr(0, 10)), format_ndi_reply("1"));  // CR optional
  EXPECT_EQ(emulator.respond("INIT \r"), "OKAYA896\r");                                // the older style, no CRC
  EXPECT_EQ(emulator.respond("\r"), "");                                               // an empty line says nothing
  EXPECT_EQ(emulator.respond_to_break(), "RESETBE6F\r");
  EXPECT_EQ(emulator.counts().resets, 1u);
  EXPECT_EQ(emulator.counts().commands, 4u);
}

TEST(NdiEmulator, RefusesBadCrcUnknownCommandsAndWrongModesWithTheDevicesCodes) {
  FixedSource source({ok_sample(1.0)});
  NdiEmulator emulator(source, {NdiDeviceKind::Aurora, {}, {}, {}});
  EXPECT_EQ(emulator.respond("INIT:E3A6\r"), format_ndi_reply("ERROR04"));  // CRC off by one
  EXPECT_EQ(emulator.respond("INIT:\r"), format_ndi_reply("ERROR04"));      // no CRC at all
  EXPECT_EQ(format_ndi_reply("ERROR04"), "ERROR046802\r");
  EXPECT_EQ(emulator.respond(cmd("FOO", "1")), format_ndi_reply("ERROR01"));
  EXPECT_EQ(emulator.respond("init \r"), format_ndi_reply("ERROR01"));            // lower-case name
  EXPECT_EQ(emulator.respond(ndi_phsr_command(0)), format_ndi_reply("ERROR10"));  // before INIT
  EXPECT_EQ(emulator.respond(cmd("TSTART")), format_ndi_reply("ERROR10"));
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_bx_command(0x0801)), format_ndi_reply("ERROR0C"));  // not tracking
  EXPECT_EQ(emulator.respond(cmd("TSTOP")), format_ndi_reply("ERROR0C"));
  ASSERT_EQ(emulator.respond(cmd("TSTART")), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(cmd("INIT")), format_ndi_reply("ERROR0C"));  // while tracking
  EXPECT_EQ(emulator.respond(ndi_pinit_command(1)), format_ndi_reply("ERROR0C"));
  EXPECT_EQ(emulator.respond(cmd("COMM", "50000")), format_ndi_reply("ERROR0C"));
  EXPECT_EQ(emulator.respond(cmd("BX", "12")), format_ndi_reply("ERROR07"));  // option not 4 hex digits
  EXPECT_EQ(emulator.counts().bad_commands, 12u);
}

TEST(NdiEmulator, AuroraListsItsWiredPortsPerPhsrOption) {
  FixedSource source({ok_sample(1.0), ok_sample(2.0), ok_sample(3.0)});
  NdiEmulator emulator(source, {NdiDeviceKind::Aurora, {}, {}, {}});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(0)), format_ndi_reply("03010010200103001"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(1)), format_ndi_reply("00"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(2)), format_ndi_reply("03010010200103001"));
  EXPECT_EQ(emulator.respond(ndi_pena_command(1, NdiToolPriority::Dynamic)), format_ndi_reply("ERROR0E"));
  ASSERT_EQ(emulator.respond(ndi_pinit_command(1)), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(2)), format_ndi_reply("020200103001"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(3)), format_ndi_reply("0101011"));
  EXPECT_EQ(emulator.respond(cmd("PENA", "01X")), format_ndi_reply("ERROR09"));
  ASSERT_EQ(emulator.respond(ndi_pena_command(1, NdiToolPriority::Dynamic)), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(3)), format_ndi_reply("00"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(4)), format_ndi_reply("0101031"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(5)), format_ndi_reply("ERROR23"));
  EXPECT_EQ(emulator.respond(ndi_pinit_command(9)), format_ndi_reply("ERROR08"));
  // The decoder of the codec reads the listing back.
  const std::vector<NdiHandleInfo> all = decode_phsr_reply(emulator.respond(ndi_phsr_command(0))).value();
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].handle, 1);
  EXPECT_EQ(all[0].status, 0x031);
  EXPECT_EQ(all[2].status, 0x001);
}

TEST(NdiEmulator, PolarisToolsAppearThroughPhrqAndPvwrInAddressOrder) {
  FixedSource source({ok_sample(1.0), ok_sample(2.0)});
  NdiEmulator emulator(source, {NdiDeviceKind::Polaris, {}, {}, {}});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(0)), format_ndi_reply("00"));
  const std::string phrq = ndi_phrq_command(NdiPhrqRequest{}).value();
  EXPECT_EQ(emulator.respond(phrq), format_ndi_reply("01"));
  EXPECT_EQ(emulator.respond(ndi_phsr_command(2)), format_ndi_reply("00"));  // no tool before PVWR
  EXPECT_EQ(emulator.respond(ndi_pinit_command(1)), format_ndi_reply("ERROR0D"));
  const Bytes definition = rom(150, 3);
  const std::vector<std::string> chunks = ndi_pvwr_commands(1, definition).value();
  ASSERT_EQ(chunks.size(), 3u);
  EXPECT_EQ(emulator.respond(chunks[0]), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(chunks[2]), format_ndi_reply("ERROR23"));  // address 0x0080 before 0x0040
  EXPECT_EQ(emulator.respond(chunks[1]), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(chunks[2]), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(2)), format_ndi_reply("0101001"));
  const std::vector<std::uint8_t> loaded = emulator.tool_definition(1);
  ASSERT_EQ(loaded.size(), 192u);  // three whole chunks, the last padded with zeros
  EXPECT_TRUE(std::equal(definition.begin(), definition.end(), loaded.begin()));
  EXPECT_TRUE(std::all_of(loaded.begin() + 150, loaded.end(), [](std::uint8_t b) { return b == 0; }));
  EXPECT_EQ(emulator.respond(ndi_pvwr_commands(5, definition).value()[0]), format_ndi_reply("ERROR08"));
  EXPECT_EQ(emulator.respond(cmd("PHRQ", "**")), format_ndi_reply("ERROR07"));
  // PHF frees the handle; the next PHRQ gets the number again.
  EXPECT_EQ(emulator.respond(ndi_phf_command(1)), "OKAYA896\r");
  EXPECT_EQ(emulator.respond(ndi_phsr_command(0)), format_ndi_reply("00"));
  EXPECT_EQ(emulator.respond(phrq), format_ndi_reply("01"));
}

TEST(NdiEmulator, BxFrameEqualsTheGoldenFrameOfTheProtocolNotes) {
  // PROTOCOLS.md §2: handle 1 valid q = (1,0,0,0), t = (10.5, -20.25, 300), error 0.125, port
  // status 0x31, frame 1; handle 2 missing.
  FixedSource source(
      {sample(TrackingStatus::Ok, Eigen::Quaterniond::Identity(), Eigen::Vector3d(10.5, -20.25, 300), 0.125),
       sample(TrackingStatus::Missing, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero(), 0.0)},
      0.01);
  NdiEmulator emulator(source, {NdiDeviceKind::Polaris, {}, {}, [] { return 0.015; }});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  ASSERT_EQ(load_tool(emulator, rom(64, 1)), 1);
  ASSERT_EQ(load_tool(emulator, rom(64, 2)), 2);
  start_tracking(emulator, 2);
  const std::string reply = emulator.respond(ndi_bx_command(0x0001));
  EXPECT_EQ(bytes_of(reply), from_hex("c4a5 3700 3b23 02 0101 0000803f 00000000 00000000 00000000 00002841 "
                                      "0000a2c1 00009643 0000003e 31000000 01000000 0202 31000000 01000000 0000 "
                                      "1490"));
  ASSERT_EQ(source.times.size(), 1u);
  EXPECT_DOUBLE_EQ(source.times[0], 0.01);  // measured at the frame's time, frame x period
}

/// The handle reports the emulator must send for the samples of
/// `TrackingRepliesFollowTheSampleStatuses`.
NdiTrackingReply expected_reply(const std::vector<Sample>& s, std::uint16_t option, std::uint32_t frame) {
  const auto valid = [&](std::uint8_t handle, const Sample& x, std::uint32_t port) {
    NdiHandleReport h;
    h.handle = handle;
    h.status = NdiHandleStatus::Valid;
    const Eigen::Quaterniond& q = x.pose.rotation();
    h.q = {q.w(), q.x(), q.y(), q.z()};
    h.t_mm = {x.pose.translation().x(), x.pose.translation().y(), x.pose.translation().z()};
    h.error = x.device_quality;
    h.port_status = port;
    h.frame_number = frame;
    return h;
  };
  const auto missing = [&](std::uint8_t handle, std::uint32_t port) {
    NdiHandleReport h;
    h.handle = handle;
    h.status = NdiHandleStatus::Missing;
    h.port_status = port;
    h.frame_number = frame;
    return h;
  };
  NdiTrackingReply r;
  r.handles.push_back(valid(1, s[0], 0x31));
  r.handles.push_back(missing(2, 0x31));  // Invalid -> missing
  r.handles.push_back((option & 0x0800) != 0 ? valid(3, s[2], 0x71) : missing(3, 0x71));
  NdiHandleReport disabled;
  disabled.handle = 4;
  disabled.status = NdiHandleStatus::Disabled;
  r.handles.push_back(disabled);
  r.handles.push_back(missing(5, 0x31));  // a fifth ROM: no sensor left for it
  return r;
}

TEST(NdiEmulator, TrackingRepliesFollowTheSampleStatuses) {
  const std::vector<Sample> samples{
      ok_sample(100.0), sample(TrackingStatus::Invalid, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero(), 0.0),
      sample(TrackingStatus::OutOfVolume, Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5), Eigen::Vector3d(1, 2, -2500), 0.75),
      ok_sample(200.0)};
  FixedSource source(samples, 0.0625);
  double t = 25 * 0.0625 + 0.01;  // frame 25
  std::vector<std::pair<std::vector<Sample>, std::uint32_t>> log;
  NdiEmulator emulator(source, {NdiDeviceKind::Polaris,
                                {},
                                [&](std::span<const Sample> s, std::uint32_t frame) {
                                  log.emplace_back(std::vector<Sample>(s.begin(), s.end()), frame);
                                },
                                [&] { return t; }});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  for (std::uint8_t k = 1; k <= 5; ++k) ASSERT_EQ(load_tool(emulator, rom(70, k)), k);
  start_tracking(emulator, 5);
  ASSERT_TRUE(emulator.disable_port(4).has_value());
  EXPECT_FALSE(emulator.disable_port(9).has_value());

  EXPECT_EQ(bytes_of(emulator.respond(ndi_bx_command(0x0001))),
            encode_bx_reply(expected_reply(samples, 0x0001, 25), 0x0001).value());
  EXPECT_EQ(bytes_of(emulator.respond(ndi_bx_command(0x0801))),
            encode_bx_reply(expected_reply(samples, 0x0801, 25), 0x0801).value());
  EXPECT_EQ(emulator.respond(ndi_tx_command(0x0801)),
            encode_tx_reply(expected_reply(samples, 0x0801, 25), 0x0801).value());
  EXPECT_EQ(emulator.respond(ndi_tx_command(0x0001)),
            encode_tx_reply(expected_reply(samples, 0x0001, 25), 0x0001).value());

  // One measurement per frame, one log entry per reply, sensor ids = the bound handles.
  EXPECT_EQ(source.times.size(), 1u);
  ASSERT_EQ(log.size(), 4u);
  EXPECT_EQ(log[0].second, 25u);
  ASSERT_EQ(log[0].first.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(log[0].first[k].sensor_id, k + 1);
  EXPECT_EQ(log[0].first[2].status, TrackingStatus::OutOfVolume);

  t = 27 * 0.0625 + 0.01;  // frame 27: a new measurement, at 27 x period
  const NdiTrackingReply later = decode_bx_reply(bytes_of(emulator.respond(ndi_bx_command(0x0001))), 0x0001).value();
  EXPECT_EQ(later.handles[0].frame_number, 27u);
  ASSERT_EQ(source.times.size(), 2u);
  EXPECT_DOUBLE_EQ(source.times[1], 27 * 0.0625);
  EXPECT_EQ(emulator.counts().frames, 5u);
}

TEST(NdiEmulator, SensorsBeyondTheLoadedRomsAreNotTracked) {
  FixedSource source({ok_sample(1.0), ok_sample(2.0), ok_sample(3.0)});
  std::vector<Sample> logged;
  NdiEmulator emulator(source, {NdiDeviceKind::Polaris,
                                {},
                                [&](std::span<const Sample> s, std::uint32_t) { logged.assign(s.begin(), s.end()); },
                                {}});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  ASSERT_EQ(load_tool(emulator, rom(10, 1)), 1);
  start_tracking(emulator, 1);
  const NdiTrackingReply reply = decode_bx_reply(bytes_of(emulator.respond(ndi_bx_command(1))), 1).value();
  ASSERT_EQ(reply.handles.size(), 1u);
  EXPECT_EQ(reply.handles[0].status, NdiHandleStatus::Valid);
  EXPECT_NEAR(reply.handles[0].t_mm[0], 1.0, 1e-6);
  ASSERT_EQ(logged.size(), 3u);
  EXPECT_EQ(logged[0].sensor_id, 1u);
  EXPECT_EQ(logged[1].sensor_id, 0u);
  EXPECT_EQ(logged[2].sensor_id, 0u);
}

TEST(NdiEmulator, EveryReplyOptionTheCodecKnowsDecodes) {
  FixedSource source(
      {ok_sample(5.0), sample(TrackingStatus::Missing, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero(), 0.0)});
  NdiEmulator emulator(source, {NdiDeviceKind::Aurora, {}, {}, {}});
  ASSERT_EQ(emulator.respond(cmd("INIT")), "OKAYA896\r");
  start_tracking(emulator, 2);
  for (const std::uint16_t option :
       std::array<std::uint16_t, 7>{0x0001, 0x0801, 0x0003, 0x0805, 0x0009, 0x1001, 0x180F}) {
    SCOPED_TRACE(option);
    const Result<NdiTrackingReply> bx = decode_bx_reply(bytes_of(emulator.respond(ndi_bx_command(option))), option);
    ASSERT_TRUE(bx.has_value()) << bx.error().message;
    ASSERT_EQ(bx->handles.size(), 2u);
    EXPECT_EQ(bx->handles[0].status, NdiHandleStatus::Valid);
    EXPECT_EQ(bx->handles[1].status, NdiHandleStatus::Missing);
    const Result<NdiTrackingReply> tx = decode_tx_reply(emulator.respond(ndi_tx_command(option)), option);
    ASSERT_TRUE(tx.has_value()) << tx.error().message;
    ASSERT_EQ(tx->handles.size(), 2u);
  }
  // Without 0x0001 TX says nothing about the states.
  const NdiTrackingReply info = decode_tx_reply(emulator.respond(ndi_tx_command(0x0002)), 0x0002).value();
  EXPECT_EQ(info.handles[0].status, NdiHandleStatus::NotReported);
}

TEST(NdiEmulator, CommAnswersAtTheOldRateThenSwitches) {
  FixedSource source({ok_sample(1.0)});
  NdiEmulator emulator(source, {});
  EXPECT_EQ(emulator.device_baud(), 9600);
  EXPECT_EQ(emulator.respond(cmd("COMM", "50000")), "OKAYA896\r");
  EXPECT_EQ(emulator.device_baud(), 115200);
  EXPECT_EQ(emulator.respond(cmd("COMM", "90000")), format_ndi_reply("ERROR06"));
  EXPECT_EQ(emulator.respond(cmd("COMM", "5000")), format_ndi_reply("ERROR07"));
  EXPECT_EQ(emulator.respond(cmd("COMM", "A0000")), "OKAYA896\r");
  EXPECT_EQ(emulator.device_baud(), 230400);
  EXPECT_EQ(emulator.respond_to_break(), "RESETBE6F\r");
  EXPECT_EQ(emulator.device_baud(), 9600);
}

TEST(NdiEmulator, InjectRefusesFaultsThatDoNothing) {
  FixedSource source({ok_sample(1.0)});
  NdiEmulator emulator(source, {});
  const Result<void> zero = emulator.inject({EmulatorFaultKind::BadCrc, 0, milliseconds{1}});
  ASSERT_FALSE(zero.has_value());
  EXPECT_NE(zero.error().message.find("bad-crc"), std::string::npos) << zero.error().message;
  const Result<void> instant = emulator.inject({EmulatorFaultKind::Stall, 1, milliseconds{0}});
  ASSERT_FALSE(instant.has_value());
  EXPECT_NE(instant.error().message.find("0 ms"), std::string::npos) << instant.error().message;
}

// ---- serving

/// Reads a text reply (up to CR) within `timeout`; empty when none came.
std::string read_reply(Transport& link, milliseconds timeout) {
  std::string out;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::array<std::uint8_t, 256> buffer{};
  while (std::chrono::steady_clock::now() < deadline) {
    const auto left = std::chrono::duration_cast<milliseconds>(deadline - std::chrono::steady_clock::now());
    const Result<std::size_t> n = link.read(buffer, std::max(left, milliseconds{1}));
    if (!n) break;
    out.append(reinterpret_cast<const char*>(buffer.data()), *n);
    if (!out.empty() && out.back() == '\r') break;
  }
  return out;
}

std::string ask(Transport& link, std::string_view command, milliseconds timeout = milliseconds{2000}) {
  EXPECT_TRUE(link.write({reinterpret_cast<const std::uint8_t*>(command.data()), command.size()}).has_value());
  return read_reply(link, timeout);
}

/// An emulator serving the device side of a pty in a thread.
class PtyServer {
 public:
  explicit PtyServer(EmulatorSource& source, NdiEmulatorOptions options = {})
      : pair_(PtyPair::open().value()), emulator_(source, std::move(options)) {
    thread_ = std::thread([this] { result_ = emulator_.serve(pair_.device(), stop_); });
  }
  ~PtyServer() {
    stop_ = true;
    thread_.join();
  }
  PtyPair& pair() { return pair_; }
  NdiEmulator& emulator() { return emulator_; }
  Result<void> stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    thread_ = std::thread([] {});
    return result_;
  }

 private:
  PtyPair pair_;
  NdiEmulator emulator_;
  std::atomic<bool> stop_{false};
  Result<void> result_;
  std::thread thread_;
};

bool has_event(const std::vector<LineEvent>& events, LineEvent event) {
  return std::find(events.begin(), events.end(), event) != events.end();
}

TEST(NdiEmulatorServe, AnswersOverAPtyWithBreakAndBaudLineEvents) {
  FixedSource source({ok_sample(1.0)});
  PtyServer server(source);
  std::unique_ptr<SerialTransport> host = SerialTransport::open(server.pair().slave_path(), 9600).value();
  EXPECT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");
  ASSERT_TRUE(host->send_break(milliseconds{5}).has_value());
  EXPECT_EQ(read_reply(*host, milliseconds{2000}), "RESETBE6F\r");
  EXPECT_EQ(ask(*host, cmd("PHSR", "00")), format_ndi_reply("ERROR10"));  // power-up state
  EXPECT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(ask(*host, cmd("COMM", "50000")), "OKAYA896\r");  // at the old rate
  EXPECT_EQ(ask(*host, cmd("INIT"), milliseconds{200}), "");  // host still at 9600: not understood
  ASSERT_TRUE(host->set_baud(115200).has_value());
  EXPECT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(server.emulator().device_baud(), 115200);
  const std::vector<LineEvent> events = server.emulator().line_events();
  EXPECT_TRUE(has_event(events, {LineEvent::Kind::Break, 5}));
  EXPECT_TRUE(has_event(events, {LineEvent::Kind::Baud, 115200}));
  EXPECT_TRUE(server.stop().has_value());
}

TEST(NdiEmulatorServe, InjectsBadCrcDroppedBytesStallAndUnplug) {
  FixedSource source({ok_sample(1.0)});
  PtyServer server(source);
  NdiEmulator& emulator = server.emulator();
  std::unique_ptr<SerialTransport> host = SerialTransport::open(server.pair().slave_path(), 9600).value();
  ASSERT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");

  ASSERT_TRUE(emulator.inject({EmulatorFaultKind::BadCrc, 1, {}}).has_value());
  const std::string corrupted = ask(*host, cmd("INIT"));
  EXPECT_TRUE(corrupted.starts_with("OKAY")) << corrupted;
  EXPECT_FALSE(parse_ndi_reply(corrupted).has_value());
  EXPECT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");

  ASSERT_TRUE(emulator.inject({EmulatorFaultKind::DropBytes, 4, {}}).has_value());
  EXPECT_EQ(ask(*host, cmd("INIT")), "A896\r");
  EXPECT_EQ(ask(*host, cmd("INIT")), "OKAYA896\r");

  ASSERT_TRUE(emulator.inject({EmulatorFaultKind::Stall, 1, milliseconds{400}}).has_value());
  EXPECT_EQ(ask(*host, cmd("INIT"), milliseconds{150}), "");
  ASSERT_TRUE(host->send_break(milliseconds{5}).has_value());  // ignored while stalled
  EXPECT_EQ(read_reply(*host, milliseconds{100}), "");
  std::this_thread::sleep_for(milliseconds{300});
  EXPECT_EQ(ask(*host, cmd("PHSR", "00")), format_ndi_reply("00"));  // not reset by a stall

  ASSERT_TRUE(emulator.inject({EmulatorFaultKind::Unplug, 1, milliseconds{200}}).has_value());
  EXPECT_EQ(ask(*host, cmd("INIT"), milliseconds{100}), "");
  EXPECT_EQ(read_reply(*host, milliseconds{2000}), "RESETBE6F\r");  // power-up message at 9600
  EXPECT_EQ(ask(*host, cmd("PHSR", "00")), format_ndi_reply("ERROR10"));

  const EmulatorCounts counts = emulator.counts();
  EXPECT_EQ(counts.corrupted_replies, 1u);
  EXPECT_EQ(counts.bytes_dropped, 4u);
  EXPECT_EQ(counts.resets, 1u);
  EXPECT_TRUE(server.stop().has_value());
}

TEST(NdiEmulatorServe, ServesATcpClientUntilItLeaves) {
  FixedSource source({ok_sample(1.0)});
  NdiEmulator emulator(source, {});
  TcpListener listener = TcpListener::listen("127.0.0.1", 0).value();
  std::unique_ptr<TcpTransport> client =
      TcpTransport::connect("127.0.0.1", listener.port(), milliseconds{2000}).value();
  std::unique_ptr<TcpTransport> accepted = listener.accept(milliseconds{2000}).value();
  ASSERT_NE(accepted, nullptr);
  std::atomic<bool> stop{false};
  Result<void> served;
  std::thread thread([&] { served = emulator.serve(*accepted, stop); });
  EXPECT_EQ(ask(*client, cmd("INIT")), "OKAYA896\r");
  EXPECT_EQ(ask(*client, cmd("COMM", "50000")), "OKAYA896\r");
  EXPECT_EQ(ask(*client, cmd("INIT")), "OKAYA896\r");  // no rate on TCP
  client->close();
  thread.join();
  ASSERT_FALSE(served.has_value());
  EXPECT_EQ(served.error().code, ErrorCode::Io);
}

}  // namespace
}  // namespace hybridtrack::devices
