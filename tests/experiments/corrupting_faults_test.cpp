// The safety invariant under corrupting faults (docs/safety.md, issue 21), in rooms nothing
// was tuned on: the first three test-range worlds (1000-1002, a fixed rule, not picked by
// their results), each calibrated at start-up as `run` does and run for 160 s through the
// fused engine with a random schedule of faults that drop nothing but make samples plausible
// and wrong:
//  - EM drift: every EM reading drifts away, 0 to 4 mm over the window;
//  - EM latency jitter: every EM sample arrives 0-15 ms later than usual, at random;
//  - one wrong EM sensor: one of the stylus's three sensors 3 mm off (a loose sensor);
//  - an optical bias: one tool's optical pose 1.5 mm off (a reflection, a partly hidden marker);
// with the optics blocked in about half of the windows, so that EM carries the tools.
// Asserted, for the Ok poses during a fault and 2 s after it: true error within the bound plus
// the or-case invariant's 0.5 mm margin, and none beyond 2 mm, for EM latency jitter, for a
// wrong sensor on a tool with several, and for EM drift while the optics see the tools.
// Counted and printed, not asserted, because nothing in the devices' data can tell them from
// true motion: EM drift while the optics are blocked (every sensor moves alike, as a tool
// does) and the optical bias (the optics are the reference).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include "hybridtrack/experiments/guarantee.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"

