// The Flock of Birds emulator byte for byte over a pty: EXAMINE replies, POINT records equal to
// the codec's encoding of the source's pose, group mode, RS232-TO-FBB addressing, STREAM
// pacing, RTS reset, skipped records and the injected faults.
#include "hybridtrack/emulators/fob_emulator.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "hybridtrack/devices/protocol/fob_command.hpp"
#include "hybridtrack/devices/protocol/fob_examine.hpp"
#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "support/served_emulator.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;
using ::testing::ElementsAre;
using ::testing::ElementsAreArray;
using ::testing::HasSubstr;
using Bytes = std::vector<std::uint8_t>;

/// Bird k (from 0) at emulator time t: a known pose, or what the test fixed for it.
class ScriptedBirds final : public EmulatorSource {
 public:
  ScriptedBirds(std::size_t birds, double period_s) : birds_(birds), period_s_(period_s), fixed_(birds) {
    status_.assign(birds, TrackingStatus::Ok);
  }

  [[nodiscard]] std::size_t sensor_count() const override { return birds_; }
  [[nodiscard]] double period_s() const override { return period_s_; }
  void measure(double t_s, std::vector<Sample>& out) override {
    const std::lock_guard lock(mutex_);
    out.resize(birds_);
    for (std::size_t k = 0; k < birds_; ++k) {
      out[k] = Sample{};
      out[k].sensor_id = static_cast<std::uint32_t>(k + 1);
      out[k].status = status_[k];
      out[k].pose = fixed_[k] ? *fixed_[k] : moving_pose(k, t_s);
    }
  }

  /// A pose that moves 1 mm and ~5 mrad per 5 ms.
  static Pose moving_pose(std::size_t k, double t) {
    const double kk = static_cast<double>(k);
    const Eigen::Vector3d p(400.0 + 50.0 * std::cos(4.0 * t + kk), -100.0 + 90.0 * kk + 50.0 * std::sin(4.0 * t + kk),
                            100.0 + 40.0 * kk + 15.0 * std::sin(2.3 * t));
    const Eigen::Vector3d r(0.6 * std::sin(1.1 * t + kk), 0.8 * std::cos(0.9 * t + 0.5 * kk),
                            1.2 + 0.5 * std::sin(1.7 * t) + 0.4 * kk);
    return *Pose::from_rotation_vector(r, p);
  }

  void fix(std::size_t k, const Pose& pose) {
    const std::lock_guard lock(mutex_);
    fixed_[k] = pose;
  }
  void set_status(std::size_t k, TrackingStatus status) {
    const std::lock_guard lock(mutex_);
    status_[k] = status;
  }

 private:
  std::size_t birds_;
  double period_s_;
  std::mutex mutex_;
  std::vector<std::optional<Pose>> fixed_;
  std::vector<TrackingStatus> status_;
};

using Served = hybridtrack::testing::ServedEmulator<FobEmulator>;

/// The frames the emulator reported through `on_frame`.
class SentFrameLog {
 public:
  struct Frame {
    double t_s = 0.0;
    std::vector<Sample> measurement;
    Bytes sent;
    bool streaming = false;
  };
  std::function<void(const FobEmulatorFrame&)> callback() {
    return [this](const FobEmulatorFrame& f) {
      const std::lock_guard lock(mutex_);
      frames_.push_back(
          Frame{f.t_s, {f.measurement.begin(), f.measurement.end()}, {f.sent.begin(), f.sent.end()}, f.streaming});
    };
  }
  std::vector<Frame> frames() const {
    const std::lock_guard lock(mutex_);
    return frames_;
  }
  /// The frames once there are at least `n` (the callback runs after the bytes are written),
  /// or what there is after 2 s.
  std::vector<Frame> frames(std::size_t n) const {
    const auto until = std::chrono::steady_clock::now() + milliseconds(2000);
    while (frames().size() < n && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(milliseconds(1));
    }
    return frames();
  }

 private:
  mutable std::mutex mutex_;
  std::vector<Frame> frames_;
};

/// A pty with an emulator of `birds` birds on its device side; the test is the host.
struct Bench {
  explicit Bench(std::size_t birds, double period_s = 0.01, FobEmulatorOptions options = {})
      : pair(*PtyPair::open()), source(birds, period_s), emulator(source, with_log(std::move(options), log)) {
    served.emplace(emulator, pair.device());
  }
  static FobEmulatorOptions with_log(FobEmulatorOptions options, SentFrameLog& log) {
    options.on_frame = log.callback();
    return options;
  }

