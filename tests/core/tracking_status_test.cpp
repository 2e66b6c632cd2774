#include "hybridtrack/core/tracking_status.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "hybridtrack/core/sample.hpp"

namespace hybridtrack {
namespace {

TEST(TrackingStatus, ZeroValueIsInvalidAndNotUsable) {
  EXPECT_EQ(TrackingStatus{}, TrackingStatus::Invalid);
  EXPECT_EQ(static_cast<int>(TrackingStatus::Invalid), 0);
  EXPECT_FALSE(is_usable(TrackingStatus{}));
  const Sample s;
  EXPECT_EQ(s.status, TrackingStatus::Invalid);
  EXPECT_EQ(s.source, Source::None);
  EXPECT_TRUE(std::isinf(s.error_mm));
}

TEST(TrackingStatus, OnlyOkIsUsable) {
  for (const auto s : {TrackingStatus::Invalid, TrackingStatus::Missing, TrackingStatus::OutOfVolume,
                       TrackingStatus::Distorted, TrackingStatus::Stale, TrackingStatus::Uncertain}) {
    EXPECT_FALSE(is_usable(s)) << to_string(s);
  }
  EXPECT_TRUE(is_usable(TrackingStatus::Ok));
}

TEST(TrackingStatus, NamesRoundTripCaseInsensitive) {
  for (const auto s : {TrackingStatus::Invalid, TrackingStatus::Ok, TrackingStatus::Missing,
                       TrackingStatus::OutOfVolume, TrackingStatus::Distorted, TrackingStatus::Stale, TrackingStatus::Uncertain}) {
    EXPECT_EQ(parse_tracking_status(to_string(s)), s);
  }
  EXPECT_EQ(parse_tracking_status("ok"), TrackingStatus::Ok);
  EXPECT_EQ(parse_tracking_status("out_of_volume"), TrackingStatus::OutOfVolume);
  EXPECT_FALSE(parse_tracking_status("OKAY"));
  EXPECT_FALSE(parse_tracking_status(""));
}

}  // namespace
}  // namespace hybridtrack
