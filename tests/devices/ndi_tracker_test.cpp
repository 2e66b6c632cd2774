// The NDI driver against the NDI emulator, end to end: Polaris over a pty (PVWR-loaded tools, BX
// and TX), Aurora over a pty (wired coils, per-sensor error as device quality), Vega over TCP.
// Every sample the driver hands out is compared with what the emulator measured for the same
// frame number (its on_frame log), within the quantisation of the reply format. Faults: bad CRC,
// ERRORxx replies, dropped bytes, a stall beyond the silent limit, an unplugged device; after
// each the driver must never hand out a stale or made-up pose as Ok, and must recover.
#include "hybridtrack/devices/drivers/ndi_tracker.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <map>
#include <mutex>
#include <numeric>
#include <set>
#include <thread>

#include "hybridtrack/emulators/ndi_emulator.hpp"
#include "support/allocation_probe.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;
using Bytes = std::vector<std::uint8_t>;

constexpr double kPeriod = 0.005;  // 200 Hz
constexpr std::uint32_t kDeviceId = 4;
constexpr milliseconds kReadTimeout{500};

/// Known poses as functions of the frame index n = t / period, for 1..3 sensors:
///  sensor 0 is out of volume when n % 9 is 4 or 5; sensor 1 is missing when n % 10 is 3 or 4;
///  sensor 2 is invalid when n % 11 is 5. `always_ok`: all Ok.
class ScriptedTools final : public EmulatorSource {
 public:
  explicit ScriptedTools(std::size_t sensors = 3, bool always_ok = false) : sensors_(sensors), always_ok_(always_ok) {}
  [[nodiscard]] std::size_t sensor_count() const override { return sensors_; }
  [[nodiscard]] double period_s() const override { return kPeriod; }
  void measure(double t_s, std::vector<Sample>& out) override {
    const long n = std::lround(t_s / kPeriod);
    out.resize(sensors_);
    for (std::size_t k = 0; k < sensors_; ++k) {
      const double kd = static_cast<double>(k);
      const double nd = static_cast<double>(n);
      const double angle = 0.3 + 0.4 * kd + 0.5 * std::sin(0.01 * nd);
      const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 2.0 * kd + 1.0, 3.0).normalized();
      const Eigen::Vector3d p(100.0 + 50.0 * kd + 10.0 * std::sin(0.05 * nd), -200.0 + 20.0 * std::cos(0.03 * nd),
                              -1500.0 + 30.0 * kd + 5.0 * std::sin(0.02 * nd));
      Sample s;
      s.pose = Pose::from_rotation_vector(angle * axis, p).value();
      s.device_quality = 0.05 + 0.01 * kd + 0.001 * static_cast<double>(n % 10);
      s.status = TrackingStatus::Ok;
      if (!always_ok_) {
        if (k == 0 && (n % 9 == 4 || n % 9 == 5)) s.status = TrackingStatus::OutOfVolume;
        if (k == 1 && (n % 10 == 3 || n % 10 == 4)) s.status = TrackingStatus::Missing;
        if (k == 2 && n % 11 == 5) s.status = TrackingStatus::Invalid;
      }
      out[k] = s;
    }
  }

 private:
  std::size_t sensors_;
  bool always_ok_;
};

/// The emulator's on_frame log: the first report of each frame number.
class FramesByNumber {
 public:
  void add(std::span<const Sample> samples, std::uint32_t frame) {
    std::lock_guard lock(mutex_);
    frames_.try_emplace(frame, samples.begin(), samples.end());
  }
  [[nodiscard]] std::optional<std::vector<Sample>> at(std::uint32_t frame) const {
    std::lock_guard lock(mutex_);
    const auto it = frames_.find(frame);
    if (it == frames_.end()) return std::nullopt;
    return it->second;
  }

 private:
  mutable std::mutex mutex_;
  std::map<std::uint32_t, std::vector<Sample>> frames_;
};

/// An emulator serving the device side of a pty.
class PtyRig {
 public:
  PtyRig(NdiDeviceKind kind, EmulatorSource& source)
      : pair_(PtyPair::open().value()),
        emulator_(source, {kind, {}, [this](std::span<const Sample> s, std::uint32_t f) { log_.add(s, f); }, {}}) {
    thread_ = std::thread([this] { result_ = emulator_.serve(pair_.device(), stop_); });
  }
  ~PtyRig() {
    stop_ = true;
    thread_.join();
  }
  [[nodiscard]] TransportFactory factory() const { return serial_port(pair_.slave_path(), 9600); }
  NdiEmulator& emulator() { return emulator_; }
  const FramesByNumber& log() const { return log_; }

 private:
  PtyPair pair_;
  FramesByNumber log_;
  NdiEmulator emulator_;
  std::atomic<bool> stop_{false};
  Result<void> result_;
  std::thread thread_;
};

