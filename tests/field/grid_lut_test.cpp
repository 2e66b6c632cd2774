#include "hybridtrack/field/grid_lut.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <numeric>
#include <random>

#include "hybridtrack/core/pose.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::exp_so3;

using Field = std::function<Eigen::Vector3d(const Eigen::Vector3d&)>;

/// A calibration grid as in the paper: 5 x 5 x 5 nodes 50 mm apart (EM frame, mm).
struct GridSpec {
  Eigen::Vector3d origin_em_mm{-100.0, -120.0, -300.0};
  double spacing_mm = 50.0;
  GridCounts counts{5, 5, 5};
  double jitter_mm = 1.5;  ///< uniform placement error per axis, +-
};

/// One generated node: its lattice index and what the stylus there reported.
struct GeneratedNode {
  std::array<std::size_t, 3> ijk{};
  Eigen::Vector3d p_mag = Eigen::Vector3d::Zero();
};

/// Samples of the distortion `delta` at the grid nodes (generated i-fastest, optionally
/// shuffled): p_measured = node + jitter, p_reference = p_measured + delta(p_measured).
/// With `rotvec`, orientations too: q_reference = exp(rotvec(p_measured)) * q_measured.
FieldSamples grid_samples(std::mt19937_64& rng, const GridSpec& g, const Field& delta, const Field& rotvec = nullptr,
                          std::vector<GeneratedNode>* nodes = nullptr, bool shuffle = false) {
  std::uniform_real_distribution<double> jitter(-g.jitter_mm, g.jitter_mm);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  std::vector<GeneratedNode> gen;
  for (std::size_t k = 0; k < g.counts[2]; ++k) {
    for (std::size_t j = 0; j < g.counts[1]; ++j) {
      for (std::size_t i = 0; i < g.counts[0]; ++i) {
        const Eigen::Vector3d lattice =
            g.origin_em_mm +
            g.spacing_mm * Eigen::Vector3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
        const Eigen::Vector3d offset(jitter(rng), jitter(rng), jitter(rng));
        gen.push_back({{i, j, k}, lattice + offset});
      }
    }
  }
  if (shuffle) std::shuffle(gen.begin(), gen.end(), rng);
  FieldSamples s;
  for (const GeneratedNode& node : gen) {
    s.p_measured_em.push_back(node.p_mag);
    s.p_reference_em.push_back(node.p_mag + delta(node.p_mag));
    if (rotvec) {
      const Eigen::Quaterniond q_meas =
          Pose::from_rotation_vector(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)), Eigen::Vector3d::Zero())
              ->rotation();
      const Eigen::Quaterniond q_corr =
          Pose::from_rotation_vector(rotvec(node.p_mag), Eigen::Vector3d::Zero())->rotation();
      s.q_measured_em.push_back(q_meas);
      s.q_reference_em.push_back(q_corr * q_meas);
    }
  }
  if (nodes != nullptr) *nodes = gen;
  return s;
}

