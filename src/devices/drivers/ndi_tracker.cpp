// The NDI Combined API driver: probe (INIT, serial break, RESET), COMM, tool set-up, and the
// BX / TX polling loop with its error accounting. See ndi_tracker.hpp.
#include "hybridtrack/devices/drivers/ndi_tracker.hpp"
#include "hybridtrack/devices/protocol/ndi_version.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <thread>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"
#include "protocol/ndi_framing.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;

constexpr std::size_t kReceiveBytes = 0xFFFF + 8;  ///< the largest BX frame
constexpr std::size_t kLogEvery = 100;             ///< log the first and then every 100th of a kind
constexpr milliseconds kCloseTimeout{200};         ///< best-effort TSTOP on close
constexpr milliseconds kResyncQuiet{5};            ///< after a bad reply: discard input until quiet this long
constexpr milliseconds kResyncLimit{50};           ///< ... or for this long at most
constexpr std::size_t kMaxToolDefinitionBytes = 0x10000;

std::span<const std::uint8_t> as_bytes(std::string_view text) {
  return {reinterpret_cast<const std::uint8_t*>(text.data()), text.size()};
}

std::string_view as_text(std::span<const std::uint8_t> bytes) {
  return {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
}

/// A command as people write it: without its CRC and CR ("PINIT:01"), long ones cut.
std::string label_of(std::string_view command) {
  if (!command.empty() && command.back() == '\r') command.remove_suffix(1);
  if (command.find(':') != std::string_view::npos && command.size() >= 4) command.remove_suffix(4);
  if (command.size() > 24) return fmt::format("{}...", command.substr(0, 24));
  return std::string(command);
}

bool should_log(std::size_t count) {
  return count == 1 || count % kLogEvery == 0;
}

/// Whether a handle report carries a frame number (TX / BX with 0x0001: valid and missing).
bool has_frame_number(const NdiHandleReport& h) {
  return h.status == NdiHandleStatus::Valid || h.status == NdiHandleStatus::Missing;
}

/// The body CRC of a BX frame matches (the header CRC was checked when it was framed).
bool bx_body_crc_ok(std::span<const std::uint8_t> frame) {
  if (frame.size() < 8) return false;
  const std::span<const std::uint8_t> body = frame.subspan(6, frame.size() - 8);
  const auto crc = static_cast<std::uint16_t>(frame[frame.size() - 2] | (frame[frame.size() - 1] << 8U));
  return crc == ndi_crc16(body);
}

/// For a text reply: true when its 4 CRC digits are hex and differ from the computed CRC.
bool text_crc_wrong(std::string_view text) {
  if (text.size() < 5 || text.back() != '\r') return false;
  const std::string_view framed = text.substr(0, text.size() - 1);
  const std::optional<std::uint32_t> crc = detail::parse_hex(framed.substr(framed.size() - 4));
  return crc && *crc != ndi_crc16(framed.substr(0, framed.size() - 4));
}

}  // namespace

