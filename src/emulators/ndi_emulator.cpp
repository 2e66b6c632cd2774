// An NDI Combined API device answering over a Transport: the command set, the handle model of
// Polaris and Aurora, tracking replies from an EmulatorSource, line events and faults.
// See ndi_emulator.hpp.
#include "hybridtrack/emulators/ndi_emulator.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include "hybridtrack/devices/protocol/ndi_fields.hpp"

namespace hybridtrack::devices {
namespace {

using std::chrono::milliseconds;

constexpr std::size_t kMaxLine = 4096;    ///< longest command line before ERROR02
constexpr milliseconds kReadSlice{10};    ///< serve's read timeout: how often `stop` is checked
constexpr double kTxErrorLimit = 9.9999;  ///< largest |error| the TX field holds
constexpr std::uint32_t kPortReady =
    ndi_port_status::kToolInPort | ndi_port_status::kInitialized | ndi_port_status::kEnabled;  // 0x31

// ERRORxx codes the emulator uses (ndi_error_description's table).
constexpr std::uint8_t kInvalidCommand = 0x01;
constexpr std::uint8_t kCommandTooLong = 0x02;
constexpr std::uint8_t kBadCrc = 0x04;
constexpr std::uint8_t kBadCommParameters = 0x06;
constexpr std::uint8_t kWrongParameterCount = 0x07;
constexpr std::uint8_t kInvalidHandle = 0x08;
constexpr std::uint8_t kInvalidPriority = 0x09;
constexpr std::uint8_t kInvalidMode = 0x0C;
constexpr std::uint8_t kNoTool = 0x0D;
constexpr std::uint8_t kNotInitialised = 0x0E;
constexpr std::uint8_t kSystemNotInitialised = 0x10;
constexpr std::uint8_t kInternalError = 0x1A;
constexpr std::uint8_t kOutOfRange = 0x23;

std::string hex(std::uint32_t value, std::size_t digits) {
  std::string out;
  detail::append_hex(out, value, digits);
  return out;
}

bool is_hex(std::string_view text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) { return detail::hex_digit(c) >= 0; });
}

/// True when a `NAME:...` line's last 4 characters are no CRC of what precedes them.
bool crc_style_and_wrong(std::string_view line) {
  const std::size_t colon = line.find(':');
  const std::size_t space = line.find(' ');
  if (colon == std::string_view::npos || (space != std::string_view::npos && space < colon)) return false;
  if (line.size() - colon - 1 < 4) return true;
  const std::string_view crc_text = line.substr(line.size() - 4);
  if (!is_hex(crc_text)) return true;
  const std::optional<std::uint32_t> crc = detail::parse_hex(crc_text);
  return !crc || *crc != ndi_crc16(line.substr(0, line.size() - 4));
}

}  // namespace

std::string_view to_string(NdiDeviceKind kind) noexcept {
  switch (kind) {
    case NdiDeviceKind::Polaris:
      return "polaris";
    case NdiDeviceKind::Aurora:
      return "aurora";
  }
  return "unknown";
}

NdiEmulator::NdiEmulator(EmulatorSource& source, NdiEmulatorOptions options)
    : source_(source), options_(std::move(options)), period_s_(source.period_s()), t0_(SteadyClock::now()) {
  if (options_.version.empty()) {
    options_.version = options_.kind == NdiDeviceKind::Polaris
                           ? "Polaris emulator\nNDI S/N: P9-00001\nhybridtrack NDI Combined API emulator 1.0"
                           : "Aurora emulator\nNDI S/N: A9-00001\nhybridtrack NDI Combined API emulator 1.0";
  }
  if (!(period_s_ > 0.0) || !std::isfinite(period_s_)) period_s_ = 1.0 / 60.0;
  std::lock_guard lock(state_mutex_);
  power_up();
}

double NdiEmulator::now_s() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(SteadyClock::now() - t0_).count();
}