/// An emulator serving TCP clients one after the other (a Vega).
class TcpRig {
 public:
  TcpRig(NdiDeviceKind kind, EmulatorSource& source)
      : listener_(TcpListener::listen("127.0.0.1", 0).value()),
        emulator_(source, {kind, {}, [this](std::span<const Sample> s, std::uint32_t f) { log_.add(s, f); }, {}}) {
    thread_ = std::thread([this] {
      while (!stop_) {
        Result<std::unique_ptr<TcpTransport>> client = listener_.accept(milliseconds{20});
        if (!client) return;
        if (*client) (void)emulator_.serve(**client, stop_);
      }
    });
  }
  ~TcpRig() {
    stop_ = true;
    thread_.join();
  }
  [[nodiscard]] TransportFactory factory() const { return tcp_endpoint("127.0.0.1", listener_.port()); }
  NdiEmulator& emulator() { return emulator_; }
  const FramesByNumber& log() const { return log_; }

 private:
  TcpListener listener_;
  FramesByNumber log_;
  NdiEmulator emulator_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

Bytes tool_definition(std::size_t size, std::uint8_t seed) {
  Bytes out(size);
  for (std::size_t k = 0; k < size; ++k) out[k] = static_cast<std::uint8_t>(std::size_t{seed} * 31 + 5 * k);
  return out;
}

NdiTrackerOptions polaris_options(TransportFactory factory) {
  NdiTrackerOptions o;
  o.tracker.name = "ndi test";
  o.tracker.device_id = kDeviceId;
  o.tracker.source = Source::Optical;
  o.transport = std::move(factory);
  o.baud = 115200;
  o.tool_definitions = {tool_definition(100, 1), tool_definition(150, 2)};
  o.binary = true;
  o.reply_option = 0x0801;
  o.error_mm = kNdiPolarisRmsMm;
  o.reply_timeout = milliseconds{500};
  o.comm_settle = milliseconds{20};
  o.break_duration = milliseconds{5};
  o.reset_timeout = milliseconds{500};
  o.duplicate_poll = milliseconds{1};
  return o;
}

std::unique_ptr<NdiTracker> make(NdiTrackerOptions options) {
  Result<std::unique_ptr<NdiTracker>> t = NdiTracker::create(std::move(options));
  EXPECT_TRUE(t.has_value()) << t.error().message;
  return t ? std::move(*t) : nullptr;
}

/// How far driver output may be from the emulator's truth.
struct Tolerance {
  double t_mm;     ///< per translation component
  double q;        ///< per quaternion component (after the driver's normalisation)
  double quality;  ///< error value
};
/// BX: float32 (1500 mm -> 1.2e-4 mm per ulp).
constexpr Tolerance kBxTolerance{2e-4, 2e-6, 1e-6};
/// TX: the encoder rounds to 0.01 mm and 1e-4: half a step, plus (quaternion) up to ~1e-4 of the
/// normalisation of the rounded quaternion.
constexpr Tolerance kTxTolerance{0.005 + 1e-9, 2e-4, 0.5e-4 + 1e-9};

/// Checks each frame the driver hands out against the emulator's log and collects what it saw.
class Checker {
 public:
  enum class Read { Frame, Silent, Bad, Fault };

  Checker(const FramesByNumber& log, double error_mm, bool oov_poses, Tolerance tolerance)
      : log_(log), error_mm_(error_mm), oov_poses_(oov_poses), tolerance_(tolerance) {}

  std::set<std::uint32_t> disabled;  ///< handles the emulator was told to disable
  std::map<TrackingStatus, std::size_t> seen;
  std::size_t disabled_seen = 0;
  std::size_t frames = 0;
  double max_dt_mm = 0.0;
  double max_dq = 0.0;
  double max_dquality = 0.0;