Result<std::unique_ptr<NdiTracker>> NdiTracker::create(NdiTrackerOptions options) {
  const std::string& name = options.tracker.name;
  const auto invalid = [&](const std::string& message) {
    return fail(ErrorCode::InvalidArgument, fmt::format("NDI tracker '{}': {}", name, message));
  };
  if (!options.transport) return invalid("no transport factory");
  if (options.serial) {
    if (options.baud <= 0 || !ndi_baud_code(static_cast<std::uint32_t>(options.baud))) {
      return invalid(
          fmt::format("baud {} has no COMM code (9600, 14400, 19200, 38400, 57600, 115200, 230400, "
                      "921600, 1228739)",
                      options.baud));
    }
    if (!is_supported_baud(options.baud)) {
      return invalid(
          fmt::format("baud {} has a COMM code but cannot be set on this host's serial ports", options.baud));
    }
  }
  for (std::size_t k = 0; k < options.tool_definitions.size(); ++k) {
    const std::size_t size = options.tool_definitions[k].size();
    if (size == 0) return invalid(fmt::format("tool definition {} is empty", k));
    if (size > kMaxToolDefinitionBytes) {
      return invalid(fmt::format("tool definition {} has {} bytes, more than the 65536 PVWR can address", k, size));
    }
  }
  const std::uint16_t option = options.reply_option;
  if ((option & ~ndi_reply_option::kSupported) != 0) {
    return invalid(fmt::format("reply option 0x{:04X} has bits 0x{:04X} that the decoders do not know", option,
                               option & ~ndi_reply_option::kSupported));
  }
  if ((option & ndi_reply_option::kTransforms) == 0) {
    return invalid(
        fmt::format("reply option 0x{:04X} lacks 0x0001 (transformations): the driver reports poses", option));
  }
  if (!std::isfinite(options.error_mm) || options.error_mm <= 0.0) {
    return invalid(fmt::format("error_mm {} is not a finite RMS accuracy > 0 mm (Polaris {}, Vega {}, Aurora {})",
                               options.error_mm, kNdiPolarisRmsMm, kNdiVegaRmsMm, kNdiAuroraRmsMm));
  }
  if (!std::isfinite(options.frame_rate_hz) || options.frame_rate_hz < 0.0) {
    return invalid(fmt::format("frame_rate_hz {} is neither 0 (unknown) nor a positive rate", options.frame_rate_hz));
  }
  const auto positive = [&](milliseconds value, std::string_view what) -> Result<void> {
    if (value.count() <= 0) return invalid(fmt::format("{} {} ms is not > 0", what, value.count()));
    return {};
  };
  for (const Result<void>& r :
       {positive(options.reply_timeout, "reply_timeout"), positive(options.break_duration, "break_duration"),
        positive(options.reset_timeout, "reset_timeout")}) {
    if (!r) return std::unexpected(r.error());
  }
  if (options.comm_settle.count() < 0) {
    return invalid(fmt::format("comm_settle {} ms is negative", options.comm_settle.count()));
  }
  if (options.duplicate_poll.count() < 0) {
    return invalid(fmt::format("duplicate_poll {} ms is negative", options.duplicate_poll.count()));
  }
  return std::unique_ptr<NdiTracker>(new NdiTracker(std::move(options)));
}

DeviceIdentity NdiTracker::identity() const {
  const NdiVersion v = parse_ndi_version(version_);
  return {v.model, v.serial};
}

NdiTracker::NdiTracker(NdiTrackerOptions options) : Tracker(options.tracker), options_(std::move(options)) {
  rx_.resize(kReceiveBytes);
}

NdiTracker::~NdiTracker() {
  close();
}

std::string NdiTracker::where(std::string_view command) const {
  return fmt::format("{}: {}", transport_ ? transport_->name() : std::string("(not connected)"), label_of(command));
}

// ---- bytes on the wire

Result<NdiTracker::Got> NdiTracker::exchange(std::span<const std::uint8_t> command, Clock::time_point deadline) {
  if (!transport_) return fail(ErrorCode::Io, "NDI: not connected");
  const Result<std::size_t> stray = transport_->drain_input();
  if (!stray) return std::unexpected(stray.error());
  counts_.stray_bytes += *stray;
  rx_size_ = 0;
  reply_size_ = 0;
  ++counts_.commands;
  if (const Result<void> w = transport_->write(command); !w) return std::unexpected(w.error());
  return receive(deadline);
}

Result<NdiTracker::Got> NdiTracker::receive(Clock::time_point deadline) {
  for (;;) {
    const Result<std::optional<std::size_t>> extent =
        ndi_reply_extent(std::span<const std::uint8_t>(rx_.data(), rx_size_));
    if (!extent) return rx_[0] == ndi_binary_start::kBx2 ? Got::Garbage : Got::BadHeader;
    if (*extent) {
      reply_size_ = **extent;
      return Got::Reply;
    }
    if (rx_size_ == rx_.size()) return Got::Garbage;
    const auto left = std::chrono::ceil<milliseconds>(deadline - Clock::now());
    const Result<std::size_t> n =
        transport_->read(std::span<std::uint8_t>(rx_).subspan(rx_size_), std::max(left, milliseconds{0}));
    if (!n) return std::unexpected(n.error());
    rx_size_ += *n;
    if (*n == 0 && left.count() <= 0) return Got::Timeout;
  }
}

