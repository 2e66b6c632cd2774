#include "hybridtrack/sim/occluders.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>

namespace hybridtrack::sim {
namespace {

// A vertical capsule: axis from the origin to (0, 0, 100) mm, radius 10 mm.
const Capsule kCapsule{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 100), 10.0};

TEST(Capsule, SegmentThroughTheCylinderBlocks) {
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(50, 0, 50)));
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 9.9, 50), Eigen::Vector3d(50, 9.9, 50)));
  // Oblique, crossing the axis between the caps.
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, -30, 0), Eigen::Vector3d(50, 30, 100)));
}

TEST(Capsule, SegmentPassingBesideMisses) {
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-50, 20, 50), Eigen::Vector3d(50, 20, 50)));
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-50, 0, 120), Eigen::Vector3d(50, 0, 120)));  // above the cap
}

TEST(Capsule, TangentSegmentDoesNotBlock) {
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-50, 10, 50), Eigen::Vector3d(50, 10, 50)));
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 9.999, 50), Eigen::Vector3d(50, 9.999, 50)));
}

TEST(Capsule, HemisphericalCapsCount) {
  // 5 mm above the top end: inside the cap (radius 10) though beyond the cylinder.
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 0, 105), Eigen::Vector3d(50, 0, 105)));
  // At (x, 0, 106) the cap spans |x| < 8; a segment at y = 8.5 passes sqrt(36 + 72.25) > 10 away.
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-50, 8.5, 106), Eigen::Vector3d(50, 8.5, 106)));
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 7.5, 106), Eigen::Vector3d(50, 7.5, 106)));
}

TEST(Capsule, SegmentEndingBeforeTheSolidDoesNotBlock) {
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(-10.5, 0, 50)));
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(-9.5, 0, 50)));
  // Order of the end points does not matter.
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(-10.5, 0, 50), Eigen::Vector3d(-50, 0, 50)));
}

TEST(Capsule, SegmentParallelToTheAxis) {
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(5, 0, -50), Eigen::Vector3d(5, 0, 150)));
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(15, 0, -50), Eigen::Vector3d(15, 0, 150)));
  // Parallel, inside the radius, but ending below the bottom cap.
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(5, 0, -50), Eigen::Vector3d(5, 0, -9)));
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(5, 0, -50), Eigen::Vector3d(5, 0, -8)));  // cap reaches z > -8.66
}

TEST(Capsule, SegmentInsideBlocksAndEmptySegmentDoesNot) {
  EXPECT_TRUE(kCapsule.blocks(Eigen::Vector3d(1, 1, 40), Eigen::Vector3d(-1, 2, 60)));
  EXPECT_FALSE(kCapsule.blocks(Eigen::Vector3d(1, 1, 40), Eigen::Vector3d(1, 1, 40)));
}

TEST(Capsule, DegenerateAxisIsASphere) {
  const Capsule sphere{Eigen::Vector3d(10, 20, 30), Eigen::Vector3d(10, 20, 30), 5.0};
  EXPECT_TRUE(sphere.blocks(Eigen::Vector3d(0, 24, 30), Eigen::Vector3d(20, 24, 30)));
  EXPECT_FALSE(sphere.blocks(Eigen::Vector3d(0, 25.5, 30), Eigen::Vector3d(20, 25.5, 30)));
}

TEST(SegmentDistance, KnownAnswers) {
  // Skew perpendicular segments 7 mm apart.
  EXPECT_NEAR(segment_segment_distance_mm(Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(1, 0, 0),
                                          Eigen::Vector3d(0, -1, 7), Eigen::Vector3d(0, 1, 7)),
              7.0, 1e-12);
  // Collinear, separated by a 3 mm gap.
  EXPECT_NEAR(segment_segment_distance_mm(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(5, 0, 0),
                                          Eigen::Vector3d(9, 0, 0)),
              3.0, 1e-12);
  // Closest points at end points: (1,0,0) and (4,4,0) -> 5.
  EXPECT_NEAR(segment_segment_distance_mm(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(4, 4, 0),
                                          Eigen::Vector3d(4, 9, 0)),
              5.0, 1e-12);
}