  /// One read: `before` are the driver's counts before it.
  Read check(const NdiTracker& tracker, const NdiTrackerCounts& before, const Result<void>& result,
             const std::vector<Sample>& out) {
    const NdiTrackerCounts& after = tracker.counts();
    EXPECT_EQ(out.size(), tracker.sensor_ids().size());
    const auto all = [&](TrackingStatus status) {
      for (const Sample& s : out) EXPECT_EQ(s.status, status) << "handle " << s.sensor_id;
    };
    if (!result) {
      all(TrackingStatus::Invalid);
      return Read::Fault;
    }
    if (after.frames == before.frames) {
      if (after.timeouts > before.timeouts) {
        all(TrackingStatus::Missing);
        return Read::Silent;
      }
      EXPECT_GT(after.bad_crc + after.error_replies + after.garbage,
                before.bad_crc + before.error_replies + before.garbage);
      all(TrackingStatus::Invalid);
      return Read::Bad;
    }
    const std::optional<std::uint32_t> frame = tracker.last_frame_number();
    EXPECT_TRUE(frame.has_value());
    if (!frame) return Read::Frame;
    const std::optional<std::vector<Sample>> truth = log_.at(*frame);
    EXPECT_TRUE(truth.has_value()) << "frame " << *frame << " was never built by the emulator";
    if (!truth) return Read::Frame;
    ++frames;
    for (std::size_t k = 0; k < out.size(); ++k) {
      const Sample& s = out[k];
      EXPECT_EQ(s.sensor_id, tracker.sensor_ids()[k]);
      EXPECT_EQ(s.device_id, kDeviceId);
      if (disabled.contains(s.sensor_id)) {
        EXPECT_EQ(s.status, TrackingStatus::Invalid) << "disabled handle " << s.sensor_id;
        ++disabled_seen;
        continue;
      }
      const auto e =
          std::find_if(truth->begin(), truth->end(), [&](const Sample& x) { return x.sensor_id == s.sensor_id; });
      EXPECT_NE(e, truth->end()) << "handle " << s.sensor_id << " is bound to no sensor";
      if (e == truth->end()) continue;
      TrackingStatus expected = TrackingStatus::Missing;
      if (e->status == TrackingStatus::Ok) expected = TrackingStatus::Ok;
      if (e->status == TrackingStatus::OutOfVolume && oov_poses_) expected = TrackingStatus::OutOfVolume;
      EXPECT_EQ(s.status, expected) << "handle " << s.sensor_id << " frame " << *frame;
      ++seen[s.status];
      if (s.status != TrackingStatus::Ok && s.status != TrackingStatus::OutOfVolume) {
        EXPECT_TRUE(s.pose.translation().isZero()) << "a pose on a " << to_string(s.status) << " sample";
        continue;
      }
      for (int i = 0; i < 3; ++i) {
        const double d = std::abs(s.pose.translation()[i] - e->pose.translation()[i]);
        max_dt_mm = std::max(max_dt_mm, d);
        EXPECT_LE(d, tolerance_.t_mm) << "handle " << s.sensor_id << " frame " << *frame << " axis " << i;
      }
      const Eigen::Vector4d qs = s.pose.rotation().coeffs();
      const Eigen::Vector4d qe = e->pose.rotation().coeffs();
      const double dq = (qs - qe).cwiseAbs().maxCoeff();
      max_dq = std::max(max_dq, dq);
      EXPECT_LE(dq, tolerance_.q) << "handle " << s.sensor_id << " frame " << *frame;
      const double dquality = std::abs(s.device_quality - e->device_quality);
      max_dquality = std::max(max_dquality, dquality);
      EXPECT_LE(dquality, tolerance_.quality) << "handle " << s.sensor_id;
      if (s.status == TrackingStatus::Ok) {
        EXPECT_EQ(s.error_mm, error_mm_);
        // Never stale: each Ok pose of a handle comes from a newer frame than the last.
        const auto [it, fresh] = last_ok_.try_emplace(s.sensor_id, *frame);
        if (!fresh) {
          EXPECT_GT(*frame, it->second) << "handle " << s.sensor_id << ": a stale pose marked Ok";
          it->second = *frame;
        }
      } else {
        EXPECT_TRUE(std::isinf(s.error_mm));
      }
    }
    return Read::Frame;
  }

  /// Reads until `done()` or `max_reads`; returns the kinds of reads seen.
  std::map<Read, std::size_t> run(NdiTracker& tracker, const std::function<bool()>& done, std::size_t max_reads = 3000,
                                  milliseconds timeout = kReadTimeout) {
    std::map<Read, std::size_t> kinds;
    std::vector<Sample> out;
    for (std::size_t r = 0; r < max_reads && !done(); ++r) {
      const NdiTrackerCounts before = tracker.counts();
      const Result<void> result = tracker.read(out, timeout);
      const Read kind = check(tracker, before, result, out);
      ++kinds[kind];
      if (kind == Read::Fault) break;
    }
    return kinds;
  }

  /// Reads `n` reads and returns the kind of each.
  std::vector<Read> reads(NdiTracker& tracker, std::size_t n, milliseconds timeout = kReadTimeout) {
    std::vector<Read> kinds;
    std::vector<Sample> out;
    for (std::size_t r = 0; r < n; ++r) {
      const NdiTrackerCounts before = tracker.counts();
      const Result<void> result = tracker.read(out, timeout);
      kinds.push_back(check(tracker, before, result, out));
    }
    return kinds;
  }

  [[nodiscard]] std::size_t count(TrackingStatus status) const {
    const auto it = seen.find(status);
    return it == seen.end() ? 0 : it->second;
  }

  void report(const char* what) const {
    std::printf("[   NDI    ] %s: %zu frames, max |dt| %.3g mm, max |dq| %.3g, max |d error| %.3g\n", what, frames,
                max_dt_mm, max_dq, max_dquality);
  }

 private:
  const FramesByNumber& log_;
  double error_mm_;
  bool oov_poses_;
  Tolerance tolerance_;
  std::map<std::uint32_t, std::uint32_t> last_ok_;
};

bool saw_line_event(const std::vector<LineEvent>& events, LineEvent event) {
  return std::find(events.begin(), events.end(), event) != events.end();
}

/// Reads until `n` frames in a row came with data; false when `max_reads` pass first.
bool settle(NdiTracker& tracker, Checker& checker, std::size_t n, std::size_t max_reads = 200) {
  std::size_t in_a_row = 0;
  for (std::size_t r = 0; r < max_reads; ++r) {
    const std::vector<Checker::Read> kinds = checker.reads(tracker, 1);
    in_a_row = kinds[0] == Checker::Read::Frame ? in_a_row + 1 : 0;
    if (in_a_row >= n) return true;
    if (kinds[0] == Checker::Read::Fault) return false;
  }
  return false;
}

// ---- options

TEST(NdiTrackerCreate, RejectsOptionsNamingTheValue) {
  const auto message = [](const std::function<void(NdiTrackerOptions&)>& edit) {
    NdiTrackerOptions o = polaris_options(serial_port("/dev/null", 9600));
    edit(o);
    Result<std::unique_ptr<NdiTracker>> t = NdiTracker::create(std::move(o));
    return t ? std::string("(accepted)") : t.error().message;
  };
  EXPECT_EQ(message([](NdiTrackerOptions&) {}), "(accepted)");
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.baud = 14400; }).find("14400 has a COMM code but cannot be set"),
            std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.baud = 12345; }).find("12345 has no COMM code"), std::string::npos);
  EXPECT_EQ(message([](NdiTrackerOptions& o) {
              o.serial = false;
              o.baud = 14400;
            }),
            "(accepted)");
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.error_mm = std::nan(""); }).find("error_mm nan"), std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.reply_option = 0x0002; }).find("0x0002 lacks 0x0001"),
            std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.reply_option = 0x4001; }).find("bits 0x4000"), std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.tool_definitions.push_back({}); }).find("tool definition 2 is empty"),
            std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.transport = nullptr; }).find("no transport"), std::string::npos);
  EXPECT_NE(message([](NdiTrackerOptions& o) { o.reply_timeout = milliseconds{0}; }).find("reply_timeout 0 ms"),
            std::string::npos);
}

