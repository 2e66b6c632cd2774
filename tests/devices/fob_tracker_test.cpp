// The Flock of Birds driver against the emulator on a pty: every pose equals the emulator's
// within the 14-bit quantisation (1 and 3 birds, three formats, two scales, STREAM and
// POINT); frames built from crafted bytes (gaps, bad records, resynchronisation); faults
// (lost bytes, stalls, an unplugged flock, a vanished device) and the reconnection after them.
#include "hybridtrack/devices/drivers/fob_tracker.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <numbers>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "hybridtrack/emulators/fob_emulator.hpp"
#include "support/allocation_probe.hpp"
#include "support/served_emulator.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;
using Frame = std::vector<Sample>;
using Bytes = std::vector<std::uint8_t>;

/// Centres of the test motion: within 36 in (914.4 mm), and beyond it but within 72 in.
const Eigen::Vector3d kCentre36(400.0, -100.0, 100.0);
const Eigen::Vector3d kCentre72(1200.0, -300.0, 200.0);

/// Bird k (from 0) at emulator time t: circles at 200 mm/s (1 mm per 5 ms period) and
/// turning at ~1 rad/s, so two frames a period apart never look alike within the bounds.
class CirclingBirds final : public EmulatorSource {
 public:
  CirclingBirds(std::size_t birds, double period_s, Eigen::Vector3d centre)
      : birds_(birds), period_s_(period_s), centre_(std::move(centre)) {}

  [[nodiscard]] std::size_t sensor_count() const override { return birds_; }
  [[nodiscard]] double period_s() const override { return period_s_; }
  void measure(double t_s, std::vector<Sample>& out) override {
    out.resize(birds_);
    for (std::size_t k = 0; k < birds_; ++k) {
      out[k] = Sample{};
      out[k].sensor_id = static_cast<std::uint32_t>(k + 1);
      out[k].status = TrackingStatus::Ok;
      out[k].pose = pose(k, t_s);
    }
  }
  [[nodiscard]] Pose pose(std::size_t k, double t) const {
    const double kk = static_cast<double>(k);
    const Eigen::Vector3d p =
        centre_ + Eigen::Vector3d(50.0 * std::cos(4.0 * t + kk), 90.0 * kk + 50.0 * std::sin(4.0 * t + kk),
                                  40.0 * kk + 15.0 * std::sin(2.3 * t));
    const Eigen::Vector3d r(0.6 * std::sin(1.1 * t + kk), 0.8 * std::cos(0.9 * t + 0.5 * kk),
                            1.2 + 0.5 * std::sin(1.7 * t) + 0.4 * kk);
    return *Pose::from_rotation_vector(r, p);
  }

 private:
  std::size_t birds_;
  double period_s_;
  Eigen::Vector3d centre_;
};

using Served = hybridtrack::testing::ServedEmulator<FobEmulator>;

/// The source's measurement of every set the emulator sent, in order.
class MeasurementLog {
 public:
  std::function<void(const FobEmulatorFrame&)> callback() {
    return [this](const FobEmulatorFrame& f) {
      const std::lock_guard lock(mutex_);
      frames_.emplace_back(f.measurement.begin(), f.measurement.end());
    };
  }
  [[nodiscard]] std::vector<Frame> frames() const {
    const std::lock_guard lock(mutex_);
    return frames_;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<Frame> frames_;
};

/// A pty, a scripted source and an emulator of it on the pty's device side.
struct Rig {
  Rig(std::size_t birds, const Eigen::Vector3d& centre, double period_s = 0.005)
      : pair(*PtyPair::open()), source(birds, period_s, centre), emulator(source, logged()) {}
  FobEmulatorOptions logged() {
    FobEmulatorOptions o;
    o.on_frame = log.callback();
    return o;
  }
  void serve() { served.emplace(emulator, pair.device()); }