  void write(const Bytes& bytes) { ASSERT_TRUE(pair.host().write(bytes)); }
  void write(const FobCommand& command) { ASSERT_TRUE(pair.host().write(command.bytes())); }
  /// Exactly `n` reply bytes (fails the test when they do not come within 2 s).
  Bytes read(std::size_t n) {
    Bytes out(n);
    auto ok = pair.host().read_exactly(out, milliseconds(2000));
    EXPECT_TRUE(ok) << ok.error().message;
    return out;
  }
  /// Everything that arrives until the line is quiet for `quiet`.
  Bytes read_all(milliseconds quiet = milliseconds(100)) {
    Bytes out;
    std::array<std::uint8_t, 256> chunk{};
    for (;;) {
      auto n = pair.host().read(chunk, quiet);
      EXPECT_TRUE(n);
      if (!n || *n == 0) return out;
      out.insert(out.end(), chunk.begin(), chunk.begin() + static_cast<std::ptrdiff_t>(*n));
    }
  }
  Bytes examine(FobParameter p) {
    write(fob_examine_value(p));
    return read(*fob_examine_reply_bytes(p));
  }
  void change(const Result<FobCommand>& command) {
    ASSERT_TRUE(command);
    write(*command);
  }

  PtyPair pair;
  ScriptedBirds source;
  SentFrameLog log;
  FobEmulator emulator;
  std::optional<Served> served;
};

Bytes word(std::uint16_t w) {
  return {static_cast<std::uint8_t>(w & 0xFF), static_cast<std::uint8_t>(w >> 8)};
}

/// The record the codec makes of `pose` for bird `address` (0: no group address).
Bytes encoded(const Pose& pose, FobRecordFormat format, FobPositionScale scale, std::uint8_t address = 0,
              bool button = false) {
  FobMeasurement m = fob_measurement_from_pose(pose, format);
  if (address != 0) m.fbb_address = address;
  if (button) m.button = 0x00;
  const auto r = encode_fob_record(m, FobRecordLayout{format, button, address != 0}, scale);
  EXPECT_TRUE(r) << r.error().message;
  if (!r) return {};
  return {r->bytes().begin(), r->bytes().end()};
}

Pose fixed_pose(const Eigen::Vector3d& p_mm) {
  return *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -0.2, 0.9), p_mm);
}

TEST(FobEmulator, ExamineRepliesAtPowerUpOfOneBird) {
  Bench b(1);
  // STATUS: master (bit 15), running (12), POSITION/ANGLES (code 4 in bits 4-1), POINT.
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x90));
  EXPECT_THAT(b.examine(FobParameter::Revision), ElementsAre(3, 67));
  EXPECT_THAT(b.examine(FobParameter::ModelId),
              ElementsAreArray(Bytes{'6', 'D', 'F', 'O', 'B', ' ', ' ', ' ', ' ', ' '}));
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(0, 0));
  EXPECT_THAT(b.examine(FobParameter::Hemisphere), ElementsAre(0, 0));
  EXPECT_THAT(b.examine(FobParameter::SerialNumber), ElementsAreArray(word(1001)));
  EXPECT_THAT(b.examine(FobParameter::CrystalSpeed), ElementsAreArray(word(25)));
  EXPECT_THAT(b.examine(FobParameter::ErrorCode), ElementsAre(0));
  EXPECT_THAT(b.examine(FobParameter::ExpandedError), ElementsAre(0, 0));
  EXPECT_THAT(b.examine(FobParameter::FbbAddressMode), ElementsAre(0));
  EXPECT_THAT(b.examine(FobParameter::GroupMode), ElementsAre(0));
  Bytes system(14, 0);
  system[0] = 0xE1;  // accessible, running, receiver, transmitter 0
  EXPECT_THAT(b.examine(FobParameter::FbbSystemStatus), ElementsAreArray(system));

  // The codec reads them back as the bird's state.
  const auto status = decode_fob_status(b.examine(FobParameter::Status));
  ASSERT_TRUE(status);
  EXPECT_TRUE(status->master);
  EXPECT_TRUE(status->running);
  EXPECT_FALSE(status->initialized);
  EXPECT_EQ(status->format, FobRecordFormat::PositionAngles);
  const auto model = decode_fob_model_id(b.examine(FobParameter::ModelId));
  ASSERT_TRUE(model);
  EXPECT_EQ(model->text, "6DFOB");
  EXPECT_EQ(b.emulator.counts().commands, 14u);
  EXPECT_EQ(b.emulator.counts().bad_commands, 0u);
}