TEST(NdiTrackerConnect, NamesThePortAndTheCommandWhenNothingAnswers) {
  PtyPair pair = PtyPair::open().value();  // nobody serves the device side
  NdiTrackerOptions o = polaris_options(serial_port(pair.slave_path(), 9600));
  o.reply_timeout = milliseconds{100};
  o.reset_timeout = milliseconds{100};
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  const Result<void> opened = tracker->open();
  ASSERT_FALSE(opened.has_value());
  EXPECT_EQ(tracker->state(), TrackerState::Faulted);
  EXPECT_NE(opened.error().message.find(pair.slave_path() + ": no RESET within 100 ms after a 5 ms serial break "
                                                            "(INIT before it: no reply within 100 ms)"),
            std::string::npos)
      << opened.error().message;
  EXPECT_EQ(tracker->counts().breaks, 1u);
  EXPECT_TRUE(saw_line_event(pair.device().take_line_events(), {LineEvent::Kind::Break, 5}));
}

// ---- end to end

TEST(NdiTrackerEndToEnd, PolarisBxOverAPtyMatchesTheEmulatorFrameForFrame) {
  ScriptedTools source(3);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  const Bytes rom1 = o.tool_definitions[0];
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_EQ(std::vector<std::uint32_t>(tracker->sensor_ids().begin(), tracker->sensor_ids().end()),
            (std::vector<std::uint32_t>{1, 2}));  // the PVWR-loaded tools in file order
  const Bytes loaded = rig.emulator().tool_definition(1);
  ASSERT_GE(loaded.size(), rom1.size());
  EXPECT_TRUE(std::equal(rom1.begin(), rom1.end(), loaded.begin()));
  EXPECT_TRUE(saw_line_event(rig.emulator().line_events(), {LineEvent::Kind::Baud, 115200}));  // COMM happened
  EXPECT_EQ(rig.emulator().device_baud(), 115200);
  EXPECT_NE(tracker->version().find("Polaris emulator"), std::string::npos);
  EXPECT_EQ(tracker->identity().model, "Polaris emulator");
  EXPECT_EQ(tracker->identity().serial, "P9-00001");

  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, true, kBxTolerance);
  checker.run(*tracker, [&] {
    return checker.frames >= 100 && checker.count(TrackingStatus::Ok) > 0 &&
           checker.count(TrackingStatus::OutOfVolume) > 0 && checker.count(TrackingStatus::Missing) > 0;
  });
  EXPECT_GE(checker.frames, 100u);
  EXPECT_GT(checker.count(TrackingStatus::Ok), 0u);
  EXPECT_GT(checker.count(TrackingStatus::OutOfVolume), 0u);  // handle 1 (sensor 0), with its pose
  EXPECT_GT(checker.count(TrackingStatus::Missing), 0u);      // handle 2 (sensor 1)

  // The device disables handle 2 (a tool pulled out): DISABLED -> Invalid.
  ASSERT_TRUE(rig.emulator().disable_port(2).has_value());
  checker.disabled.insert(2);
  checker.run(*tracker, [&] { return checker.disabled_seen >= 5; });
  EXPECT_GE(checker.disabled_seen, 5u);
  checker.report("Polaris BX 0x0801");

  // Handle 2 freed behind the driver's back: the replies no longer list it -> Invalid.
  ASSERT_EQ(rig.emulator().respond(format_ndi_command("TSTOP")), "OKAYA896\r");
  ASSERT_EQ(rig.emulator().respond(ndi_phf_command(2)), "OKAYA896\r");
  ASSERT_EQ(rig.emulator().respond(format_ndi_command("TSTART")), "OKAYA896\r");
  const std::size_t before_unlisted = checker.disabled_seen;
  ASSERT_TRUE(settle(*tracker, checker, 5));
  EXPECT_GE(checker.disabled_seen, before_unlisted + 5);

  const NdiTrackerCounts& c = tracker->counts();
  EXPECT_EQ(c.bad_crc + c.error_replies + c.garbage, 0u);
  EXPECT_EQ(c.connects, 1u);
  EXPECT_EQ(c.breaks, 0u);
  ASSERT_TRUE(tracker->stop().has_value());
  tracker->close();
  EXPECT_EQ(tracker->state(), TrackerState::Closed);
}

