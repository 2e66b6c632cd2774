#pragma once
/// The identity an NDI tracker gives in its `VER 0` reply: the first line names the system
/// ("Polaris Control Firmware", "Aurora Control Firmware"), a line `NDI S/N: P4-00148` its
/// serial number (the reply of real devices, as IGSTK logged them:
/// ../shared/realdata/igstk/Input).

#include <string>
#include <string_view>

namespace hybridtrack::devices {

/// What `VER 0` says about the device.
struct NdiVersion {
  std::string model;   ///< the first line, trimmed ("Polaris Control Firmware"); empty: none
  std::string serial;  ///< after "S/N:" on the line starting "NDI S/N:", trimmed ("P4-00148"); empty: none
};

/// Reads `VER 0`'s reply data (without CRC). Never fails: what is not there stays empty.
[[nodiscard]] NdiVersion parse_ndi_version(std::string_view reply);

}  // namespace hybridtrack::devices