void NdiEmulator::power_up() {
  mode_ = Mode::NotInitialised;
  ports_.clear();
  device_baud_ = kNdiResetBaud;
  pending_baud_.reset();
  if (options_.kind == NdiDeviceKind::Aurora) {
    const std::size_t n = std::min<std::size_t>(source_.sensor_count(), 0xFE);
    for (std::size_t k = 0; k < n; ++k) {
      Port port;
      port.handle = static_cast<std::uint8_t>(k + 1);
      port.occupied = true;
      port.sensor = k;
      ports_.push_back(std::move(port));
    }
  }
}

std::string NdiEmulator::error_reply(std::uint8_t code) {
  return format_ndi_reply(fmt::format("ERROR{:02X}", code));
}

std::string NdiEmulator::okay_reply() {
  return format_ndi_reply("OKAY");
}

NdiEmulator::Port* NdiEmulator::find_port(std::string_view hex_handle) {
  const std::optional<std::uint32_t> handle = hex_handle.size() == 2 ? detail::parse_hex(hex_handle) : std::nullopt;
  if (!handle) return nullptr;
  const auto it = std::find_if(ports_.begin(), ports_.end(), [&](const Port& p) { return p.handle == *handle; });
  return it == ports_.end() ? nullptr : &*it;
}

// ---- commands

std::string NdiEmulator::process(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.empty()) return {};
  std::string reply;
  if (crc_style_and_wrong(line)) {
    reply = error_reply(kBadCrc);
  } else if (const Result<NdiCommand> parsed = parse_ndi_command(line); !parsed) {
    reply = error_reply(kInvalidCommand);
  } else {
    const NdiCommand& c = *parsed;
    const std::string_view name = c.name;
    const bool setup_command = name == "PHSR" || name == "PHRQ" || name == "PVWR" || name == "PINIT" ||
                               name == "PENA" || name == "PHF" || name == "TSTART";
    if (setup_command && mode_ == Mode::NotInitialised) {
      reply = error_reply(kSystemNotInitialised);
    } else if (name == "INIT") {
      if (mode_ == Mode::Tracking) {
        reply = error_reply(kInvalidMode);
      } else {
        mode_ = Mode::Setup;
        reply = okay_reply();
      }
    } else if (name == "RESET") {
      power_up();
      {
        std::lock_guard lock(fault_mutex_);
        ++counts_.resets;
      }
      reply = format_ndi_reply("RESET");
    } else if (name == "COMM") {
      reply = comm_reply(c);
    } else if (name == "VER") {
      reply = format_ndi_reply(options_.version);
    } else if (name == "BEEP") {
      reply = format_ndi_reply("1");
    } else if (name == "PHSR") {
      reply = phsr_reply(c);
    } else if (name == "PHRQ") {
      reply = phrq_reply(c);
    } else if (name == "PVWR") {
      reply = pvwr_reply(c);
    } else if (name == "PINIT") {
      reply = pinit_reply(c);
    } else if (name == "PENA") {
      reply = pena_reply(c);
    } else if (name == "PHF") {
      reply = phf_reply(c);
    } else if (name == "TSTART") {
      if (mode_ == Mode::Tracking) {
        reply = error_reply(kInvalidMode);
      } else {
        mode_ = Mode::Tracking;
        reply = okay_reply();
      }
    } else if (name == "TSTOP") {
      if (mode_ != Mode::Tracking) {
        reply = error_reply(kInvalidMode);
      } else {
        mode_ = Mode::Setup;
        reply = okay_reply();
      }
    } else if (name == "BX" || name == "TX") {
      reply = tracking_reply(c, name == "BX");
    } else {
      reply = error_reply(kInvalidCommand);
    }
  }
  std::lock_guard lock(fault_mutex_);
  if (reply.starts_with("ERROR")) {
    ++counts_.bad_commands;
  } else {
    ++counts_.commands;
  }
  return reply;
}