Result<NdiReply> NdiTracker::ask(std::string_view command) {
  const Result<Got> got = exchange(as_bytes(command), Clock::now() + options_.reply_timeout);
  if (!got) return std::unexpected(got.error().with_context(where(command)));
  switch (*got) {
    case Got::Timeout:
      return fail(ErrorCode::Io,
                  fmt::format("{}: no reply within {} ms", where(command), options_.reply_timeout.count()));
    case Got::BadHeader:
    case Got::Garbage:
      return fail(ErrorCode::Parse, fmt::format("{}: reply '{}' cannot be framed", where(command),
                                                detail::printable(as_text({rx_.data(), rx_size_}))));
    case Got::Reply:
      break;
  }
  Result<NdiReply> reply = parse_ndi_reply(as_text(reply_bytes()));
  if (!reply) return std::unexpected(reply.error().with_context(where(command)));
  if (reply->kind == NdiReplyKind::Reset) ++counts_.resets;
  return reply;
}

Result<void> NdiTracker::ask_okay(std::string_view command) {
  const Result<NdiReply> reply = ask(command);
  if (!reply) return std::unexpected(reply.error());
  if (reply->kind == NdiReplyKind::Okay || reply->kind == NdiReplyKind::Warning) return {};
  return std::unexpected(ndi_reply_error(*reply).with_context(where(command)));
}

Result<std::string> NdiTracker::ask_data(std::string_view command) {
  const Result<NdiReply> reply = ask(command);
  if (!reply) return std::unexpected(reply.error());
  if (reply->kind != NdiReplyKind::Data) return std::unexpected(ndi_reply_error(*reply).with_context(where(command)));
  return reply->body;
}

Result<std::vector<NdiHandleInfo>> NdiTracker::ask_phsr(std::uint8_t option) {
  const std::string command = ndi_phsr_command(option);
  const Result<NdiReply> reply = ask(command);
  if (!reply) return std::unexpected(reply.error());
  Result<std::vector<NdiHandleInfo>> handles = decode_phsr_reply(as_text(reply_bytes()));
  if (!handles) return std::unexpected(handles.error().with_context(where(command)));
  return handles;
}

// ---- connect

namespace {

/// What one INIT got during the probe.
enum class InitAnswer : std::uint8_t { Okay, Reset, Error, Silent, Garbage };

}  // namespace

