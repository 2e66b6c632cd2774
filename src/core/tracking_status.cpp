#include "hybridtrack/core/tracking_status.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <utility>

namespace hybridtrack {
namespace {

constexpr std::array<std::pair<TrackingStatus, std::string_view>, 7> kNames{{
    {TrackingStatus::Invalid, "INVALID"},
    {TrackingStatus::Ok, "OK"},
    {TrackingStatus::Missing, "MISSING"},
    {TrackingStatus::OutOfVolume, "OUT_OF_VOLUME"},
    {TrackingStatus::Distorted, "DISTORTED"},
    {TrackingStatus::Stale, "STALE"},
    {TrackingStatus::Uncertain, "UNCERTAIN"},
}};

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::toupper(static_cast<unsigned char>(x)) == std::toupper(static_cast<unsigned char>(y));
         });
}

}  // namespace

std::string_view to_string(TrackingStatus status) noexcept {
  for (const auto& [value, name] : kNames) {
    if (value == status) return name;
  }
  return "INVALID";
}

std::optional<TrackingStatus> parse_tracking_status(std::string_view text) noexcept {
  for (const auto& [value, name] : kNames) {
    if (iequals(text, name)) return value;
  }
  return std::nullopt;
}

}  // namespace hybridtrack
