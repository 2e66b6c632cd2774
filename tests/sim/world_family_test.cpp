#include "hybridtrack/sim/world_family.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <variant>
#include <vector>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::sim {
namespace {

const Eigen::Vector3d kCentre(-40.0, 0.0, 110.0);

const ToolSpec& tool(const Scene& s, const std::string& name) {
  for (const ToolSpec& t : s.tools) {
    if (t.name == name) return t;
  }
  ADD_FAILURE() << "no tool " << name;
  return s.tools.front();
}

/// Train worlds 1-40, generated once for the tests that look at many.
const std::vector<Scene>& train_worlds() {
  static const std::vector<Scene> worlds = [] {
    std::vector<Scene> out;
    for (std::uint64_t seed = 1; seed <= 40; ++seed) {
      auto w = generate_world(seed);
      EXPECT_TRUE(w) << seed << ": " << w.error().message;
      if (w) out.push_back(std::move(*w));
    }
    return out;
  }();
  return worlds;
}

TEST(WorldFamily, SeedsAreSplitIntoDisjointTrainAndTestRanges) {
  EXPECT_EQ(world_split(1), WorldSplit::Train);
  EXPECT_EQ(world_split(999), WorldSplit::Train);
  EXPECT_EQ(world_split(1000), WorldSplit::Test);
  EXPECT_EQ(world_split(1999), WorldSplit::Test);
  EXPECT_FALSE(world_split(0));
  EXPECT_FALSE(world_split(2000));
  auto none = generate_world(2000);
  ASSERT_FALSE(none);
  EXPECT_THAT(none.error().message, ::testing::HasSubstr("world seed 2000: outside the train (1-999) and test (1000-1999)"));
  EXPECT_FALSE(generate_world(5, 60.0));
}

TEST(WorldFamily, TheSameSeedIsTheSameWorldAndAnotherSeedAnother) {
  auto a = generate_world(1000);
  auto b = load_scenario("world:1000");
  auto c = generate_world(1001);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->name, "world:1000");
  EXPECT_EQ(a->distorters.size(), b->distorters.size());
  double same = 0.0, other = 0.0;
  for (double t = 70.0; t < 600.0; t += 7.3) {
    same = std::max(same, translation_distance_mm(tool(*a, "Stylus").T_world_tool.pose_at(t),
                                                  tool(*b, "Stylus").T_world_tool.pose_at(t)));
    other = std::max(other, translation_distance_mm(tool(*a, "Stylus").T_world_tool.pose_at(t),
                                                    tool(*c, "Stylus").T_world_tool.pose_at(t)));
  }
  EXPECT_EQ(same, 0.0);
  EXPECT_GT(other, 10.0);
  // Generator 2's draws too: the devices, the marker, the reference, the steel.
  EXPECT_EQ(a->em.latency_s, b->em.latency_s);
  EXPECT_EQ(a->em.gain_drift_per_hour, b->em.gain_drift_per_hour);
  EXPECT_EQ(a->optical.latency_s, b->optical.latency_s);
  EXPECT_NE(a->em.latency_s, c->em.latency_s);
  for (std::size_t i = 0; i < a->distorters.size(); ++i) {
    EXPECT_EQ(a->distorters[i].T_world_distorter.pose_at(0.0).matrix(),
              b->distorters[i].T_world_distorter.pose_at(0.0).matrix());
  }
  for (double t = 0.0; t < 600.0; t += 3.7) {
    EXPECT_EQ(tool(*a, "Reference").T_world_tool.pose_at(t).matrix(),
              tool(*b, "Reference").T_world_tool.pose_at(t).matrix());
  }
  const auto leds_a = tool(*a, "Stylus").optical->led_displacement_mm();
  const auto leds_b = tool(*b, "Stylus").optical->led_displacement_mm();
  EXPECT_TRUE(std::equal(leds_a.begin(), leds_a.end(), leds_b.begin()));
  // The calibration sweep is or-case's in every world.
  auto or_case = load_scenario("or-case");
  ASSERT_TRUE(or_case);
  for (double t = 0.0; t < 62.0; t += 1.1) {
    EXPECT_LT(translation_distance_mm(tool(*a, "Stylus").T_world_tool.pose_at(t),
                                      tool(*or_case, "Stylus").T_world_tool.pose_at(t)),
              1e-9)
        << t;
  }
}