namespace hybridtrack::experiments::corrupting_faults {
namespace {

constexpr double kMarginMm = 0.5;
constexpr double kDurationS = 160.0;
constexpr double kAfterS = 2.0;  ///< a fault's effects are judged this long after it ends

enum class Fault { EmDrift, EmLatencyJitter, WrongEmSensor, OpticalBias };
constexpr const char* kNames[] = {"EM drift", "EM latency jitter", "one wrong EM sensor", "optical bias"};

struct Window {
  Fault fault;
  double from_s, to_s;
  bool optics_blocked;
  Eigen::Vector3d direction;  ///< of the drift, the wrong sensor's offset or the optical bias
};

/// Five windows of 2-6 s after the calibration sweep and the start of navigation (62 s).
std::vector<Window> schedule(std::uint64_t world) {
  std::mt19937_64 rng(world * 104729);
  std::uniform_int_distribution<int> kind(0, 3);
  std::uniform_real_distribution<double> length(2.0, 6.0), unit(-1.0, 1.0);
  std::bernoulli_distribution blocked(0.5);
  std::vector<Window> out;
  const double first = 70.0, slot = (kDurationS - first - 2.0) / 5.0;
  for (int k = 0; k < 5; ++k) {
    std::uniform_real_distribution<double> start(first + k * slot, first + (k + 1) * slot - 6.0 - kAfterS);
    const double from = start(rng);
    Eigen::Vector3d d(unit(rng), unit(rng), unit(rng));
    out.push_back({static_cast<Fault>(kind(rng)), from, from + length(rng), blocked(rng), d.normalized()});
  }
  return out;
}

/// The kinds of fault (with the optics in view or blocked) the property is asserted for.
bool asserted(const std::string& key) {
  return key.starts_with("EM latency jitter") || key.starts_with("one wrong EM sensor") ||
         key == "EM drift, optics in view";
}

struct Tally {
  std::uint64_t ok = 0, ok_during = 0, beyond_bound = 0, beyond_claim = 0;
  double worst_excess_mm = -INFINITY;
};

TEST(SafetyInvariant, OkPosesStayWithinTheirBoundUnderCorruptingFaultsInTestWorlds) {
  std::map<std::string, Tally> by_fault;
  std::uint64_t ok_total = 0;
  for (const std::uint64_t world : {1000u, 1001u, 1002u}) {
    SCOPED_TRACE("world:" + std::to_string(world));
    auto scene = sim::load_scenario("world:" + std::to_string(world));
    ASSERT_TRUE(scene.has_value()) << scene.error().message;
    simdevices::ScenarioCalibrationOptions c;
    c.run_dir = std::filesystem::temp_directory_path() /
                ("hybridtrack-corrupting-faults-" + std::to_string(static_cast<long>(::getpid())));
    auto calibration = simdevices::calibrate_scenario(*scene, c);
    std::filesystem::remove_all(c.run_dir);
    ASSERT_TRUE(calibration.has_value()) << calibration.error().message;

    const std::vector<Window> windows = schedule(world);
    const auto active = [&](double t, double after_s) -> const Window* {
      for (const Window& w : windows) {
        if (t >= w.from_s && t < w.to_s + after_s) return &w;
      }
      return nullptr;
    };
    std::mt19937_64 jitter_rng(world);
    std::uniform_real_distribution<double> jitter(0.0, 0.015);
    std::uint32_t wrong_sensor = 0, biased_tool = 0;
    bool chosen_optical = false;
    GuaranteeOptions o;
    o.seeds = {world + 1};
    o.duration_s = kDurationS;
    o.modes = {fusion::FusionMode::Fused};
    o.bound_margin_mm = kMarginMm;
    o.mutate = [&](std::uint64_t, Sample& s) {
      const bool em = s.source == Source::Em;
      // The wrong sensor: the highest EM channel (the stylus's third; the reference has one).
      // The biased tool: the first optical channel seen.
      if (em) wrong_sensor = std::max(wrong_sensor, s.sensor_id);
      if (!em && !chosen_optical) biased_tool = s.sensor_id, chosen_optical = true;
      const Window* w = active(s.time.host_s, 0.0);
      if (w == nullptr) return true;
      if (!em && w->optics_blocked) return false;
      const auto shift = [&](const Eigen::Vector3d& d) {
        auto p = Pose::from_quaternion(s.pose.rotation(), s.pose.translation() + d);
        if (p) s.pose = *p;
      };
      switch (w->fault) {
        case Fault::EmDrift:
          if (em) shift(4.0 * (s.time.host_s - w->from_s) / (w->to_s - w->from_s) * w->direction);
          break;
        case Fault::EmLatencyJitter:
          if (em) s.time.host_s += jitter(jitter_rng);
          break;
        case Fault::WrongEmSensor:
          if (em && s.sensor_id == wrong_sensor) shift(3.0 * w->direction);
          break;
        case Fault::OpticalBias:
          if (!em && s.sensor_id == biased_tool) shift(1.5 * w->direction);
          break;
      }
      return true;
    };
    o.on_pose = [&](fusion::FusionMode, std::uint64_t, const fusion::ToolPose& p, double error_mm) {
      if (p.status != TrackingStatus::Ok) return;
      ++ok_total;
      const Window* w = active(p.t_s, kAfterS);
      const std::string key = w ? std::string(kNames[static_cast<int>(w->fault)]) +
                                      (w->optics_blocked ? ", optics blocked" : ", optics in view")
                                : "no fault";
      Tally& t = by_fault[key];
      ++t.ok;
      t.worst_excess_mm = std::max(t.worst_excess_mm, error_mm - p.error_bound_mm);
      if (w != nullptr && p.t_s < w->to_s) ++t.ok_during;
      if (error_mm > p.error_bound_mm + kMarginMm) {
        ++t.beyond_bound;
        if (asserted(key) && t.beyond_bound <= 3) {
          ADD_FAILURE() << "t " << p.t_s << " tool " << p.tool << ": Ok pose " << error_mm << " mm off, bound "
                        << p.error_bound_mm << " mm, during " << key;
        }
      }
      if (error_mm > 2.0) ++t.beyond_claim;
    };
    auto report = run_guarantee(*scene, calibration->calibration, o);
    ASSERT_TRUE(report.has_value()) << report.error().message;
  }
  EXPECT_GT(ok_total, 100000u);
  for (const auto& [fault, t] : by_fault) {
    std::printf("[ faults   ] %-36s Ok %7llu (during %6llu), beyond bound + %.1f mm %4llu, beyond 2 mm %4llu, worst "
                "error - bound %+.2f mm\n",
                fault.c_str(), static_cast<unsigned long long>(t.ok), static_cast<unsigned long long>(t.ok_during),
                kMarginMm, static_cast<unsigned long long>(t.beyond_bound),
                static_cast<unsigned long long>(t.beyond_claim), t.worst_excess_mm);
    if (!asserted(fault)) continue;
    EXPECT_EQ(t.beyond_bound, 0u) << fault;
    EXPECT_EQ(t.beyond_claim, 0u) << fault;
  }
  std::size_t asserted_kinds = 0;
  for (const auto& [fault, t] : by_fault) asserted_kinds += asserted(fault) && t.ok_during > 0 ? 1 : 0;
  EXPECT_GE(asserted_kinds, 3u) << "the schedules hit several of the asserted kinds of fault";
}

}  // namespace
}  // namespace hybridtrack::experiments::corrupting_faults
