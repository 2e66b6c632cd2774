#include "hybridtrack/devices/drivers/fob_tracker.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <thread>
#include <utility>

#include "hybridtrack/devices/protocol/fob_record.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

/// Highest bird count: AUTOCONFIG and RS232-TO-FBB in normal addressing.
constexpr std::size_t kMaxBirds = 14;

std::string scale_text(FobPositionScale scale) {
  return fmt::format("{:.0f} in", fob_full_scale_in(scale));
}

/// " of bird 2" for an addressed command, "" for the master reached without a prefix.
std::string of_bird(std::size_t address) {
  return address == 0 ? std::string() : fmt::format(" of bird {}", address);
}

std::string hex_bytes(std::span<const std::uint8_t> bytes) {
  std::string text;
  for (const std::uint8_t b : bytes) text += fmt::format("{}{:02X}", text.empty() ? "" : " ", b);
  return text;
}

/// Decodes an EXAMINE reply with `decode`, or fails naming the port and the request.
template <class Decode>
auto decoded(Result<std::span<const std::uint8_t>> reply, const std::string& port, std::string_view what,
             Decode&& decode) -> decltype(decode(*reply)) {
  if (!reply) return std::unexpected(reply.error());
  auto value = decode(*reply);
  if (!value) return std::unexpected(value.error().with_context(fmt::format("{}: reply to {}", port, what)));
  return value;
}

}  // namespace

Result<std::unique_ptr<FobTracker>> FobTracker::create(FobTrackerOptions options) {
  const std::string& name = options.tracker.name;
  const auto refuse = [&](std::string what) {
    return fail(ErrorCode::InvalidArgument, fmt::format("FOB tracker '{}': {}", name, what));
  };
  if (!options.transport) return refuse("no transport factory (serial_port(path, baud))");
  if (options.birds < 1 || options.birds > kMaxBirds) {
    return refuse(
        fmt::format("birds = {}: 1 (standalone) to {} (a flock in normal addressing)", options.birds, kMaxBirds));
  }
  if (!fob_has_position(options.format) || !fob_has_orientation(options.format)) {
    return refuse(
        fmt::format("record format {} has no whole pose: use POSITION/ANGLES, POSITION/MATRIX or "
                    "POSITION/QUATERNION",
                    to_string(options.format)));
  }
  if (!std::isfinite(options.error_mm) || options.error_mm < 0.0) {
    return refuse(fmt::format("error_mm = {} is not a finite value >= 0", options.error_mm));
  }
  const std::array<std::pair<const char*, milliseconds>, 3> waits{{{"reset_hold", options.reset_hold},
                                                                   {"reset_settle", options.reset_settle},
                                                                   {"autoconfig_settle", options.autoconfig_settle}}};
  for (const auto& [what, value] : waits) {
    if (value.count() < 0) return refuse(fmt::format("{} = {} ms is negative", what, value.count()));
  }
  if (options.reply_timeout.count() <= 0) {
    return refuse(fmt::format("reply_timeout = {} ms is not > 0", options.reply_timeout.count()));
  }
  if (options.stop_quiet.count() <= 0) {
    return refuse(fmt::format("stop_quiet = {} ms is not > 0", options.stop_quiet.count()));
  }
  return std::unique_ptr<FobTracker>(new FobTracker(std::move(options)));
}

DeviceIdentity FobTracker::identity() const {
  DeviceIdentity id;
  id.model = info_.model;
  if (info_.serial_number != 0) id.serial = std::to_string(info_.serial_number);
  return id;
}

FobTracker::FobTracker(FobTrackerOptions options)
    : Tracker(options.tracker),
      fob_(std::move(options)),
      framer_(FobRecordLayout{}, static_cast<unsigned>(fob_.birds)),
      slots_(fob_.birds) {
  ids_.reserve(fob_.birds);
  for (std::size_t a = 1; a <= fob_.birds; ++a) ids_.push_back(static_cast<std::uint32_t>(a));
  layout_ = FobRecordLayout{fob_.format, false, group_mode()};
}

FobTracker::~FobTracker() {
  if (transport_ != nullptr) transport_->close();
}

FobTrackerCounts FobTracker::counts() const noexcept {
  FobTrackerCounts c = counts_;
  c.records = framer_.counts().records;
  c.rejected = framer_.counts().rejected();
  c.discarded_bytes = framer_.counts().discarded_bytes;
  return c;
}

std::string FobTracker::port() const {
  return transport_ != nullptr ? transport_->name() : options().name;
}

Result<void> FobTracker::send(const FobCommand& command, std::string_view what) {
  if (auto ok = transport_->write(command.bytes()); !ok) {
    return std::unexpected(ok.error().with_context(fmt::format("sending {}", what)));
  }
  return {};
}