TEST(WorldFamily, AWorldNameThatIsNotANumberIsRefused) {
  auto bad = load_scenario("world:12a");
  ASSERT_FALSE(bad);
  EXPECT_THAT(bad.error().message, ::testing::HasSubstr("a world is 'world:N' with N a seed"));
  EXPECT_FALSE(load_scenario("world:"));
}

TEST(WorldFamily, AWorldsIdentityNamesItsSeedAndTheGenerator) {
  auto world = scenario_identity("world:1007");
  ASSERT_TRUE(world);
  EXPECT_EQ(*world, "world:1007 (generator " + std::to_string(kWorldGeneratorVersion) + ")");
  auto builtin = scenario_identity("or-case");
  ASSERT_TRUE(builtin);
  EXPECT_EQ(*builtin, builtin_scenario_text("or-case"));
  EXPECT_FALSE(scenario_identity("/nonexistent/scene.toml"));
}

// What varies stays within the ranges the family states (world_family.hpp), over 40 worlds.
TEST(WorldFamily, EveryWorldIsWithinTheStatedRanges) {
  std::size_t with_steel = 0, with_instrument = 0;
  double fastest = 0.0, fastest_turn = 0.0;
  ASSERT_EQ(train_worlds().size(), 40u);
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const Scene* w = &train_worlds()[seed - 1];
    std::size_t steel = 0;
    for (const DistorterSpec& d : w->distorters) {
      if (d.name.starts_with("retractor") || d.name.starts_with("clamp")) {
        ++steel;
        const Pose p = d.T_world_distorter.pose_at(0.0);
        EXPECT_EQ(translation_distance_mm(p, d.T_world_distorter.pose_at(300.0)), 0.0) << d.name;  // static
        // 150-300 mm, or moved out from where it was drawn to clear a sensor or the emitter.
        const double r = (p.translation() - kCentre).norm();
        EXPECT_GE(r, 120.0) << seed << " " << d.name;
        EXPECT_LE(r, 400.0) << seed << " " << d.name;
        const double mu_r = std::visit([](const auto& s) { return s.mu_r; }, d.shape);
        EXPECT_GE(mu_r, 50.0);
        EXPECT_LE(mu_r, 1000.0);
      }
      if (d.name == "steel rod") {
        for (double t = 62.0; t < 600.0; t += 1.0) {
          if ((d.T_world_distorter.pose_at(t).translation() - kCentre).norm() < 300.0) {
            ++with_instrument;
            break;
          }
        }
      }
    }
    EXPECT_LE(steel, 4u);
    with_steel += steel > 0 ? 1 : 0;
    const Trajectory& path = tool(*w, "Stylus").T_world_tool;
    for (double t = 62.0; t < 599.0; t += 0.02) {
      const Pose a = path.pose_at(t), b = path.pose_at(t + 0.01);
      fastest = std::max(fastest, translation_distance_mm(a, b) / 0.01);
      fastest_turn = std::max(fastest_turn, rotation_distance_deg(a, b) / 0.01);
    }
  }
  EXPECT_GT(with_steel, 20u);      // most worlds have steel near the site
  EXPECT_GT(with_instrument, 15u);  // and an instrument brought in
  // Fast hands, as the issue asks (up to 500 mm/s and 180 deg/s), not faster.
  EXPECT_GT(fastest, 350.0);
  EXPECT_LT(fastest, 550.0);
  EXPECT_GT(fastest_turn, 100.0);
  EXPECT_LT(fastest_turn, 200.0);
}