/// Uniform random points inside the lattice box of `g`.
std::vector<Eigen::Vector3d> interior_points(std::mt19937_64& rng, const GridSpec& g, std::size_t n) {
  std::vector<Eigen::Vector3d> out;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (std::size_t m = 0; m < n; ++m) {
    Eigen::Vector3d p;
    for (int a = 0; a < 3; ++a) {
      p(a) = g.origin_em_mm(a) + unit(rng) * g.spacing_mm * static_cast<double>(g.counts[a] - 1);
    }
    out.push_back(p);
  }
  return out;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

const Eigen::Matrix3d kA = (Eigen::Matrix3d() << 0.02, -0.01, 0.015, 0.005, 0.03, -0.02, -0.01, 0.01, 0.025).finished();
const Eigen::Vector3d kB(3.0, -2.0, 5.0);

Eigen::Vector3d linear_field(const Eigen::Vector3d& p) {
  return kA * p + kB;
}

/// A smooth nonlinear distortion of about 8 mm with a 500 mm wavelength (EM frame, mm).
Eigen::Vector3d wavy_field(const Eigen::Vector3d& p) {
  const double k = 2.0 * M_PI / 500.0;
  return 8.0 * Eigen::Vector3d(std::sin(k * p.x() + 0.3) * std::cos(k * p.y()),
                               std::sin(k * p.y()) * std::cos(k * p.z() + 1.0),
                               std::cos(k * p.x()) * std::sin(k * p.z()));
}

/// A smooth rotation-vector field of up to about 8 degrees and a 600 mm wavelength (EM frame, rad).
Eigen::Vector3d wavy_rotation(const Eigen::Vector3d& p) {
  const double k = 2.0 * M_PI / 600.0;
  return 0.08 * Eigen::Vector3d(std::sin(k * p.x()) + 0.5, std::cos(k * p.y()) * std::sin(k * p.z()),
                                std::sin(k * (p.x() + p.y())));
}

// --- the paper's equations ---------------------------------------------------------------

TEST(GridLut, PaperEquationsTwoAndThreeTermByTerm) {
  // Registration T_opt_em = (R, T): the optical tracker sees the true position, the EM
  // tracker a distorted one. The reference of eq. (2) is R^T (P_opt - T).
  const Pose T_opt_em = *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -0.2, 1.1), Eigen::Vector3d(400, -150, -1200));
  const Eigen::Matrix3d R = T_opt_em.rotation_matrix();
  const Eigen::Vector3d& T = T_opt_em.translation();
  std::mt19937_64 rng(41);
  GridSpec g;
  std::vector<GeneratedNode> gen;
  FieldSamples s = grid_samples(rng, g, wavy_field, nullptr, &gen, /*shuffle=*/true);
  std::vector<Eigen::Vector3d> P_opt(s.size());
  for (std::size_t m = 0; m < s.size(); ++m) {
    // The stylus tip truly sits at p_true (EM frame); the EM tracker reports P_mag.
    const Eigen::Vector3d p_true_em = s.p_measured_em[m] + wavy_field(s.p_measured_em[m]);
    P_opt[m] = R * p_true_em + T;
    s.p_reference_em[m] = R.transpose() * (P_opt[m] - T);
  }
  auto lut = fit_grid_lut(s);
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->counts(), (GridCounts{5, 5, 5}));
  EXPECT_EQ(lut->node_count(), 125u);
  EXPECT_LT((lut->origin_em_mm() - g.origin_em_mm).norm(), 0.5);
  EXPECT_FALSE(lut->corrects_orientation());
  const NearestNodeModel nearest = lut->nearest();
  const TrilinearModel trilinear = lut->trilinear();
  for (std::size_t m = 0; m < s.size(); ++m) {
    const auto [i, j, k] = gen[m].ijk;
    const std::size_t node = lut->node_index(i, j, k);
    ASSERT_EQ(node, i + 5 * (j + 5 * k));  // i fastest
    const Eigen::Vector3d& P_mag = s.p_measured_em[m];
    EXPECT_EQ(lut->p_mag_em_mm()[node], P_mag) << "node " << node;
    // eq. (2): Delta = R^T (P_opt - T) - P_mag.
    const Eigen::Vector3d delta = R.transpose() * (P_opt[m] - T) - P_mag;
    EXPECT_LT((lut->delta_em_mm()[node] - delta).norm(), 1e-12) << "node " << node;
    // eq. (3) with the closest node: P' = R (P_mag + Delta) + T reproduces P_opt.
    const Eigen::Vector3d P_corrected = R * (P_mag + nearest.position_offset(P_mag)) + T;
    EXPECT_LT((P_corrected - P_opt[m]).norm(), 1e-9) << "node " << node;
    // The trilinear reading returns Delta_ijk on the lattice position itself.
    EXPECT_LT((trilinear.position_offset(lut->node_position_em_mm(i, j, k)) - delta).norm(), 1e-9);
  }
}

TEST(GridLut, VolumeIsTheLatticeBoxAndMethodsAreNamed) {
  std::mt19937_64 rng(42);
  GridSpec g;
  g.jitter_mm = 0.0;
  auto lut = fit_grid_lut(grid_samples(rng, g, linear_field));
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_LT((lut->volume().min_mm - g.origin_em_mm).norm(), 1e-9);
  EXPECT_LT((lut->volume().max_mm - (g.origin_em_mm + Eigen::Vector3d::Constant(200.0))).norm(), 1e-9);
  EXPECT_DOUBLE_EQ(lut->spacing_mm(), 50.0);
  EXPECT_LT(lut->max_placement_mm(), 1e-9);
  const std::unique_ptr<FieldModel> nearest = std::make_unique<NearestNodeModel>(lut->nearest());
  const std::unique_ptr<FieldModel> trilinear = std::make_unique<TrilinearModel>(lut->trilinear());
  EXPECT_EQ(nearest->method(), "nearest");
  EXPECT_EQ(trilinear->method(), "trilinear");
  EXPECT_EQ(nearest->volume().max_mm, lut->volume().max_mm);
  EXPECT_EQ(trilinear->volume().min_mm, lut->volume().min_mm);
}

