// The NDI Combined API decoders over every real Aurora / Polaris capture of IGSTK
// (../shared/realdata/igstk/Input): each reply is decoded in the context of the command sent
// before it (TX / BX / GX tracking data, PHSR / PHRQ handle lists, OKAY for set-up commands,
// CRC-checked text for the rest), every command and reply CRC is checked, TX and BX replies are
// re-encoded byte for byte, and the handle counts are compared with the figures below.
// Skipped when the folder is absent.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/devices/protocol/capture_decoder.hpp"
#include "hybridtrack/devices/protocol/capture_log.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "support/golden_frames.hpp"

namespace hybridtrack::devices {
namespace {

using Bytes = std::vector<std::uint8_t>;

using hybridtrack::testing::kIgstkCaptures;

/// What one capture holds, counted while decoding it.
struct Tally {
  std::size_t commands = 0;
  std::size_t crc_commands = 0;        ///< commands sent with a CRC (checked)
  std::size_t replies = 0;             ///< text replies (CRC checked) and BX frames (both CRCs checked)
  std::size_t tx = 0, bx = 0, gx = 0;  ///< tracking replies decoded
  std::size_t handles = 0;
  std::size_t valid = 0;        ///< valid with a pose
  std::size_t status_only = 0;  ///< "valid" without a pose (BX without option 0x0001)
  std::size_t missing = 0, disabled = 0;
  std::size_t not_reported = 0;  ///< TX without option 0x0001 (and UNOCCUPIED)
  std::size_t ok_samples = 0, out_of_volume_samples = 0;
  std::size_t passive_strays = 0;
  std::size_t error_replies = 0, resets = 0;
  double text_norm_error = 0.0;    ///< largest | |q| - 1 | of a TX / GX quaternion
  double binary_norm_error = 0.0;  ///< the same for BX
  std::vector<std::string> failures;
};

bool is_tracking(std::string_view name) {
  return name == "TX" || name == "BX" || name == "GX";
}

/// Commands answered by OKAY (or WARNINGxx, or ERRORxx, counted separately).
bool expects_okay(std::string_view name) {
  for (const std::string_view n :
       {"INIT", "COMM", "PINIT", "PENA", "PHF", "PVWR", "PDIS", "TSTART", "TSTOP", "DSTART", "DSTOP", "IRINIT"}) {
    if (name == n) return true;
  }
  return false;
}

void count_handles(const NdiTrackingReply& reply, bool binary, Tally& tally) {
  for (const NdiHandleReport& h : reply.handles) {
    ++tally.handles;
    const Sample sample = ndi_handle_sample(h, binary ? Source::Optical : Source::Em, 0, {});
    switch (h.status) {
      case NdiHandleStatus::Valid: {
        if (!h.has_pose) {
          ++tally.status_only;
          EXPECT_EQ(sample.status, TrackingStatus::Invalid);
          break;
        }
        ++tally.valid;
        const double norm = std::sqrt(h.q[0] * h.q[0] + h.q[1] * h.q[1] + h.q[2] * h.q[2] + h.q[3] * h.q[3]);
        double& worst = binary ? tally.binary_norm_error : tally.text_norm_error;
        worst = std::max(worst, std::abs(norm - 1.0));
        if (sample.status == TrackingStatus::Ok) ++tally.ok_samples;
        if (sample.status == TrackingStatus::OutOfVolume) ++tally.out_of_volume_samples;
        break;
      }
      case NdiHandleStatus::Missing:
        ++tally.missing;
        EXPECT_EQ(sample.status, TrackingStatus::Missing);
        break;
      case NdiHandleStatus::Disabled:
        ++tally.disabled;
        EXPECT_EQ(sample.status, TrackingStatus::Invalid);
        break;
      case NdiHandleStatus::Unoccupied:
      case NdiHandleStatus::NotReported:
        ++tally.not_reported;
        EXPECT_EQ(sample.status, TrackingStatus::Invalid);
        break;
    }
  }
  tally.passive_strays += reply.passive_strays.size();
}

/// Checks one complete reply, as the library's walker decoded it in the context of its command.
void check_reply(const NdiCaptureReply& r, Tally& tally, const std::string& where) {
  ++tally.replies;
  const auto failed = [&](const std::string& what) { tally.failures.push_back(where + ": " + what); };
  const NdiReply* reply = r.text;
  if (reply != nullptr) {
    if (reply->kind == NdiReplyKind::Reset) {
      ++tally.resets;  // after power-up or a break: valid at any point
      return;
    }
    if (reply->kind == NdiReplyKind::Error) {
      ++tally.error_replies;
      return;
    }
  }
  if (r.command == nullptr) return;  // reported by the walker
  const std::string& name = r.command->name;
  const std::string_view text(reinterpret_cast<const char*>(r.bytes.data()), r.bytes.size());
  if (is_tracking(name)) {
    if (r.tracking == nullptr) return;  // reported by the walker
    const NdiTrackingReply& decoded = *r.tracking;
    if (name == "BX") {
      ++tally.bx;
      count_handles(decoded, true, tally);
      const Result<Bytes> again = encode_bx_reply(decoded, r.option);
      if (!again || *again != Bytes(r.bytes.begin(), r.bytes.end())) failed("BX reply does not re-encode byte for byte");
      return;
    }
    if (name == "TX") {
      ++tally.tx;
      count_handles(decoded, false, tally);
      const Result<std::string> again = encode_tx_reply(decoded, r.option);
      if (!again || *again != text) failed("TX reply does not re-encode character for character");
      return;
    }
    ++tally.gx;
    count_handles(decoded, false, tally);
    return;
  }
  if (r.binary) return;  // reported by the walker
  if (name == "PHSR") {
    const Result<std::vector<NdiHandleInfo>> handles = decode_phsr_reply(text);
    if (!handles) failed(handles.error().message);
    return;
  }
  if (name == "PHRQ") {
    const Result<std::uint8_t> handle = decode_phrq_reply(text);
    if (!handle) failed(handle.error().message);
    return;
  }
  if (expects_okay(name)) {
    if (reply->kind != NdiReplyKind::Okay && reply->kind != NdiReplyKind::Warning) {
      failed(name + " answered by '" + reply->body + "', not OKAY");
    }
    return;
  }
  // VER, SFLIST, PHINF, PSTAT, BEEP, SSTAT, IRCHK: data replies, only their CRC is checked.
  if (reply->kind != NdiReplyKind::Data) failed(name + " answered by '" + reply->body + "'");
}

/// Checks the parameters of set-up commands that have a decoder.
void check_command(const NdiCommand& command, Tally& tally, const std::string& where) {
  if (command.name == "COMM") {
    const Result<NdiCommSettings> settings = parse_comm_parameters(command.parameters);
    if (!settings) tally.failures.push_back(where + ": " + settings.error().message);
  }
  if (command.name == "PVWR") {
    const Result<NdiPvwrChunk> chunk = parse_pvwr_parameters(command.parameters);
    if (!chunk) tally.failures.push_back(where + ": " + chunk.error().message);
  }
}

/// The library's walker, tallying what it finds; every problem it reports is a failure.
struct TallyWalker : NdiCaptureWalker {
  Tally tally;
  std::string file;