Result<void> NdiTracker::probe() {
  static const std::string kInit = format_ndi_command("INIT");
  std::string last;  // what the last INIT got, for the message
  const auto init_once = [&]() -> Result<InitAnswer> {
    const Result<Got> got = exchange(as_bytes(kInit), Clock::now() + options_.reply_timeout);
    if (!got) return std::unexpected(got.error().with_context(where(kInit)));
    if (*got == Got::Timeout) {
      last = fmt::format("no reply within {} ms", options_.reply_timeout.count());
      return InitAnswer::Silent;
    }
    const std::string_view text =
        as_text(*got == Got::Reply ? reply_bytes() : std::span<const std::uint8_t>(rx_.data(), rx_size_));
    const Result<NdiReply> reply = *got == Got::Reply ? parse_ndi_reply(text) : Result<NdiReply>(NdiReply{});
    if (*got != Got::Reply || !reply || reply->kind == NdiReplyKind::Data) {
      last = fmt::format("reply '{}' is no reply of an NDI device{}", detail::printable(text),
                         options_.serial ? fmt::format(" at {} baud", kNdiResetBaud) : std::string());
      return InitAnswer::Garbage;
    }
    switch (reply->kind) {
      case NdiReplyKind::Okay:
      case NdiReplyKind::Warning:
        return InitAnswer::Okay;
      case NdiReplyKind::Reset:
        ++counts_.resets;
        last = "device replied RESET";
        return InitAnswer::Reset;
      default:
        last = ndi_reply_error(*reply).message;
        return InitAnswer::Error;
    }
  };

  if (options_.serial) {
    if (const Result<void> b = transport_->set_baud(kNdiResetBaud); !b) return b;
  }
  Result<InitAnswer> answer = init_once();
  if (answer && *answer == InitAnswer::Reset) answer = init_once();  // it had just powered up
  if (answer && *answer == InitAnswer::Error) {
    // Typically ERROR0C: still tracking from an earlier session.
    static const std::string kTstop = format_ndi_command("TSTOP");
    const Result<Got> stopped = exchange(as_bytes(kTstop), Clock::now() + options_.reply_timeout);
    if (!stopped) return std::unexpected(stopped.error().with_context(where(kTstop)));
    answer = init_once();
  }
  if (!answer) return std::unexpected(answer.error());
  if (*answer == InitAnswer::Okay) return {};
  if (!options_.serial) {
    return fail(ErrorCode::Io,
                fmt::format("{}: {}; a TCP link has no serial break to reset the device", where(kInit), last));
  }
  spdlog::info("NDI {}: INIT: {}: sending a serial break", transport_->name(), last);
  if (const Result<void> b = transport_->send_break(options_.break_duration); !b) return b;
  ++counts_.breaks;
  rx_size_ = 0;
  const Clock::time_point deadline = Clock::now() + options_.reset_timeout;
  for (;;) {
    const Result<Got> got = receive(deadline);
    if (!got) return std::unexpected(got.error());
    if (*got == Got::Timeout) {
      return fail(
          ErrorCode::Io,
          fmt::format("{}: no RESET within {} ms after a {} ms serial break (INIT before it: {})", transport_->name(),
                      options_.reset_timeout.count(), options_.break_duration.count(), last));
    }
    if (*got == Got::Reply) {
      const Result<NdiReply> reply = parse_ndi_reply(as_text(reply_bytes()));
      if (reply && reply->kind == NdiReplyKind::Reset) {
        ++counts_.resets;
        break;
      }
      // Something else (a late reply at the old rate): drop it and keep waiting.
      std::memmove(rx_.data(), rx_.data() + reply_size_, rx_size_ - reply_size_);
      rx_size_ -= reply_size_;
    } else {
      rx_size_ = 0;
    }
  }
  answer = init_once();
  if (!answer) return std::unexpected(answer.error());
  if (*answer != InitAnswer::Okay) {
    return fail(ErrorCode::Io, fmt::format("{} after the serial break and RESET: {}", where(kInit), last));
  }
  return {};
}

Result<void> NdiTracker::switch_baud() {
  if (!options_.serial || options_.baud == kNdiResetBaud) return {};
  NdiCommSettings settings;
  settings.baud = static_cast<std::uint32_t>(options_.baud);
  const Result<std::string> parameters = format_comm_parameters(settings);
  if (!parameters) return std::unexpected(parameters.error());
  const std::string comm = format_ndi_command("COMM", *parameters);
  if (const Result<void> ok = ask_okay(comm); !ok) return ok;  // OKAY comes at the old rate
  std::this_thread::sleep_for(options_.comm_settle);
  if (const Result<void> b = transport_->set_baud(options_.baud); !b) return b;
  return {};
}

