// Flock of Birds captures: the walker that follows the host's commands, and the decoder
// built on it.
#include <fmt/format.h>

#include <string>
#include <utility>

#include "hybridtrack/devices/protocol/capture_decoder.hpp"
#include "hybridtrack/devices/protocol/fob_command.hpp"

namespace hybridtrack::devices {

void FobCaptureWalker::walk(const CaptureLog& log) {
  for (const CaptureEntry& entry : log.entries) {
    if (entry.direction == Direction::ToDevice) {
      if (framer_.partial_bytes() != 0) {
        on_problem(entry.line, fmt::format("{} bytes of an incomplete FOB record before this command dropped",
                                           framer_.partial_bytes()));
        framer_.clear_partial();
      }
      handle_command(entry);
      continue;
    }
    switch (expect_) {
      case Expect::Examine: {
        const Result<FobExamineValue> value = decode_fob_examine_reply(asked_, entry.bytes);
        if (!value) {
          on_problem(entry.line, value.error().message);
        } else {
          if (asked_ == FobParameter::PositionScaling) birds_.at(target_).scale = std::get<FobPositionScale>(*value);
          on_examine(asked_, target_, *value, entry);
        }
        expect_ = Expect::Nothing;
        break;
      }
      case Expect::Records:
        feed_records(entry.bytes, entry.line, entry.t_s, 0, false);
        check_framer(entry.line, false);
        break;
      case Expect::Nothing:
        on_problem(entry.line, fmt::format("a receive of {} bytes that no command asked for", entry.bytes.size()));
        break;
    }
  }
  if (framer_.partial_bytes() != 0) {
    const std::size_t line = log.entries.empty() ? 0 : log.entries.back().line;
    on_problem(line, fmt::format("the log ends inside a FOB record ({} bytes)", framer_.partial_bytes()));
  }
}

void FobCaptureWalker::walk_bytes(std::span<const std::uint8_t> bytes, const FobRecordLayout& layout,
                                  FobPositionScale scale) {
  for (FobBirdState& b : birds_) {
    b.layout = layout;
    b.layout.group_mode = false;
    b.scale = scale;
  }
  group_mode_ = layout.group_mode;
  flock_size_ = layout.group_mode ? 14u : 1u;
  framer_.set_layout(layout);
  feed_records(bytes, 0, std::nullopt, 0, true);
  check_framer(bytes.size(), true);
  if (framer_.partial_bytes() != 0) {
    on_problem(record_start_, fmt::format("the capture ends inside a FOB record ({} bytes)", framer_.partial_bytes()));
  }
}

void FobCaptureWalker::handle_command(const CaptureEntry& entry) {
  std::span<const std::uint8_t> rest(entry.bytes);
  while (!rest.empty()) {
    const Result<FobDecodedCommand> c = decode_fob_command(rest);
    if (!c) {
      on_problem(entry.line, c.error().message);
      expect_ = Expect::Nothing;
      prefix_ = 0;
      return;
    }
    rest = rest.subspan(c->size);
    if (c->kind == FobCommandKind::Rs232ToFbb) {
      prefix_ = c->address;
      continue;
    }
    target_ = prefix_ != 0 ? prefix_ : 1;
    prefix_ = 0;
    expect_ = Expect::Nothing;
    if (target_ >= birds_.size()) {
      on_problem(entry.line, fmt::format("command to FBB address {}, outside 1..14", target_));
      target_ = 1;
      continue;
    }
    FobBirdState& b = birds_.at(target_);
    switch (c->kind) {
      case FobCommandKind::SelectFormat:
        b.layout.format = c->format;
        break;
      case FobCommandKind::ButtonMode:
        b.layout.button_mode = c->button_mode;
        break;
      case FobCommandKind::ExamineValue: {
        const std::optional<FobParameter> p = fob_parameter_from_byte(c->parameter);
        if (!p) {
          on_problem(entry.line, fmt::format("EXAMINE VALUE of unknown parameter {}", c->parameter));
          break;
        }
        asked_ = *p;
        expect_ = Expect::Examine;
        break;
      }
      case FobCommandKind::ChangeValue:
        if (c->parameter == static_cast<std::uint8_t>(FobParameter::GroupMode)) group_mode_ = c->value == 1;
        if (c->parameter == static_cast<std::uint8_t>(FobParameter::AutoConfig)) flock_size_ = c->value;
        if (c->parameter == static_cast<std::uint8_t>(FobParameter::PositionScaling)) {
          b.scale = c->value == 1 ? FobPositionScale::Inches72 : FobPositionScale::Inches36;
        }
        break;
      case FobCommandKind::Point:
      case FobCommandKind::Stream: {
        expect_ = Expect::Records;
        FobRecordLayout layout = birds_.at(group_mode_ ? 1 : target_).layout;
        if (group_mode_) {
          for (unsigned other = 2; other <= flock_size_ && other < birds_.size(); ++other) {
            if (!(birds_.at(other).layout == layout)) {
              on_problem(entry.line,
                         fmt::format("group mode with birds of different layouts (bird {}): bird 1's used", other));
              break;
            }
          }
        }
        layout.group_mode = group_mode_;
        framer_.set_layout(layout);
        break;
      }
      default:
        break;
    }
  }
}

void FobCaptureWalker::feed_records(std::span<const std::uint8_t> bytes, std::size_t line, std::optional<double> t_s,
                                    std::size_t offset_base, bool raw) {
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    const bool done = framer_.push(bytes[i]);
    if (framer_.partial_bytes() == 1) record_start_ = offset_base + i;
    if (framer_.counts().rejected() != seen_.rejected()) {
      check_framer(raw ? offset_base + i : line, raw);
    }
    if (!done) continue;
    const std::span<const std::uint8_t> r = framer_.record();
    const std::size_t at = raw ? offset_base + i + 1 - r.size() : line;
    const unsigned b = group_mode_ ? unsigned{r.back()} : target_;
    if (group_mode_ && b > flock_size_) {
      on_problem(at, fmt::format("record of FBB address {}, outside the flock of {}", b, flock_size_));
    }
    const FobPositionScale scale = birds_.at(b).scale;
    on_record(FobCaptureRecord{t_s, at, b, r, framer_.layout(), scale, decode_fob_record(r, framer_.layout(), scale)});
  }
}

