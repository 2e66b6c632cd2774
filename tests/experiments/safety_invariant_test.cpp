// The safety invariant (docs/safety.md), as a property over randomised runs: or-case with
// random noise seeds and a random schedule of device faults (a camera or EM cable pulled,
// both, a burst of Invalid EM samples, a clock that jumps back, an EM rate that collapses),
// through the fused engine. For every served pose: an `Ok` pose's true error is within its
// error bound plus the stated margin; and a fault shows: while a device is gone, no `Ok`
// pose comes from it, and with both gone no pose is `Ok`.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/experiments/guarantee.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"
#include "support/or_case_calibration.hpp"

namespace hybridtrack::experiments {
namespace {

using hybridtrack::testing::or_case_calibration;

/// The stated margin: an `Ok` pose's true error stays within its bound plus this (mm).
constexpr double kMarginMm = 0.5;
/// A fault shows in the served poses within this time of its start (the engine's 50 ms
/// staleness limits plus the devices' latency), s.
constexpr double kShowsWithinS = 0.15;

enum class Fault { OpticalGone, EmGone, BothGone, EmInvalid, ClockBack, EmRateCollapse };
const char* name(Fault f) {
  constexpr const char* kNames[] = {"optical gone", "EM gone",    "both gone",
                                    "EM invalid",   "clock back", "EM rate collapse"};
  return kNames[static_cast<int>(f)];
}

struct Window {
  Fault fault;
  double from_s, to_s;
};

/// A random fault schedule for one seed: six windows of 0.5-3 s, apart, after the start-up.
std::vector<Window> schedule(std::uint64_t seed, double duration_s) {
  std::mt19937_64 rng(seed * 7919);
  std::uniform_int_distribution<int> kind(0, 5);
  std::uniform_real_distribution<double> length(0.5, 3.0);
  std::vector<Window> out;
  double t = 15.0;
  const double slot = (duration_s - 20.0) / 6.0;
  for (int k = 0; k < 6; ++k, t += slot) {
    std::uniform_real_distribution<double> start(t, t + slot - 3.5);
    const double from = start(rng);
    out.push_back({static_cast<Fault>(kind(rng)), from, from + length(rng)});
  }
  return out;
}

TEST(SafetyInvariant, OkPosesStayWithinTheirBoundAndEveryFaultShowsUnderRandomFaults) {
  auto scene = sim::load_scenario("or-case");
  ASSERT_TRUE(scene.has_value());
  GuaranteeOptions o;
  o.seeds = {11, 12, 13};
  o.duration_s = 140.0;
  o.modes = {fusion::FusionMode::Fused};
  o.bound_margin_mm = kMarginMm;
  std::map<std::uint64_t, std::vector<Window>> windows;
  for (const std::uint64_t seed : o.seeds) windows[seed] = schedule(seed, o.duration_s);
  std::uint64_t em_count = 0;
  const auto active = [&](std::uint64_t seed, double t, double after_s) -> const Window* {
    for (const Window& w : windows[seed]) {
      if (t >= w.from_s + after_s && t < w.to_s) return &w;
    }
    return nullptr;
  };
  o.mutate = [&](std::uint64_t seed, Sample& s) {
    const bool em = s.source == Source::Em;
    if (em) ++em_count;
    const Window* w = active(seed, s.time.host_s, 0.0);
    if (w == nullptr) return true;
    switch (w->fault) {
      case Fault::OpticalGone:
        return em;
      case Fault::EmGone:
        return !em;
      case Fault::BothGone:
        return false;
      case Fault::EmInvalid:
        if (em) s.status = TrackingStatus::Invalid;
        return true;
      case Fault::ClockBack:  // the EM device's clock and its host stamps jump back 0.25 s
        if (em) {
          s.time.device_s -= 0.25;
          s.time.host_s -= 0.25;
        }
        return true;
      case Fault::EmRateCollapse:
        return !em || em_count % 12 == 0;
    }
    return true;
  };
  std::uint64_t ok = 0, beyond = 0, unshown = 0;
  std::map<std::string, std::uint64_t> beyond_by, unshown_by;
  std::map<std::string, std::uint64_t> shown;  // fault -> poses served during it
  double worst_excess_mm = -INFINITY;
  o.on_pose = [&](fusion::FusionMode, std::uint64_t seed, const fusion::ToolPose& p, double error_mm) {
    const bool is_ok = p.status == TrackingStatus::Ok;
    if (is_ok) {
      ++ok;
      worst_excess_mm = std::max(worst_excess_mm, error_mm - p.error_bound_mm);
      if (error_mm > p.error_bound_mm + kMarginMm) {
        ++beyond;
        const Window* during = active(seed, p.t_s, -1.0);
        ++beyond_by[during ? name(during->fault) : "no fault"];
        ADD_FAILURE() << "seed " << seed << " t " << p.t_s << ": Ok pose " << error_mm << " mm off, bound "
                      << p.error_bound_mm << " mm";
      }
    }
    // Within the window, away from its edges: poses are stamped with the aligned time, the
    // window with the samples' host time.
    const Window* w = active(seed, p.t_s, kShowsWithinS);
    if (w == nullptr || p.t_s > w->to_s - kShowsWithinS) return;
    ++shown[name(w->fault)];
    bool violates = false;
    switch (w->fault) {
      case Fault::OpticalGone:
        violates = is_ok && p.source != Source::Em;
        break;
      case Fault::EmGone:
      case Fault::EmInvalid:
      case Fault::ClockBack:  // its samples are dropped as older than the newest: EM is gone
        violates = is_ok && p.source != Source::Optical;
        break;
      case Fault::BothGone:
        violates = is_ok;
        break;
      default:
        break;  // the bound still holds (checked above)
    }
    if (violates) {
      ++unshown;
      ++unshown_by[name(w->fault)];
      if (unshown <= 5) {
        ADD_FAILURE() << "seed " << seed << " t " << p.t_s << ": " << name(w->fault) << " from " << w->from_s
                      << " s, yet an Ok pose from " << to_string(p.source);
      }
    }
  };
  auto report = run_guarantee(*scene, or_case_calibration(), o);
  ASSERT_TRUE(report.has_value()) << report.error().message;
  EXPECT_EQ(beyond, 0u);
  EXPECT_EQ(unshown, 0u);
  EXPECT_GT(ok, 30000u);
  EXPECT_GE(shown.size(), 3u);  // the schedules hit several kinds of fault
  std::printf("[ safety   ] %llu Ok poses, worst error minus bound %.3f mm (margin %.1f); poses during faults:",
              static_cast<unsigned long long>(ok), worst_excess_mm, kMarginMm);
  for (const auto& [fault, n] : shown) std::printf(" %s %llu;", fault.c_str(), static_cast<unsigned long long>(n));
  std::printf("\n[ safety   ] beyond the bound:");
  for (const auto& [fault, n] : beyond_by) std::printf(" %s %llu;", fault.c_str(), static_cast<unsigned long long>(n));
  std::printf(" unshown:");
  for (const auto& [fault, n] : unshown_by) std::printf(" %s %llu;", fault.c_str(), static_cast<unsigned long long>(n));
  std::printf("\n");
}

}  // namespace
}  // namespace hybridtrack::experiments
