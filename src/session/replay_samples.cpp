#include "hybridtrack/session/replay_samples.hpp"

#include <fmt/format.h>

#include "hybridtrack/io/device_csv.hpp"
#include "hybridtrack/io/ndi_track_export.hpp"
#include "hybridtrack/io/plus_device.hpp"
#include "hybridtrack/io/plus_sequence.hpp"

namespace hybridtrack::session {

Result<std::vector<Sample>> read_replay_samples(const DeviceConfig& device, std::uint32_t device_id, Source source) {
  std::vector<Sample> samples;
  if (device.file_format == "device-csv") {
    auto read = io::read_device_csv(device.file, {device_id, source});
    if (!read) return std::unexpected(read.error());
    samples = std::move(*read);
  } else if (device.file_format == "ndi-track") {
    if (!device.counter_rate_hz) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("{}: an ndi-track file needs counter_rate_hz (the export has no clock)", device.file));
    }
    auto read = io::read_ndi_track_export(device.file, {*device.counter_rate_hz});
    if (!read) return std::unexpected(read.error());
    samples = io::ndi_track_samples(*read, device_id, source);
    for (Sample& s : samples) ++s.sensor_id;  // the k-th tool of the export is channel k + 1
  } else if (device.file_format == "plus") {
    auto file = io::read_sequence_file(device.file);
    if (!file) return std::unexpected(file.error());
    auto read = io::plus_device_samples(*file, {device.plus_frame, device.plus_transforms}, device_id, source);
    if (!read) return std::unexpected(read.error());
    samples = std::move(*read);
  } else {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: file_format \"{}\" is not a device file (device-csv, ndi-track or plus)",
                            device.file, device.file_format));
  }
  for (Sample& s : samples) {
    s.time.host_s += device.time_offset_s;
    s.time.device_s += device.time_offset_s;
  }
  return samples;
}

}  // namespace hybridtrack::session