std::string NdiEmulator::comm_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  if (command.parameters.size() != 5) return error_reply(kWrongParameterCount);
  const Result<NdiCommSettings> settings = parse_comm_parameters(command.parameters);
  if (!settings) return error_reply(kBadCommParameters);
  pending_baud_ = static_cast<int>(settings->baud);
  return okay_reply();
}

std::string NdiEmulator::phsr_reply(const NdiCommand& command) {
  std::uint32_t option = 0;
  if (!command.parameters.empty()) {
    const std::optional<std::uint32_t> parsed =
        command.parameters.size() == 2 ? detail::parse_hex(command.parameters) : std::nullopt;
    if (!parsed) return error_reply(kWrongParameterCount);
    option = *parsed;
  }
  if (option > 4) return error_reply(kOutOfRange);
  std::string entries;
  std::uint32_t count = 0;
  for (const Port& p : ports_) {
    bool listed = false;
    switch (option) {
      case 0:
        listed = true;
        break;
      case 1:  // to be freed: the emulator never leaves stale handles behind
        break;
      case 2:
        listed = p.occupied && !p.initialised;
        break;
      case 3:
        listed = p.initialised && !p.enabled;
        break;
      default:
        listed = p.enabled;
        break;
    }
    if (!listed) continue;
    const std::uint32_t status = (p.occupied ? ndi_port_status::kToolInPort : 0U) |
                                 (p.initialised ? ndi_port_status::kInitialized : 0U) |
                                 (p.enabled ? ndi_port_status::kEnabled : 0U);
    entries += hex(p.handle, 2);
    entries += hex(status, 3);
    ++count;
  }
  return format_ndi_reply(hex(count, 2) + entries);
}

std::string NdiEmulator::phrq_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  if (command.parameters.size() != 14) return error_reply(kWrongParameterCount);
  std::uint32_t handle = 1;
  while (handle <= 0xFF &&
         std::any_of(ports_.begin(), ports_.end(), [&](const Port& p) { return p.handle == handle; })) {
    ++handle;
  }
  if (handle > 0xFF) return error_reply(kOutOfRange);
  Port port;
  port.handle = static_cast<std::uint8_t>(handle);
  const auto at = std::lower_bound(ports_.begin(), ports_.end(), port.handle,
                                   [](const Port& p, std::uint8_t h) { return p.handle < h; });
  ports_.insert(at, std::move(port));
  return format_ndi_reply(hex(handle, 2));
}

std::string NdiEmulator::pvwr_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  const Result<NdiPvwrChunk> chunk = parse_pvwr_parameters(command.parameters);
  if (!chunk) return error_reply(kWrongParameterCount);
  Port* port = find_port(std::string_view(command.parameters).substr(0, 2));
  if (port == nullptr) return error_reply(kInvalidHandle);
  if (chunk->address == 0) port->rom.clear();
  if (chunk->address != port->rom.size()) return error_reply(kOutOfRange);
  port->rom.insert(port->rom.end(), chunk->bytes.begin(), chunk->bytes.end());
  if (!port->occupied) {
    port->occupied = true;
    if (!port->sensor) {
      for (std::size_t k = 0; k < source_.sensor_count(); ++k) {
        const bool bound =
            std::any_of(ports_.begin(), ports_.end(), [&](const Port& p) { return p.sensor && *p.sensor == k; });
        if (!bound) {
          port->sensor = k;
          break;
        }
      }
    }
  }
  return okay_reply();
}

std::string NdiEmulator::pinit_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  if (command.parameters.size() != 2) return error_reply(kWrongParameterCount);
  Port* port = find_port(command.parameters);
  if (port == nullptr) return error_reply(kInvalidHandle);
  if (!port->occupied) return error_reply(kNoTool);
  port->initialised = true;
  return okay_reply();
}

std::string NdiEmulator::pena_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  if (command.parameters.size() != 3) return error_reply(kWrongParameterCount);
  Port* port = find_port(std::string_view(command.parameters).substr(0, 2));
  if (port == nullptr) return error_reply(kInvalidHandle);
  const char priority = command.parameters[2];
  if (priority != 'S' && priority != 'D' && priority != 'B') return error_reply(kInvalidPriority);
  if (!port->initialised) return error_reply(kNotInitialised);
  port->enabled = true;
  return okay_reply();
}