// --- accuracy on known fields -------------------------------------------------------------

TEST(GridLut, TrilinearReproducesALinearFieldUpToThePlacementError) {
  std::mt19937_64 rng(43);
  GridSpec g;  // +-1.5 mm placement
  auto lut = fit_grid_lut(grid_samples(rng, g, linear_field, nullptr, nullptr, /*shuffle=*/true));
  ASSERT_TRUE(lut) << lut.error().message;
  const TrilinearModel trilinear = lut->trilinear();
  const NearestNodeModel nearest = lut->nearest();
  const double norm_A = kA.jacobiSvd().singularValues()(0);
  // Delta_ijk is A P_mag + b, attributed to the lattice position: off by A (lattice - P_mag)
  // at each node, and a convex combination of those in between.
  const double trilinear_bound = norm_A * lut->max_placement_mm() + 1e-9;
  const double nearest_bound = norm_A * (g.spacing_mm * std::sqrt(3.0) / 2.0 + lut->max_placement_mm()) + 1e-9;
  ASSERT_GT(lut->max_placement_mm(), 0.5);
  double trilinear_max = 0.0;
  double nearest_max = 0.0;
  for (const Eigen::Vector3d& p : interior_points(rng, g, 3000)) {
    const Eigen::Vector3d truth = linear_field(p);
    const double e_tri = (trilinear.position_offset(p) - truth).norm();
    const double e_near = (nearest.position_offset(p) - truth).norm();
    EXPECT_LE(e_tri, trilinear_bound);
    EXPECT_LE(e_near, nearest_bound);
    trilinear_max = std::max(trilinear_max, e_tri);
    nearest_max = std::max(nearest_max, e_near);
  }
  EXPECT_GT(nearest_max, 5.0 * trilinear_max) << "nearest " << nearest_max << " trilinear " << trilinear_max;
  EXPECT_GT(nearest_max, 0.5 * norm_A * g.spacing_mm);
}

TEST(GridLut, TrilinearIsExactForALinearFieldWithoutPlacementError) {
  std::mt19937_64 rng(44);
  GridSpec g;
  g.jitter_mm = 0.0;
  g.spacing_mm = 20.0;
  g.counts = {4, 3, 6};  // not a cube, so a mixed-up axis order shows
  GridLutOptions options;
  options.spacing_mm = 20.0;
  auto lut = fit_grid_lut(grid_samples(rng, g, linear_field, nullptr, nullptr, /*shuffle=*/true), options);
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->counts(), (GridCounts{4, 3, 6}));
  const TrilinearModel trilinear = lut->trilinear();
  const NearestNodeModel nearest = lut->nearest();
  double nearest_max = 0.0;
  for (const Eigen::Vector3d& p : interior_points(rng, g, 2000)) {
    EXPECT_LT((trilinear.position_offset(p) - linear_field(p)).norm(), 1e-9);
    nearest_max = std::max(nearest_max, (nearest.position_offset(p) - linear_field(p)).norm());
  }
  EXPECT_GT(nearest_max, 0.1);
}

TEST(GridLut, TrilinearBeatsNearestOnASmoothNonlinearField) {
  std::mt19937_64 rng(45);
  GridSpec g;
  auto lut = fit_grid_lut(grid_samples(rng, g, wavy_field));
  ASSERT_TRUE(lut) << lut.error().message;
  const TrilinearModel trilinear = lut->trilinear();
  const NearestNodeModel nearest = lut->nearest();
  double before = 0.0;
  double sq_tri = 0.0;
  double sq_near = 0.0;
  const std::vector<Eigen::Vector3d> points = interior_points(rng, g, 3000);
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d truth = wavy_field(p);
    before += truth.squaredNorm();
    sq_tri += (trilinear.position_offset(p) - truth).squaredNorm();
    sq_near += (nearest.position_offset(p) - truth).squaredNorm();
  }
  const double n = static_cast<double>(points.size());
  const double rms_before = std::sqrt(before / n);
  const double rms_tri = std::sqrt(sq_tri / n);
  const double rms_near = std::sqrt(sq_near / n);
  EXPECT_GT(rms_before, 4.0);
  EXPECT_LT(rms_tri, 0.1 * rms_before) << rms_tri;
  EXPECT_LT(rms_tri, 0.35 * rms_near) << "trilinear " << rms_tri << " nearest " << rms_near;
}

