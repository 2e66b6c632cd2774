#pragma once
/// `dwells.csv` of a collection folder (docs/file-formats.md): one row per dwell and EM
/// sensor, the `DwellRecord` fields. Its pose columns are named as `hybridtrack handeye` reads
/// them (em_x..em_qz: the sensor in the EM frame; opt_x..opt_qz: its tool's marker in the
/// optical frame), so one sensor's rows are a hand-eye input as they are.
///
///   dwell,tool,sensor,t_start,t_end,em_samples,optical_samples,
///   em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz,
///   em_sd_mm,em_rotation_sd_deg,optical_sd_mm,range_mm

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/session/collector.hpp"

namespace hybridtrack::session {

/// The records as `dwells.csv` text (header first; positions to 1e-6 mm, quaternions 1e-12).
[[nodiscard]] std::string format_dwell_records(std::span<const DwellRecord> records);
/// Reads `dwells.csv`; errors name the file, line and column.
[[nodiscard]] Result<std::vector<DwellRecord>> read_dwell_records(const std::filesystem::path& path);

}  // namespace hybridtrack::session
