#include "hybridtrack/registration/registered_time_offset.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace hybridtrack::registration {
namespace {

/// A hand-like path (mm): several sines, up to about 300 mm/s, with `scale` of that speed.
Eigen::Vector3d hand_path(double t, double scale) {
  return scale * Eigen::Vector3d(60.0 * std::sin(1.7 * t) + 20.0 * std::sin(5.3 * t + 1.0),
                                 50.0 * std::sin(1.1 * t + 0.4) + 15.0 * std::sin(4.1 * t),
                                 30.0 * std::sin(2.3 * t + 2.0));
}

struct TrackSeries {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> p;
};

/// Reference at 60 Hz without noise; moving at 144 Hz, `delta_s` late, with 0.3 mm noise per
/// axis and a smooth 0.8 mm static error (a registration that is not perfect).
void make_series(double delta_s, double scale, TrackSeries& ref, TrackSeries& mov) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0.0, 0.3);
  for (double t = 0.0; t < 120.0; t += 1.0 / 60.0) {
    ref.t.push_back(t);
    ref.p.push_back(hand_path(t, scale));
  }
  for (double t = 0.0; t < 120.0; t += 1.0 / 144.0) {
    const Eigen::Vector3d p = hand_path(t, scale);
    const Eigen::Vector3d field(0.8 * std::sin(p.x() / 40.0), 0.5 * std::cos(p.y() / 50.0), 0.3);
    mov.t.push_back(t + delta_s);
    mov.p.push_back(p + field + Eigen::Vector3d(n(rng), n(rng), n(rng)));
  }
}

TEST(RegisteredTimeOffset, FindsAClockOffsetToAFractionOfAMillisecond) {
  TrackSeries ref, mov;
  make_series(0.012, 1.0, ref, mov);
  RegisteredOffsetOptions o;
  o.initial_offset_s = 0.005;  // what a speed correlation might say: 7 ms off
  auto r = registered_time_offset(ref.t, ref.p, mov.t, mov.p, o);
  ASSERT_TRUE(r);
  ASSERT_TRUE(r->usable()) << r->degeneracy();
  EXPECT_NEAR(r->offset_s, 0.012, 0.0003);
  EXPECT_LT(r->uncertainty_s, 0.0005);
  EXPECT_GT(r->uncertainty_s, 0.0);
  EXPECT_EQ(r->segments_used, 5u);
}

TEST(RegisteredTimeOffset, AnOffsetBeyondTheSearchIsNotUsable) {
  TrackSeries ref, mov;
  make_series(0.080, 1.0, ref, mov);
  auto r = registered_time_offset(ref.t, ref.p, mov.t, mov.p, {});
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->usable());
  EXPECT_TRUE(r->at_search_edge);
}

TEST(RegisteredTimeOffset, ASlowPointIsNotUsableAndBadInputIsNamed) {
  TrackSeries ref, mov;
  make_series(0.012, 0.05, ref, mov);  // about 15 mm/s at most
  auto r = registered_time_offset(ref.t, ref.p, mov.t, mov.p, {});
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->usable());
  EXPECT_NE(r->degeneracy().find("too little fast motion"), std::string::npos);

  RegisteredOffsetOptions bad;
  bad.segments = 2;
  auto e = registered_time_offset(ref.t, ref.p, mov.t, mov.p, bad);
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("segments 2"), std::string::npos);
  mov.t[10] = mov.t[9];
  e = registered_time_offset(ref.t, ref.p, mov.t, mov.p, {});
  ASSERT_FALSE(e);
  EXPECT_NE(e.error().message.find("moving times do not increase at index 10"), std::string::npos);
}

}  // namespace
}  // namespace hybridtrack::registration