Result<void> NdiTracker::do_connect() {
  if (transport_) transport_->close();
  transport_.reset();
  tracking_ = false;
  rx_size_ = 0;
  Result<std::unique_ptr<Transport>> link = options_.transport();
  if (!link) return std::unexpected(link.error().with_context("NDI: cannot open the link"));
  transport_ = std::move(*link);
  if (const Result<void> p = probe(); !p) return p;
  if (const Result<void> s = switch_baud(); !s) return s;
  static const std::string kVer = format_ndi_command("VER", "0");
  Result<std::string> version = ask_data(kVer);
  if (!version) {
    if (options_.serial && options_.baud != kNdiResetBaud) {
      return std::unexpected(version.error().with_context(fmt::format("after COMM to {} baud", options_.baud)));
    }
    return std::unexpected(version.error());
  }
  version_ = std::move(*version);
  ++counts_.connects;
  if (ever_connected_) ++counts_.reconnects;
  ever_connected_ = true;
  spdlog::info("NDI {}: connected ({}): {}", transport_->name(),
               options_.serial ? fmt::format("{} baud", options_.baud) : std::string("no serial rate"),
               detail::printable(version_, 60));
  return {};
}

// ---- configure

Result<void> NdiTracker::do_configure() {
  sensor_ids_.clear();
  const Result<std::vector<NdiHandleInfo>> stale = ask_phsr(0x01);
  if (!stale) return std::unexpected(stale.error());
  for (const NdiHandleInfo& h : *stale) {
    if (const Result<void> r = ask_okay(ndi_phf_command(h.handle)); !r) return r;
  }
  // Handles this driver loaded before: a device that was not reset still has them (and their
  // tools). A reset device answers ERROR08 (no such handle), which is fine.
  for (const std::uint8_t handle : loaded_handles_) {
    const Result<NdiReply> r = ask(ndi_phf_command(handle));
    if (!r && r.error().code == ErrorCode::Io) return std::unexpected(r.error());
  }
  loaded_handles_.clear();
  for (std::size_t k = 0; k < options_.tool_definitions.size(); ++k) {
    const std::vector<std::uint8_t>& rom = options_.tool_definitions[k];
    const auto context = [&](const Error& e) {
      return std::unexpected(e.with_context(fmt::format("tool definition {} ({} bytes)", k, rom.size())));
    };
    const Result<std::string> phrq = ndi_phrq_command(NdiPhrqRequest{});
    if (!phrq) return context(phrq.error());
    const Result<NdiReply> reply = ask(*phrq);
    if (!reply) return context(reply.error());
    const Result<std::uint8_t> handle = decode_phrq_reply(as_text(reply_bytes()));
    if (!handle) return context(handle.error().with_context(where(*phrq)));
    const Result<std::vector<std::string>> chunks = ndi_pvwr_commands(*handle, rom);
    if (!chunks) return context(chunks.error());
    for (const std::string& chunk : *chunks) {
      if (const Result<void> r = ask_okay(chunk); !r) return context(r.error());
    }
    loaded_handles_.push_back(*handle);
  }
  const Result<std::vector<NdiHandleInfo>> uninitialised = ask_phsr(0x02);
  if (!uninitialised) return std::unexpected(uninitialised.error());
  for (const NdiHandleInfo& h : *uninitialised) {
    if (const Result<void> r = ask_okay(ndi_pinit_command(h.handle)); !r) return r;
  }
  const Result<std::vector<NdiHandleInfo>> not_enabled = ask_phsr(0x03);
  if (!not_enabled) return std::unexpected(not_enabled.error());
  for (const NdiHandleInfo& h : *not_enabled) {
    if (const Result<void> r = ask_okay(ndi_pena_command(h.handle, NdiToolPriority::Dynamic)); !r) return r;
  }
  const Result<std::vector<NdiHandleInfo>> enabled = ask_phsr(0x04);
  if (!enabled) return std::unexpected(enabled.error());
  for (const std::uint8_t handle : loaded_handles_) sensor_ids_.push_back(handle);
  std::vector<std::uint32_t> others;
  for (const NdiHandleInfo& h : *enabled) {
    if (std::find(loaded_handles_.begin(), loaded_handles_.end(), h.handle) == loaded_handles_.end()) {
      others.push_back(h.handle);
    }
  }
  std::sort(others.begin(), others.end());
  sensor_ids_.insert(sensor_ids_.end(), others.begin(), others.end());
  if (sensor_ids_.empty()) {
    return fail(ErrorCode::NotFound, fmt::format("{}: no port handle is enabled: no tool definitions were given and "
                                                 "the device lists no tool in a port",
                                                 transport_->name()));
  }
  tracking_command_ = options_.binary ? ndi_bx_command(options_.reply_option) : ndi_tx_command(options_.reply_option);
  reply_.handles.reserve(sensor_ids_.size() + 8);
  return {};
}