  PtyPair pair;
  MeasurementLog log;
  CirclingBirds source;
  FobEmulator emulator;
  std::optional<Served> served;
};

FobTrackerOptions driver_options(const std::string& path, std::size_t birds, FobRecordFormat format,
                                 FobPositionScale scale, bool stream = true) {
  FobTrackerOptions o;
  o.tracker.name = "fob test";
  o.tracker.device_id = 4;
  o.tracker.source = Source::Em;
  o.tracker.fault_after_silent_reads = 10;
  o.transport = serial_port(path, 115200);
  o.birds = birds;
  o.format = format;
  o.scale = scale;
  o.stream = stream;
  o.reset_hold = milliseconds(10);
  o.reset_settle = milliseconds(20);
  o.reply_timeout = milliseconds(500);
  o.autoconfig_settle = milliseconds(10);
  o.stop_quiet = milliseconds(30);
  return o;
}

std::unique_ptr<FobTracker> make_tracker(FobTrackerOptions options) {
  auto t = FobTracker::create(std::move(options));
  EXPECT_TRUE(t) << t.error().message;
  return t ? std::move(*t) : nullptr;
}

/// Worst-case differences of a decoded pose from the pose encoded, per component of the
/// position (mm) and as the angle of the relative rotation (rad), from the 14-bit words.
/// With δ = 2^-13 (the word step relative to full scale):
///  - position: each axis is rounded to the nearest step: |Δ| <= step / 2;
///  - POSITION/QUATERNION: each component is rounded (|Δ| <= δ/2), a component near +1
///    saturates at 1 - δ (|Δ| <= δ); so |Δq| <= sqrt(δ² + 3 (δ/2)²) = 1.32 δ, and the angle
///    between unit quaternions q and (q + Δq)/|q + Δq| is at most 2 |Δq| = 2.65 δ: bound 3 δ;
///  - POSITION/MATRIX: element errors E with ‖E‖_F <= sqrt(3 δ² + 6 (δ/2)²) = 2.12 δ; the
///    nearest rotation to R + E differs from R by the skew part of RᵀE, an angle
///    <= ‖E‖_F / √2 = 1.5 δ: bound 2 δ;
///  - POSITION/ANGLES: each of azimuth, elevation, roll is rounded to half a step of
///    180° δ = π δ rad, and the angle of a product of rotations is at most the sum of the
///    angles of the factors' errors: 3 π δ / 2 = 4.71 δ.
/// (δ = 1.22e-4: 3.7e-4, 2.4e-4 and 5.8e-4 rad, i.e. 0.021, 0.014 and 0.033 deg.)
struct Bounds {
  double position_mm = 0.0;
  double angle_rad = 0.0;
};

Bounds bounds(FobRecordFormat format, FobPositionScale scale) {
  constexpr double d = kFobWordStep;
  const double angle = format == FobRecordFormat::PositionAngles   ? 1.5 * std::numbers::pi * d
                       : format == FobRecordFormat::PositionMatrix ? 2.0 * d
                                                                   : 3.0 * d;
  return {0.5 * fob_position_step_mm(scale) + 1e-9, angle + 1e-9};
}

struct Worst {
  double position_mm = 0.0;
  double angle_rad = 0.0;
  std::size_t ok_samples = 0;
};

/// Whether every `Ok` sample of `frame` is the pose of its bird in `logged` within `b`.
bool same_measurement(const Frame& frame, const Frame& logged, const Bounds& b, Worst* worst) {
  Worst w;
  for (const Sample& s : frame) {
    if (s.status != TrackingStatus::Ok) continue;
    if (s.sensor_id < 1 || s.sensor_id > logged.size()) return false;
    const Pose& truth = logged[s.sensor_id - 1].pose;
    const double dp = (s.pose.translation() - truth.translation()).cwiseAbs().maxCoeff();
    const double da = rotation_distance_rad(s.pose, truth);
    if (dp > b.position_mm || da > b.angle_rad) return false;
    w.position_mm = std::max(w.position_mm, dp);
    w.angle_rad = std::max(w.angle_rad, da);
    ++w.ok_samples;
  }
  if (worst != nullptr) {
    worst->position_mm = std::max(worst->position_mm, w.position_mm);
    worst->angle_rad = std::max(worst->angle_rad, w.angle_rad);
    worst->ok_samples += w.ok_samples;
  }
  return true;
}

/// Matches every driver frame with an `Ok` sample to a frame of the emulator's log, in order
/// and never twice (so no `Ok` pose is stale or made up). `consecutive`: the matched log
/// frames follow each other from the first (nothing lost or skipped between them).
Worst check_against_log(const std::vector<Frame>& frames, const std::vector<Frame>& log, const Bounds& b,
                        bool consecutive) {
  Worst worst;
  std::size_t next = 0;
  std::size_t matched = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const bool any_ok = std::ranges::any_of(frames[i], [](const Sample& s) { return s.status == TrackingStatus::Ok; });
    if (!any_ok) continue;
    std::size_t j = next;
    while (j < log.size() && !same_measurement(frames[i], log[j], b, nullptr)) ++j;
    if (j == log.size()) {
      ADD_FAILURE() << "driver frame " << i << " matches no emulator frame from " << next << " of " << log.size();
      return worst;
    }
    if (consecutive) {
      EXPECT_EQ(j, matched) << "driver frame " << i;
    }
    (void)same_measurement(frames[i], log[j], b, &worst);
    next = j + 1;
    ++matched;
  }
  return worst;
}

/// `n` frames read with `timeout` each; every read must succeed.
std::vector<Frame> read_frames(FobTracker& tracker, std::size_t n, milliseconds timeout = milliseconds(1000)) {
  std::vector<Frame> frames;
  Frame out;
  for (std::size_t i = 0; i < n; ++i) {
    auto r = tracker.read(out, timeout);
    EXPECT_TRUE(r) << r.error().message;
    if (!r) break;
    frames.push_back(out);
  }
  return frames;
}

bool all_ok(const Frame& f) {
  return !f.empty() && std::ranges::all_of(f, [](const Sample& s) { return s.status == TrackingStatus::Ok; });
}