TEST(NdiTrackerEndToEnd, PolarisTxOverAPtyIsWithinTheTextQuantisation) {
  ScriptedTools source(2);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.binary = false;
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, true, kTxTolerance);
  checker.run(*tracker, [&] {
    return checker.frames >= 100 && checker.count(TrackingStatus::OutOfVolume) > 0 &&
           checker.count(TrackingStatus::Missing) > 0;
  });
  EXPECT_GE(checker.frames, 100u);
  EXPECT_GT(checker.count(TrackingStatus::OutOfVolume), 0u);
  EXPECT_GT(checker.count(TrackingStatus::Missing), 0u);
  checker.report("Polaris TX 0x0801");

  // A text reply with a bad CRC: counted, its frame Invalid, the next frames fine.
  ASSERT_TRUE(rig.emulator().inject({EmulatorFaultKind::BadCrc, 1, {}}).has_value());
  const std::vector<Checker::Read> kinds = checker.reads(*tracker, 3);
  EXPECT_EQ(kinds, (std::vector<Checker::Read>{Checker::Read::Bad, Checker::Read::Frame, Checker::Read::Frame}));
  EXPECT_EQ(tracker->counts().bad_crc, 1u);
  EXPECT_EQ(tracker->state(), TrackerState::Tracking);
}

TEST(NdiTrackerEndToEnd, AuroraWiredSensorsCarryTheirErrorValueAsDeviceQuality) {
  ScriptedTools source(3);
  PtyRig rig(NdiDeviceKind::Aurora, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.tracker.source = Source::Em;
  o.tool_definitions.clear();
  o.reply_option = 0x0001;  // out-of-volume coils arrive as missing
  o.error_mm = kNdiAuroraRmsMm;
  o.baud = 9600;  // no COMM
  o.frame_rate_hz = 1.0 / kPeriod;
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_EQ(std::vector<std::uint32_t>(tracker->sensor_ids().begin(), tracker->sensor_ids().end()),
            (std::vector<std::uint32_t>{1, 2, 3}));
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiAuroraRmsMm, false, kBxTolerance);
  checker.run(*tracker, [&] { return checker.frames >= 100 && checker.count(TrackingStatus::Missing) > 0; });
  EXPECT_GE(checker.frames, 100u);
  EXPECT_GT(checker.count(TrackingStatus::Missing), 0u);
  EXPECT_EQ(checker.count(TrackingStatus::OutOfVolume), 0u);
  checker.report("Aurora BX 0x0001");
  std::vector<Sample> out;
  ASSERT_TRUE(tracker->read(out, kReadTimeout).has_value());
  const double frame_time_s = static_cast<double>(tracker->last_frame_number().value()) * kPeriod;
  for (const Sample& s : out) {
    EXPECT_EQ(s.source, Source::Em);
    EXPECT_NEAR(s.time.device_s, frame_time_s, 1e-9);  // frame number / frame rate
    if (s.status == TrackingStatus::Ok) {
      EXPECT_GE(s.device_quality, 0.05);  // the coil's own error value, not a constant
      EXPECT_LT(s.device_quality, 0.08);
    }
  }
  for (const LineEvent& e : rig.emulator().line_events()) {
    EXPECT_FALSE(e.kind == LineEvent::Kind::Baud && e.value != 9600) << "COMM to " << e.value;
  }
  EXPECT_EQ(rig.emulator().device_baud(), 9600);
}

TEST(NdiTrackerEndToEnd, VegaOverTcpNeedsNoBreakAndNoComm) {
  ScriptedTools source(2);
  TcpRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.serial = false;
  o.error_mm = kNdiVegaRmsMm;
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiVegaRmsMm, true, kBxTolerance);
  checker.run(*tracker, [&] { return checker.frames >= 60 && checker.count(TrackingStatus::OutOfVolume) > 0; });
  EXPECT_GE(checker.frames, 60u);
  EXPECT_GT(checker.count(TrackingStatus::Ok), 0u);
  checker.report("Vega TCP BX 0x0801");
  EXPECT_TRUE(rig.emulator().line_events().empty());
  EXPECT_EQ(rig.emulator().device_baud(), 9600);  // no COMM over TCP
  EXPECT_EQ(tracker->counts().breaks, 0u);
  // A reconnect over TCP to a device another session left tracking: INIT gets ERROR0C, the
  // driver stops tracking and initialises again (no break on TCP).
  tracker->close();
  ASSERT_EQ(rig.emulator().respond(format_ndi_command("TSTART")), "OKAYA896\r");
  const std::size_t refused = rig.emulator().counts().bad_commands;
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  EXPECT_EQ(rig.emulator().counts().bad_commands, refused + 1);  // the first INIT
  ASSERT_TRUE(tracker->start().has_value());
  EXPECT_TRUE(settle(*tracker, checker, 10));
  EXPECT_EQ(tracker->counts().reconnects, 1u);
}

// ---- faults

