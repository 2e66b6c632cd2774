#include <arpa/inet.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string_view>

#include "hybridtrack/igtl/server.hpp"
#include "hybridtrack/igtl/wire.hpp"
#include "printable.hpp"

namespace hybridtrack::igtl {
namespace {

Result<void> check_device_name(std::string_view what, const std::string& name) {
  if (name.empty() || name.size() > kNameBytes) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} '{}' has {} characters (expected 1-{})", what, name, name.size(), kNameBytes));
  }
  if (!detail::printable(name)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{} '{}' has a character outside printable ASCII", what, name));
  }
  return {};
}

}  // namespace

Result<void> validate(const ServerOptions& o) {
  in_addr address{};
  if (::inet_pton(AF_INET, o.host.c_str(), &address) != 1) {
    return fail(ErrorCode::InvalidArgument, fmt::format("host '{}' is not an IPv4 address", o.host));
  }
  if (auto ok = check_device_name("tracker_name", o.tracker_name); !ok) return ok;
  std::set<std::string_view> seen{o.tracker_name};
  std::set<std::string_view> element_names;
  for (std::size_t k = 0; k < o.device_names.size(); ++k) {
    if (auto ok = check_device_name(fmt::format("device_names[{}]", k), o.device_names[k]); !ok) return ok;
    if (!seen.insert(o.device_names[k]).second) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("device_names[{}] '{}' is used twice (or is the tracker_name)", k, o.device_names[k]));
    }
    const std::string_view element_name = std::string_view(o.device_names[k]).substr(0, kElementNameChars);
    if (!element_names.insert(element_name).second) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("device_names[{}] '{}' has the same first {} characters as another (TDATA element "
                              "names are cut to {})",
                              k, o.device_names[k], kElementNameChars, kElementNameChars));
    }
  }
  if (!std::isfinite(o.max_rate_hz) || o.max_rate_hz < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_rate_hz {} (expected a finite value >= 0)", o.max_rate_hz));
  }
  if (!std::isfinite(o.utc_offset_s)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("utc_offset_s {} is not finite", o.utc_offset_s));
  }
  if (o.client_queue_messages < 1) return fail(ErrorCode::InvalidArgument, "client_queue_messages 0 (expected >= 1)");
  if (o.publish_queue_frames < 1) return fail(ErrorCode::InvalidArgument, "publish_queue_frames 0 (expected >= 1)");
  if (o.max_clients < 1) return fail(ErrorCode::InvalidArgument, "max_clients 0 (expected >= 1)");
  if (o.max_body_bytes < kMinBodyBytes || o.max_body_bytes > kMaxBodyBytesLimit) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max_body_bytes {} (expected {}-{})", o.max_body_bytes, kMinBodyBytes, kMaxBodyBytesLimit));
  }
  return {};
}

}  // namespace hybridtrack::igtl