TEST(GridLut, OutsideTheLatticeTheBorderValueIsUsedAndNanPropagates) {
  std::mt19937_64 rng(46);
  GridSpec g;
  auto lut = fit_grid_lut(grid_samples(rng, g, wavy_field));
  ASSERT_TRUE(lut) << lut.error().message;
  const Eigen::Vector3d far_below = g.origin_em_mm - Eigen::Vector3d(1e4, 3e3, 1e9);
  const Eigen::Vector3d corner = lut->delta_em_mm()[lut->node_index(0, 0, 0)];
  EXPECT_LT((lut->trilinear().position_offset(far_below) - corner).norm(), 1e-12);
  EXPECT_LT((lut->nearest().position_offset(far_below) - corner).norm(), 1e-12);
  // Beyond the top face of the box the value is that on the face.
  const Eigen::Vector3d on_face = g.origin_em_mm + Eigen::Vector3d(60.0, 110.0, 200.0);
  const Eigen::Vector3d above = g.origin_em_mm + Eigen::Vector3d(60.0, 110.0, 900.0);
  EXPECT_LT((lut->trilinear().position_offset(above) - lut->trilinear().position_offset(on_face)).norm(), 1e-12);
  const Eigen::Vector3d nan_point(0.0, std::nan(""), 0.0);
  EXPECT_TRUE(lut->trilinear().position_offset(nan_point).hasNaN());
  EXPECT_TRUE(lut->nearest().position_offset(nan_point).hasNaN());
  // No orientations: no rotation correction.
  EXPECT_FALSE(lut->trilinear().corrects_orientation());
  EXPECT_EQ(lut->trilinear().rotation_correction(g.origin_em_mm), Eigen::Vector3d::Zero());
  EXPECT_TRUE(lut->rotation_correction_em_rad().empty());
}

// --- orientation --------------------------------------------------------------------------

TEST(GridLut, SmoothRotationFieldIsCorrected) {
  std::mt19937_64 rng(47);
  GridSpec g;
  FieldSamples s = grid_samples(rng, g, wavy_field, wavy_rotation);
  // q and -q are the same rotation: the stored correction must not depend on the sign.
  for (std::size_t m = 0; m < s.size(); m += 3) s.q_measured_em[m].coeffs() *= -1.0;
  for (std::size_t m = 1; m < s.size(); m += 4) s.q_reference_em[m].coeffs() *= -1.0;
  auto lut = fit_grid_lut(s);
  ASSERT_TRUE(lut) << lut.error().message;
  ASSERT_TRUE(lut->corrects_orientation());
  ASSERT_EQ(lut->rotation_correction_em_rad().size(), 125u);
  for (std::size_t node = 0; node < 125; ++node) {
    const Eigen::Vector3d& p_mag = lut->p_mag_em_mm()[node];
    EXPECT_LT((lut->rotation_correction_em_rad()[node] - wavy_rotation(p_mag)).norm(), 1e-9) << "node " << node;
  }
  const TrilinearModel trilinear = lut->trilinear();
  const NearestNodeModel nearest = lut->nearest();
  EXPECT_TRUE(trilinear.corrects_orientation());
  EXPECT_TRUE(nearest.corrects_orientation());
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  double before = 0.0;
  double after_tri = 0.0;
  double after_near = 0.0;
  const std::vector<Eigen::Vector3d> points = interior_points(rng, g, 2000);
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Quaterniond q_measured = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
    const Eigen::Quaterniond q_true = exp_so3(wavy_rotation(p)) * q_measured;
    const Eigen::Quaterniond q_tri = exp_so3(trilinear.rotation_correction(p)) * q_measured;
    const Eigen::Quaterniond q_near = exp_so3(nearest.rotation_correction(p)) * q_measured;
    before += q_true.angularDistance(q_measured);
    after_tri += q_true.angularDistance(q_tri);
    after_near += q_true.angularDistance(q_near);
  }
  const double n = static_cast<double>(points.size());
  EXPECT_GT(before / n, deg_to_rad(3.0));
  EXPECT_LT(after_tri, 0.08 * before) << "mean after " << rad_to_deg(after_tri / n) << " deg";
  EXPECT_LT(after_near, 0.3 * before);
  EXPECT_LT(after_tri, 0.4 * after_near);
}

// --- refused input ------------------------------------------------------------------------

class GridLutErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937_64 rng(48);
    GridSpec g;
    g.jitter_mm = 0.0;  // keeps the distances in the messages exact
    samples = grid_samples(rng, g, linear_field, wavy_rotation);
  }
  static std::size_t sample_of(std::size_t i, std::size_t j, std::size_t k) { return i + 5 * (j + 5 * k); }
  void erase(std::size_t m) {
    samples.p_measured_em.erase(samples.p_measured_em.begin() + static_cast<std::ptrdiff_t>(m));
    samples.p_reference_em.erase(samples.p_reference_em.begin() + static_cast<std::ptrdiff_t>(m));
    samples.q_measured_em.erase(samples.q_measured_em.begin() + static_cast<std::ptrdiff_t>(m));
    samples.q_reference_em.erase(samples.q_reference_em.begin() + static_cast<std::ptrdiff_t>(m));
  }
  FieldSamples samples;
};

TEST_F(GridLutErrors, TheUntouchedSetFits) {
  auto lut = fit_grid_lut(samples);
  ASSERT_TRUE(lut) << lut.error().message;
}

TEST_F(GridLutErrors, MissingNodeIsNamed) {
  erase(sample_of(2, 3, 1));
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_EQ(lut.error().code, ErrorCode::NotFound);
  EXPECT_TRUE(contains(lut.error().message, "grid node (2, 3, 1) at (0.000, 30.000, -250.000) mm has no sample"))
      << lut.error().message;
}

TEST_F(GridLutErrors, MissingNodeIsFoundEvenWithADuplicateElsewhereFillingTheCount) {
  // Node (0, 0, 0)'s sample is gone and node (4, 4, 4) has two: the count is still 125.
  samples.p_measured_em[sample_of(0, 0, 0)] = samples.p_measured_em[sample_of(4, 4, 4)];
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "samples 0 and 124 both fall on grid node (4, 4, 4)"))
      << lut.error().message;
}

TEST_F(GridLutErrors, DuplicateNodeIsNamed) {
  samples.p_measured_em.push_back(samples.p_measured_em[sample_of(1, 4, 2)] + Eigen::Vector3d(0.5, -0.3, 0.2));
  samples.p_reference_em.push_back(samples.p_reference_em[sample_of(1, 4, 2)]);
  samples.q_measured_em.push_back(samples.q_measured_em[sample_of(1, 4, 2)]);
  samples.q_reference_em.push_back(samples.q_reference_em[sample_of(1, 4, 2)]);
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "samples 71 and 125 both fall on grid node (1, 4, 2)"))
      << lut.error().message;
}

TEST_F(GridLutErrors, SampleTooFarFromItsNodeIsNamedWithItsDistance) {
  // 14 mm off along x also moves the fitted origin by 14 / 125 mm: 13.888 mm from the node.
  samples.p_measured_em[sample_of(2, 2, 2)] += Eigen::Vector3d(14.0, 0.0, 0.0);
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message,
                       "sample 62 at (14.000, -20.000, -200.000) mm is 13.888 mm from its grid "
                       "node (2, 2, 2)"))
      << lut.error().message;
  EXPECT_TRUE(contains(lut.error().message, "limit 12.500 mm")) << lut.error().message;
  // A wider limit accepts it; a tighter one refuses ordinary placement error.
  EXPECT_TRUE(fit_grid_lut(samples, GridLutOptions{.spacing_mm = 50.0, .max_node_distance_mm = 20.0}));
  std::mt19937_64 rng(49);
  const FieldSamples jittered = grid_samples(rng, GridSpec{}, linear_field);
  EXPECT_TRUE(fit_grid_lut(jittered, GridLutOptions{.spacing_mm = 50.0, .max_node_distance_mm = 3.0}));
  auto tight = fit_grid_lut(jittered, GridLutOptions{.spacing_mm = 50.0, .max_node_distance_mm = 0.5});
  ASSERT_FALSE(tight);
  EXPECT_TRUE(contains(tight.error().message, "(limit 0.500 mm)")) << tight.error().message;
}

TEST(GridLutInput, OneNodeAlongAnAxisIsRefused) {
  std::mt19937_64 rng(50);
  GridSpec g;
  g.counts = {5, 5, 1};
  auto lut = fit_grid_lut(grid_samples(rng, g, linear_field));
  ASSERT_FALSE(lut);
  EXPECT_EQ(lut.error().code, ErrorCode::Degenerate);
  EXPECT_TRUE(contains(lut.error().message, "1 grid node(s) along z")) << lut.error().message;
}

