#include "hybridtrack/devices/protocol/ndi_version.hpp"

namespace hybridtrack::devices {
namespace {

std::string_view trimmed(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t\r");
  return s.substr(first, last - first + 1);
}

}  // namespace

NdiVersion parse_ndi_version(std::string_view reply) {
  NdiVersion v;
  bool first = true;
  while (!reply.empty()) {
    const auto end = reply.find('\n');
    const std::string_view line = trimmed(reply.substr(0, end));
    reply = end == std::string_view::npos ? std::string_view() : reply.substr(end + 1);
    if (first) {
      v.model = std::string(line);
      first = false;
    }
    constexpr std::string_view kSerial = "NDI S/N:";
    if (v.serial.empty() && line.starts_with(kSerial)) v.serial = std::string(trimmed(line.substr(kSerial.size())));
  }
  return v;
}

}  // namespace hybridtrack::devices
