#include "hybridtrack/emulators/fob_emulator.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <thread>

#include "hybridtrack/devices/protocol/fob_record.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;

/// Longest wait in one turn of the serving loop (the `stop` flag is checked every turn).
constexpr milliseconds kTurn{10};
/// Write timeout set on the served transport (a host that does not read loses bytes).
constexpr milliseconds kWriteTimeout{10};
/// ERROR CODE after a refused AUTOCONFIG (this emulator's code).
constexpr std::uint8_t kAutoconfigError = 1;

/// The STATUS word's record-format code (bits 4-1).
unsigned status_format_code(FobRecordFormat format) {
  switch (format) {
    case FobRecordFormat::Position:
      return 1;
    case FobRecordFormat::Angles:
      return 2;
    case FobRecordFormat::Matrix:
      return 3;
    case FobRecordFormat::PositionAngles:
      return 4;
    case FobRecordFormat::PositionMatrix:
      return 5;
    case FobRecordFormat::Quaternion:
      return 7;
    case FobRecordFormat::PositionQuaternion:
      return 8;
  }
  return 0;
}

/// Unit vector (transmitter frame: x forward, y right, z down) of the half space a bird in
/// `hemisphere` reports positions in.
Eigen::Vector3d hemisphere_axis(FobHemisphere hemisphere) {
  switch (hemisphere) {
    case FobHemisphere::Forward:
      return Eigen::Vector3d::UnitX();
    case FobHemisphere::Aft:
      return -Eigen::Vector3d::UnitX();
    case FobHemisphere::Right:
      return Eigen::Vector3d::UnitY();
    case FobHemisphere::Left:
      return -Eigen::Vector3d::UnitY();
    case FobHemisphere::Lower:
      return Eigen::Vector3d::UnitZ();
    case FobHemisphere::Upper:
      return -Eigen::Vector3d::UnitZ();
  }
  return Eigen::Vector3d::UnitX();
}

/// Whether `bytes` (not a whole command by `decode_fob_command`) are the start of one: some
/// data bytes appended make a command longer than them. Two fillers cover every command
/// with data (zeros: HEMISPHERE forward, BUTTON MODE 0, EXAMINE any, CHANGE VALUE of a
/// known parameter; 0x03 then zeros: CHANGE VALUE POSITION SCALING after a lone `P`).
bool starts_a_command(std::span<const std::uint8_t> bytes) {
  if (bytes.empty() || bytes.size() >= FobCommand::kCapacity) return false;
  for (const std::uint8_t filler : {std::uint8_t{0x00}, std::uint8_t{0x03}}) {
    std::array<std::uint8_t, FobCommand::kCapacity> padded{};
    std::ranges::copy(bytes, padded.begin());
    padded[bytes.size()] = filler;
    const auto decoded = decode_fob_command(padded);
    if (decoded && decoded->size > bytes.size()) return true;
  }
  return false;
}

void put_word(std::array<std::uint8_t, 126>& reply, std::size_t& n, std::uint16_t word) {
  reply[n++] = static_cast<std::uint8_t>(word & 0xFFu);
  reply[n++] = static_cast<std::uint8_t>(word >> 8);
}

bool printable_model(const std::string& model) {
  if (model.empty() || model.size() > 10) return false;
  return std::ranges::all_of(model, [](char c) { return c >= 0x20 && c <= 0x7E; });
}

}  // namespace

FobEmulator::FobEmulator(EmulatorSource& source, FobEmulatorOptions options)
    : source_(source), options_(std::move(options)) {
  out_.reserve(kFobMaxRecordBytes * fob_max_address(FobAddressMode::SuperExpanded));
  sent_.reserve(fob_max_address(FobAddressMode::SuperExpanded));
  command_bytes_.reserve(64);
}

