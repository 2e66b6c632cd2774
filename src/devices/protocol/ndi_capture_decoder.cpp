// NDI Combined API captures: the walker that keeps each reply in the context of the command
// before it, and the decoder built on it.
#include <fmt/format.h>

#include <string>
#include <utility>
#include <vector>

#include "hybridtrack/devices/protocol/capture_decoder.hpp"

namespace hybridtrack::devices {
namespace {

bool is_tracking(std::string_view name) {
  return name == "TX" || name == "BX" || name == "GX";
}

bool is_bx_frame(std::span<const std::uint8_t> bytes) {
  return bytes.size() >= 2 && bytes[0] == 0xC4 && bytes[1] == 0xA5;
}

/// The context raw byte captures are decoded in.
const NdiCommand& raw_bx_command() {
  static const NdiCommand command{"BX", "0001", NdiCommandStyle::Crc, std::nullopt};
  return command;
}
const NdiCommand& raw_tx_command() {
  static const NdiCommand command{"TX", "0001", NdiCommandStyle::Crc, std::nullopt};
  return command;
}

}  // namespace

void NdiCaptureWalker::walk(const CaptureLog& log) {
  // The sample-program and sent/recv logs dropped the CR that ends every reply: put it back,
  // so that the replies are framed as on the wire.
  const bool restore_cr = log.format != "igstk-serial";
  std::optional<NdiCommand> command;
  std::vector<std::uint8_t> stream;  // received bytes not yet part of a complete reply
  for (const CaptureEntry& entry : log.entries) {
    if (entry.direction == Direction::ToDevice) {
      if (!stream.empty()) {
        on_problem(entry.line, fmt::format("{} bytes of an incomplete reply before this command", stream.size()));
        stream.clear();
      }
      const std::string_view text(reinterpret_cast<const char*>(entry.bytes.data()), entry.bytes.size());
      if (text.empty() || text == "\r") continue;  // the sent/recv logs end with empty sends
      Result<NdiCommand> parsed = parse_ndi_command(text);
      if (!parsed) {
        on_problem(entry.line, parsed.error().message);
        command.reset();
        continue;
      }
      command = std::move(*parsed);
      on_command(*command, entry);
      continue;
    }
    stream.insert(stream.end(), entry.bytes.begin(), entry.bytes.end());
    if (restore_cr && (stream.empty() || stream.back() != '\r')) stream.push_back('\r');
    while (!stream.empty()) {
      const Result<std::optional<std::size_t>> extent = ndi_reply_extent(stream);
      if (!extent) {
        on_problem(entry.line, extent.error().message);
        stream.clear();
        break;
      }
      if (!*extent) break;
      reply(std::span<const std::uint8_t>(stream).first(**extent), command ? &*command : nullptr, entry.line,
            entry.t_s);
      stream.erase(stream.begin(), stream.begin() + static_cast<std::ptrdiff_t>(**extent));
    }
  }
  if (!stream.empty()) {
    const std::size_t line = log.entries.empty() ? 0 : log.entries.back().line;
    on_problem(line, fmt::format("the log ends inside a reply ({} bytes)", stream.size()));
  }
}

void NdiCaptureWalker::walk_bytes(std::span<const std::uint8_t> bytes) {
  raw_ = true;
  std::size_t at = 0;
  bool in_garbage = false;  // one problem per run of unframeable bytes
  while (at < bytes.size()) {
    const std::span<const std::uint8_t> rest = bytes.subspan(at);
    const Result<std::optional<std::size_t>> extent = ndi_reply_extent(rest);
    if (!extent) {
      if (!in_garbage) on_problem(at, extent.error().message + ": skipping to the next reply");
      in_garbage = true;
      ++at;
      continue;
    }
    in_garbage = false;
    const std::optional<std::size_t> size = *extent;
    if (!size) {
      on_problem(at, fmt::format("the capture ends inside a reply ({} bytes)", rest.size()));
      break;
    }
    reply(rest.first(*size), nullptr, at, std::nullopt);
    at += *size;
  }
  raw_ = false;
}

void NdiCaptureWalker::reply(std::span<const std::uint8_t> bytes, const NdiCommand* command, std::size_t line,
                             std::optional<double> t_s) {
  const bool raw = raw_;
  NdiCaptureReply r;
  r.t_s = t_s;
  r.line = line;
  r.bytes = bytes;
  r.binary = is_bx_frame(bytes);
  r.command = command;
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  std::optional<NdiReply> parsed;
  if (!r.binary) {
    Result<NdiReply> p = parse_ndi_reply(text);
    if (!p) {
      on_problem(line, p.error().message);
      return;
    }
    parsed = std::move(*p);
    r.text = &*parsed;
    if (parsed->kind == NdiReplyKind::Reset || parsed->kind == NdiReplyKind::Error ||
        (raw && parsed->kind != NdiReplyKind::Data)) {
      on_reply(r);
      return;
    }
  }
  if (raw) {
    command = r.binary ? &raw_bx_command() : &raw_tx_command();
    r.command = command;
  }
  if (command == nullptr) {
    on_problem(line, "a reply before any command");
    on_reply(r);
    return;
  }
  const std::string& name = command->name;
  if (!is_tracking(name)) {
    if (r.binary) on_problem(line, name + " answered by a BX frame");
    on_reply(r);
    return;
  }
  const Result<std::uint16_t> option = ndi_reply_option_of(*command);
  if (!option) {
    on_problem(line, option.error().message);
    on_reply(r);
    return;
  }
  r.option = *option;
  Result<void> decoded;
  if (name == "BX") {
    if (!r.binary) {
      on_problem(line, fmt::format("BX answered by text '{}'", r.text->body));
      on_reply(r);
      return;
    }
    decoded = decode_bx_reply(bytes, *option, tracking_);
  } else if (r.binary) {
    on_problem(line, name + " answered by a BX frame");
    on_reply(r);
    return;
  } else if (name == "TX") {
    decoded = decode_tx_reply(text, *option, tracking_);
  } else {
    Result<NdiTrackingReply> gx = decode_gx_reply(text, *option);
    if (gx) {
      tracking_ = std::move(*gx);
    } else {
      decoded = std::unexpected(gx.error());
    }
  }
  if (decoded) {
    r.tracking = &tracking_;
  } else {
    on_problem(line, name + " reply: " + decoded.error().message);
  }
  on_reply(r);
}

namespace {

class NdiDecoder final : public NdiCaptureWalker {
 public:
  DecodedCapture out;