TEST(FobEmulator, AFlockRunsOnlyAfterAutoconfigAndRefusesTooManyBirds) {
  Bench b(3);
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x80));  // master, not running
  Bytes system(14, 0);
  system[0] = 0xA1;
  system[1] = system[2] = 0xA0;
  EXPECT_THAT(b.examine(FobParameter::FbbSystemStatus), ElementsAreArray(system));
  b.write(fob_point());
  EXPECT_TRUE(b.read_all().empty()) << "no record before AUTOCONFIG";

  b.change(fob_autoconfig(4));  // more birds than the flock has
  EXPECT_THAT(b.examine(FobParameter::ErrorCode), ElementsAre(1));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0xA0));  // the error bit
  EXPECT_EQ(b.emulator.counts().bad_commands, 1u);

  b.change(fob_autoconfig(3));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0xD0));  // master, initialised, running
  EXPECT_THAT(b.examine(FobParameter::ErrorCode), ElementsAre(0));
  system[0] = 0xE1;
  system[1] = system[2] = 0xE0;
  EXPECT_THAT(b.examine(FobParameter::FbbSystemStatus), ElementsAreArray(system));

  // FBB RESET: the slaves start over; AUTOCONFIG is needed again.
  b.write(fob_fbb_reset());
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x80));
  EXPECT_EQ(b.emulator.counts().resets, 1u);
}

TEST(FobEmulator, PointSendsTheCodecsRecordOfTheSourcePoseInEveryFormatAndScale) {
  Bench b(1);
  const Pose pose = fixed_pose(Eigen::Vector3d(812.3, -455.6, 120.25));  // within 36 in (914.4 mm)
  b.source.fix(0, pose);
  for (const FobPositionScale scale : {FobPositionScale::Inches36, FobPositionScale::Inches72}) {
    b.write(fob_change_position_scaling(scale));
    for (const FobRecordFormat format : kFobRecordFormats) {
      b.write(fob_select_format(format));
      b.write(fob_point());
      const Bytes want = encoded(pose, format, scale);
      EXPECT_EQ(b.read(want.size()), want) << to_string(format) << " at " << fob_full_scale_in(scale) << " in";
    }
  }
  EXPECT_TRUE(b.read_all(milliseconds(50)).empty());
  const auto frames = b.log.frames(14);
  ASSERT_EQ(frames.size(), 14u);
  EXPECT_FALSE(frames[0].streaming);
  EXPECT_THAT(frames[0].sent, ElementsAre(1));
}

TEST(FobEmulator, GroupModePointSendsEveryBirdWithItsAddressInItsOwnFormat) {
  Bench b(3);
  b.change(fob_autoconfig(3));
  b.source.fix(0, fixed_pose({100, 200, 300}));
  b.source.fix(1, fixed_pose({-150, 20, 30}));  // aft of the transmitter: sent as (150, -20, -30)
  b.source.fix(2, fixed_pose({700, -800, 10}));
  // Birds 1 and 3 in POSITION/QUATERNION, bird 2 in POSITION/MATRIX, each by its prefix.
  for (const unsigned address : {1u, 3u}) {
    b.write(*fob_rs232_to_fbb(address));
    b.write(fob_select_format(FobRecordFormat::PositionQuaternion));
  }
  b.write(*fob_rs232_to_fbb(2));
  b.write(fob_select_format(FobRecordFormat::PositionMatrix));
  b.write(fob_change_group_mode(true));
  EXPECT_THAT(b.examine(FobParameter::GroupMode), ElementsAre(1));
  b.write(fob_point());

  const Pose folded = fixed_pose({150, -20, -30});
  Bytes want = encoded(fixed_pose({100, 200, 300}), FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36, 1);
  const Bytes second = encoded(folded, FobRecordFormat::PositionMatrix, FobPositionScale::Inches36, 2);
  const Bytes third =
      encoded(fixed_pose({700, -800, 10}), FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36, 3);
  want.insert(want.end(), second.begin(), second.end());
  want.insert(want.end(), third.begin(), third.end());
  const Bytes got = b.read(want.size());
  EXPECT_EQ(got, want);
  EXPECT_EQ(got[14], 1);
  EXPECT_EQ(got[14 + 25], 2);
  EXPECT_EQ(got.back(), 3);
  const auto frames = b.log.frames(1);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_THAT(frames[0].sent, ElementsAre(1, 2, 3));
}