std::string NdiEmulator::phf_reply(const NdiCommand& command) {
  if (mode_ == Mode::Tracking) return error_reply(kInvalidMode);
  if (command.parameters.size() != 2) return error_reply(kWrongParameterCount);
  const Port* port = find_port(command.parameters);
  if (port == nullptr) return error_reply(kInvalidHandle);
  ports_.erase(ports_.begin() + (port - ports_.data()));
  return okay_reply();
}

void NdiEmulator::measure_frame(std::uint32_t frame) {
  if (measured_frame_ && *measured_frame_ == frame) return;
  source_.measure(static_cast<double>(frame) * period_s_, samples_);
  samples_.resize(source_.sensor_count());
  measured_frame_ = frame;
}

std::string NdiEmulator::tracking_reply(const NdiCommand& command, bool binary) {
  if (mode_ != Mode::Tracking) return error_reply(kInvalidMode);
  const Result<std::uint16_t> option = ndi_reply_option_of(command);
  if (!option) return error_reply(kWrongParameterCount);
  const bool transforms = (*option & ndi_reply_option::kTransforms) != 0;
  const bool all_transforms = (*option & ndi_reply_option::kAllTransforms) != 0;
  const double t = std::max(0.0, now_s());
  const auto frame = static_cast<std::uint32_t>(std::floor(t / period_s_));
  measure_frame(frame);

  reply_.handles.clear();
  reply_.passive_strays.clear();
  reply_.system_status = 0;
  for (const Port& port : ports_) {
    if (!port.initialised) continue;
    NdiHandleReport h;
    h.handle = port.handle;
    if (!port.enabled) {
      h.status = NdiHandleStatus::Disabled;
    } else {
      const Sample* sample = port.sensor && *port.sensor < samples_.size() ? &samples_[*port.sensor] : nullptr;
      std::uint32_t port_status = kPortReady;
      bool pose = false;
      if (sample != nullptr && sample->status == TrackingStatus::Ok) {
        pose = true;
      } else if (sample != nullptr && sample->status == TrackingStatus::OutOfVolume) {
        port_status |= ndi_port_status::kOutOfVolume;
        pose = all_transforms;
      }
      h.status = pose ? NdiHandleStatus::Valid : NdiHandleStatus::Missing;
      if (pose) {
        const Eigen::Quaterniond& q = sample->pose.rotation();
        const Eigen::Vector3d& p = sample->pose.translation();
        h.q = {q.w(), q.x(), q.y(), q.z()};
        h.t_mm = {p.x(), p.y(), p.z()};
        h.error = std::isfinite(sample->device_quality) ? sample->device_quality : 0.0;
        if (!binary) h.error = std::clamp(h.error, -kTxErrorLimit, kTxErrorLimit);
      }
      h.port_status = port_status;
      h.frame_number = frame;
    }
    if (!transforms && !binary) h.status = NdiHandleStatus::NotReported;
    if ((*option & ndi_reply_option::kToolInfo) != 0) {
      NdiToolInfo info;
      if (h.status == NdiHandleStatus::Valid) std::fill_n(info.markers.begin(), 3, std::uint8_t{3});  // 3 used
      h.tool_info = info;
    }
    if ((*option & ndi_reply_option::kActiveStray) != 0) h.active_stray = NdiActiveStray{};  // none defined
    reply_.handles.push_back(std::move(h));
  }

  log_ = samples_;
  for (std::size_t k = 0; k < log_.size(); ++k) {
    const auto bound = std::find_if(ports_.begin(), ports_.end(), [&](const Port& p) { return p.sensor == k; });
    log_[k].sensor_id = bound == ports_.end() ? 0U : bound->handle;
  }
  if (options_.on_frame) options_.on_frame(log_, frame);
  {
    std::lock_guard lock(fault_mutex_);
    ++counts_.frames;
  }
  if (binary) {
    const Result<std::vector<std::uint8_t>> bytes = encode_bx_reply(reply_, *option);
    if (!bytes) return error_reply(kInternalError);
    return std::string(bytes->begin(), bytes->end());
  }
  Result<std::string> text = encode_tx_reply(reply_, *option);
  if (!text) return error_reply(kInternalError);
  return std::move(*text);
}