double FobEmulator::elapsed_s() const {
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

void FobEmulator::power_up() {
  const std::size_t n = source_.sensor_count();
  birds_.assign(n, Bird{});
  flock_size_ = n == 1 ? 1 : 0;
  initialized_ = false;
  group_mode_ = false;
  sleeping_ = false;
  streaming_ = false;
  stream_bird_ = 0;
  target_ = 0;
  error_code_ = 0;
  crystal_speed_mhz_ = options_.crystal_speed_mhz;
  filter_ = 0;
  rate_count_ = 0;
  report_every_ = 1;
  command_bytes_.clear();
}

Result<void> FobEmulator::serve(Transport& transport, const std::atomic<bool>& stop) {
  const std::size_t n_birds = source_.sensor_count();
  const unsigned max_address = fob_max_address(options_.address_mode);
  if (n_birds == 0 || n_birds > max_address) {
    return fail(
        ErrorCode::InvalidArgument,
        fmt::format("FOB emulator: {} birds: a flock has 1 to {} in this addressing mode", n_birds, max_address));
  }
  const double period = source_.period_s();
  if (!(period > 0.0) || !std::isfinite(period)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("FOB emulator: source period {} s is not > 0", period));
  }
  if (!printable_model(options_.model)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB emulator: MODEL ID '{}' is not 1 to 10 printable characters", options_.model));
  }
  transport.set_write_timeout(kWriteTimeout);
  auto* serial = dynamic_cast<SerialTransport*>(&transport);
  start_ = Clock::now();
  last_t_s_ = 0.0;
  in_reset_ = false;
  power_up();

  std::array<std::uint8_t, 256> input{};
  while (!stop.load()) {
    milliseconds wait = kTurn;
    if (streaming_) {
      const double due_s = static_cast<double>(next_tick_) * period * report_every_ - elapsed_s();
      wait = std::clamp(milliseconds(static_cast<long>(std::ceil(due_s * 1000.0))), milliseconds{0}, kTurn);
    }
    auto got = transport.read(input, wait);
    if (!got) {
      // EIO on a pty master: nobody holds the host side open (a host unplugged). Wait for it.
      if (!transport.is_open() || serial == nullptr || !serial->is_pty()) return std::unexpected(got.error());
      std::this_thread::sleep_for(kTurn);
      continue;
    }
    bool silent = false;
    {
      const std::lock_guard lock(mutex_);
      silent = Clock::now() < silent_until_;
      if (!silent && unplug_pending_) {
        unplug_pending_ = false;
        in_reset_ = false;
        power_up();
      }
    }
    std::vector<LineEvent> events;
    if (serial != nullptr) events = serial->take_line_events();
    if (silent) {                      // a stalled or unplugged flock hears nothing, not even RTS
      if (streaming_) start_stream();  // the periods of the silence are skipped (and no busy wait)
      continue;
    }
    for (const LineEvent& e : events) {
      if (e.kind != LineEvent::Kind::Rts) continue;
      if (e.value != 0 && !in_reset_) {
        in_reset_ = true;
        streaming_ = false;
        const std::lock_guard lock(mutex_);
        ++counts_.common.resets;
      } else if (e.value == 0 && in_reset_) {
        in_reset_ = false;
        power_up();
      }
    }
    if (in_reset_) continue;
    handle_input(transport, std::span<const std::uint8_t>(input.data(), *got));
    stream_tick(transport);
  }
  return {};
}

void FobEmulator::handle_input(Transport& transport, std::span<const std::uint8_t> bytes) {
  command_bytes_.insert(command_bytes_.end(), bytes.begin(), bytes.end());
  std::size_t used = 0;
  while (used < command_bytes_.size()) {
    const std::span<const std::uint8_t> rest(command_bytes_.data() + used, command_bytes_.size() - used);
    const auto command = decode_fob_command(rest);
    if (command) {
      used += command->size;
      execute(transport, *command);
      continue;
    }
    if (starts_a_command(rest)) break;  // wait for its data bytes
    ++used;                             // not a command: skip the byte
    count_command(false);
  }
  command_bytes_.erase(command_bytes_.begin(), command_bytes_.begin() + static_cast<std::ptrdiff_t>(used));
}

void FobEmulator::count_command(bool good) {
  const std::lock_guard lock(mutex_);
  if (good) {
    ++counts_.common.commands;
  } else {
    ++counts_.common.bad_commands;
  }
}

bool FobEmulator::flock_running() const {
  return flock_size_ > 0 && !sleeping_;
}

void FobEmulator::start_stream() {
  const double period = source_.period_s() * report_every_;
  streaming_ = true;
  next_tick_ = static_cast<long>(std::floor(elapsed_s() / period)) + 1;
}

void FobEmulator::stream_tick(Transport& transport) {
  if (!streaming_) return;
  const double period = source_.period_s() * report_every_;
  const double now = elapsed_s();
  if (now < static_cast<double>(next_tick_) * period) return;
  const long tick = static_cast<long>(std::floor(now / period));  // the latest period: missed ones are skipped
  next_tick_ = tick + 1;
  send_set(transport, static_cast<double>(tick) * period, true);
}

