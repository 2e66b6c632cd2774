#include "hybridtrack/emulators/emulator.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>

namespace hybridtrack::devices {
namespace {

TEST(EmulatorFault, ParsesEveryKindWithAndWithoutItsNumber) {
  auto drop = parse_emulator_fault("drop-bytes:5");
  ASSERT_TRUE(drop) << drop.error().message;
  EXPECT_EQ(drop->kind, EmulatorFaultKind::DropBytes);
  EXPECT_EQ(drop->count, 5u);

  auto crc = parse_emulator_fault("bad-crc");
  ASSERT_TRUE(crc);
  EXPECT_EQ(crc->kind, EmulatorFaultKind::BadCrc);
  EXPECT_EQ(crc->count, 1u);

  auto stall = parse_emulator_fault("stall:2500");
  ASSERT_TRUE(stall);
  EXPECT_EQ(stall->kind, EmulatorFaultKind::Stall);
  EXPECT_EQ(stall->duration, std::chrono::milliseconds(2500));

  auto unplug = parse_emulator_fault("unplug");
  ASSERT_TRUE(unplug);
  EXPECT_EQ(unplug->kind, EmulatorFaultKind::Unplug);
  EXPECT_EQ(unplug->duration, std::chrono::milliseconds(1000));
  auto garbage = parse_emulator_fault("garbage:300");
  ASSERT_TRUE(garbage);
  EXPECT_EQ(garbage->kind, EmulatorFaultKind::Garbage);
  EXPECT_EQ(garbage->count, 300u);
  for (const auto kind : {EmulatorFaultKind::DropBytes, EmulatorFaultKind::BadCrc, EmulatorFaultKind::Stall,
                          EmulatorFaultKind::Unplug, EmulatorFaultKind::Garbage}) {
    auto back = parse_emulator_fault(to_string(kind));
    ASSERT_TRUE(back);
    EXPECT_EQ(back->kind, kind);
  }
}

TEST(EmulatorFault, RefusesBadTextNamingIt) {
  for (const char* text : {"", "melt", "stall:", "stall:0", "stall:-3", "drop-bytes:5x", "bad-crc:99999999"}) {
    auto f = parse_emulator_fault(text);
    ASSERT_FALSE(f) << text;
    EXPECT_EQ(f.error().code, ErrorCode::InvalidArgument);
    EXPECT_NE(f.error().message.find(std::string("'") + text + "'"), std::string::npos) << f.error().message;
  }
}

TEST(LineNoise, IsRepeatableFromItsStateAndHoldsEveryKindOfByte) {
  std::uint64_t a = 0, b = 0;
  std::string x, y;
  append_line_noise(x, 4096, a);
  append_line_noise(y, 4096, b);
  EXPECT_EQ(x, y);
  EXPECT_EQ(a, b);
  std::string z;
  append_line_noise(z, 4096, a);  // the state went on: other bytes
  EXPECT_NE(z, x);
  // What a driver must survive: CRs (NDI reply ends), 0xA5 (BX start), phasing-bit bytes (FOB).
  EXPECT_NE(x.find('\r'), std::string::npos);
  EXPECT_NE(x.find('\xA5'), std::string::npos);
  std::size_t high = 0;
  for (const char c : x) high += (static_cast<unsigned char>(c) & 0x80) != 0;
  EXPECT_GT(high, 1500u);
  EXPECT_LT(high, 2600u);
}

}  // namespace
}  // namespace hybridtrack::devices