TEST(FobEmulator, Rs232ToFbbSendsTheNextCommandToOneBird) {
  Bench b(3);
  b.change(fob_autoconfig(3));
  b.write(*fob_rs232_to_fbb(2));
  b.write(fob_select_format(FobRecordFormat::PositionQuaternion));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0xD0)) << "the master is untouched";
  // Bird 2: initialised, running, POSITION/QUATERNION (code 8), not the master.
  b.write(*fob_rs232_to_fbb(2));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x10, 0x50));
  b.write(*fob_rs232_to_fbb(2));
  EXPECT_THAT(b.examine(FobParameter::SerialNumber), ElementsAreArray(word(1002)));

  // Outside group mode, POINT to bird 2 gives its record alone, without an address.
  const Pose pose = fixed_pose({10, 20, 30});
  b.source.fix(1, pose);
  b.write(*fob_rs232_to_fbb(2));
  b.write(fob_point());
  const Bytes want = encoded(pose, FobRecordFormat::PositionQuaternion, FobPositionScale::Inches36);
  EXPECT_EQ(b.read(want.size()), want);

  // Nobody at address 5: no reply, a refused command.
  const std::size_t bad = b.emulator.counts().bad_commands;
  b.write(*fob_rs232_to_fbb(5));
  b.write(fob_examine_value(FobParameter::Status));
  EXPECT_TRUE(b.read_all().empty());
  EXPECT_EQ(b.emulator.counts().bad_commands, bad + 1);
}

TEST(FobEmulator, StreamSendsOneSetPerPeriodUntilAnotherCommand) {
  constexpr double kPeriod = 0.01;
  Bench b(1, kPeriod);
  const auto start = std::chrono::steady_clock::now();
  b.write(fob_stream());
  std::this_thread::sleep_for(milliseconds(300));
  b.write(fob_examine_value(FobParameter::Status));  // stops the stream; its reply comes last
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const Bytes got = b.read_all(milliseconds(150));
  const auto frames = b.log.frames();

  const std::size_t record = fob_record_bytes(FobRecordFormat::PositionAngles, false);
  ASSERT_EQ(got.size(), frames.size() * record + 2);
  // The STATUS word says the bird was streaming (bit 0) when the EXAMINE came.
  EXPECT_THAT(Bytes(got.end() - 2, got.end()), ElementsAre(0x09, 0x90));
  // At most one set per period; on a loaded machine some periods may be skipped, not bunched.
  const double expected = elapsed / kPeriod;
  EXPECT_LE(static_cast<double>(frames.size()), expected + 1.0);
  EXPECT_GE(static_cast<double>(frames.size()), 0.5 * 0.3 / kPeriod);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_TRUE(frames[i].streaming);
    const double periods = frames[i].t_s / kPeriod;  // sent at the period boundaries
    EXPECT_NEAR(periods, std::round(periods), 1e-6);
    if (i > 0) {
      EXPECT_GT(frames[i].t_s, frames[i - 1].t_s);
    }
    const Bytes want =
        encoded(frames[i].measurement[0].pose, FobRecordFormat::PositionAngles, FobPositionScale::Inches36);
    EXPECT_TRUE(std::equal(want.begin(), want.end(), got.begin() + static_cast<std::ptrdiff_t>(i * record)))
        << "record " << i;
  }
  EXPECT_TRUE(b.read_all(milliseconds(60)).empty()) << "the stream stopped";
}

TEST(FobEmulator, ReportRateSendsEveryEighthPeriod) {
  constexpr double kPeriod = 0.005;
  Bench b(1, kPeriod);
  b.write(fob_report_rate(FobReportRate::Every8));
  b.write(fob_stream());
  std::this_thread::sleep_for(milliseconds(250));
  b.write(fob_point());
  (void)b.read_all();
  const auto frames = b.log.frames();
  ASSERT_GE(frames.size(), 3u);
  for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
    const double periods = frames[i].t_s / (8 * kPeriod);
    EXPECT_NEAR(periods, std::round(periods), 1e-6) << i;
  }
}