Result<void> FobTracker::send_to(std::size_t address, const FobCommand& command, std::string_view what) {
  if (address != 0) {
    const auto prefix = fob_rs232_to_fbb(static_cast<unsigned>(address));
    if (!prefix) return std::unexpected(prefix.error());
    if (auto ok = send(*prefix, what); !ok) return ok;
  }
  return send(command, what);
}

Result<std::span<const std::uint8_t>> FobTracker::examine(std::size_t address, FobParameter parameter) {
  const std::string what =
      fmt::format("EXAMINE {} ({}){}", to_string(parameter), static_cast<unsigned>(parameter), of_bird(address));
  const auto size = fob_examine_reply_bytes(parameter, info_.address_mode);
  if (!size) return std::unexpected(size.error());
  if (auto ok = send_to(address, fob_examine_value(parameter), what); !ok) return std::unexpected(ok.error());
  const std::span<std::uint8_t> reply(reply_.data(), *size);
  if (auto ok = transport_->read_exactly(reply, fob_.reply_timeout); !ok) {
    return fail(ErrorCode::Io, fmt::format("{}: no reply to {} within {} ms ({})", port(), what,
                                           fob_.reply_timeout.count(), ok.error().message));
  }
  return std::span<const std::uint8_t>(reply);
}

Result<void> FobTracker::do_connect() {
  auto opened = fob_.transport();
  if (!opened) return std::unexpected(opened.error());
  transport_ = std::move(*opened);
  info_ = FobDeviceInfo{};

  // Reset: RTS high holds the flock in reset; after RTS low it boots to power-up defaults.
  if (auto ok = transport_->set_rts(true); !ok) return ok;
  std::this_thread::sleep_for(fob_.reset_hold);
  if (auto ok = transport_->set_rts(false); !ok) return ok;
  std::this_thread::sleep_for(fob_.reset_settle);
  if (auto ok = transport_->drain_input(); !ok) return std::unexpected(ok.error());

  const auto status = decoded(examine(0, FobParameter::Status), port(), "EXAMINE STATUS", decode_fob_status);
  if (!status) return std::unexpected(status.error());
  info_.status = *status;
  const auto revision = decoded(examine(0, FobParameter::Revision), port(), "EXAMINE REVISION", decode_fob_revision);
  if (!revision) return std::unexpected(revision.error());
  info_.revision = *revision;
  const auto model = decoded(examine(0, FobParameter::ModelId), port(), "EXAMINE MODEL ID", decode_fob_model_id);
  if (!model) return std::unexpected(model.error());
  info_.model = model->text;
  const auto serial =
      decoded(examine(0, FobParameter::SerialNumber), port(), "EXAMINE SERIAL #", [](std::span<const std::uint8_t> r) {
        return decode_fob_word_value(FobParameter::SerialNumber, r);
      });
  // Older firmware may not know SERIAL #: the flock still tracks, only unidentified.
  if (serial) {
    info_.serial_number = serial->value;
  } else {
    spdlog::warn("{}: no serial number ({}); the calibration cannot be checked against this flock", port(),
                 serial.error().message);
    if (auto ok = transport_->drain_input(); !ok) return std::unexpected(ok.error());
  }
  if (!group_mode()) return {};

  if (!status->master) {
    return fail(ErrorCode::Io, fmt::format("{}: the bird on this port is not the flock's master (STATUS 0x{:04X}): "
                                           "group mode needs the master's serial port",
                                           port(), status->word));
  }
  const auto mode =
      decoded(examine(0, FobParameter::FbbAddressMode), port(), "EXAMINE FBB ADDR MODE", decode_fob_address_mode);
  if (!mode) return std::unexpected(mode.error());
  info_.address_mode = *mode;
  return check_system_status(false, "before AUTOCONFIG");
}

Result<void> FobTracker::check_system_status(bool running, std::string_view when) {
  const FobAddressMode mode = info_.address_mode;
  const auto status = decoded(examine(0, FobParameter::FbbSystemStatus), port(), "EXAMINE FBB SYSTEM STATUS",
                              [mode](std::span<const std::uint8_t> r) { return decode_fob_system_status(r, mode); });
  if (!status) return std::unexpected(status.error());
  std::size_t ready = 0;
  for (std::size_t a = 1; a <= fob_.birds && a <= status->devices.size(); ++a) {
    const FobBusDevice& d = status->devices[a - 1];
    if (d.accessible() && (!running || d.running())) ++ready;
  }
  if (ready == fob_.birds) return {};
  const std::size_t shown = std::min(status->devices.size(), fob_.birds);
  return fail(ErrorCode::Io,
              fmt::format("{}: FBB SYSTEM STATUS {} shows {} of birds 1..{} accessible{} (bytes {}); {} birds "
                          "were asked for",
                          port(), when, ready, fob_.birds, running ? " and running" : "",
                          hex_bytes(std::span<const std::uint8_t>(reply_.data(), shown)), fob_.birds));
}