/// No sample that is not `Ok` carries anything but the identity (nothing stale leaks out).
void expect_non_ok_hold_no_pose(const std::vector<Frame>& frames) {
  for (const Frame& f : frames) {
    for (const Sample& s : f) {
      if (s.status == TrackingStatus::Ok) continue;
      EXPECT_TRUE(s.pose.translation().isZero()) << "a " << to_string(s.status) << " sample carries a position";
    }
  }
}

// ---------------------------------------------------------------------------------------
// Options and requests.

TEST(FobTracker, CreateRefusesBadOptionsNamingTheValue) {
  const auto refused = [](FobTrackerOptions o, const std::string& text) {
    auto t = FobTracker::create(std::move(o));
    ASSERT_FALSE(t) << text;
    EXPECT_EQ(t.error().code, ErrorCode::InvalidArgument);
    EXPECT_THAT(t.error().message, HasSubstr(text));
  };
  const auto base = [] {
    return driver_options("/dev/null", 1, FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36);
  };
  FobTrackerOptions o = base();
  o.birds = 0;
  refused(o, "birds = 0");
  o.birds = 15;
  refused(o, "birds = 15");
  o = base();
  o.format = FobRecordFormat::Position;
  refused(o, "POSITION has no whole pose");
  o.format = FobRecordFormat::Quaternion;
  refused(o, "QUATERNION has no whole pose");
  o = base();
  o.error_mm = -1.0;
  refused(o, "error_mm = -1");
  o.error_mm = std::nan("");
  refused(o, "error_mm = nan");
  o = base();
  o.transport = nullptr;
  refused(o, "no transport factory");
  o = base();
  o.reply_timeout = milliseconds(0);
  refused(o, "reply_timeout = 0 ms");
  o = base();
  o.reset_hold = milliseconds(-5);
  refused(o, "reset_hold = -5 ms");

  auto t = FobTracker::create(base());
  ASSERT_TRUE(t);
  EXPECT_THAT(std::vector<std::uint32_t>((*t)->sensor_ids().begin(), (*t)->sensor_ids().end()),
              ::testing::ElementsAre(1u));
  o = base();
  o.birds = 3;
  t = FobTracker::create(o);
  ASSERT_TRUE(t);
  EXPECT_THAT(std::vector<std::uint32_t>((*t)->sensor_ids().begin(), (*t)->sensor_ids().end()),
              ::testing::ElementsAre(1u, 2u, 3u));
}

TEST(FobTracker, StartWhileClosedIsRefused) {
  auto t = make_tracker(driver_options("/dev/null", 1, FobRecordFormat::PositionAngles, FobPositionScale::Inches36));
  ASSERT_NE(t, nullptr);
  const auto r = t->start();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(r.error().message, HasSubstr("not allowed while closed"));
  EXPECT_EQ(t->state(), TrackerState::Closed);
}

TEST(FobTracker, OpenFailsNamingThePortAndTheRequestWhenNothingAnswers) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair);
  FobTrackerOptions o =
      driver_options(pair->slave_path(), 1, FobRecordFormat::PositionAngles, FobPositionScale::Inches36);
  o.reply_timeout = milliseconds(100);
  auto t = make_tracker(o);
  const auto r = t->open();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Io);
  EXPECT_THAT(r.error().message, HasSubstr(pair->slave_path()));
  EXPECT_THAT(r.error().message, HasSubstr("no reply to EXAMINE STATUS (0) within 100 ms"));
  EXPECT_EQ(t->state(), TrackerState::Faulted);
}

TEST(FobTracker, OpenFailsNamingTheCountWhenTheFlockHasFewerBirds) {
  Rig rig(2, kCentre36);
  rig.serve();
  auto t = make_tracker(
      driver_options(rig.pair.slave_path(), 3, FobRecordFormat::PositionAngles, FobPositionScale::Inches36));
  const auto r = t->open();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Io);
  EXPECT_THAT(r.error().message, HasSubstr("FBB SYSTEM STATUS before AUTOCONFIG shows 2 of birds 1..3 accessible"));
  EXPECT_THAT(r.error().message, HasSubstr(rig.pair.slave_path()));
}

// ---------------------------------------------------------------------------------------
// End to end: the driver's poses are the emulator's.

struct E2eCase {
  std::size_t birds;
  FobRecordFormat format;
  FobPositionScale scale;
  bool stream;
};

std::string case_name(const ::testing::TestParamInfo<E2eCase>& info) {
  const E2eCase& c = info.param;
  const char* format = c.format == FobRecordFormat::PositionAngles   ? "Angles"
                       : c.format == FobRecordFormat::PositionMatrix ? "Matrix"
                                                                     : "Quaternion";
  return "Birds" + std::to_string(c.birds) + "_" + format +
         (c.scale == FobPositionScale::Inches72 ? "_72in" : "_36in") + (c.stream ? "_Stream" : "_Point");
}