// ---- public

std::string NdiEmulator::respond(std::string_view line) {
  std::lock_guard lock(state_mutex_);
  std::string reply = process(line);
  if (const std::optional<int> baud = std::exchange(pending_baud_, std::nullopt)) device_baud_ = *baud;
  return reply;
}

std::string NdiEmulator::respond_to_break() {
  std::lock_guard lock(state_mutex_);
  power_up();
  {
    std::lock_guard faults(fault_mutex_);
    ++counts_.resets;
  }
  return format_ndi_reply("RESET");
}

Result<void> NdiEmulator::send(Transport& transport, std::string reply) {
  if (reply.empty()) return {};
  {
    std::lock_guard lock(fault_mutex_);
    if (bad_crc_left_ > 0) {
      --bad_crc_left_;
      ++counts_.corrupted_replies;
      if (static_cast<std::uint8_t>(reply[0]) == ndi_binary_start::kBx && reply.size() >= 8) {
        reply.back() = static_cast<char>(reply.back() ^ 0x5A);  // the body CRC's high byte
      } else if (reply.size() >= 2) {
        char& digit = reply[reply.size() - 2];  // the last CRC digit
        digit = digit == '0' ? '1' : '0';
      }
    }
    const std::size_t drop = std::min(drop_left_, reply.size());
    drop_left_ -= drop;
    counts_.bytes_dropped += drop;
    reply.erase(0, drop);
    if (garbage_left_ > 0) {  // line noise, then the reply
      std::string noisy;
      noisy.reserve(garbage_left_ + reply.size());
      append_line_noise(noisy, garbage_left_, noise_state_);
      noisy += reply;
      reply = std::move(noisy);
      counts_.garbage_bytes += garbage_left_;
      garbage_left_ = 0;
    }
    counts_.bytes_sent += reply.size();
  }
  return transport.write({reinterpret_cast<const std::uint8_t*>(reply.data()), reply.size()});
}

Result<void> NdiEmulator::serve(Transport& transport, const std::atomic<bool>& stop) {
  auto* serial = dynamic_cast<SerialTransport*>(&transport);
  std::array<std::uint8_t, 4096> buffer{};
  std::string line;
  bool overflow = false;
  while (!stop.load(std::memory_order_relaxed)) {
    const Result<std::size_t> n = transport.read(buffer, kReadSlice);
    if (!n) return std::unexpected(n.error());
    // Taken after the read: an event made before the bytes were written is seen with them.
    const std::vector<LineEvent> events = serial != nullptr ? serial->take_line_events() : std::vector<LineEvent>{};
    std::lock_guard state(state_mutex_);
    bool silent = false;
    bool power_up_now = false;
    {
      std::lock_guard faults(fault_mutex_);
      silent = SteadyClock::now() < silent_until_;
      if (!silent && power_up_after_silence_) {
        power_up_after_silence_ = false;
        power_up_now = true;
        ++counts_.resets;
      }
      events_.insert(events_.end(), events.begin(), events.end());
    }
    if (!options_.line_events) host_baud_ = device_baud_;  // the host follows, unseen
    if (power_up_now) {
      power_up();
      if (!options_.line_events) host_baud_ = device_baud_;
      line.clear();
      if (serial != nullptr && host_baud_ == device_baud_) {
        if (const Result<void> w = send(transport, format_ndi_reply("RESET")); !w) return w;
      }
    }
    bool discard = false;
    for (const LineEvent& e : events) {
      if (e.kind == LineEvent::Kind::Baud) host_baud_ = e.value;
      if (e.kind != LineEvent::Kind::Break || silent) continue;
      power_up();
      {
        std::lock_guard faults(fault_mutex_);
        ++counts_.resets;
      }
      line.clear();
      overflow = false;
      discard = true;  // what came with the break was sent before it
      if (host_baud_ == device_baud_) {
        if (const Result<void> w = send(transport, format_ndi_reply("RESET")); !w) return w;
      }
    }
    if (silent) line.clear();
    if (silent || discard) continue;
    if (serial != nullptr && host_baud_ != device_baud_) continue;  // garbled at the wrong rate
    for (std::size_t k = 0; k < *n; ++k) {
      const auto c = static_cast<char>(buffer[k]);
      if (c == '\r') {
        if (!overflow) {
          if (const Result<void> w = send(transport, process(line)); !w) return w;
          if (pending_baud_) device_baud_ = *std::exchange(pending_baud_, std::nullopt);
          if (!options_.line_events) host_baud_ = device_baud_;
        }
        line.clear();
        overflow = false;
      } else if (!overflow) {
        line.push_back(c);
        if (line.size() > kMaxLine) {
          if (const Result<void> w = send(transport, error_reply(kCommandTooLong)); !w) return w;
          overflow = true;
          line.clear();
        }
      }
    }
  }
  return {};
}

