#include "run_devices.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <charconv>
#include <fstream>
#include <iterator>
#include <limits>

#include "commands.hpp"
#include "hybridtrack/devices/drivers/fob_tracker.hpp"
#include "hybridtrack/devices/drivers/ndi_tracker.hpp"
#include "hybridtrack/devices/drivers/replay_tracker.hpp"
#include "hybridtrack/devices/transport/transport.hpp"
#include "hybridtrack/session/replay_samples.hpp"
#include "hybridtrack/io/recording.hpp"

namespace hybridtrack::app {
namespace {

/// An id no tool has (the engine counts its samples as unknown).
constexpr std::uint32_t kUnknownSensor = std::numeric_limits<std::uint32_t>::max();

std::expected<std::vector<std::uint8_t>, std::string> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::unexpected(fmt::format("{}: cannot open", path));
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return std::unexpected(fmt::format("{}: read failed", path));
  return bytes;
}

/// "host:port" into its parts.
std::expected<std::pair<std::string, std::uint16_t>, std::string> split_endpoint(const std::string& text) {
  const std::size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0) return std::unexpected("expected \"host:port\"");
  unsigned port = 0;
  const char* first = text.data() + colon + 1;
  const char* last = text.data() + text.size();
  const auto [end, ec] = std::from_chars(first, last, port);
  if (ec != std::errc{} || end != last || port == 0 || port > 65535) {
    return std::unexpected(fmt::format("port '{}' is not 1..65535", text.substr(colon + 1)));
  }
  return std::pair{text.substr(0, colon), static_cast<std::uint16_t>(port)};
}

devices::FobRecordFormat fob_format(const std::string& name) {
  if (name == "position/angles") return devices::FobRecordFormat::PositionAngles;
  if (name == "position/matrix") return devices::FobRecordFormat::PositionMatrix;
  return devices::FobRecordFormat::PositionQuaternion;
}

devices::FobHemisphere fob_hemisphere(const std::string& name) {
  using H = devices::FobHemisphere;
  if (name == "aft") return H::Aft;
  if (name == "upper") return H::Upper;
  if (name == "lower") return H::Lower;
  if (name == "left") return H::Left;
  if (name == "right") return H::Right;
  return H::Forward;
}

/// The ROM files of the tools with one, in optical channel order. The NDI tracker numbers
/// loaded tools in load order, so their channels must be 1, 2, ... in that order.
std::expected<std::vector<std::string>, std::string> rom_files_of(const std::vector<ToolDefinition>& tools) {
  std::vector<std::pair<std::uint32_t, std::string>> roms;
  for (const ToolDefinition& t : tools) {
    if (t.optical && !t.optical->rom_file.empty()) roms.emplace_back(t.optical->channel, t.optical->rom_file);
  }
  std::sort(roms.begin(), roms.end());
  std::vector<std::string> out;
  for (std::size_t k = 0; k < roms.size(); ++k) {
    if (roms[k].first != k + 1) {
      return std::unexpected(fmt::format("tool file rom {}: its optical channel is {}, but it is the {}th ROM "
                                         "loaded (the tracker numbers loaded tools 1, 2, ...)",
                                         roms[k].second, roms[k].first, k + 1));
    }
    out.push_back(std::move(roms[k].second));
  }
  return out;
}

int config_error(const std::string& role, const std::string& what) {
  fmt::print(stderr, "error: devices.{}: {}\n", role, what);
  return kExitInputError;
}

}  // namespace

Sample RunDevice::to_engine(const Sample& s) const {
  if (!channels_by_report_order) return s;
  Sample out = s;
  const std::span<const std::uint32_t> ids = tracker->sensor_ids();
  const auto it = std::find(ids.begin(), ids.end(), s.sensor_id);
  out.sensor_id = it != ids.end() ? static_cast<std::uint32_t>(it - ids.begin()) + 1 : kUnknownSensor;
  return out;
}