// An axis-aligned box 20 x 40 x 60 mm centred at the origin.
const Box kBox{Pose::identity(), Eigen::Vector3d(10, 20, 30)};

TEST(Box, SegmentThroughBlocksAndBesideMisses) {
  EXPECT_TRUE(kBox.blocks(Eigen::Vector3d(-50, 0, 0), Eigen::Vector3d(50, 0, 0)));
  EXPECT_TRUE(kBox.blocks(Eigen::Vector3d(-50, -50, -50), Eigen::Vector3d(50, 50, 50)));  // diagonal
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 25, 0), Eigen::Vector3d(50, 25, 0)));
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 0, 31), Eigen::Vector3d(50, 0, 31)));
}

TEST(Box, GrazingAFaceOrAnEdgeDoesNotBlock) {
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 20, 0), Eigen::Vector3d(50, 20, 0)));    // in the y = 20 face
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 20, 30), Eigen::Vector3d(50, 20, 30)));  // along an edge
  EXPECT_TRUE(kBox.blocks(Eigen::Vector3d(-50, 19.99, 0), Eigen::Vector3d(50, 19.99, 0)));
}

TEST(Box, SegmentEndingBeforeTheBoxDoesNotBlock) {
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 0, 0), Eigen::Vector3d(-10.5, 0, 0)));
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(-50, 0, 0), Eigen::Vector3d(-10, 0, 0)));  // ends on the face
  EXPECT_TRUE(kBox.blocks(Eigen::Vector3d(-50, 0, 0), Eigen::Vector3d(-9.5, 0, 0)));
  EXPECT_TRUE(kBox.blocks(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(50, 0, 0)));  // starts inside
  EXPECT_FALSE(kBox.blocks(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 0)));  // empty segment
}

TEST(Box, RotatedBoxUsesItsOwnFrame) {
  // A 20 mm cube turned 45 deg about z: its corners reach 14.14 mm along world x.
  const Box cube{*Pose::from_rotation_vector(Eigen::Vector3d(0, 0, std::numbers::pi / 4.0), Eigen::Vector3d::Zero()),
                 Eigen::Vector3d(10, 10, 10)};
  const Box unrotated{Pose::identity(), Eigen::Vector3d(10, 10, 10)};
  const Eigen::Vector3d from(12, -50, 0);
  const Eigen::Vector3d to(12, 50, 0);
  EXPECT_TRUE(cube.blocks(from, to));
  EXPECT_FALSE(unrotated.blocks(from, to));
  EXPECT_FALSE(cube.blocks(Eigen::Vector3d(14.5, -50, 0), Eigen::Vector3d(14.5, 50, 0)));
  // Translated as well: the same test moved by (100, 200, 300).
  const Box moved{
      *Pose::from_rotation_vector(Eigen::Vector3d(0, 0, std::numbers::pi / 4.0), Eigen::Vector3d(100, 200, 300)),
      Eigen::Vector3d(10, 10, 10)};
  const Eigen::Vector3d shift(100, 200, 300);
  EXPECT_TRUE(moved.blocks(from + shift, to + shift));
  EXPECT_FALSE(moved.blocks(from, to));
}

TEST(Occluder, VariantAndListDispatch) {
  const std::array<Occluder, 2> scene{
      Occluder{kCapsule}, Occluder{Box{*Pose::from_rotation_vector(Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 500)),
                                       Eigen::Vector3d(10, 10, 10)}}};
  EXPECT_TRUE(blocks(scene[0], Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(50, 0, 50)));
  EXPECT_FALSE(blocks(scene[1], Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(50, 0, 50)));
  EXPECT_TRUE(any_blocks(scene, Eigen::Vector3d(-50, 0, 500), Eigen::Vector3d(50, 0, 500)));
  EXPECT_FALSE(any_blocks(scene, Eigen::Vector3d(-50, 0, 300), Eigen::Vector3d(50, 0, 300)));
  EXPECT_FALSE(any_blocks({}, Eigen::Vector3d(-50, 0, 50), Eigen::Vector3d(50, 0, 50)));
}

}  // namespace
}  // namespace hybridtrack::sim
