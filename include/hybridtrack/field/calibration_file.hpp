#pragma once
/// Calibration files (docs/file-formats.md): one JSON object
///   {"format": "hybridtrack-calibration", "version": 1, "units": {...}, "frames": {...},
///    "em_device", "optical_device", "created_utc", "source", "method",
///    "T_opt_em" (16 numbers, row-major, mm), "registration", "sensor_offsets",
///    "volume", "volume_margin_mm", "out_of_volume", "fit", "model",
///    "devices": {"em": {...}, "optical": {...}} (version 2; either may be null), "tools",
///    "checksum": "crc32:xxxxxxxx"}
/// The checksum is the CRC-32 (zlib) of the compact serialisation (nlohmann::json::dump()
/// with sorted keys) of the object without its "checksum" member, so re-indenting a file
/// keeps it valid while any change of a value is caught. Written atomically (temporary file,
/// then rename). Reading fails, naming the cause, on a missing or unreadable file, text that
/// is not JSON (e.g. truncated), another format or version, a checksum that does not match,
/// a missing or malformed field, or a device other than the expected one; nothing falls back
/// to uncorrected readings.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibration.hpp"

namespace hybridtrack::field {

/// The value of "format".
inline constexpr std::string_view kCalibrationFormat = "hybridtrack-calibration";
/// The version this build writes. It reads version 1 too (which has no "devices" and
/// "tools" members: such a calibration has no device figures).
inline constexpr int kCalibrationFileVersion = 2;

/// What a loaded calibration must match; an empty string matches anything.
struct CalibrationExpectation {
  std::string em_device;
  std::string optical_device;
};

/// The file's JSON object, checksum included.
[[nodiscard]] Result<nlohmann::json> calibration_to_json(const Calibration& calibration);

/// "crc32:xxxxxxxx" of `j` without its "checksum" member (see the file comment).
[[nodiscard]] std::string calibration_checksum(const nlohmann::json& j);

/// Parses calibration file text; `source_name` prefixes every error.
[[nodiscard]] Result<Calibration> parse_calibration(std::string_view text, std::string_view source_name,
                                                   const CalibrationExpectation& expect = {});

/// Writes `calibration` to `path` atomically.
[[nodiscard]] Result<void> write_calibration_file(const std::filesystem::path& path, const Calibration& calibration);

/// Reads and checks a calibration file.
[[nodiscard]] Result<Calibration> read_calibration_file(const std::filesystem::path& path,
                                                        const CalibrationExpectation& expect = {});

}  // namespace hybridtrack::field