std::vector<E2eCase> all_cases() {
  std::vector<E2eCase> cases;
  for (const std::size_t birds : {std::size_t{1}, std::size_t{3}}) {
    for (const FobRecordFormat format :
         {FobRecordFormat::PositionAngles, FobRecordFormat::PositionMatrix, FobRecordFormat::PositionQuaternion}) {
      for (const FobPositionScale scale : {FobPositionScale::Inches36, FobPositionScale::Inches72}) {
        for (const bool stream : {true, false}) cases.push_back({birds, format, scale, stream});
      }
    }
  }
  return cases;
}

class FobEndToEnd : public ::testing::TestWithParam<E2eCase> {};

TEST_P(FobEndToEnd, EveryPoseIsTheEmulatorsWithinTheQuantisation) {
  const E2eCase c = GetParam();
  constexpr std::size_t kFrames = 12;
  // At 72 in the motion lies beyond 36 in: only a scale that took effect can report it.
  Rig rig(c.birds, c.scale == FobPositionScale::Inches72 ? kCentre72 : kCentre36);
  rig.serve();
  auto tracker = make_tracker(driver_options(rig.pair.slave_path(), c.birds, c.format, c.scale, c.stream));
  ASSERT_NE(tracker, nullptr);
  const auto opened = tracker->open();
  ASSERT_TRUE(opened) << opened.error().message;
  EXPECT_EQ(tracker->device_info().model, "6DFOB");
  EXPECT_EQ(tracker->device_info().revision, (FobRevision{3, 67}));
  EXPECT_EQ(tracker->device_info().status.format, c.format);
  EXPECT_EQ(tracker->device_info().status.initialized, c.birds > 1);
  ASSERT_TRUE(tracker->start());
  const std::vector<Frame> frames = read_frames(*tracker, kFrames);
  ASSERT_TRUE(tracker->stop());
  tracker->close();
  ASSERT_TRUE(rig.served->halt());

  ASSERT_EQ(frames.size(), kFrames);
  for (const Frame& f : frames) {
    ASSERT_EQ(f.size(), c.birds);
    for (std::size_t k = 0; k < c.birds; ++k) {
      EXPECT_EQ(f[k].status, TrackingStatus::Ok);
      EXPECT_EQ(f[k].sensor_id, k + 1);
      EXPECT_EQ(f[k].device_id, 4u);
      EXPECT_EQ(f[k].source, Source::Em);
      EXPECT_EQ(f[k].error_mm, 1.8);
    }
  }
  const Bounds b = bounds(c.format, c.scale);
  const Worst w = check_against_log(frames, rig.log.frames(), b, true);
  EXPECT_EQ(w.ok_samples, kFrames * c.birds);
  std::printf("[ fob e2e  ] %-32s max |dp| %.4f mm (bound %.4f), max angle %.2e rad (bound %.2e)\n",
              case_name({c, 0}).c_str(), w.position_mm, b.position_mm, w.angle_rad, b.angle_rad);
  const FobTrackerCounts counts = tracker->counts();
  EXPECT_GE(counts.records, kFrames * c.birds);
  EXPECT_EQ(counts.rejected, 0u);
  EXPECT_EQ(counts.discarded_bytes, 0u);
  EXPECT_EQ(counts.invalid_records, 0u);
  EXPECT_EQ(counts.incomplete_frames, 0u);
  EXPECT_EQ(counts.connects, 1u);
}

INSTANTIATE_TEST_SUITE_P(FormatsScalesModes, FobEndToEnd, ::testing::ValuesIn(all_cases()), case_name);

TEST(FobTracker, StopThenStartStreamsAgain) {
  Rig rig(1, kCentre36);
  rig.serve();
  auto t = make_tracker(
      driver_options(rig.pair.slave_path(), 1, FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36));
  ASSERT_TRUE(t->open());
  EXPECT_EQ(t->identity().serial, "1001");  // the emulator's master bird
  EXPECT_EQ(t->identity().model, t->device_info().model);
  EXPECT_FALSE(t->identity().model.empty());
  ASSERT_TRUE(t->start());
  std::vector<Frame> frames = read_frames(*t, 4);
  ASSERT_TRUE(t->stop());
  EXPECT_EQ(t->state(), TrackerState::Configured);
  ASSERT_TRUE(t->start());
  const std::vector<Frame> more = read_frames(*t, 4);
  frames.insert(frames.end(), more.begin(), more.end());
  ASSERT_TRUE(rig.served->halt());  // every set sent is in the log
  ASSERT_EQ(frames.size(), 8u);
  for (const Frame& f : frames) EXPECT_TRUE(all_ok(f));
  (void)check_against_log(frames, rig.log.frames(),
                          bounds(FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36), false);
}

// ---------------------------------------------------------------------------------------
// Frames from crafted bytes: the emulator configures the driver, then the test is the flock.

