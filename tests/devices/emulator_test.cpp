#include "hybridtrack/devices/emulator.hpp"

#include <gtest/gtest.h>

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
  for (const auto kind :
       {EmulatorFaultKind::DropBytes, EmulatorFaultKind::BadCrc, EmulatorFaultKind::Stall, EmulatorFaultKind::Unplug}) {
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

}  // namespace
}  // namespace hybridtrack::devices
