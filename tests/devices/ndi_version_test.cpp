#include "hybridtrack/devices/protocol/ndi_version.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "hybridtrack/devices/protocol/capture_log.hpp"
#include "support/golden_frames.hpp"

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::kIgstkCaptures;

TEST(NdiVersion, ReadsTheModelAndTheSerialNumber) {
  const NdiVersion v = parse_ndi_version(
      "Polaris Vicra Control Firmware\nNDI S/N: P6-00462\nCharacterization Date: 03/02/07\n(C) Northern Digital Inc.\n");
  EXPECT_EQ(v.model, "Polaris Vicra Control Firmware");
  EXPECT_EQ(v.serial, "P6-00462");
}

TEST(NdiVersion, WhatIsNotThereStaysEmpty) {
  EXPECT_EQ(parse_ndi_version("").model, "");
  EXPECT_EQ(parse_ndi_version("").serial, "");
  const NdiVersion v = parse_ndi_version("  Polaris emulator \r\nno serial here");
  EXPECT_EQ(v.model, "Polaris emulator");
  EXPECT_EQ(v.serial, "");
  // The Aurora's field generator line is not the system's serial number.
  EXPECT_EQ(parse_ndi_version("Aurora\nAurora Field Generator S/N: 107\n").serial, "");
}

/// The `VER 0` reply data of a real device in an IGSTK capture (CRC and CR removed).
std::string version_reply(const std::string& file) {
  const auto log = read_capture_log(kIgstkCaptures / file);
  EXPECT_TRUE(log) << (log ? "" : log.error().message);
  if (!log) return {};
  for (const CaptureEntry& e : log->entries) {
    const std::string text(e.bytes.begin(), e.bytes.end());
    if (e.direction == Direction::FromDevice && text.find("NDI S/N:") != std::string::npos && text.size() > 5) {
      return text.substr(0, text.size() - 5);  // 4 hex digits of CRC and the CR
    }
  }
  ADD_FAILURE() << file << ": no VER reply";
  return {};
}

TEST(NdiVersion, RealPolarisAndAuroraReplies) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const NdiVersion polaris = parse_ndi_version(version_reply("polaris_stream_08_31_2005_NDICommandInterpreter.txt"));
  EXPECT_EQ(polaris.model, "Polaris Control Firmware");
  EXPECT_EQ(polaris.serial, "P4-00148");
  const NdiVersion aurora = parse_ndi_version(version_reply("aurora_stream_multichan_11_11_2005.txt"));
  EXPECT_EQ(aurora.model, "Aurora Control Firmware");
  EXPECT_EQ(aurora.serial, "A4-X0118");
}

}  // namespace
}  // namespace hybridtrack::devices