TEST_F(GridLutErrors, NanIsNamed) {
  samples.p_reference_em[17].y() = std::nan("");
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "reference position of sample 17 is (")) << lut.error().message;
  samples.p_reference_em[17].y() = 0.0;
  const double x3 = samples.p_measured_em[3].x();
  samples.p_measured_em[3].x() = std::numeric_limits<double>::infinity();
  lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "measured position of sample 3 is (inf")) << lut.error().message;
  samples.p_measured_em[3].x() = x3;
  samples.q_reference_em[9].w() = std::nan("");
  lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "reference orientation of sample 9 has a NaN")) << lut.error().message;
  samples.q_reference_em[9].coeffs() << 0.0, 0.0, 0.0, 1.2;
  lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "reference orientation of sample 9 has norm 1.2")) << lut.error().message;
}

TEST_F(GridLutErrors, SizeMismatchIsNamed) {
  samples.p_reference_em.pop_back();
  auto lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "125 measured positions but 124 reference positions"))
      << lut.error().message;
  samples.p_reference_em.push_back(samples.p_measured_em.back());
  samples.q_reference_em.pop_back();
  lut = fit_grid_lut(samples);
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "125 samples but 125 measured and 124 reference orientations"))
      << lut.error().message;
  samples.q_measured_em.clear();
  samples.q_reference_em.clear();
  EXPECT_TRUE(fit_grid_lut(samples));  // positions only
}

TEST_F(GridLutErrors, BadOptionsAndEmptyInputAreRefused) {
  auto lut = fit_grid_lut(samples, GridLutOptions{.spacing_mm = 0.0});
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "grid spacing 0 mm")) << lut.error().message;
  lut = fit_grid_lut(samples, GridLutOptions{.spacing_mm = 50.0, .max_node_distance_mm = -1.0});
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "largest node distance -1 mm")) << lut.error().message;
  lut = fit_grid_lut(FieldSamples{});
  ASSERT_FALSE(lut);
  EXPECT_TRUE(contains(lut.error().message, "no calibration samples")) << lut.error().message;
}

TEST(GridLutFromNodes, RoundTripsTheNodeArraysAndRefusesBadSizes) {
  std::mt19937_64 rng(51);
  auto lut = fit_grid_lut(grid_samples(rng, GridSpec{}, wavy_field, wavy_rotation));
  ASSERT_TRUE(lut) << lut.error().message;
  const auto copy = [](std::span<const Eigen::Vector3d> v) { return std::vector<Eigen::Vector3d>(v.begin(), v.end()); };
  auto rebuilt = GridLut::from_nodes(lut->origin_em_mm(), lut->spacing_mm(), lut->counts(), copy(lut->p_mag_em_mm()),
                                     copy(lut->delta_em_mm()), copy(lut->rotation_correction_em_rad()));
  ASSERT_TRUE(rebuilt) << rebuilt.error().message;
  EXPECT_DOUBLE_EQ(rebuilt->max_placement_mm(), lut->max_placement_mm());
  const Eigen::Vector3d p(-13.0, 7.0, -222.0);
  EXPECT_EQ(rebuilt->trilinear().position_offset(p), lut->trilinear().position_offset(p));
  EXPECT_EQ(rebuilt->trilinear().rotation_correction(p), lut->trilinear().rotation_correction(p));

  auto short_delta = GridLut::from_nodes(lut->origin_em_mm(), 50.0, lut->counts(), copy(lut->p_mag_em_mm()),
                                         std::vector<Eigen::Vector3d>(124, Eigen::Vector3d::Zero()), {});
  ASSERT_FALSE(short_delta);
  EXPECT_TRUE(contains(short_delta.error().message, "5 x 5 x 5 = 125 nodes has 125 measured positions, 124 offsets"))
      << short_delta.error().message;
  auto flat = GridLut::from_nodes(lut->origin_em_mm(), 50.0, GridCounts{125, 1, 1}, copy(lut->p_mag_em_mm()),
                                  copy(lut->delta_em_mm()), {});
  ASSERT_FALSE(flat);
  EXPECT_TRUE(contains(flat.error().message, "1 node(s) along y")) << flat.error().message;
}

// --- filling missing nodes ----------------------------------------------------------------