// ---- tracking

Result<void> NdiTracker::do_start() {
  static const std::string kTstart = format_ndi_command("TSTART");
  if (const Result<void> r = ask_okay(kTstart); !r) return r;
  tracking_ = true;
  bad_in_a_row_ = 0;  // last_frame_ stays: a frame handed out before a restart is not new after it
  return {};
}

Result<void> NdiTracker::do_stop() {
  static const std::string kTstop = format_ndi_command("TSTOP");
  tracking_ = false;
  return ask_okay(kTstop);
}

void NdiTracker::do_close() {
  if (transport_ && tracking_) {
    static const std::string kTstop = format_ndi_command("TSTOP");
    (void)exchange(as_bytes(kTstop), Clock::now() + std::min(options_.reply_timeout, kCloseTimeout));
  }
  tracking_ = false;
  if (transport_) transport_->close();
  transport_.reset();
}

void NdiTracker::emit_invalid(std::vector<Sample>& out) const {
  out.clear();
  for (const std::uint32_t id : sensor_ids_) {
    Sample s;  // Invalid, identity pose
    s.device_id = options_.tracker.device_id;
    s.sensor_id = id;
    s.source = options_.tracker.source;
    out.push_back(s);
  }
}

Result<bool> NdiTracker::bad_reply(std::vector<Sample>& out, std::string_view kind, std::size_t count,
                                   std::string reason) {
  ++bad_in_a_row_;
  // Resynchronise: the rest of a broken reply may still be on its way; discard it until the
  // line is quiet, so that it does not prefix the next reply.
  rx_size_ = 0;
  const Clock::time_point until = Clock::now() + kResyncLimit;
  while (Clock::now() < until) {
    const Result<std::size_t> n = transport_->read(rx_, kResyncQuiet);
    if (!n || *n == 0) break;
    counts_.stray_bytes += *n;
  }
  if (should_log(count)) {
    spdlog::warn("NDI {}: {} reply to {} (#{}): {}", transport_->name(), kind, label_of(tracking_command_), count,
                 reason);
  }
  if (bad_in_a_row_ > options_.max_bad_replies_in_a_row) {
    return fail(ErrorCode::Io,
                fmt::format("{}: {} bad replies in a row (more than {}); the last: {}: {}", where(tracking_command_),
                            bad_in_a_row_, options_.max_bad_replies_in_a_row, kind, reason));
  }
  emit_invalid(out);
  return true;
}