// ---- generator 2 -------------------------------------------------------------------------

/// Points of every EM sensor's path over [0, 600] s, every `step_s` (world frame, mm).
std::vector<Eigen::Vector3d> sensor_path(const Scene& s, double step_s) {
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i * step_s <= 600.0; ++i) {
    for (const ToolSpec& t : s.tools) {
      const Pose T_world_tool = t.T_world_tool.pose_at(i * step_s);
      for (const EmSensorSpec& sensor : t.em_sensors) out.push_back(T_world_tool * sensor.T_tool_sensor.translation());
    }
  }
  return out;
}

bool is_static_steel(const DistorterSpec& d) {
  return d.name.find("retractor") != std::string::npos || d.name.find("clamp") != std::string::npos;
}

TEST(WorldFamily, GeneratorTwoKeepsGeneratorOnesNavigation) {
  // Known answer from generator 1 (`hybridtrack simulate --scenario world:7`, optical.csv,
  // true pose of the stylus in the optical frame): the v1 draws are drawn as before.
  auto w = generate_world(7);
  ASSERT_TRUE(w);
  const Pose T_opt_world = w->T_world_opt.inverse();
  const Pose at_80 = T_opt_world * tool(*w, "Stylus").T_world_tool.pose_at(80.0);
  const Pose at_95 = T_opt_world * tool(*w, "Stylus").T_world_tool.pose_at(95.0);
  EXPECT_LT((at_80.translation() - Eigen::Vector3d(-41.3861, -60.9014, 1480.7773)).norm(), 1e-3);
  EXPECT_LT((at_95.translation() - Eigen::Vector3d(-37.4630, 5.3515, 1409.6526)).norm(), 1e-3);
  EXPECT_NEAR(std::abs(at_80.rotation().w()), 0.3071819, 1e-6);
}

TEST(WorldFamily, EveryWorldsDevicesAreWithinTheStatedRanges) {
  auto or_case = load_scenario("or-case");
  ASSERT_TRUE(or_case);
  std::size_t gaussian = 0, bursts = 0, bent = 0;
  std::vector<double> em_latencies;
  ASSERT_EQ(train_worlds().size(), 40u);
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const Scene* w = &train_worlds()[seed - 1];
    const OpticalTrackerConfig& o = w->optical;
    ASSERT_TRUE(o.stated_latency_s.has_value());
    EXPECT_EQ(*o.stated_latency_s, 0.020);
    EXPECT_LE(std::abs(o.latency_s - 0.020), 0.010 + 1e-12) << seed;
    EXPECT_GE(o.latency_jitter_s, 0.0);
    EXPECT_LE(o.latency_jitter_s, 0.003);
    const EmDeviceSpec& em = w->em;
    EXPECT_GE(em.latency_s, 0.005);
    EXPECT_LE(em.latency_s, 0.040);
    EXPECT_GE(em.latency_jitter_s, 0.0);
    EXPECT_LE(em.latency_jitter_s, 0.005);
    EXPECT_GE(em.position_noise_mm, 0.7 * or_case->em.position_noise_mm);
    EXPECT_LE(em.position_noise_mm, 1.8 * or_case->em.position_noise_mm);
    if (em.noise_tail_dof == 0.0) {
      ++gaussian;
    } else {
      EXPECT_GE(em.noise_tail_dof, 3.0) << seed;
      EXPECT_LE(em.noise_tail_dof, 30.0) << seed;
    }
    if (em.burst_rate_per_min > 0.0) {
      ++bursts;
      EXPECT_LE(em.burst_rate_per_min, 2.0);
      EXPECT_GE(em.burst_rate_per_min, 0.2);
      EXPECT_GE(em.burst_duration_s, 0.2);
      EXPECT_LE(em.burst_duration_s, 2.0);
      EXPECT_GE(em.burst_noise_factor, 5.0);
      EXPECT_LE(em.burst_noise_factor, 20.0);
    }
    EXPECT_LE(em.gain_drift_per_hour.cwiseAbs().maxCoeff(), 0.003);
    EXPECT_GT(em.gain_drift_per_hour.cwiseAbs().minCoeff(), 0.0);
    em_latencies.push_back(em.latency_s);

    const OpticalTool& stylus = *tool(*w, "Stylus").optical;
    const OpticalTool design = make_stylus_tool(stylus.id());
    std::size_t displaced = 0;
    for (std::size_t i = 0; i < stylus.led_count(); ++i) {
      EXPECT_EQ(stylus.p_leds_in_tool()[i], design.p_leds_in_tool()[i]);  // the tracker fits the design
      const double d = stylus.led_displacement_mm()[i].norm();
      if (d == 0.0) continue;
      ++displaced;
      EXPECT_GE(d, 0.3 - 1e-12);
      EXPECT_LE(d, 1.5 + 1e-12);
    }
    EXPECT_LE(displaced, 1u);
    bent += displaced;
    EXPECT_TRUE(SimulatedWorld::create(*w)) << seed;
  }
  // 30 %, 40 % and 30 % of 40 worlds: 12, 16 and 12 (binomial sd about 3).
  EXPECT_GE(gaussian, 4u);
  EXPECT_LE(gaussian, 22u);
  EXPECT_GE(bursts, 6u);
  EXPECT_LE(bursts, 26u);
  EXPECT_GE(bent, 4u);
  EXPECT_LE(bent, 22u);
  std::sort(em_latencies.begin(), em_latencies.end());
  EXPECT_EQ(std::adjacent_find(em_latencies.begin(), em_latencies.end()), em_latencies.end());  // all differ
}