/// One group-mode record of bird `address` at 36 in (`raw_q`: the quaternion words to send).
Bytes record(std::uint8_t address, const Pose& pose, FobRecordFormat format = FobRecordFormat::PositionQuaternion,
             std::optional<Eigen::Quaterniond> raw_q = std::nullopt) {
  FobMeasurement m = fob_measurement_from_pose(pose, format);
  if (raw_q) m.q_device_sensor = *raw_q;
  m.fbb_address = address;
  const auto r = encode_fob_record(m, FobRecordLayout{format, false, true}, FobPositionScale::Inches36);
  EXPECT_TRUE(r);
  return {r->bytes().begin(), r->bytes().end()};
}

/// The pose the driver must make of a POSITION/QUATERNION record (the codec's decoding).
Pose decoded_pose(const Bytes& bytes) {
  const auto m = decode_fob_record(bytes, FobRecordLayout{FobRecordFormat::PositionQuaternion, false, true},
                                   FobPositionScale::Inches36);
  EXPECT_TRUE(m);
  const auto p = fob_pose(*m);
  EXPECT_TRUE(p);
  return *p;
}

/// A tracker of 3 birds in `format`, configured by the emulator and started; the emulator is
/// halted so the test writes the flock's bytes itself.
struct CraftedRig {
  explicit CraftedRig(FobRecordFormat format = FobRecordFormat::PositionQuaternion) : rig(3, kCentre36) {
    rig.serve();
    tracker = make_tracker(driver_options(rig.pair.slave_path(), 3, format, FobPositionScale::Inches36));
    const auto opened = tracker->open();
    EXPECT_TRUE(opened) << opened.error().message;
    EXPECT_TRUE(rig.served->halt());
    EXPECT_TRUE(tracker->start());
  }
  void write(const Bytes& bytes) { EXPECT_TRUE(rig.pair.device().write(bytes)); }

  Rig rig;
  std::unique_ptr<FobTracker> tracker;
};

TEST(FobTracker, FramesFromCraftedBytesMarkGapsBadRecordsAndLostBytes) {
  CraftedRig c;
  const auto pose = [](int frame, int bird) {
    return *Pose::from_rotation_vector(Eigen::Vector3d(0.1 * frame, 0.2 * bird, 0.3),
                                       Eigen::Vector3d(100.0 + 10 * frame, 50.0 * bird, -20.0));
  };
  std::vector<Bytes> records;
  Bytes stream;
  const auto add = [&](Bytes r) {
    stream.insert(stream.end(), r.begin(), r.end());
    records.push_back(std::move(r));
  };
  // A: whole.  B: bird 2's quaternion has norm 0.5.  C: bird 2 absent.  D: bird 1 absent.
  // E: bird 3 absent (the frame ends at F's bird 1).  F: bird 2 lost 3 bytes inside.
  // G: 2 bytes of noise first, then whole.
  for (int b = 1; b <= 3; ++b) add(record(static_cast<std::uint8_t>(b), pose(0, b)));
  add(record(1, pose(1, 1)));
  add(record(2, pose(1, 2), FobRecordFormat::PositionQuaternion, Eigen::Quaterniond(0.5, 0.0, 0.0, 0.0)));
  add(record(3, pose(1, 3)));
  add(record(1, pose(2, 1)));
  add(record(3, pose(2, 3)));
  add(record(2, pose(3, 2)));
  add(record(3, pose(3, 3)));
  add(record(1, pose(4, 1)));
  add(record(2, pose(4, 2)));
  add(record(1, pose(5, 1)));
  Bytes cut = record(2, pose(5, 2));
  cut.erase(cut.begin() + 3, cut.begin() + 6);
  stream.insert(stream.end(), cut.begin(), cut.end());
  add(record(3, pose(5, 3)));
  stream.push_back(0x11);
  stream.push_back(0x22);
  for (int b = 1; b <= 3; ++b) add(record(static_cast<std::uint8_t>(b), pose(6, b)));
  c.write(stream);

  using S = TrackingStatus;
  // Per frame: the expected status of birds 1..3, and which `records` entry each Ok one is.
  const std::vector<std::array<S, 3>> statuses{
      {S::Ok, S::Ok, S::Ok},      {S::Ok, S::Invalid, S::Ok}, {S::Ok, S::Missing, S::Ok}, {S::Missing, S::Ok, S::Ok},
      {S::Ok, S::Ok, S::Missing}, {S::Ok, S::Invalid, S::Ok}, {S::Ok, S::Ok, S::Ok}};
  const std::vector<std::array<int, 3>> which{{0, 1, 2},    {3, -1, 5},   {6, -1, 7},  {-1, 8, 9},
                                              {10, 11, -1}, {12, -1, 13}, {14, 15, 16}};
  std::vector<Frame> frames = read_frames(*c.tracker, statuses.size(), milliseconds(500));
  ASSERT_EQ(frames.size(), statuses.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    ASSERT_EQ(frames[f].size(), 3u);
    for (std::size_t k = 0; k < 3; ++k) {
      const Sample& s = frames[f][k];
      EXPECT_EQ(s.sensor_id, k + 1);
      EXPECT_EQ(s.status, statuses[f][k]) << "frame " << f << " bird " << k + 1;
      if (which[f][k] < 0) continue;
      const Pose want = decoded_pose(records[static_cast<std::size_t>(which[f][k])]);
      EXPECT_TRUE(s.pose.translation() == want.translation()) << "frame " << f << " bird " << k + 1;
      EXPECT_TRUE(s.pose.rotation().coeffs() == want.rotation().coeffs()) << "frame " << f << " bird " << k + 1;
    }
  }
  expect_non_ok_hold_no_pose(frames);

  // Nothing more: a silent read gives Missing samples, never the last poses again.
  Frame out;
  ASSERT_TRUE(c.tracker->read(out, milliseconds(50)));
  ASSERT_EQ(out.size(), 3u);
  for (const Sample& s : out) EXPECT_EQ(s.status, TrackingStatus::Missing);
  expect_non_ok_hold_no_pose({out});

  const FobTrackerCounts counts = c.tracker->counts();
  EXPECT_EQ(counts.records, 17u);
  EXPECT_EQ(counts.rejected, 1u);
  EXPECT_EQ(counts.discarded_bytes, 2u);
  EXPECT_EQ(counts.invalid_records, 1u);
  EXPECT_EQ(counts.incomplete_frames, 4u);
  EXPECT_EQ(counts.timeouts, 1u);
}