Result<void> FobTracker::configure_bird(std::size_t address) {
  const std::string bird = of_bird(address);
  // Position scale, then read back: the scale decides what every position word means.
  if (auto ok = send_to(address, fob_change_position_scaling(fob_.scale), "CHANGE VALUE POSITION SCALING"); !ok) {
    return ok;
  }
  const auto scale = decoded(examine(address, FobParameter::PositionScaling), port(), "EXAMINE POSITION SCALING" + bird,
                             decode_fob_position_scaling);
  if (!scale) return std::unexpected(scale.error());
  if (*scale != fob_.scale) {
    return fail(ErrorCode::Io, fmt::format("{}: POSITION SCALING{} is {} after CHANGE VALUE to {}", port(), bird,
                                           scale_text(*scale), scale_text(fob_.scale)));
  }
  if (auto ok = send_to(address, fob_hemisphere(fob_.hemisphere), "HEMISPHERE"); !ok) return ok;
  const auto hemisphere =
      decoded(examine(address, FobParameter::Hemisphere), port(), "EXAMINE HEMISPHERE" + bird, decode_fob_hemisphere);
  if (!hemisphere) return std::unexpected(hemisphere.error());
  if (*hemisphere != fob_.hemisphere) {
    return fail(ErrorCode::Io, fmt::format("{}: HEMISPHERE{} is {} after asking for {}", port(), bird,
                                           to_string(*hemisphere), to_string(fob_.hemisphere)));
  }
  if (auto ok = send_to(address, fob_select_format(fob_.format), to_string(fob_.format)); !ok) return ok;
  const auto status =
      decoded(examine(address, FobParameter::Status), port(), "EXAMINE STATUS" + bird, decode_fob_status);
  if (!status) return std::unexpected(status.error());
  if (status->format != fob_.format) {
    return fail(
        ErrorCode::Io,
        fmt::format("{}: STATUS{} (0x{:04X}) shows record format {} after asking for {}", port(), bird, status->word,
                    status->format ? to_string(*status->format) : "code unknown", to_string(fob_.format)));
  }
  if (address <= 1) info_.status = *status;
  return {};
}

Result<void> FobTracker::do_configure() {
  if (group_mode()) {
    const auto autoconfig = fob_autoconfig(static_cast<unsigned>(fob_.birds));
    if (!autoconfig) return std::unexpected(autoconfig.error());
    if (auto ok = send(*autoconfig, "CHANGE VALUE AUTOCONFIG"); !ok) return ok;
    std::this_thread::sleep_for(fob_.autoconfig_settle);
    if (auto ok = check_system_status(true, fmt::format("after AUTOCONFIG {}", fob_.birds)); !ok) return ok;
    for (std::size_t a = 1; a <= fob_.birds; ++a) {
      if (auto ok = configure_bird(a); !ok) return ok;
    }
    if (auto ok = send(fob_change_group_mode(true), "CHANGE VALUE GROUP MODE"); !ok) return ok;
    const auto group =
        decoded(examine(0, FobParameter::GroupMode), port(), "EXAMINE GROUP MODE", decode_fob_group_mode);
    if (!group) return std::unexpected(group.error());
    if (!group->on) return fail(ErrorCode::Io, fmt::format("{}: GROUP MODE is off after CHANGE VALUE to 1", port()));
  } else if (auto ok = configure_bird(0); !ok) {
    return ok;
  }
  layout_ = FobRecordLayout{fob_.format, false, group_mode()};
  framer_.set_layout(layout_);
  clear_frame();
  pending_size_ = 0;
  rx_begin_ = rx_end_ = 0;
  ++counts_.connects;
  return {};
}

Result<void> FobTracker::do_start() {
  if (auto ok = transport_->drain_input(); !ok) return std::unexpected(ok.error());
  framer_.clear_partial();
  clear_frame();
  pending_size_ = 0;
  rx_begin_ = rx_end_ = 0;
  if (!fob_.stream) return {};
  if (auto ok = send(fob_stream(), "STREAM"); !ok) return ok;
  streaming_ = true;
  return {};
}