TEST(NdiTrackerFaults, BadCrcAndErrorRepliesAreCountedAndTooManyInARowFault) {
  ScriptedTools source(2);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.reply_option = 0x0001;
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, false, kBxTolerance);
  ASSERT_TRUE(settle(*tracker, checker, 5));

  ASSERT_TRUE(rig.emulator().inject({EmulatorFaultKind::BadCrc, 1, {}}).has_value());
  EXPECT_EQ(checker.reads(*tracker, 2), (std::vector<Checker::Read>{Checker::Read::Bad, Checker::Read::Frame}));
  EXPECT_EQ(tracker->counts().bad_crc, 1u);

  // Another host (here: the test) stops tracking: BX gets ERROR0C.
  const std::string kTstop = format_ndi_command("TSTOP");
  const std::string kTstart = format_ndi_command("TSTART");
  ASSERT_EQ(rig.emulator().respond(kTstop), "OKAYA896\r");
  EXPECT_EQ(checker.reads(*tracker, 1), std::vector<Checker::Read>{Checker::Read::Bad});
  EXPECT_EQ(tracker->counts().error_replies, 1u);
  EXPECT_EQ(tracker->counts().error_codes[0x0C], 1u);
  ASSERT_EQ(rig.emulator().respond(kTstart), "OKAYA896\r");
  EXPECT_EQ(checker.reads(*tracker, 1), std::vector<Checker::Read>{Checker::Read::Frame});

  // Six in a row (more than max_bad_replies_in_a_row = 5): Faulted.
  ASSERT_EQ(rig.emulator().respond(kTstop), "OKAYA896\r");
  EXPECT_EQ(checker.reads(*tracker, 6),
            (std::vector<Checker::Read>{Checker::Read::Bad, Checker::Read::Bad, Checker::Read::Bad, Checker::Read::Bad,
                                        Checker::Read::Bad, Checker::Read::Fault}));
  ASSERT_EQ(tracker->state(), TrackerState::Faulted);
  EXPECT_NE(tracker->fault()->message.find("6 bad replies in a row (more than 5)"), std::string::npos)
      << tracker->fault()->message;
  EXPECT_NE(tracker->fault()->message.find("ERROR0C"), std::string::npos) << tracker->fault()->message;

  // Reopen: the device is still at 115200, the driver starts at 9600: break, RESET, set-up.
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  EXPECT_TRUE(settle(*tracker, checker, 10));
  EXPECT_EQ(tracker->counts().breaks, 1u);
  EXPECT_EQ(tracker->counts().reconnects, 1u);
  EXPECT_GE(rig.emulator().counts().resets, 1u);
}

/// Injects `kind` once per count into a tracking Polaris: each costs frames (never a pose from
/// the damaged bytes, never a fault), then frames come again, checked against the emulator.
void expect_frames_lost_not_the_connection(EmulatorFaultKind kind, std::initializer_list<std::size_t> counts) {
  ScriptedTools source(2);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, true, kBxTolerance);
  ASSERT_TRUE(settle(*tracker, checker, 5));
  for (const std::size_t count : counts) {
    SCOPED_TRACE(count);
    const NdiTrackerCounts before = tracker->counts();
    ASSERT_TRUE(rig.emulator().inject({kind, count, {}}).has_value());
    const std::vector<Checker::Read> first = checker.reads(*tracker, 1, milliseconds{200});
    EXPECT_NE(first[0], Checker::Read::Frame);
    EXPECT_NE(first[0], Checker::Read::Fault);
    EXPECT_TRUE(settle(*tracker, checker, 5, 10));
    const NdiTrackerCounts& after = tracker->counts();
    EXPECT_GT(after.timeouts + after.garbage + after.bad_crc, before.timeouts + before.garbage + before.bad_crc);
  }
  const EmulatorCounts e = rig.emulator().counts();
  EXPECT_EQ(kind == EmulatorFaultKind::DropBytes ? e.bytes_dropped : e.garbage_bytes,
            std::accumulate(counts.begin(), counts.end(), std::size_t{0}));
  EXPECT_EQ(tracker->state(), TrackerState::Tracking);
}

TEST(NdiTrackerFaults, DroppedBytesCostAFrameNotTheConnection) {
  expect_frames_lost_not_the_connection(EmulatorFaultKind::DropBytes, {3, 30});  // the header; it and most of a handle
}

TEST(NdiTrackerFaults, LineNoiseBeforeARepliesCostsFramesNotTheConnection) {
  // A few bytes, then a burst longer than a BX reply (the noise holds CRs and BX start bytes).
  expect_frames_lost_not_the_connection(EmulatorFaultKind::Garbage, {7, 300});
}

