#pragma once
/// The samples of a replayed device file made elsewhere (`driver = "replay"` with
/// `file_format` "device-csv", "ndi-track" or "plus"), as a run sees them: the file's times
/// plus `time_offset_s` as host and device time, NDI Track's k-th tool and a PLUS device's
/// k-th transform as channel k + 1.

#include <cstdint>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/session/run_config.hpp"

namespace hybridtrack::session {

/// Reads `device.file` (device-csv, ndi-track or plus; a session recording is read by the app).
/// Fails naming the file on any error, or on another file format.
[[nodiscard]] Result<std::vector<Sample>> read_replay_samples(const DeviceConfig& device, std::uint32_t device_id,
                                                              Source source);

}  // namespace hybridtrack::session