/// A jittered 5 x 5 x 5 grid with a nonlinear field and orientations, samples in node order
/// (sample i + 5 (j + 5 k) is node (i, j, k)), from which nodes can be removed.
class GridLutFill : public ::testing::Test {
 protected:
  void SetUp() override {
    std::mt19937_64 rng(60);
    all = grid_samples(rng, GridSpec{}, wavy_field, wavy_rotation);
    ASSERT_EQ(all.size(), 125u);
  }
  static std::size_t node(std::size_t i, std::size_t j, std::size_t k) { return i + 5 * (j + 5 * k); }
  /// All samples but those of `removed` nodes.
  [[nodiscard]] FieldSamples without(const std::vector<std::size_t>& removed) const {
    FieldSamples s;
    for (std::size_t m = 0; m < all.size(); ++m) {
      if (std::find(removed.begin(), removed.end(), m) != removed.end()) continue;
      s.p_measured_em.push_back(all.p_measured_em[m]);
      s.p_reference_em.push_back(all.p_reference_em[m]);
      s.q_measured_em.push_back(all.q_measured_em[m]);
      s.q_reference_em.push_back(all.q_reference_em[m]);
    }
    return s;
  }
  /// Delta of the measured node `m` (eq. 2), by hand.
  [[nodiscard]] Eigen::Vector3d delta(std::size_t m) const { return all.p_reference_em[m] - all.p_measured_em[m]; }
  /// Rotation correction log(q_reference q_measured^-1) of the measured node `m`, by hand.
  [[nodiscard]] Eigen::Vector3d rotation(std::size_t m) const {
    const Eigen::Quaterniond q = all.q_reference_em[m] * all.q_measured_em[m].conjugate();
    return Pose::from_quaternion(q, Eigen::Vector3d::Zero())->rotation_vector();
  }
  static GridLutOptions fill() {
    GridLutOptions o;
    o.fill_missing_nodes = true;
    return o;
  }
  FieldSamples all;
};

TEST_F(GridLutFill, WithoutTheOptionAMissingNodeIsNotFoundAndNamed) {
  const FieldSamples s = without({node(2, 3, 1)});
  auto refused = fit_grid_lut(s);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().code, ErrorCode::NotFound);
  EXPECT_TRUE(contains(refused.error().message, "grid node (2, 3, 1)")) << refused.error().message;
  auto filled = fit_grid_lut(s, fill());
  ASSERT_TRUE(filled) << filled.error().message;
  EXPECT_EQ(filled->counts(), (GridCounts{5, 5, 5}));
}

TEST_F(GridLutFill, FullGridFillsNothing) {
  auto lut = fit_grid_lut(all, fill());
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->filled_node_count(), 0u);
  auto plain = fit_grid_lut(all);
  ASSERT_TRUE(plain) << plain.error().message;
  for (std::size_t m = 0; m < 125; ++m) EXPECT_EQ(lut->delta_em_mm()[m], plain->delta_em_mm()[m]);
}

TEST_F(GridLutFill, InteriorNodeGetsTheMeanOfItsSixNeighbours) {
  const std::size_t hole = node(2, 3, 1);
  auto lut = fit_grid_lut(without({hole}), fill());
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->filled_node_count(), 1u);
  const std::array<std::size_t, 6> neighbours{node(1, 3, 1), node(3, 3, 1), node(2, 2, 1),
                                              node(2, 4, 1), node(2, 3, 0), node(2, 3, 2)};
  Eigen::Vector3d mean_delta = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_rotation = Eigen::Vector3d::Zero();
  for (const std::size_t m : neighbours) {
    mean_delta += delta(m) / 6.0;
    mean_rotation += rotation(m) / 6.0;
  }
  const std::size_t l = lut->node_index(2, 3, 1);
  EXPECT_LT((lut->delta_em_mm()[l] - mean_delta).norm(), 1e-12);
  EXPECT_LT((lut->rotation_correction_em_rad()[l] - mean_rotation).norm(), 1e-12);
  // Its P_mag is its lattice position; a measured node keeps its own.
  EXPECT_LT((lut->p_mag_em_mm()[l] - lut->node_position_em_mm(2, 3, 1)).norm(), 1e-12);
  EXPECT_EQ(lut->p_mag_em_mm()[lut->node_index(1, 3, 1)], all.p_measured_em[node(1, 3, 1)]);
  // The mean differs from what was measured there: the fill does not see the removed sample.
  EXPECT_GT((lut->delta_em_mm()[l] - delta(hole)).norm(), 1e-3);
}