TEST(NdiTrackerFaults, StallBeyondTheSilentLimitFaultsAndReopenRecoversThroughABreak) {
  ScriptedTools source(2);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.tracker.fault_after_silent_reads = 3;
  o.reply_timeout = milliseconds{300};
  o.reset_timeout = milliseconds{300};
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, true, kBxTolerance);
  ASSERT_TRUE(settle(*tracker, checker, 5));

  ASSERT_TRUE(rig.emulator().inject({EmulatorFaultKind::Stall, 1, milliseconds{1000}}).has_value());
  const std::vector<Checker::Read> kinds = checker.reads(*tracker, 3, milliseconds{100});
  EXPECT_EQ(kinds, (std::vector<Checker::Read>{Checker::Read::Silent, Checker::Read::Silent, Checker::Read::Fault}));
  ASSERT_EQ(tracker->state(), TrackerState::Faulted);

  // open() fails while the device is silent (no reply, break ignored), then succeeds through
  // the break once the stall is over (the device is still at 115200 and tracking).
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds{8};
  std::size_t attempts = 0;
  Result<void> opened = fail(ErrorCode::Io, "not tried");
  while (!opened && std::chrono::steady_clock::now() < give_up) {
    ++attempts;
    opened = tracker->open();
  }
  ASSERT_TRUE(opened.has_value()) << opened.error().message;
  EXPECT_GE(attempts, 1u);
  EXPECT_GE(tracker->counts().breaks, 1u);
  EXPECT_EQ(tracker->counts().reconnects, 1u);
  ASSERT_TRUE(tracker->start().has_value());
  EXPECT_TRUE(settle(*tracker, checker, 10));
  EXPECT_GE(rig.emulator().counts().resets, 1u);
}

TEST(NdiTrackerFaults, UnplugMakesTheDriverReprobeAndReconfigure) {
  ScriptedTools source(2);
  PtyRig rig(NdiDeviceKind::Polaris, source);
  NdiTrackerOptions o = polaris_options(rig.factory());
  o.tracker.fault_after_silent_reads = 3;
  const Bytes rom2 = o.tool_definitions[1];
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  Checker checker(rig.log(), kNdiPolarisRmsMm, true, kBxTolerance);
  ASSERT_TRUE(settle(*tracker, checker, 5));

  ASSERT_TRUE(rig.emulator().inject({EmulatorFaultKind::Unplug, 1, milliseconds{300}}).has_value());
  // Silent while unplugged, then at 9600 baud while the driver talks at 115200: still silent.
  const std::map<Checker::Read, std::size_t> kinds = checker.run(
      *tracker, [] { return false; }, 20, milliseconds{100});
  ASSERT_EQ(tracker->state(), TrackerState::Faulted);
  EXPECT_EQ(kinds.count(Checker::Read::Frame), 0u);
  std::this_thread::sleep_for(milliseconds{300});
  EXPECT_EQ(rig.emulator().counts().resets, 1u);
  EXPECT_TRUE(rig.emulator().tool_definition(2).empty());  // the power-up state lost the tools

  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  EXPECT_EQ(tracker->counts().reconnects, 1u);
  const Bytes loaded = rig.emulator().tool_definition(2);  // loaded again
  ASSERT_GE(loaded.size(), rom2.size());
  EXPECT_TRUE(std::equal(rom2.begin(), rom2.end(), loaded.begin()));
  ASSERT_TRUE(tracker->start().has_value());
  EXPECT_TRUE(settle(*tracker, checker, 10));
  EXPECT_GT(checker.count(TrackingStatus::Ok), 0u);
}

// ---- no allocation per frame

/// A transport that answers in the calling thread: set-up commands through
/// `NdiEmulator::respond`, and once one tracking reply has been seen, every further one from that
/// reply with its frame numbers advanced (patched in place, so that answering allocates nothing).
class LoopbackTransport final : public Transport {
 public:
  /// `steps`: how far each further reply's frame number advances (cyclic; 0: a repeat).
  LoopbackTransport(NdiEmulator& emulator, std::string tracking_command, std::vector<std::uint32_t> steps = {1})
      : Transport("loopback"),
        emulator_(emulator),
        tracking_command_(std::move(tracking_command)),
        steps_(std::move(steps)) {
    line_.reserve(8192);
    pending_.reserve(1 << 16);
  }

 protected:
  Result<void> do_write(std::span<const std::uint8_t> bytes, milliseconds) override {
    for (const std::uint8_t b : bytes) {
      line_.push_back(static_cast<char>(b));
      if (b == '\r') {
        answer();
        line_.clear();
      }
    }
    return {};
  }
  Result<std::size_t> do_read(std::span<std::uint8_t> buffer, milliseconds) override {
    const std::size_t n = std::min(buffer.size(), pending_.size() - read_);
    std::copy_n(pending_.begin() + static_cast<std::ptrdiff_t>(read_), n, buffer.begin());
    read_ += n;
    if (read_ == pending_.size()) {
      pending_.clear();
      read_ = 0;
    }
    return n;
  }
  void do_close() noexcept override {}

 private:
  void answer() {
    if (line_ == tracking_command_ && !template_.empty()) {
      advance();
      pending_.insert(pending_.end(), template_.begin(), template_.end());
      return;
    }
    const std::string reply = emulator_.respond(line_);
    if (line_ == tracking_command_) template_.assign(reply.begin(), reply.end());
    pending_.insert(pending_.end(), reply.begin(), reply.end());
  }