void FobEmulator::execute(Transport& transport, const FobDecodedCommand& command) {
  const bool was_streaming = streaming_;
  if (command.kind != FobCommandKind::Stream) streaming_ = false;  // any other command stops STREAM
  if (command.kind == FobCommandKind::Rs232ToFbb) {
    target_ = command.address;
    count_command(true);
    return;
  }
  const std::size_t bird = target_ == 0 ? 0 : target_ - 1;
  target_ = 0;
  if (bird >= birds_.size()) {  // nobody at that FBB address answers
    count_command(false);
    return;
  }
  bool good = true;
  switch (command.kind) {
    case FobCommandKind::Point:
      count_command(true);  // before the records, as every reply
      if (group_mode_ || bird < flock_size_) {
        stream_bird_ = bird;
        send_set(transport, std::max(last_t_s_, elapsed_s()), false);
      }
      return;
    case FobCommandKind::Stream:
      stream_bird_ = bird;
      if (!streaming_) start_stream();
      break;
    case FobCommandKind::SelectFormat:
      birds_[bird].format = command.format;
      break;
    case FobCommandKind::ReportRate:
      report_every_ = command.rate == FobReportRate::Every1   ? 1
                      : command.rate == FobReportRate::Every2 ? 2
                      : command.rate == FobReportRate::Every8 ? 8
                                                              : 32;
      break;
    case FobCommandKind::Run:
      sleeping_ = false;
      break;
    case FobCommandKind::Sleep:
      sleeping_ = true;
      break;
    case FobCommandKind::Hemisphere:
      birds_[bird].hemisphere = command.hemisphere;
      break;
    case FobCommandKind::ButtonMode:
      birds_[bird].button_mode = command.button_mode;
      break;
    case FobCommandKind::ButtonRead: {
      count_command(true);
      const std::array<std::uint8_t, 1> none{0x00};
      send(transport, none, false);
      return;
    }
    case FobCommandKind::ExamineValue:
      examine(transport, command.parameter, bird, was_streaming);
      return;  // counted there
    case FobCommandKind::ChangeValue:
      good = change(command.parameter, command.value, bird);
      break;
    case FobCommandKind::FbbReset:
      for (std::size_t k = 1; k < birds_.size(); ++k) birds_[k] = Bird{};
      initialized_ = false;
      flock_size_ = birds_.size() == 1 ? 1 : 0;
      {
        const std::lock_guard lock(mutex_);
        ++counts_.common.resets;
      }
      break;
    case FobCommandKind::Rs232ToFbb:
      break;
  }
  count_command(good);
}

std::uint16_t FobEmulator::status_word(std::size_t bird, bool was_streaming) const {
  unsigned w = status_format_code(birds_[bird].format) << 1;
  if (bird == 0) w |= 1u << 15;
  if (initialized_) w |= 1u << 14;
  if (error_code_ != 0) w |= 1u << 13;
  if (bird < flock_size_ && !sleeping_) w |= 1u << 12;
  if (options_.address_mode != FobAddressMode::Normal) w |= 1u << 10;
  if (sleeping_) w |= 1u << 5;
  if (was_streaming && (group_mode_ || bird == stream_bird_)) w |= 1u;
  return static_cast<std::uint16_t>(w);
}