std::string format_name(const ::testing::TestParamInfo<FobRecordFormat>& param) {
  return param.param == FobRecordFormat::PositionAngles   ? "Angles"
         : param.param == FobRecordFormat::PositionMatrix ? "Matrix"
                                                          : "Quaternion";
}

class FobHotPath : public ::testing::TestWithParam<FobRecordFormat> {};

TEST_P(FobHotPath, ReadingAWarmStreamAllocatesNothing) {
  {
    const long before = ::hybridtrack::testing::allocations.load();
    auto* probe = new int(1);
    asm volatile("" : : "r"(probe) : "memory");
    delete probe;
    if (::hybridtrack::testing::allocations.load() == before) {
      GTEST_SKIP() << "support/allocation_probe.cpp is not linked into this test executable";
    }
  }
  CraftedRig c(GetParam());
  Bytes stream;
  constexpr int kFrames = 40;
  for (int f = 0; f < kFrames; ++f) {
    for (int b = 1; b <= 3; ++b) {
      const Bytes r = record(static_cast<std::uint8_t>(b),
                             *Pose::from_rotation_vector(Eigen::Vector3d(0.01 * f, 0.2, 0.1 * b),
                                                         Eigen::Vector3d(100.0 + f, 10.0 * b, 5.0)),
                             GetParam());
      stream.insert(stream.end(), r.begin(), r.end());
    }
  }
  c.write(stream);
  Frame out;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(c.tracker->read(out, milliseconds(500)));
  const long before = ::hybridtrack::testing::allocations.load();
  bool ok = true;
  for (int i = 0; i < 30; ++i) {
    ok = ok && c.tracker->read(out, milliseconds(500)).has_value() && all_ok(out);
  }
  const long allocated = ::hybridtrack::testing::allocations.load() - before;
  EXPECT_TRUE(ok);
  EXPECT_EQ(allocated, 0) << "in 30 reads of 3 " << to_string(GetParam()) << " records";
}

INSTANTIATE_TEST_SUITE_P(PoseFormats, FobHotPath,
                         ::testing::Values(FobRecordFormat::PositionAngles, FobRecordFormat::PositionMatrix,
                                           FobRecordFormat::PositionQuaternion),
                         format_name);

// ---------------------------------------------------------------------------------------
// Faults.

/// Reads until a read fails (at most `limit` reads); the frames before and the error.
std::pair<std::vector<Frame>, std::optional<Error>> read_until_fault(FobTracker& t, milliseconds timeout,
                                                                     std::size_t limit = 200) {
  std::vector<Frame> frames;
  Frame out;
  for (std::size_t i = 0; i < limit; ++i) {
    auto r = t.read(out, timeout);
    frames.push_back(out);
    if (!r) return {frames, r.error()};
  }
  return {frames, std::nullopt};
}

/// Three birds streaming position/quaternion at 36 in: 5 frames, then `fault`, then `after`
/// frames; the tracker's state and counts before it stops.
struct FaultRun {
  std::vector<Frame> frames;
  TrackerState state = TrackerState::Closed;
  FobTrackerCounts counts;
};
FaultRun three_birds_around(Rig& rig, const EmulatorFault& fault, std::size_t after) {
  FaultRun run;
  rig.serve();
  auto t = make_tracker(
      driver_options(rig.pair.slave_path(), 3, FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36));
  EXPECT_TRUE(t->open());
  EXPECT_TRUE(t->start());
  run.frames = read_frames(*t, 5);
  EXPECT_TRUE(rig.emulator.inject(fault));
  const std::vector<Frame> more = read_frames(*t, after);
  run.frames.insert(run.frames.end(), more.begin(), more.end());
  run.state = t->state();
  run.counts = t->counts();
  EXPECT_TRUE(t->stop());
  EXPECT_TRUE(rig.served->halt());
  return run;
}