std::string RunDevice::counts_text() const {
  if (const auto* f = dynamic_cast<const devices::FobTracker*>(tracker.get())) {
    const devices::FobTrackerCounts c = f->counts();
    return fmt::format("records {}, rejected {}, resync bytes {}, invalid records {}, incomplete frames {}, "
                       "timeouts {}, reconnects {}",
                       c.records, c.rejected, c.discarded_bytes, c.invalid_records, c.incomplete_frames, c.timeouts,
                       c.reconnects());
  }
  if (const auto* n = dynamic_cast<const devices::NdiTracker*>(tracker.get())) {
    const devices::NdiTrackerCounts& c = n->counts();
    return fmt::format("frames {}, bad CRC {}, ERROR replies {}, garbage {}, timeouts {}, frame gaps {}, "
                       "reconnects {}, breaks {}",
                       c.frames, c.bad_crc, c.error_replies, c.garbage, c.timeouts, c.frame_gaps, c.reconnects,
                       c.breaks);
  }
  return {};
}

std::expected<RunDevices, int> make_run_devices(RunSetup& setup, const std::function<double()>& clock, double speed,
                                                double t_end_s) {
  RunDevices out;
  std::optional<io::Recording> recording;  // read once for both replayed devices
  std::string recording_path;
  for (const bool em : {false, true}) {
    const session::DeviceConfig& c = em ? setup.config.em : setup.config.optical;
    const std::string role = em ? "em" : "optical";
    devices::TrackerOptions t;
    t.device_id = em ? setup.options.em_device : setup.options.optical_device;
    t.source = em ? Source::Em : Source::Optical;
    t.clock = clock;
    RunDevice d;
    d.role = role;
    d.driver = c.driver;
    if (c.driver == "sim") {
      if (!out.world) out.world = std::make_shared<simdevices::SharedWorld>(*setup.world);
      t.name = fmt::format("{}: simulated", role);
      auto tracker = simdevices::SimulatedTracker::create(out.world, {t, t_end_s, speed});
      if (!tracker) return std::unexpected(config_error(role, tracker.error().message));
      d.tracker = std::move(*tracker);
      d.description = fmt::format("{}: simulated ({} scenario)", role, setup.scene.name);
    } else if (c.driver == "replay") {
      out.all_simulated = false;
      std::vector<Sample> samples;
      double t0 = std::numeric_limits<double>::quiet_NaN();
      if (c.file_format != "recording") {
        auto read = session::read_replay_samples(c, t.device_id, t.source);
        if (!read) return std::unexpected(config_error(role, "file: " + read.error().message));
        samples = std::move(*read);
      } else {
        if (!recording || recording_path != c.file) {
          auto r = io::read_recording(c.file);
          if (!r) return std::unexpected(config_error(role, "file: " + r.error().message));
          recording = std::move(*r);
          recording_path = c.file;
        }
        for (const io::RecordedEvent& e : recording->events) {
          for (const Sample& s : e.samples) {
            if (std::isnan(t0)) t0 = s.time.host_s;
            if (s.source == t.source) samples.push_back(s);
          }
        }
      }
      // Files made elsewhere state no error for their optical poses: the configured figure, else
      // the calibration's measured jitter as a 3-D RMS, at least a Polaris' stated 0.25 mm.
      const double stated_mm = c.error_mm ? *c.error_mm
                                          : std::max(devices::kNdiPolarisRmsMm, setup.optical_error_mm.value_or(0.0));
      for (Sample& s : samples) {
        if (c.file_format == "recording") {
          s.time.host_s += c.time_offset_s;
          s.time.device_s += c.time_offset_s;
        }
        if (!em && !std::isfinite(s.error_mm)) s.error_mm = stated_mm;
      }
      // A device file's times are the session's (file time + time_offset_s): the two
      // devices' files stay on one clock.
      if (std::isnan(t0)) t0 = 0.0;
      if (samples.empty()) {
        return std::unexpected(config_error(role, fmt::format("file: {} has no {} samples", c.file, role)));
      }
      out.replay_end_s = std::max(out.replay_end_s, samples.back().time.host_s - t0);
      t.name = fmt::format("{}: replay {}", role, c.file);
      const std::size_t n = samples.size();
      auto tracker = devices::ReplayTracker::create(std::move(samples), {t, t0, speed});
      if (!tracker) return std::unexpected(config_error(role, tracker.error().message));
      d.tracker = std::move(*tracker);
      d.description = fmt::format("{}: replay of {} ({} samples)", role, c.file, n);
    } else {
      out.all_simulated = false;
      out.hardware = true;
      // The device's k-th sensor (its report order) is channel k + 1 of the tool files.
      d.channels_by_report_order = true;
      if (c.driver == "fob") {
        t.name = fmt::format("{}: fob {}", role, c.port);
        devices::FobTrackerOptions f;
        f.tracker = t;
        f.transport = devices::serial_port(c.port, c.baud.value_or(115200));
        f.birds = c.birds;
        f.format = fob_format(c.format);
        f.scale = c.scale_in == 72 ? devices::FobPositionScale::Inches72 : devices::FobPositionScale::Inches36;
        f.hemisphere = fob_hemisphere(c.hemisphere);
        f.stream = c.acquisition == "stream";
        if (c.error_mm) f.error_mm = *c.error_mm;
        auto tracker = devices::FobTracker::create(std::move(f));
        if (!tracker) return std::unexpected(config_error(role, tracker.error().message));
        d.tracker = std::move(*tracker);
        d.description = fmt::format("{}: Flock of Birds on {} ({} bird{}, {}, {} in, {})", role, c.port, c.birds,
                                    c.birds == 1 ? "" : "s", c.format, c.scale_in, c.acquisition);
      } else {
        devices::NdiTrackerOptions n;
        const bool tcp = !c.tcp.empty();
        if (tcp) {
          auto endpoint = split_endpoint(c.tcp);
          if (!endpoint) return std::unexpected(config_error(role, fmt::format("tcp '{}': {}", c.tcp, endpoint.error())));
          n.transport = devices::tcp_endpoint(endpoint->first, endpoint->second);
        } else {
          n.transport = devices::serial_port(c.port, 9600);
        }
        t.name = fmt::format("{}: ndi {}", role, tcp ? c.tcp : c.port);
        n.tracker = t;
        n.serial = !tcp;
        n.baud = c.baud.value_or(115200);
        // The tool definition (ROM) files: as configured, else the tools' own in channel order.
        std::vector<std::string> rom_files = c.tool_files;
        if (rom_files.empty() && !em) {
          auto roms = rom_files_of(setup.tool_definitions);
          if (!roms) return std::unexpected(config_error(role, roms.error()));
          rom_files = std::move(*roms);
        }
        for (const std::string& path : rom_files) {
          auto bytes = read_bytes(path);
          if (!bytes) return std::unexpected(config_error(role, "tool_files: " + bytes.error()));
          n.tool_definitions.push_back(std::move(*bytes));
        }
        n.binary = c.reply == "bx";
        n.error_mm = c.error_mm ? *c.error_mm : (em ? devices::kNdiAuroraRmsMm : devices::kNdiPolarisRmsMm);
        // The calibration's measured optical jitter, when it says more than the stated figure.
        if (!em && !c.error_mm && setup.optical_error_mm) n.error_mm = std::max(n.error_mm, *setup.optical_error_mm);
        auto tracker = devices::NdiTracker::create(std::move(n));
        if (!tracker) return std::unexpected(config_error(role, tracker.error().message));
        d.tracker = std::move(*tracker);
        d.description = fmt::format("{}: NDI {} on {} ({} tool files, {} replies)", role, em ? "Aurora" : "Polaris",
                                    tcp ? c.tcp : c.port, rom_files.size(), c.reply);
      }
    }
    out.devices.push_back(std::move(d));
  }
  return out;
}

}  // namespace hybridtrack::app