TEST(FobEmulator, RtsHighHoldsTheFlockInResetAndLowRestoresPowerUpDefaults) {
  Bench b(1);
  b.write(fob_change_position_scaling(FobPositionScale::Inches72));
  b.write(fob_select_format(FobRecordFormat::PositionQuaternion));
  b.write(fob_hemisphere(FobHemisphere::Upper));
  b.write(fob_button_mode(true));
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(1, 0));
  EXPECT_THAT(b.examine(FobParameter::Hemisphere), ElementsAre(0x0C, 0x01));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x10, 0x90));

  ASSERT_TRUE(b.pair.host().set_rts(true));
  std::this_thread::sleep_for(milliseconds(40));
  b.write(fob_examine_value(FobParameter::Status));
  EXPECT_TRUE(b.read_all().empty()) << "silent in reset";
  ASSERT_TRUE(b.pair.host().set_rts(false));
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(0, 0));
  EXPECT_THAT(b.examine(FobParameter::Hemisphere), ElementsAre(0, 0));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x90));
  EXPECT_EQ(b.emulator.counts().resets, 1u);
  // No button byte any more: a POSITION/ANGLES record of 12 bytes.
  b.write(fob_point());
  EXPECT_EQ(b.read_all().size(), 12u);
}

TEST(FobEmulator, ButtonModeAppendsTheButtonByte) {
  Bench b(1);
  const Pose pose = fixed_pose({1, 2, 3});
  b.source.fix(0, pose);
  b.write(fob_button_mode(true));
  b.write(fob_point());
  const Bytes want = encoded(pose, FobRecordFormat::PositionAngles, FobPositionScale::Inches36, 0, true);
  ASSERT_EQ(want.size(), 13u);
  EXPECT_EQ(b.read(13), want);
  b.write(Bytes{fob_byte::kButtonRead});
  EXPECT_THAT(b.read(1), ElementsAre(0x00));
}

TEST(FobEmulator, HemisphereChoosesTheSignOfThePosition) {
  Bench b(1);
  const Pose behind = fixed_pose({-300, 40, 50});
  b.source.fix(0, behind);
  b.write(fob_point());  // forward: reported as (300, -40, -50)
  const Bytes forward =
      encoded(fixed_pose({300, -40, -50}), FobRecordFormat::PositionAngles, FobPositionScale::Inches36);
  EXPECT_EQ(b.read(12), forward);
  b.write(fob_change_hemisphere(FobHemisphere::Aft));  // CHANGE VALUE 22, the same bytes as `L`
  EXPECT_THAT(b.examine(FobParameter::Hemisphere), ElementsAre(0x00, 0x01));
  b.write(fob_point());
  EXPECT_EQ(b.read(12), encoded(behind, FobRecordFormat::PositionAngles, FobPositionScale::Inches36));
}

TEST(FobEmulator, SkipsRecordsOfMissingBirdsAndPositionsBeyondTheFullScale) {
  Bench b(3);
  b.change(fob_autoconfig(3));
  b.write(fob_change_group_mode(true));
  b.source.fix(0, fixed_pose({100, 0, 0}));
  b.source.set_status(1, TrackingStatus::Missing);
  b.source.fix(2, fixed_pose({1000, 0, 0}));  // beyond 36 in (914.4 mm), within 72 in
  b.write(fob_point());
  EXPECT_EQ(b.read_all(),
            encoded(fixed_pose({100, 0, 0}), FobRecordFormat::PositionAngles, FobPositionScale::Inches36, 1));
  EXPECT_EQ(b.emulator.fob_counts().skipped_records, 2u);

  b.write(*fob_rs232_to_fbb(3));
  b.write(fob_change_position_scaling(FobPositionScale::Inches72));
  b.source.set_status(1, TrackingStatus::OutOfVolume);  // still measured: sent
  b.write(fob_point());
  EXPECT_EQ(b.read_all().size(), 3u * 13u);
  const auto frames = b.log.frames(2);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_THAT(frames[0].sent, ElementsAre(1));
  EXPECT_THAT(frames[1].sent, ElementsAre(1, 2, 3));
}

TEST(FobEmulator, SleepStopsRecordsAndRunResumesThem) {
  Bench b(1);
  b.write(fob_sleep());
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x28, 0x80));  // sleeping (bit 5), not running
  b.write(fob_point());
  EXPECT_TRUE(b.read_all().empty());
  b.write(fob_run());
  b.write(fob_point());
  EXPECT_EQ(b.read_all().size(), 12u);
}

TEST(FobEmulator, UnknownBytesAreSkippedAndCommandsMayArriveInPieces) {
  Bench b(1);
  b.write(Bytes{0x01, 0x7F});
  b.write(Bytes{fob_byte::kChangeValue});
  std::this_thread::sleep_for(milliseconds(30));
  b.write(Bytes{0x03, 0x01});
  std::this_thread::sleep_for(milliseconds(30));
  b.write(Bytes{0x00});
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(1, 0));
  EXPECT_EQ(b.emulator.counts().bad_commands, 2u);
  // CHANGE VALUE of an examine-only parameter is refused, and the bytes after it still parse.
  b.write(Bytes{fob_byte::kChangeValue, 0x00});
  EXPECT_THAT(b.examine(FobParameter::ErrorCode), ElementsAre(0));
  EXPECT_GE(b.emulator.counts().bad_commands, 3u);
}

