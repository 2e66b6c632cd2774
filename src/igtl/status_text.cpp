#include "status_text.hpp"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <utility>

namespace hybridtrack::igtl::detail {
namespace {

constexpr std::array<std::pair<std::uint32_t, const char*>, 7> kFlagNames{{
    {kFlagOccluded, "occluded"},
    {kFlagEmDistorted, "em_distorted"},
    {kFlagEmOutOfVolume, "em_out_of_volume"},
    {kFlagRegistrationDrift, "registration_drift"},
    {kFlagHandOver, "hand_over"},
    {kFlagFieldChanged, "field_changed"},
    {kFlagCalibrationError, "calibration_error"},
}};

}  // namespace

std::string_view format_status_text(const ToolPose& pose, std::span<char> buffer) noexcept {
  if (buffer.empty()) return {};
  const std::string_view source = to_string(pose.source);
  int n =
      std::snprintf(buffer.data(), buffer.size(), "source=%.*s bound_mm=%.3f flags=", static_cast<int>(source.size()),
                    source.data(), pose.error_bound_mm);
  if (n < 0) return {};
  auto used = static_cast<std::size_t>(n);
  const auto append = [&](const char* text) {
    if (used >= buffer.size()) return;
    const int k = std::snprintf(buffer.data() + used, buffer.size() - used, "%s", text);
    if (k > 0) used += static_cast<std::size_t>(k);
  };
  bool any = false;
  for (const auto& [bit, name] : kFlagNames) {
    if ((pose.flags & bit) == 0) continue;
    if (any) append(",");
    append(name);
    any = true;
  }
  if (!any) append("none");
  return {buffer.data(), std::min(used, buffer.size() - 1)};
}

}  // namespace hybridtrack::igtl::detail