void FobCaptureWalker::check_framer(std::size_t line, bool raw) {
  const FobFramerCounts& now = framer_.counts();
  if (now.rejected() != seen_.rejected() && now.last_rejection) {
    on_problem(line, to_error(*now.last_rejection).message);
  }
  if (now.discarded_bytes != seen_.discarded_bytes) {
    // Reported per entry of a log, once per call for raw bytes.
    const std::size_t n = now.discarded_bytes - seen_.discarded_bytes;
    on_problem(raw ? 0 : line, fmt::format("{} bytes without a record start (phasing bit) discarded", n));
  }
  seen_ = now;
}

namespace {

class FobDecoder final : public FobCaptureWalker {
 public:
  DecodedCapture out;

 protected:
  void on_record(const FobCaptureRecord& rec) override {
    DecodedRecord r;
    r.t_s = rec.t_s;
    r.line = rec.line;
    r.sensor = rec.bird;
    if (!rec.measurement) {
      r.note = "FOB record";
      out.problems.push_back({rec.line, fmt::format("bird {}: {}", rec.bird, rec.measurement.error().message)});
      out.records.push_back(std::move(r));
      return;
    }
    const FobMeasurement& m = *rec.measurement;
    r.note = std::string(to_string(m.format));
    if (fob_has_position(m.format)) r.position_mm = m.p_sensor_in_device_mm;
    r.status = TrackingStatus::Ok;
    if (fob_has_position(m.format) && fob_has_orientation(m.format)) {
      Result<Pose> pose = fob_pose(m);
      if (pose) {
        r.pose = *pose;
      } else {
        r.status = TrackingStatus::Invalid;
        out.problems.push_back({rec.line, fmt::format("bird {}: {}", rec.bird, pose.error().message)});
      }
    } else if (fob_has_orientation(m.format)) {
      const Result<Eigen::Quaterniond> q = fob_orientation(m);
      if (!q) {
        r.status = TrackingStatus::Invalid;
        out.problems.push_back({rec.line, fmt::format("bird {}: {}", rec.bird, q.error().message)});
      }
    }
    out.records.push_back(std::move(r));
  }
  void on_problem(std::size_t line, std::string message) override {
    out.problems.push_back({line, std::move(message)});
  }
};

}  // namespace

DecodedCapture decode_fob_capture(const CaptureLog& log) {
  FobDecoder d;
  d.walk(log);
  return std::move(d.out);
}

DecodedCapture decode_fob_bytes(std::span<const std::uint8_t> bytes, const FobRecordLayout& layout,
                                FobPositionScale scale) {
  FobDecoder d;
  d.walk_bytes(bytes, layout, scale);
  return std::move(d.out);
}

}  // namespace hybridtrack::devices