TEST_F(GridLutFill, CornerNodeGetsTheMeanOfItsThreeNeighbours) {
  auto lut = fit_grid_lut(without({node(4, 0, 4)}), fill());
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->filled_node_count(), 1u);
  EXPECT_EQ(lut->counts(), (GridCounts{5, 5, 5}));  // the corner still spans the box
  const Eigen::Vector3d mean_delta = (delta(node(3, 0, 4)) + delta(node(4, 1, 4)) + delta(node(4, 0, 3))) / 3.0;
  const Eigen::Vector3d mean_rotation =
      (rotation(node(3, 0, 4)) + rotation(node(4, 1, 4)) + rotation(node(4, 0, 3))) / 3.0;
  const std::size_t l = lut->node_index(4, 0, 4);
  EXPECT_LT((lut->delta_em_mm()[l] - mean_delta).norm(), 1e-12);
  EXPECT_LT((lut->rotation_correction_em_rad()[l] - mean_rotation).norm(), 1e-12);
  EXPECT_LT((lut->p_mag_em_mm()[l] - lut->node_position_em_mm(4, 0, 4)).norm(), 1e-12);
}

TEST_F(GridLutFill, AdjacentHolesInOneRoundUseOnlyMeasuredNeighbours) {
  // Both holes have measured neighbours, so both are filled in the first round, each from
  // its five measured neighbours (a node filled in a round counts from the next round on).
  auto lut = fit_grid_lut(without({node(2, 2, 2), node(3, 2, 2)}), fill());
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->filled_node_count(), 2u);
  const Eigen::Vector3d first = (delta(node(1, 2, 2)) + delta(node(2, 1, 2)) + delta(node(2, 3, 2)) +
                                 delta(node(2, 2, 1)) + delta(node(2, 2, 3))) / 5.0;
  const Eigen::Vector3d second = (delta(node(4, 2, 2)) + delta(node(3, 1, 2)) + delta(node(3, 3, 2)) +
                                  delta(node(3, 2, 1)) + delta(node(3, 2, 3))) / 5.0;
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(2, 2, 2)] - first).norm(), 1e-12);
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(3, 2, 2)] - second).norm(), 1e-12);
}

TEST_F(GridLutFill, NodeWithoutMeasuredNeighboursIsFilledInALaterRoundFromFilledOnes) {
  // The corner (0, 0, 0) and its three neighbours are missing: the neighbours are filled
  // first, from their measured neighbours, then the corner from their filled values.
  auto lut = fit_grid_lut(without({node(0, 0, 0), node(1, 0, 0), node(0, 1, 0), node(0, 0, 1)}), fill());
  ASSERT_TRUE(lut) << lut.error().message;
  EXPECT_EQ(lut->filled_node_count(), 4u);
  const Eigen::Vector3d x1 = (delta(node(2, 0, 0)) + delta(node(1, 1, 0)) + delta(node(1, 0, 1))) / 3.0;
  const Eigen::Vector3d y1 = (delta(node(1, 1, 0)) + delta(node(0, 2, 0)) + delta(node(0, 1, 1))) / 3.0;
  const Eigen::Vector3d z1 = (delta(node(1, 0, 1)) + delta(node(0, 1, 1)) + delta(node(0, 0, 2))) / 3.0;
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(1, 0, 0)] - x1).norm(), 1e-12);
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(0, 1, 0)] - y1).norm(), 1e-12);
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(0, 0, 1)] - z1).norm(), 1e-12);
  EXPECT_LT((lut->delta_em_mm()[lut->node_index(0, 0, 0)] - (x1 + y1 + z1) / 3.0).norm(), 1e-12);
  const Eigen::Vector3d rx1 = (rotation(node(2, 0, 0)) + rotation(node(1, 1, 0)) + rotation(node(1, 0, 1))) / 3.0;
  const Eigen::Vector3d ry1 = (rotation(node(1, 1, 0)) + rotation(node(0, 2, 0)) + rotation(node(0, 1, 1))) / 3.0;
  const Eigen::Vector3d rz1 = (rotation(node(1, 0, 1)) + rotation(node(0, 1, 1)) + rotation(node(0, 0, 2))) / 3.0;
  EXPECT_LT((lut->rotation_correction_em_rad()[lut->node_index(0, 0, 0)] - (rx1 + ry1 + rz1) / 3.0).norm(), 1e-12);
  EXPECT_LT((lut->p_mag_em_mm()[lut->node_index(0, 0, 0)] - lut->node_position_em_mm(0, 0, 0)).norm(), 1e-12);
}

}  // namespace
}  // namespace hybridtrack::field