TEST(FobTracker, LostBytesMakeOneBirdInvalidInOneFrameAndTheNextFramesOk) {
  Rig rig(3, kCentre36);
  const FaultRun run = three_birds_around(rig, EmulatorFault{EmulatorFaultKind::DropBytes, 5, milliseconds(0)}, 15);
  const std::vector<Frame>& frames = run.frames;
  ASSERT_EQ(frames.size(), 20u);
  std::size_t bad_frames = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (all_ok(frames[i])) continue;
    ++bad_frames;
    EXPECT_GE(i, 5u);
    // Bird 1's record lost bytes 1-5: rejected at bird 2's phasing byte; birds 2 and 3 are whole.
    EXPECT_EQ(frames[i][0].status, TrackingStatus::Invalid);
    EXPECT_EQ(frames[i][1].status, TrackingStatus::Ok);
    EXPECT_EQ(frames[i][2].status, TrackingStatus::Ok);
  }
  EXPECT_EQ(bad_frames, 1u);
  EXPECT_EQ(run.counts.rejected, 1u);
  EXPECT_EQ(rig.emulator.counts().bytes_dropped, 5u);
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(),
                          bounds(FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36), true);
}

TEST(FobTracker, LineNoiseBeforeARecordIsRejectedAndTheFramesAfterItAreOk) {
  Rig rig(3, kCentre36);
  const FaultRun run = three_birds_around(rig, EmulatorFault{EmulatorFaultKind::Garbage, 40, milliseconds(0)}, 25);
  const std::vector<Frame>& frames = run.frames;
  ASSERT_EQ(frames.size(), 30u);
  EXPECT_EQ(run.state, TrackerState::Tracking);
  std::size_t bad_frames = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (all_ok(frames[i])) continue;
    ++bad_frames;
    EXPECT_GE(i, 5u);
  }
  // The noise costs at most the frames it reaches into; the last ten are whole again.
  EXPECT_LE(bad_frames, 3u);
  for (std::size_t i = 20; i < frames.size(); ++i) EXPECT_TRUE(all_ok(frames[i])) << "frame " << i;
  EXPECT_EQ(rig.emulator.counts().garbage_bytes, 40u);
  EXPECT_GT(run.counts.rejected + run.counts.discarded_bytes + run.counts.invalid_records, 0u);  // seen, not taken
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(),
                          bounds(FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36), true);
}

TEST(FobTracker, AShortStallGivesMissingFramesThenOkWithoutAFault) {
  Rig rig(1, kCentre36);
  rig.serve();
  FobTrackerOptions o =
      driver_options(rig.pair.slave_path(), 1, FobRecordFormat::PositionAngles, FobPositionScale::Inches36);
  o.tracker.fault_after_silent_reads = 20;  // 20 reads of 40 ms: 800 ms of silence
  auto t = make_tracker(o);
  ASSERT_TRUE(t->open());
  ASSERT_TRUE(t->start());
  std::vector<Frame> frames = read_frames(*t, 3);
  ASSERT_TRUE(rig.emulator.inject(EmulatorFault{EmulatorFaultKind::Stall, 1, milliseconds(200)}));
  std::size_t missing = 0;
  std::size_t ok_after = 0;
  Frame out;
  for (int i = 0; i < 100 && ok_after < 5; ++i) {
    auto r = t->read(out, milliseconds(40));
    ASSERT_TRUE(r) << r.error().message;
    frames.push_back(out);
    ASSERT_EQ(out.size(), 1u);
    if (out[0].status == TrackingStatus::Missing) ++missing;
    if (missing > 0 && out[0].status == TrackingStatus::Ok) ++ok_after;
  }
  EXPECT_GE(missing, 2u);
  EXPECT_EQ(ok_after, 5u);
  EXPECT_EQ(t->state(), TrackerState::Tracking);
  ASSERT_TRUE(rig.served->halt());  // every set sent is in the log
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(), bounds(FobRecordFormat::PositionAngles, FobPositionScale::Inches36),
                          true);
}