void FobEmulator::examine(Transport& transport, std::uint8_t parameter, std::size_t bird, bool was_streaming) {
  const auto known = fob_parameter_from_byte(parameter);
  if (!known || *known == FobParameter::AutoConfig) {
    count_command(false);
    return;
  }
  std::array<std::uint8_t, 126> reply{};
  std::size_t n = 0;
  const Bird& b = birds_[bird];
  switch (*known) {
    case FobParameter::Status:
      put_word(reply, n, status_word(bird, was_streaming));
      break;
    case FobParameter::Revision:
      reply[n++] = options_.revision.major;
      reply[n++] = options_.revision.minor;
      break;
    case FobParameter::CrystalSpeed:
      put_word(reply, n, crystal_speed_mhz_);
      break;
    case FobParameter::PositionScaling:
      put_word(reply, n, b.scale == FobPositionScale::Inches72 ? 1 : 0);
      break;
    case FobParameter::Filter:
      put_word(reply, n, filter_);
      break;
    case FobParameter::RateCount:
      put_word(reply, n, rate_count_);
      break;
    case FobParameter::ErrorCode:
      reply[n++] = error_code_;
      break;
    case FobParameter::ModelId:
      for (std::size_t i = 0; i < 10; ++i) {
        reply[n++] = i < options_.model.size() ? static_cast<std::uint8_t>(options_.model[i]) : std::uint8_t{' '};
      }
      break;
    case FobParameter::ExpandedError:
      reply[n++] = error_code_;
      reply[n++] = 0;
      break;
    case FobParameter::FbbAddressMode:
      reply[n++] = static_cast<std::uint8_t>(options_.address_mode);
      break;
    case FobParameter::Hemisphere: {
      const auto h = fob_hemisphere_bytes(b.hemisphere);
      reply[n++] = h[0];
      reply[n++] = h[1];
      break;
    }
    case FobParameter::SerialNumber:
      put_word(reply, n, static_cast<std::uint16_t>(options_.serial_number + bird));
      break;
    case FobParameter::GroupMode:
      reply[n++] = group_mode_ ? 1 : 0;
      break;
    case FobParameter::FbbSystemStatus:
      for (std::size_t k = 0; k < fob_max_address(options_.address_mode); ++k) {
        std::uint8_t bits = 0;
        if (k < birds_.size()) {
          bits = 0x80 | 0x20;                               // accessible, with a receiver
          if (k < flock_size_ && !sleeping_) bits |= 0x40;  // running
          if (k == 0) bits |= 0x01;                         // the master drives the transmitter
        }
        reply[n++] = bits;
      }
      break;
    case FobParameter::AutoConfig:
      break;
  }
  count_command(true);  // before the reply: a host that has the reply sees the count
  send(transport, std::span<const std::uint8_t>(reply.data(), n), false);
}

bool FobEmulator::change(std::uint8_t parameter, std::uint16_t value, std::size_t bird) {
  const auto known = fob_parameter_from_byte(parameter);
  if (!known) return false;
  switch (*known) {
    case FobParameter::PositionScaling:
      if (value > 1) return false;
      birds_[bird].scale = value == 1 ? FobPositionScale::Inches72 : FobPositionScale::Inches36;
      return true;
    case FobParameter::Hemisphere: {
      const auto h =
          fob_hemisphere_from_bytes(static_cast<std::uint8_t>(value & 0xFFu), static_cast<std::uint8_t>(value >> 8));
      if (!h) return false;
      birds_[bird].hemisphere = *h;
      return true;
    }
    case FobParameter::GroupMode:
      if (value > 1) return false;
      group_mode_ = value == 1;
      return true;
    case FobParameter::AutoConfig:
      if (value < 1 || value > birds_.size()) {
        error_code_ = kAutoconfigError;
        initialized_ = false;
        flock_size_ = birds_.size() == 1 ? 1 : 0;
        return false;
      }
      error_code_ = 0;
      initialized_ = true;
      flock_size_ = value;
      return true;
    case FobParameter::CrystalSpeed:
      crystal_speed_mhz_ = value;
      return true;
    case FobParameter::Filter:
      filter_ = value;
      return true;
    case FobParameter::RateCount:
      rate_count_ = value;
      return true;
    default:
      return false;
  }
}