  /// The next frame number into every valid handle of the template (all handles are valid).
  void advance() {
    frame_ += steps_[step_++ % steps_.size()];
    if (template_[0] == 0xC4) {  // BX, option 0x0001: handle, status, 8 floats, port status, frame
      std::size_t at = 7;
      for (std::size_t h = 0; h < template_[6]; ++h, at += 42) {
        for (std::size_t b = 0; b < 4; ++b) template_[at + 38 + b] = static_cast<std::uint8_t>(frame_ >> (8 * b));
      }
      const std::uint16_t crc = ndi_crc16(std::span<const std::uint8_t>(template_).subspan(6, template_.size() - 8));
      template_[template_.size() - 2] = static_cast<std::uint8_t>(crc & 0xFF);
      template_[template_.size() - 1] = static_cast<std::uint8_t>(crc >> 8);
      return;
    }
    // TX: 2 hex count, per handle 2 hex handle + 51 transformation + 8 port status + 8 frame + LF.
    const auto put_hex = [&](std::size_t at, std::uint32_t value, std::size_t digits) {
      for (std::size_t d = 0; d < digits; ++d) {
        template_[at + d] = static_cast<std::uint8_t>("0123456789ABCDEF"[(value >> (4 * (digits - 1 - d))) & 0xF]);
      }
    };
    for (std::size_t at = 2; at + 70 <= template_.size() - 9; at += 70) put_hex(at + 61, frame_, 8);
    const std::size_t body = template_.size() - 5;
    put_hex(body, ndi_crc16(std::span<const std::uint8_t>(template_).first(body)), 4);
  }

  NdiEmulator& emulator_;
  std::string tracking_command_;
  std::string line_;
  Bytes pending_;
  std::size_t read_ = 0;
  Bytes template_;
  std::vector<std::uint32_t> steps_;
  std::size_t step_ = 0;
  std::uint32_t frame_ = 1000;
};

TEST(NdiTrackerFrames, RepeatedFrameNumbersAreNotHandedOutAndGapsAreCounted) {
  ScriptedTools source(2, true);
  NdiEmulator emulator(source, {NdiDeviceKind::Aurora, {}, {}, {}});
  NdiTrackerOptions o = polaris_options({});
  const std::string command = ndi_bx_command(0x0001);
  o.transport = [&]() -> Result<std::unique_ptr<Transport>> {
    return std::unique_ptr<Transport>(new LoopbackTransport(emulator, command, {1, 0, 3}));
  };
  o.serial = false;
  o.reply_option = 0x0001;
  o.tool_definitions.clear();
  std::unique_ptr<NdiTracker> tracker = make(std::move(o));
  ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
  ASSERT_TRUE(tracker->start().has_value());
  std::vector<Sample> out;
  ASSERT_TRUE(tracker->read(out, kReadTimeout).has_value());
  const std::uint32_t first = tracker->last_frame_number().value();
  std::set<std::uint32_t> handed_out{first};
  for (int k = 0; k < 30; ++k) {
    ASSERT_TRUE(tracker->read(out, kReadTimeout).has_value());
    EXPECT_TRUE(handed_out.insert(tracker->last_frame_number().value()).second) << "frame handed out twice";
    for (const Sample& s : out) EXPECT_EQ(s.status, TrackingStatus::Ok);
  }
  const NdiTrackerCounts& c = tracker->counts();
  EXPECT_EQ(c.frames, 31u);
  EXPECT_EQ(c.duplicate_frames, 15u);  // every third reply repeats the frame before it
  EXPECT_EQ(c.frame_gaps, (tracker->last_frame_number().value() - first) - 30u);
  EXPECT_GT(c.frame_gaps, 20u);
}

/// True when tests/support/allocation_probe.cpp is linked into this test (it counts `new`).
bool allocation_probe_linked() {
  const long before = hybridtrack::testing::allocations.load();
  auto* text = new std::string(100, 'x');
  asm volatile("" : : "r"(text) : "memory");
  delete text;
  return hybridtrack::testing::allocations.load() > before;
}

TEST(NdiTrackerAllocation, ReadsDoNotAllocateOnceWarm) {
  if (!allocation_probe_linked()) {
    GTEST_SKIP() << "support/allocation_probe.cpp is not linked into ndi_driver_test";
  }
  for (const bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "BX" : "TX");
    ScriptedTools source(3, true);
    NdiEmulator emulator(source, {NdiDeviceKind::Aurora, {}, {}, {}});
    NdiTrackerOptions o = polaris_options({});
    const std::string command = binary ? ndi_bx_command(0x0001) : ndi_tx_command(0x0001);
    o.transport = [&]() -> Result<std::unique_ptr<Transport>> {
      return std::unique_ptr<Transport>(new LoopbackTransport(emulator, command));
    };
    o.serial = false;
    o.binary = binary;
    o.reply_option = 0x0001;
    o.tool_definitions.clear();
    std::unique_ptr<NdiTracker> tracker = make(std::move(o));
    ASSERT_TRUE(tracker->open().has_value()) << tracker->fault()->message;
    ASSERT_TRUE(tracker->start().has_value());
    std::vector<Sample> out;
    for (int k = 0; k < 20; ++k) ASSERT_TRUE(tracker->read(out, kReadTimeout).has_value());
    const long before = hybridtrack::testing::allocations.load();
    std::size_t ok = 0;
    for (int k = 0; k < 500; ++k) {
      if (!tracker->read(out, kReadTimeout)) break;
      for (const Sample& s : out) ok += s.status == TrackingStatus::Ok ? 1 : 0;
    }
    const long allocated = hybridtrack::testing::allocations.load() - before;
    EXPECT_EQ(allocated, 0);
    EXPECT_EQ(ok, 500u * 3u);
    EXPECT_EQ(tracker->counts().frames, 520u);
  }
}

}  // namespace
}  // namespace hybridtrack::devices