TEST(WorldFamily, TheReferenceBreathesAndIsBumpedOnlyDuringNavigation) {
  auto or_case = load_scenario("or-case");
  ASSERT_TRUE(or_case);
  const Trajectory& table_borne = tool(*or_case, "Reference").T_world_tool;
  std::size_t breathing = 0, bumped = 0, still = 0;
  ASSERT_EQ(train_worlds().size(), 40u);
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const Scene* w = &train_worlds()[seed - 1];
    const ToolSpec& reference = tool(*w, "Reference");
    EXPECT_FALSE(reference.freehand_pairs);
    std::vector<double> bumps;
    for (const SceneEvent& e : w->events) {
      if (e.what.starts_with("reference tool bumped")) bumps.push_back(e.t_s);
    }
    double before_navigation = 0.0, overall = 0.0, turned = 0.0;
    for (double t = 0.0; t <= 600.0; t += 0.05) {
      const Pose a = reference.T_world_tool.pose_at(t), b = table_borne.pose_at(t);
      const double d = translation_distance_mm(a, b);
      if (t < 67.0) before_navigation = std::max(before_navigation, d);
      overall = std::max(overall, d);
      turned = std::max(turned, rotation_distance_rad(a, b));
    }
    EXPECT_LT(turned, 1e-9) << seed;  // breathing and bumps shift, they do not turn
    EXPECT_LE(before_navigation, 3.0 + 1e-9) << seed;
    EXPECT_LE(bumps.size(), 2u);
    for (const double t : bumps) {
      EXPECT_GE(t, 67.0);
      EXPECT_LE(t, 590.0);
    }
    EXPECT_LE(overall, 3.0 + 30.0 * static_cast<double>(bumps.size()) + 1e-9) << seed;
    if (before_navigation > 0.0) {
      ++breathing;
      EXPECT_GT(before_navigation, 0.45) << seed;  // the keys sit on the turning points
    }
    bumped += bumps.empty() ? 0 : 1;
    if (before_navigation == 0.0 && bumps.empty()) {
      ++still;
      EXPECT_EQ(overall, 0.0) << seed;  // or-case's own path
    }
  }
  EXPECT_GE(breathing, 10u);  // half of 40 (sd about 3)
  EXPECT_LE(breathing, 30u);
  EXPECT_GT(bumped, 10u);  // two thirds draw 1 or 2 bumps
  EXPECT_GT(still, 0u);
}