TEST(FobTracker, ALongStallFaultsAndReopeningRecovers) {
  Rig rig(1, kCentre72);
  rig.serve();
  FobTrackerOptions o =
      driver_options(rig.pair.slave_path(), 1, FobRecordFormat::PositionMatrix, FobPositionScale::Inches72);
  o.tracker.fault_after_silent_reads = 5;
  auto t = make_tracker(o);
  ASSERT_TRUE(t->open());
  ASSERT_TRUE(t->start());
  std::vector<Frame> frames = read_frames(*t, 3);
  const auto stall_end = Clock::now() + milliseconds(600);
  ASSERT_TRUE(rig.emulator.inject(EmulatorFault{EmulatorFaultKind::Stall, 1, milliseconds(600)}));
  auto [before, error] = read_until_fault(*t, milliseconds(30));
  frames.insert(frames.end(), before.begin(), before.end());
  ASSERT_TRUE(error);
  EXPECT_EQ(error->code, ErrorCode::Io);
  EXPECT_THAT(error->message, HasSubstr("no data in 5 reads"));
  EXPECT_EQ(t->state(), TrackerState::Faulted);
  for (const Sample& s : frames.back()) EXPECT_EQ(s.status, TrackingStatus::Invalid);

  std::this_thread::sleep_until(stall_end + milliseconds(50));
  const auto reopened = t->open();
  ASSERT_TRUE(reopened) << reopened.error().message;
  ASSERT_TRUE(t->start());
  const std::vector<Frame> after = read_frames(*t, 5);
  ASSERT_EQ(after.size(), 5u);
  for (const Frame& f : after) EXPECT_TRUE(all_ok(f));
  frames.insert(frames.end(), after.begin(), after.end());
  EXPECT_EQ(t->counts().connects, 2u);
  EXPECT_EQ(t->counts().reconnects(), 1u);
  EXPECT_EQ(rig.emulator.counts().resets, 2u);  // both connects reset the flock with RTS
  ASSERT_TRUE(rig.served->halt());              // every set sent is in the log
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(), bounds(FobRecordFormat::PositionMatrix, FobPositionScale::Inches72),
                          false);
}

TEST(FobTracker, AnUnpluggedFlockFaultsAndReopeningResetsAndReconfiguresIt) {
  Rig rig(3, kCentre72);
  rig.serve();
  FobTrackerOptions o =
      driver_options(rig.pair.slave_path(), 3, FobRecordFormat::PositionAngles, FobPositionScale::Inches72);
  o.tracker.fault_after_silent_reads = 5;
  auto t = make_tracker(o);
  ASSERT_TRUE(t->open());
  ASSERT_TRUE(t->start());
  std::vector<Frame> frames = read_frames(*t, 3);
  const auto back = Clock::now() + milliseconds(300);
  ASSERT_TRUE(rig.emulator.inject(EmulatorFault{EmulatorFaultKind::Unplug, 1, milliseconds(300)}));
  auto [before, error] = read_until_fault(*t, milliseconds(30));
  frames.insert(frames.end(), before.begin(), before.end());
  ASSERT_TRUE(error);
  EXPECT_EQ(t->state(), TrackerState::Faulted);

  // Back at power-up defaults (POSITION/ANGLES, 36 in, no group mode, not autoconfigured):
  // the motion beyond 36 in can be reported again only after a full reset and configuration.
  std::this_thread::sleep_until(back + milliseconds(50));
  const auto reopened = t->open();
  ASSERT_TRUE(reopened) << reopened.error().message;
  ASSERT_TRUE(t->start());
  const std::vector<Frame> after = read_frames(*t, 5);
  ASSERT_EQ(after.size(), 5u);
  for (const Frame& f : after) EXPECT_TRUE(all_ok(f));
  frames.insert(frames.end(), after.begin(), after.end());
  EXPECT_EQ(rig.emulator.counts().resets, 3u);  // RTS, unplug, RTS
  EXPECT_EQ(t->counts().reconnects(), 1u);
  ASSERT_TRUE(rig.served->halt());  // every set sent is in the log
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(), bounds(FobRecordFormat::PositionAngles, FobPositionScale::Inches72),
                          false);
}

TEST(FobTracker, AVanishedDeviceFaultsWithAnIoErrorNamingThePort) {
  Rig rig(1, kCentre36);
  rig.serve();
  auto t = make_tracker(
      driver_options(rig.pair.slave_path(), 1, FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36));
  ASSERT_TRUE(t->open());
  ASSERT_TRUE(t->start());
  std::vector<Frame> frames = read_frames(*t, 2);
  ASSERT_TRUE(rig.served->halt());
  rig.pair.device().close();
  auto [before, error] = read_until_fault(*t, milliseconds(100));
  frames.insert(frames.end(), before.begin(), before.end());
  ASSERT_TRUE(error);
  EXPECT_EQ(error->code, ErrorCode::Io);
  EXPECT_THAT(error->message, HasSubstr(rig.pair.slave_path()));
  EXPECT_THAT(error->message, ::testing::Not(HasSubstr("no data in")));  // the link failed, not silence
  EXPECT_EQ(t->state(), TrackerState::Faulted);
  for (const Sample& s : frames.back()) EXPECT_EQ(s.status, TrackingStatus::Invalid);
  Frame out;
  EXPECT_FALSE(t->read(out, milliseconds(10)));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].status, TrackingStatus::Invalid);
  expect_non_ok_hold_no_pose(frames);
  (void)check_against_log(frames, rig.log.frames(),
                          bounds(FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36), true);
}

}  // namespace
}  // namespace hybridtrack::devices