void FobEmulator::send_set(Transport& transport, double t_s, bool streaming) {
  if (!flock_running()) return;
  t_s = std::max(t_s, last_t_s_);
  last_t_s_ = t_s;
  source_.measure(t_s, measurement_);
  out_.clear();
  sent_.clear();
  const std::size_t first = group_mode_ ? 0 : stream_bird_;
  const std::size_t last = group_mode_ ? flock_size_ : stream_bird_ + 1;
  std::size_t skipped = 0;
  for (std::size_t k = first; k < last && k < flock_size_ && k < birds_.size(); ++k) {
    const Bird& bird = birds_[k];
    if (k >= measurement_.size()) {
      ++skipped;
      continue;
    }
    const Sample& s = measurement_[k];
    const bool finite = s.pose.translation().allFinite() && s.pose.rotation().coeffs().allFinite();
    if (s.status == TrackingStatus::Missing || s.status == TrackingStatus::Invalid || !finite) {
      ++skipped;
      continue;
    }
    FobMeasurement m = fob_measurement_from_pose(s.pose, bird.format);
    if (m.p_sensor_in_device_mm.dot(hemisphere_axis(bird.hemisphere)) < 0.0) {
      m.p_sensor_in_device_mm = -m.p_sensor_in_device_mm;
    }
    const FobRecordLayout layout{bird.format, bird.button_mode, group_mode_};
    if (bird.button_mode) m.button = 0x00;
    if (group_mode_) m.fbb_address = static_cast<std::uint8_t>(k + 1);
    const auto record = encode_fob_record(m, layout, bird.scale);
    if (!record) {  // beyond the full scale
      ++skipped;
      continue;
    }
    const auto bytes = record->bytes();
    out_.insert(out_.end(), bytes.begin(), bytes.end());
    sent_.push_back(static_cast<std::uint8_t>(k + 1));
  }
  {
    const std::lock_guard lock(mutex_);
    counts_.skipped_records += skipped;
    if (!sent_.empty()) ++counts_.common.frames;
  }
  if (sent_.empty()) return;
  send(transport, out_, true);
  if (options_.on_frame) options_.on_frame(FobEmulatorFrame{t_s, measurement_, sent_, streaming});
}

void FobEmulator::send(Transport& transport, std::span<const std::uint8_t> bytes, bool record) {
  std::size_t keep = 0;  // bytes sent before the dropped run
  std::size_t drop = 0;
  noise_.clear();
  {
    const std::lock_guard lock(mutex_);
    if (record && garbage_pending_ > 0) {
      append_line_noise(noise_, garbage_pending_, noise_state_);
      counts_.common.garbage_bytes += garbage_pending_;
      garbage_pending_ = 0;
    }
    if (record && drop_pending_ > 0) {
      if (drop_armed_) {
        keep = 1;  // the phasing byte goes out, the loss is inside the record
        drop_armed_ = false;
      }
      drop = std::min(drop_pending_, bytes.size() - keep);
      drop_pending_ -= drop;
      counts_.common.bytes_dropped += drop;
    }
  }
  std::size_t sent = 0;
  std::size_t lost = 0;
  const auto write = [&](std::span<const std::uint8_t> part) {
    if (part.empty()) return;
    if (transport.write(part)) {
      sent += part.size();
    } else {
      lost += part.size();
    }
  };
  write({reinterpret_cast<const std::uint8_t*>(noise_.data()), noise_.size()});
  write(bytes.first(keep));
  write(bytes.subspan(keep + drop));
  const std::lock_guard lock(mutex_);
  counts_.common.bytes_sent += sent;
  counts_.lost_bytes += lost;
}

Result<void> FobEmulator::inject(const EmulatorFault& fault) {
  const std::lock_guard lock(mutex_);
  switch (fault.kind) {
    case EmulatorFaultKind::DropBytes:
      if (fault.count == 0) return fail(ErrorCode::InvalidArgument, "FOB emulator: drop-bytes of 0 bytes");
      drop_pending_ += fault.count;
      drop_armed_ = true;
      return {};
    case EmulatorFaultKind::Garbage:
      if (fault.count == 0) return fail(ErrorCode::InvalidArgument, "FOB emulator: garbage of 0 bytes");
      garbage_pending_ += fault.count;
      return {};
    case EmulatorFaultKind::BadCrc:
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("FOB emulator: fault '{}' refused: the Flock of Birds protocol has no CRC",
                              to_string(fault.kind)));
    case EmulatorFaultKind::Stall:
    case EmulatorFaultKind::Unplug: {
      if (fault.duration.count() <= 0) {
        return fail(ErrorCode::InvalidArgument, fmt::format("FOB emulator: fault '{}' of {} ms: needs a duration > 0",
                                                            to_string(fault.kind), fault.duration.count()));
      }
      silent_until_ = std::max(silent_until_, Clock::now() + fault.duration);
      if (fault.kind == EmulatorFaultKind::Unplug) {
        unplug_pending_ = true;
        ++counts_.common.resets;
      }
      return {};
    }
  }
  return fail(ErrorCode::InvalidArgument, "FOB emulator: unknown fault kind");
}

EmulatorCounts FobEmulator::counts() const {
  const std::lock_guard lock(mutex_);
  return counts_.common;
}

FobEmulatorCounts FobEmulator::fob_counts() const {
  const std::lock_guard lock(mutex_);
  return counts_;
}

}  // namespace hybridtrack::devices