TEST(WorldFamily, StaticSteelClearsTheSensorsAndTheCloseSteelComesNear) {
  std::size_t close = 0, within_50 = 0;
  ASSERT_EQ(train_worlds().size(), 40u);
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    const Scene* w = &train_worlds()[seed - 1];
    const std::vector<Eigen::Vector3d> path = sensor_path(*w, 0.02);
    const Eigen::Vector3d emitter = w->T_world_em.pose_at(0.0).translation();
    std::size_t close_here = 0;
    for (const DistorterSpec& d : w->distorters) {
      if (!is_static_steel(d)) continue;
      double approach = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector3d& p : path) approach = std::min(approach, steel_surface_distance_mm(d, p));
      EXPECT_GE(approach, 29.0) << seed << " " << d.name;
      EXPECT_GE(steel_surface_distance_mm(d, emitter), 50.0 - 1e-9) << seed << " " << d.name;
      EXPECT_EQ(translation_distance_mm(d.T_world_distorter.pose_at(0.0), d.T_world_distorter.pose_at(500.0)), 0.0);
      if (!d.name.starts_with("close")) continue;
      ++close_here;
      EXPECT_LE(approach, 201.0) << seed << " " << d.name;
      within_50 += approach < 50.0 ? 1 : 0;
      const double mu_r = std::visit([](const auto& shape) { return shape.mu_r; }, d.shape);
      EXPECT_GE(mu_r, 50.0);
      EXPECT_LE(mu_r, 1000.0);
      if (const auto* rod = std::get_if<InducedRod>(&d.shape)) {
        EXPECT_GE(rod->length_mm, 60.0);
        EXPECT_LE(rod->length_mm, 200.0);
        EXPECT_GE(rod->diameter_mm, 3.0);
        EXPECT_LE(rod->diameter_mm, 12.0);
      } else {
        const double radius = std::get<InducedSphere>(d.shape).radius_mm;
        EXPECT_GE(radius, 5.0);
        EXPECT_LE(radius, 20.0);
      }
    }
    EXPECT_LE(close_here, 4u);
    close += close_here;
  }
  EXPECT_GT(close, 25u);     // about 2 per world drawn, a few left out
  EXPECT_GT(within_50, 5u);  // log-uniform 30-200 mm: 27 % of them nearer than 50 mm
}

TEST(WorldFamily, TestWorldsAreNotTrainWorlds) {
  std::vector<double> train, test;
  ASSERT_EQ(train_worlds().size(), 40u);
  for (std::uint64_t k = 0; k < 20; ++k) {
    const Scene* a = &train_worlds()[k];
    auto b = generate_world(kTestWorldFirst + k);
    ASSERT_TRUE(b);
    train.push_back(a->em.latency_s + a->optical.latency_s);
    test.push_back(b->em.latency_s + b->optical.latency_s);
  }
  for (const double t : test) EXPECT_EQ(std::count(train.begin(), train.end(), t), 0);
}

TEST(WorldFamily, AGeneratedWorldRunsWithFiniteReadings) {
  auto scene = generate_world(1003);
  ASSERT_TRUE(scene);
  auto world = SimulatedWorld::create(std::move(*scene));
  ASSERT_TRUE(world) << world.error().message;
  std::vector<EmReading> em;
  for (double t = 60.0; t < 70.0; t += 0.05) {
    world->em_cycle(t, em);
    for (const EmReading& r : em) {
      if (r.sample.status == TrackingStatus::Ok) {
        EXPECT_TRUE(r.sample.pose.translation().allFinite()) << t;
      }
    }
  }
}

}  // namespace
}  // namespace hybridtrack::sim