Result<void> NdiEmulator::inject(const EmulatorFault& fault) {
  std::lock_guard lock(fault_mutex_);
  switch (fault.kind) {
    case EmulatorFaultKind::DropBytes:
    case EmulatorFaultKind::BadCrc:
    case EmulatorFaultKind::Garbage:
      if (fault.count == 0) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("NDI emulator: fault '{}' needs a count > 0, not 0", to_string(fault.kind)));
      }
      (fault.kind == EmulatorFaultKind::DropBytes ? drop_left_
       : fault.kind == EmulatorFaultKind::BadCrc  ? bad_crc_left_
                                                  : garbage_left_) += fault.count;
      return {};
    case EmulatorFaultKind::Stall:
    case EmulatorFaultKind::Unplug:
      if (fault.duration.count() <= 0) {
        return fail(ErrorCode::InvalidArgument, fmt::format("NDI emulator: fault '{}' needs a duration > 0, not {} ms",
                                                            to_string(fault.kind), fault.duration.count()));
      }
      silent_until_ = std::max(silent_until_, SteadyClock::now() + fault.duration);
      if (fault.kind == EmulatorFaultKind::Unplug) power_up_after_silence_ = true;
      return {};
  }
  return fail(ErrorCode::InvalidArgument, "NDI emulator: unknown fault kind");
}

Result<void> NdiEmulator::disable_port(std::uint8_t handle) {
  std::lock_guard lock(state_mutex_);
  const auto it = std::find_if(ports_.begin(), ports_.end(), [&](const Port& p) { return p.handle == handle; });
  if (it == ports_.end()) {
    return fail(ErrorCode::NotFound, fmt::format("NDI emulator: no port handle {:02X} to disable", handle));
  }
  it->enabled = false;
  return {};
}

EmulatorCounts NdiEmulator::counts() const {
  std::lock_guard lock(fault_mutex_);
  return counts_;
}

std::vector<LineEvent> NdiEmulator::line_events() const {
  std::lock_guard lock(fault_mutex_);
  return events_;
}

int NdiEmulator::device_baud() const {
  std::lock_guard lock(state_mutex_);
  return device_baud_;
}

std::vector<std::uint8_t> NdiEmulator::tool_definition(std::uint8_t handle) const {
  std::lock_guard lock(state_mutex_);
  const auto it = std::find_if(ports_.begin(), ports_.end(), [&](const Port& p) { return p.handle == handle; });
  return it == ports_.end() ? std::vector<std::uint8_t>{} : it->rom;
}

}  // namespace hybridtrack::devices
