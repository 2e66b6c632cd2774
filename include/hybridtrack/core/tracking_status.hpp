#pragma once
/// The status that travels with every pose through every module, into files and onto
/// the wire. Its zero value is `Invalid`: a default-constructed sample is never usable.

#include <cstdint>
#include <optional>
#include <string_view>

namespace hybridtrack {

/// Whether a pose may be used, and if not, why. Only `Ok` is usable.
enum class TrackingStatus : std::uint8_t {
  Invalid = 0,  ///< no valid pose (the zero value; device error, not initialised)
  Ok,           ///< trusted: measured, checked and within its error bound
  Missing,      ///< not seen: out of the camera's view, occluded, sensor unplugged
  OutOfVolume,  ///< outside the calibrated or measurement volume; not corrected
  Distorted,    ///< the EM field is distorted here (a detector fired)
  Stale,        ///< the last pose is older than the configured freshness limit
  Uncertain,    ///< measured, but its error bound exceeds the configured limit
};

/// Upper-case name as in PLUS files ("OK", "INVALID", "MISSING", "OUT_OF_VOLUME", ...).
[[nodiscard]] std::string_view to_string(TrackingStatus status) noexcept;

/// Parses a name written by `to_string` (case-insensitive); `nullopt` for anything else.
[[nodiscard]] std::optional<TrackingStatus> parse_tracking_status(std::string_view text) noexcept;

/// True only for `Ok`.
[[nodiscard]] constexpr bool is_usable(TrackingStatus status) noexcept {
  return status == TrackingStatus::Ok;
}

}  // namespace hybridtrack