  void on_command(const NdiCommand& command, const CaptureEntry& entry) override {
    ++tally.commands;
    if (command.crc) ++tally.crc_commands;
    check_command(command, tally, file + ":" + std::to_string(entry.line));
  }
  void on_reply(const NdiCaptureReply& reply) override {
    check_reply(reply, tally, file + ":" + std::to_string(reply.line));
  }
  void on_problem(std::size_t line, std::string message) override {
    tally.failures.push_back(file + ":" + std::to_string(line) + ": " + message);
  }
};

Tally decode_capture(const std::string& file) {
  const Result<CaptureLog> log = read_capture_log(kIgstkCaptures / file);
  if (!log) {
    Tally tally;
    tally.failures.push_back(log.error().message);
    return tally;
  }
  TallyWalker walker;
  walker.file = file;
  walker.walk(*log);
  return walker.tally;
}

/// The figures each capture must give, as this decoder counts them. Cross-checked by hand:
/// the TX / GX reply counts equal `grep -c 'TX:'` / `grep -c 'GX:'` over the commands, the
/// missing handles equal `grep -o MISSING` over the replies.
struct NdiCaptureFigures {
  std::string file;
  std::size_t commands = 0, crc_commands = 0, replies = 0;
  std::size_t tx = 0, bx = 0, gx = 0;
  std::size_t handles = 0, valid = 0, status_only = 0, missing = 0, disabled = 0, not_reported = 0;
  std::size_t ok = 0, out_of_volume = 0;
  std::size_t strays = 0, errors = 0, resets = 0;
};

const std::vector<NdiCaptureFigures>& expected_figures() {
  // clang-format off
  static const std::vector<NdiCaptureFigures> table = {
      {.file = "aurora_stream_03_30_2005_1.txt",
       .commands = 1092, .crc_commands = 1070, .replies = 1094, .tx = 0, .bx = 0, .gx = 1070, .handles = 3210,
       .valid = 854, .status_only = 0, .missing = 216, .disabled = 2140, .not_reported = 0, .ok = 854,
       .out_of_volume = 0, .strays = 0, .errors = 0, .resets = 2},
      {.file = "aurora_stream_03_30_2005_2.txt",
       .commands = 1017, .crc_commands = 1017, .replies = 1018, .tx = 1000, .bx = 0, .gx = 0, .handles = 1000,
       .valid = 780, .status_only = 0, .missing = 220, .disabled = 0, .not_reported = 0, .ok = 780,
       .out_of_volume = 0, .strays = 0, .errors = 0, .resets = 1},
      {.file = "aurora_stream_09_28_2005.txt",
       .commands = 90, .crc_commands = 90, .replies = 91, .tx = 10, .bx = 0, .gx = 0, .handles = 30,
       .valid = 0, .status_only = 0, .missing = 30, .disabled = 0, .not_reported = 0, .ok = 0,
       .out_of_volume = 0, .strays = 0, .errors = 0, .resets = 1},
      {.file = "aurora_stream_multichan_11_11_2005.txt",
       .commands = 56, .crc_commands = 56, .replies = 58, .tx = 11, .bx = 0, .gx = 0, .handles = 21,
       .valid = 18, .status_only = 0, .missing = 2, .disabled = 1, .not_reported = 0, .ok = 18,
       .out_of_volume = 0, .strays = 0, .errors = 1, .resets = 2},
      {.file = "polaris_stream_03_31_2005_1.txt",
       .commands = 1018, .crc_commands = 1018, .replies = 1019, .tx = 1000, .bx = 0, .gx = 0, .handles = 1000,
       .valid = 762, .status_only = 0, .missing = 238, .disabled = 0, .not_reported = 0, .ok = 0,
       .out_of_volume = 762, .strays = 0, .errors = 0, .resets = 1},
      {.file = "polaris_stream_03_31_2005_2.txt",
       .commands = 1018, .crc_commands = 1018, .replies = 1019, .tx = 1000, .bx = 0, .gx = 0, .handles = 1000,
       .valid = 858, .status_only = 0, .missing = 142, .disabled = 0, .not_reported = 0, .ok = 0,
       .out_of_volume = 858, .strays = 0, .errors = 0, .resets = 1},
      {.file = "polaris_stream_08_31_2005_NDICommandInterpreter.txt",
       .commands = 350, .crc_commands = 350, .replies = 351, .tx = 151, .bx = 151, .gx = 0, .handles = 604,
       .valid = 195, .status_only = 50, .missing = 259, .disabled = 0, .not_reported = 100, .ok = 195,
       .out_of_volume = 0, .strays = 300, .errors = 0, .resets = 1},
  };
  // clang-format on
  return table;
}

class NdiCapture : public ::testing::TestWithParam<NdiCaptureFigures> {};

TEST_P(NdiCapture, EveryReplyDecodesInContext) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const NdiCaptureFigures& want = GetParam();
  const Tally got = decode_capture(want.file);
  for (const std::string& failure : got.failures) ADD_FAILURE() << failure;
  SCOPED_TRACE(fmt::format(
      "{}: {} commands ({} with CRC), {} replies; TX {} BX {} GX {}; handles {}: valid {} "
      "(Ok {}, out of volume {}), status only {}, missing {}, disabled {}, not reported {}; "
      "strays {}, ERROR {}, RESET {}; | |q| - 1 | text {:.3g}, binary {:.3g}",
      want.file, got.commands, got.crc_commands, got.replies, got.tx, got.bx, got.gx, got.handles, got.valid,
      got.ok_samples, got.out_of_volume_samples, got.status_only, got.missing, got.disabled, got.not_reported,
      got.passive_strays, got.error_replies, got.resets, got.text_norm_error, got.binary_norm_error));
  EXPECT_EQ(got.commands, want.commands);
  EXPECT_EQ(got.crc_commands, want.crc_commands);
  EXPECT_EQ(got.replies, want.replies);
  EXPECT_EQ(got.tx, want.tx);
  EXPECT_EQ(got.bx, want.bx);
  EXPECT_EQ(got.gx, want.gx);
  EXPECT_EQ(got.handles, want.handles);
  EXPECT_EQ(got.valid, want.valid);
  EXPECT_EQ(got.status_only, want.status_only);
  EXPECT_EQ(got.missing, want.missing);
  EXPECT_EQ(got.disabled, want.disabled);
  EXPECT_EQ(got.not_reported, want.not_reported);
  EXPECT_EQ(got.ok_samples, want.ok);
  EXPECT_EQ(got.out_of_volume_samples, want.out_of_volume);
  EXPECT_EQ(got.passive_strays, want.strays);
  EXPECT_EQ(got.error_replies, want.errors);
  EXPECT_EQ(got.resets, want.resets);
  EXPECT_EQ(got.handles, got.valid + got.status_only + got.missing + got.disabled + got.not_reported);
  EXPECT_EQ(got.valid, got.ok_samples + got.out_of_volume_samples);  // no reported pose is malformed
  // Text fields have 1e-4 resolution and the devices truncate: a unit quaternion reads up to
  // 1e-4 x sum |q_i| <= 2e-4 off. Binary32 is good to ~1e-7; the device's own normalisation
  // leaves ~1e-6.
  EXPECT_LE(got.text_norm_error, 2e-4);
  EXPECT_LE(got.binary_norm_error, 2e-6);
}

INSTANTIATE_TEST_SUITE_P(NdiRealCaptures, NdiCapture, ::testing::ValuesIn(expected_figures()),
                         [](const ::testing::TestParamInfo<NdiCaptureFigures>& param_info) {
                           std::string name = param_info.param.file.substr(0, param_info.param.file.find('.'));
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

}  // namespace
}  // namespace hybridtrack::devices