 protected:
  void on_reply(const NdiCaptureReply& r) override {
    if (r.text != nullptr && r.text->kind == NdiReplyKind::Error) {
      const std::string to = r.command != nullptr ? " to " + r.command->name : std::string();
      out.problems.push_back({r.line, ndi_reply_error(*r.text).message + to});
      return;
    }
    if (r.tracking == nullptr) return;
    for (const NdiHandleReport& h : r.tracking->handles) {
      const Sample s = ndi_handle_sample(h, Source::None, 0, {});
      DecodedRecord rec;
      rec.t_s = r.t_s;
      rec.line = r.line;
      rec.sensor = h.handle;
      rec.status = s.status;
      if (s.status == TrackingStatus::Ok || s.status == TrackingStatus::OutOfVolume) {
        rec.pose = s.pose;
        rec.position_mm = s.pose.translation();
      }
      if (h.has_pose) rec.quality = h.error;
      if (h.status == NdiHandleStatus::Valid && h.has_pose && s.status == TrackingStatus::Invalid) {
        out.problems.push_back(
            {r.line, fmt::format("handle {:02X}: transformation rejected (quaternion not unit or a value not finite)",
                                 h.handle)});
      }
      rec.note = r.command != nullptr ? r.command->name : std::string();
      out.records.push_back(std::move(rec));
    }
  }
  void on_problem(std::size_t line, std::string message) override {
    out.problems.push_back({line, std::move(message)});
  }
};

}  // namespace

DecodedCapture decode_ndi_capture(const CaptureLog& log) {
  NdiDecoder d;
  d.walk(log);
  return std::move(d.out);
}

DecodedCapture decode_ndi_bytes(std::span<const std::uint8_t> bytes) {
  NdiDecoder d;
  d.walk_bytes(bytes);
  return std::move(d.out);
}

}  // namespace hybridtrack::devices