TEST(FobEmulator, DropBytesLosesBytesInsideTheNextRecord) {
  Bench b(1);
  const Pose pose = fixed_pose({5, 6, 7});
  b.source.fix(0, pose);
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x90)) << "replies are not records: kept";
  ASSERT_TRUE(b.emulator.inject(EmulatorFault{EmulatorFaultKind::DropBytes, 3, milliseconds(0)}));
  EXPECT_THAT(b.examine(FobParameter::Status), ElementsAre(0x08, 0x90));
  b.write(fob_point());
  const Bytes whole = encoded(pose, FobRecordFormat::PositionAngles, FobPositionScale::Inches36);
  Bytes want{whole[0]};
  want.insert(want.end(), whole.begin() + 4, whole.end());
  EXPECT_EQ(b.read_all(), want);
  EXPECT_EQ(b.emulator.counts().bytes_dropped, 3u);
  b.write(fob_point());
  EXPECT_EQ(b.read_all(), whole);
}

TEST(FobEmulator, BadCrcIsRefused) {
  Bench b(1);
  const auto r = b.emulator.inject(EmulatorFault{EmulatorFaultKind::BadCrc, 1, milliseconds(0)});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(r.error().message, HasSubstr("no CRC"));
}

TEST(FobEmulator, StallIgnoresCommandsThenAnswersAgainWithItsSettings) {
  Bench b(1);
  b.write(fob_change_position_scaling(FobPositionScale::Inches72));
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(1, 0));
  ASSERT_TRUE(b.emulator.inject(EmulatorFault{EmulatorFaultKind::Stall, 1, milliseconds(250)}));
  b.write(fob_examine_value(FobParameter::Status));
  EXPECT_TRUE(b.read_all().empty());
  std::this_thread::sleep_for(milliseconds(200));
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(1, 0)) << "the command during the stall is lost";
  EXPECT_TRUE(b.read_all(milliseconds(50)).empty());
}

TEST(FobEmulator, UnplugComesBackAtPowerUpDefaults) {
  Bench b(1);
  b.write(fob_change_position_scaling(FobPositionScale::Inches72));
  b.write(fob_stream());
  ASSERT_TRUE(b.emulator.inject(EmulatorFault{EmulatorFaultKind::Unplug, 1, milliseconds(200)}));
  std::this_thread::sleep_for(milliseconds(20));
  (void)b.read_all(milliseconds(150));  // records sent before the unplug; then silence
  std::this_thread::sleep_for(milliseconds(100));
  EXPECT_TRUE(b.read_all(milliseconds(50)).empty()) << "no stream after power-up";
  EXPECT_THAT(b.examine(FobParameter::PositionScaling), ElementsAre(0, 0));
  EXPECT_EQ(b.emulator.counts().resets, 1u);
}

TEST(FobEmulator, ServeRefusesASourceItCannotEmulate) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair);
  std::atomic<bool> stop{false};
  ScriptedBirds none(0, 0.01);
  FobEmulator empty(none, {});
  auto r = empty.serve(pair->device(), stop);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("0 birds"));

  ScriptedBirds one(1, 0.01);
  FobEmulatorOptions long_model;
  long_model.model = "MUCH TOO LONG";
  FobEmulator wordy(one, long_model);
  r = wordy.serve(pair->device(), stop);
  ASSERT_FALSE(r);
  EXPECT_THAT(r.error().message, HasSubstr("MUCH TOO LONG"));
}

TEST(FobEmulator, ServeEndsOnStopAndFailsOnAClosedTransport) {
  auto pair = PtyPair::open();
  ASSERT_TRUE(pair);
  ScriptedBirds one(1, 0.01);
  FobEmulator emulator(one, {});
  {
    Served served(emulator, pair->device());
    std::this_thread::sleep_for(milliseconds(30));
    const auto start = std::chrono::steady_clock::now();
    EXPECT_TRUE(served.halt());
    EXPECT_LT(std::chrono::steady_clock::now() - start, milliseconds(500));
  }
  pair->device().close();
  std::atomic<bool> stop{false};
  const auto r = emulator.serve(pair->device(), stop);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Io);
}

}  // namespace
}  // namespace hybridtrack::devices