Result<bool> NdiTracker::do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) {
  const Clock::time_point deadline = Clock::now() + timeout;
  const std::span<const std::uint8_t> command = as_bytes(tracking_command_);
  for (;;) {
    const Result<Got> got = exchange(command, deadline);
    if (!got) return std::unexpected(got.error().with_context(where(tracking_command_)));
    switch (*got) {
      case Got::Timeout:
        ++counts_.timeouts;
        if (should_log(counts_.timeouts)) {
          spdlog::warn("NDI {}: no new frame within {} ms (#{})", transport_->name(), timeout.count(),
                       counts_.timeouts);
        }
        return false;
      case Got::BadHeader:
        ++counts_.bad_crc;
        return bad_reply(out, "bad CRC", counts_.bad_crc, "BX header CRC is wrong");
      case Got::Garbage:
        ++counts_.garbage;
        return bad_reply(out, "unframed", counts_.garbage,
                         fmt::format("'{}'", detail::printable(as_text({rx_.data(), rx_size_}))));
      case Got::Reply:
        break;
    }
    const std::span<const std::uint8_t> bytes = reply_bytes();
    const bool bx_frame =
        bytes.size() >= 2 && bytes[0] == ndi_binary_start::kBx && bytes[1] == ndi_binary_start::kSecond;
    if (bx_frame) {
      if (!options_.binary) {
        ++counts_.garbage;
        return bad_reply(out, "unexpected", counts_.garbage, "a BX frame where a TX reply was expected");
      }
      if (!bx_body_crc_ok(bytes)) {
        ++counts_.bad_crc;
        return bad_reply(out, "bad CRC", counts_.bad_crc, "BX body CRC is wrong");
      }
      if (const Result<void> d = decode_bx_reply(bytes, options_.reply_option, reply_); !d) {
        ++counts_.garbage;
        return bad_reply(out, "undecodable", counts_.garbage, d.error().message);
      }
    } else {
      const std::string_view text = as_text(bytes);
      if (text_crc_wrong(text)) {
        ++counts_.bad_crc;
        return bad_reply(out, "bad CRC", counts_.bad_crc, fmt::format("'{}'", detail::printable(text)));
      }
      const Result<detail::ReplyView> view = detail::frame_reply(text);
      if (!view) {
        ++counts_.garbage;
        return bad_reply(out, "unframed", counts_.garbage, view.error().message);
      }
      if (view->kind == NdiReplyKind::Reset) {
        ++counts_.resets;
        return fail(ErrorCode::Io, fmt::format("{}: device replied RESET: it was reset or lost power; open it again",
                                               where(tracking_command_)));
      }
      if (view->kind == NdiReplyKind::Error) {
        ++counts_.error_replies;
        ++counts_.error_codes[view->code];
        return bad_reply(out, "ERROR", counts_.error_replies,
                         fmt::format("ERROR{:02X} ({})", view->code, ndi_error_description(view->code)));
      }
      if (view->kind != NdiReplyKind::Data || options_.binary) {
        ++counts_.garbage;
        return bad_reply(out, "unexpected", counts_.garbage, fmt::format("'{}'", detail::printable(view->body)));
      }
      if (const Result<void> d = decode_tx_reply(text, options_.reply_option, reply_); !d) {
        ++counts_.garbage;
        return bad_reply(out, "undecodable", counts_.garbage, d.error().message);
      }
    }
    ++counts_.replies;
    bad_in_a_row_ = 0;
    std::optional<std::uint32_t> frame;
    for (const NdiHandleReport& h : reply_.handles) {
      if (has_frame_number(h) && (!frame || h.frame_number - *frame < 0x80000000U)) frame = h.frame_number;
    }
    if (frame && last_frame_ && *frame == *last_frame_) {
      ++counts_.duplicate_frames;  // not a new measurement: ask again
      if (Clock::now() + options_.duplicate_poll >= deadline) {
        ++counts_.timeouts;
        return false;
      }
      std::this_thread::sleep_for(options_.duplicate_poll);
      continue;
    }
    if (frame && last_frame_) {
      const std::uint32_t step = *frame - *last_frame_;
      if (step > 1 && step < 0x80000000U) counts_.frame_gaps += step - 1;
    }
    if (frame) last_frame_ = frame;
    ++counts_.frames;
    for (const std::uint32_t id : sensor_ids_) {
      const auto report = std::find_if(reply_.handles.begin(), reply_.handles.end(),
                                       [id](const NdiHandleReport& h) { return h.handle == id; });
      if (report == reply_.handles.end()) {
        Sample s;  // not listed: Invalid
        s.device_id = options_.tracker.device_id;
        s.sensor_id = id;
        s.source = options_.tracker.source;
        out.push_back(s);
        continue;
      }
      Timestamps time;
      if (options_.frame_rate_hz > 0.0 && has_frame_number(*report)) {
        time.device_s = static_cast<double>(report->frame_number) / options_.frame_rate_hz;
      }
      Sample s = ndi_handle_sample(*report, options_.tracker.source, options_.tracker.device_id, time);
      if (s.status == TrackingStatus::Ok) s.error_mm = options_.error_mm;
      out.push_back(s);
    }
    return true;
  }
}

}  // namespace hybridtrack::devices
