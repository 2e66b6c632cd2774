#include "hybridtrack/sim/world_family.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <variant>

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
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    auto w = generate_world(seed);
    ASSERT_TRUE(w) << seed << ": " << w.error().message;
    std::size_t steel = 0;
    for (const DistorterSpec& d : w->distorters) {
      if (d.name.starts_with("retractor") || d.name.starts_with("clamp")) {
        ++steel;
        const Pose p = d.T_world_distorter.pose_at(0.0);
        EXPECT_EQ(translation_distance_mm(p, d.T_world_distorter.pose_at(300.0)), 0.0) << d.name;  // static
        const double r = (p.translation() - kCentre).norm();
        EXPECT_GE(r, 150.0 - 1e-9) << seed << " " << d.name;
        EXPECT_LE(r, 300.0 + 1e-9) << seed << " " << d.name;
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