Result<void> FobTracker::drain_until_quiet() {
  const auto limit = Clock::now() + fob_.reply_timeout + fob_.stop_quiet;
  while (Clock::now() < limit) {
    auto n = transport_->read(rx_, fob_.stop_quiet);
    if (!n) return std::unexpected(n.error());
    if (*n == 0) break;
  }
  rx_begin_ = rx_end_ = 0;
  return {};
}

Result<void> FobTracker::do_stop() {
  if (streaming_) {
    streaming_ = false;
    if (auto ok = send(fob_point(), "POINT (to stop STREAM)"); !ok) return ok;
    if (auto ok = drain_until_quiet(); !ok) return ok;
  }
  framer_.clear_partial();
  clear_frame();
  pending_size_ = 0;
  return {};
}

void FobTracker::do_close() {
  if (transport_ != nullptr) transport_->close();
  transport_.reset();
  streaming_ = false;
  framer_.clear_partial();
  clear_frame();
  pending_size_ = 0;
  rx_begin_ = rx_end_ = 0;
}

void FobTracker::clear_frame() noexcept {
  for (Slot& s : slots_) s.filled = false;
  last_address_ = 0;
  frame_lost_bytes_ = false;
}

void FobTracker::place(std::size_t address, std::span<const std::uint8_t> record) {
  Slot& slot = slots_[address - 1];
  slot.filled = true;
  slot.valid = false;
  const auto m = decode_fob_record(record, layout_, fob_.scale);
  if (m) {
    const auto pose = fob_pose(*m);
    if (pose) {
      slot.pose = *pose;
      slot.valid = true;
    }
  }
  if (!slot.valid) ++counts_.invalid_records;
}

bool FobTracker::take_record(std::span<const std::uint8_t> record, bool point) {
  // The framer checked the group address (1..N); a standalone bird is address 1.
  const std::size_t address = layout_.group_mode ? record.back() : 1;
  if (last_address_ != 0 && address <= last_address_) {
    // The next frame has begun (the birds report in address order): keep the record for it.
    if (!point) {
      std::ranges::copy(record, pending_.begin());
      pending_size_ = record.size();
    }
    return true;
  }
  place(address, record);
  last_address_ = address;
  return address == fob_.birds;
}

bool FobTracker::collect(bool point) {
  if (pending_size_ > 0) {
    const std::size_t size = pending_size_;
    pending_size_ = 0;
    if (take_record(std::span<const std::uint8_t>(pending_.data(), size), point)) return true;
  }
  while (rx_begin_ < rx_end_) {
    const std::size_t lost_before = framer_.counts().rejected() + framer_.counts().discarded_bytes;
    const bool whole = framer_.push(rx_[rx_begin_++]);
    if (framer_.counts().rejected() + framer_.counts().discarded_bytes != lost_before) frame_lost_bytes_ = true;
    if (whole && take_record(framer_.record(), point)) return true;
  }
  return false;
}

void FobTracker::emit(std::vector<Sample>& out) {
  bool incomplete = false;
  for (std::size_t a = 1; a <= fob_.birds; ++a) {
    const Slot& slot = slots_[a - 1];
    Sample s;
    s.sensor_id = static_cast<std::uint32_t>(a);
    if (slot.filled && slot.valid) {
      s.status = TrackingStatus::Ok;
      s.pose = slot.pose;
      s.error_mm = fob_.error_mm;
    } else if (slot.filled) {
      s.status = TrackingStatus::Invalid;
    } else {
      s.status = frame_lost_bytes_ ? TrackingStatus::Invalid : TrackingStatus::Missing;
      incomplete = true;
    }
    out.push_back(s);
  }
  if (incomplete) ++counts_.incomplete_frames;
  clear_frame();
}

Result<bool> FobTracker::do_read(std::vector<Sample>& out, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  const bool point = !fob_.stream;
  if (point) {
    // One POINT, one set of records: nothing older may be taken for its answer.
    framer_.clear_partial();
    clear_frame();
    pending_size_ = 0;
    rx_begin_ = rx_end_ = 0;
    if (auto ok = transport_->drain_input(); !ok) return std::unexpected(ok.error());
    if (auto ok = send(fob_point(), "POINT"); !ok) return std::unexpected(ok.error());
  }
  for (;;) {
    if (collect(point)) {
      emit(out);
      return true;
    }
    const auto left = std::chrono::ceil<milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) break;
    rx_begin_ = rx_end_ = 0;
    auto n = transport_->read(rx_, left);
    if (!n) return std::unexpected(n.error());
    rx_end_ = *n;
  }
  if (last_address_ != 0) {  // a frame cut short by the timeout: hand out what came
    emit(out);
    return true;
  }
  ++counts_.timeouts;
  return false;
}

}  // namespace hybridtrack::devices
