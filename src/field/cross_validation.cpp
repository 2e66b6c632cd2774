#include "hybridtrack/field/cross_validation.hpp"

#include <cstdint>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <utility>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::field {
namespace {

bool all_finite(const Eigen::Vector3d& v) {
  return v.allFinite();
}

bool quaternion_ok(const Eigen::Quaterniond& q) {
  return q.coeffs().allFinite() && std::abs(q.norm() - 1.0) <= kTextRotationTolerance;
}

/// Angle (deg) of the rotation between two unit quaternions.
double angle_between_deg(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const Eigen::Quaterniond d = a.conjugate() * b;
  return rad_to_deg(2.0 * std::atan2(d.vec().norm(), std::abs(d.w())));
}

/// Error of one sample after correction by `model`: position (mm) and, when `with_rotation`,
/// rotation (deg).
std::pair<double, double> sample_error(const FieldModel& model, const FieldSamples& s, std::size_t i,
                                       bool with_rotation) {
  const Eigen::Vector3d& p = s.p_measured_em[i];
  const Eigen::Vector3d corrected = p + model.position_offset(p);
  const double position_error = (corrected - s.p_reference_em[i]).norm();
  double rotation_error = kNotComputed;
  if (with_rotation) {
    const Eigen::Quaterniond q = corrected_orientation(model.rotation_correction(p), s.q_measured_em[i]);
    rotation_error = angle_between_deg(q, s.q_reference_em[i].normalized());
  }
  return {position_error, rotation_error};
}

void append_sample(const FieldSamples& from, std::size_t i, FieldSamples& to) {
  to.p_measured_em.push_back(from.p_measured_em[i]);
  to.p_reference_em.push_back(from.p_reference_em[i]);
  if (from.has_orientation()) {
    to.q_measured_em.push_back(from.q_measured_em[i]);
    to.q_reference_em.push_back(from.q_reference_em[i]);
  }
}

double rms(const std::vector<double>& v) {
  double sum = 0.0;
  for (const double x : v) sum += x * x;
  return std::sqrt(sum / static_cast<double>(v.size()));
}

}  // namespace

Result<void> check_samples(const FieldSamples& samples) {
  const std::size_t n = samples.p_measured_em.size();
  if (n == 0) return fail(ErrorCode::InvalidArgument, "no calibration samples");
  if (samples.p_reference_em.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("size mismatch: {} measured positions but {} reference positions", n,
                            samples.p_reference_em.size()));
  }
  if (samples.q_measured_em.size() != samples.q_reference_em.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("size mismatch: {} measured orientations but {} reference orientations",
                            samples.q_measured_em.size(), samples.q_reference_em.size()));
  }
  if (!samples.q_measured_em.empty() && samples.q_measured_em.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("size mismatch: {} orientations for {} positions", samples.q_measured_em.size(), n));
  }
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& pm = samples.p_measured_em[i];
    const Eigen::Vector3d& pr = samples.p_reference_em[i];
    if (!all_finite(pm)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("measured position {} is not finite: ({}, {}, {})", i, pm.x(), pm.y(), pm.z()));
    }
    if (!all_finite(pr)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("reference position {} is not finite: ({}, {}, {})", i, pr.x(), pr.y(), pr.z()));
    }
  }
  for (std::size_t i = 0; i < samples.q_measured_em.size(); ++i) {
    for (const auto& [name, q] :
         {std::pair{"measured", samples.q_measured_em[i]}, std::pair{"reference", samples.q_reference_em[i]}}) {
      if (!quaternion_ok(q)) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("{} orientation {} is not a unit quaternion: (w {}, x {}, y {}, z {}), norm {}", name,
                                i, q.w(), q.x(), q.y(), q.z(), q.norm()));
      }
    }
  }
  return {};
}

Eigen::Vector3d rotation_offset_rad(const Eigen::Quaterniond& q_reference_em, const Eigen::Quaterniond& q_measured_em) {
  Eigen::Quaterniond d = q_reference_em.normalized() * q_measured_em.normalized().conjugate();
  if (d.w() < 0.0) d.coeffs() = -d.coeffs();
  const double s = d.vec().norm();
  if (s < 1e-12) return 2.0 * d.vec();  // first order near the identity
  const double angle = 2.0 * std::atan2(s, d.w());
  return d.vec() * (angle / s);
}

Eigen::Quaterniond corrected_orientation(const Eigen::Vector3d& r_rad, const Eigen::Quaterniond& q_measured_em) {
  const double angle = r_rad.norm();
  Eigen::Quaterniond e = Eigen::Quaterniond::Identity();
  if (angle < 1e-12) {
    e = Eigen::Quaterniond(1.0, 0.5 * r_rad.x(), 0.5 * r_rad.y(), 0.5 * r_rad.z());
    e.normalize();
  } else {
    e = Eigen::Quaterniond(Eigen::AngleAxisd(angle, r_rad / angle));
  }
  return e * q_measured_em.normalized();
}

Volume bounding_volume(const std::vector<Eigen::Vector3d>& points_em) {
  Volume v;
  if (points_em.empty()) return v;
  v.min_mm = points_em.front();
  v.max_mm = points_em.front();
  for (const Eigen::Vector3d& p : points_em) {
    v.min_mm = v.min_mm.cwiseMin(p);
    v.max_mm = v.max_mm.cwiseMax(p);
  }
  return v;
}

Volume supported_volume(const std::vector<Eigen::Vector3d>& points_em, double cell_mm) {
  Volume v = bounding_volume(points_em);
  if (!(cell_mm > 0.0) || points_em.empty()) return v;
  const Eigen::Vector3d extent = v.max_mm - v.min_mm;
  constexpr double kMaxCells = 1e6;
  double cell = cell_mm;
  const auto count = [&](double c) {
    return ((extent / c).array().floor() + 1.0).prod();
  };
  while (count(cell) > kMaxCells) cell *= 1.25;
  v.cell_mm = cell;
  for (int a = 0; a < 3; ++a) v.cells[static_cast<std::size_t>(a)] = static_cast<std::size_t>(std::floor(extent(a) / cell)) + 1;
  const std::array<std::size_t, 3>& n = v.cells;
  std::vector<std::uint8_t> hit(n[0] * n[1] * n[2], 0);
  const auto cell_of = [&](const Eigen::Vector3d& p, int a) {
    const double u = (p(a) - v.min_mm(a)) / cell;
    return u <= 0.0 ? std::size_t{0} : std::min(static_cast<std::size_t>(u), n[static_cast<std::size_t>(a)] - 1);
  };
  for (const Eigen::Vector3d& p : points_em) hit[cell_of(p, 0) + n[0] * (cell_of(p, 1) + n[1] * cell_of(p, 2))] = 1;
  v.supported.assign(hit.size(), 0);
  for (std::size_t k = 0; k < n[2]; ++k)
    for (std::size_t j = 0; j < n[1]; ++j)
      for (std::size_t i = 0; i < n[0]; ++i) {
        if (hit[i + n[0] * (j + n[1] * k)] == 0) continue;
        for (std::size_t dk = k == 0 ? 0 : k - 1; dk <= std::min(k + 1, n[2] - 1); ++dk)
          for (std::size_t dj = j == 0 ? 0 : j - 1; dj <= std::min(j + 1, n[1] - 1); ++dj)
            for (std::size_t di = i == 0 ? 0 : i - 1; di <= std::min(i + 1, n[0] - 1); ++di)
              v.supported[di + n[0] * (dj + n[1] * dk)] = 1;
      }
  // The hull's interior: a cell with supported cells on both sides along all three axes lies
  // between the samples, however sparse they are (an orthogonal hull: within the convex
  // hull, short of its slanted faces).
  const auto at = [&](std::size_t i, std::size_t j, std::size_t k) { return i + n[0] * (j + n[1] * k); };
  const std::vector<std::uint8_t> dilated = v.supported;
  // First and last supported index of every line along each axis.
  struct Span {
    std::size_t first = SIZE_MAX, last = 0;
  };
  std::vector<Span> along_x(n[1] * n[2]), along_y(n[0] * n[2]), along_z(n[0] * n[1]);
  for (std::size_t k = 0; k < n[2]; ++k)
    for (std::size_t j = 0; j < n[1]; ++j)
      for (std::size_t i = 0; i < n[0]; ++i) {
        if (dilated[at(i, j, k)] == 0) continue;
        for (auto [span, m] : {std::pair{&along_x[j + n[1] * k], i}, std::pair{&along_y[i + n[0] * k], j},
                               std::pair{&along_z[i + n[0] * j], k}}) {
          span->first = std::min(span->first, m);
          span->last = std::max(span->last, m);
        }
      }
  const auto between = [](const Span& s, std::size_t m) { return s.first != SIZE_MAX && s.first < m && m < s.last; };
  for (std::size_t k = 0; k < n[2]; ++k)
    for (std::size_t j = 0; j < n[1]; ++j)
      for (std::size_t i = 0; i < n[0]; ++i) {
        if (dilated[at(i, j, k)] != 0) continue;
        if (between(along_x[j + n[1] * k], i) && between(along_y[i + n[0] * k], j) &&
            between(along_z[i + n[0] * j], k)) {
          v.supported[at(i, j, k)] = 1;
        }
      }
  return v;
}

double volume_coverage(const std::vector<Eigen::Vector3d>& points_em, const Volume& volume, int cells) {
  if (cells < 1) return kNotComputed;
  const auto c = static_cast<std::size_t>(cells);
  std::vector<bool> occupied(c * c * c, false);
  const Eigen::Vector3d extent = volume.max_mm - volume.min_mm;
  for (const Eigen::Vector3d& p : points_em) {
    if (!volume.contains(p)) continue;
    std::array<std::size_t, 3> idx{};
    for (int k = 0; k < 3; ++k) {
      const double u = extent(k) > 0.0 ? (p(k) - volume.min_mm(k)) / extent(k) : 0.0;
      const auto cell = static_cast<long>(std::floor(u * cells));
      idx[k] = static_cast<std::size_t>(std::clamp(cell, 0L, static_cast<long>(cells - 1)));
    }
    occupied[(idx[0] * c + idx[1]) * c + idx[2]] = true;
  }
  const auto count = static_cast<double>(std::count(occupied.begin(), occupied.end(), true));
  return count / static_cast<double>(occupied.size());
}

std::vector<int> cv_fold_assignment(std::size_t n, int folds, std::uint64_t seed) {
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  std::mt19937_64 rng(seed);
  // Fisher-Yates with a rejection-sampled index: unbiased and independent of the standard
  // library's distributions, whose output is implementation-defined.
  for (std::size_t i = n; i > 1; --i) {
    const std::uint64_t bound = i;
    const std::uint64_t limit =
        std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % bound;
    std::uint64_t x = rng();
    while (x >= limit) x = rng();
    std::swap(order[i - 1], order[static_cast<std::size_t>(x % bound)]);
  }
  std::vector<int> fold(n, 0);
  const auto k = static_cast<std::size_t>(std::max(folds, 1));
  for (std::size_t i = 0; i < n; ++i) fold[order[i]] = static_cast<int>(i % k);
  return fold;
}

std::vector<int> cv_block_fold_assignment(const std::vector<Eigen::Vector3d>& points_em, double block_mm, int folds,
                                          std::uint64_t seed, std::size_t* blocks) {
  std::vector<int> fold(points_em.size(), 0);
  if (points_em.empty() || !(block_mm > 0.0)) {
    if (blocks != nullptr) *blocks = 0;
    return fold;
  }
  const Volume box = bounding_volume(points_em);
  using Key = std::array<std::int64_t, 3>;
  std::vector<Key> key(points_em.size());
  for (std::size_t i = 0; i < points_em.size(); ++i) {
    for (int a = 0; a < 3; ++a) {
      key[i][static_cast<std::size_t>(a)] =
          static_cast<std::int64_t>(std::floor((points_em[i](a) - box.min_mm(a)) / block_mm));
    }
  }
  std::vector<Key> cubes = key;
  std::sort(cubes.begin(), cubes.end());
  cubes.erase(std::unique(cubes.begin(), cubes.end()), cubes.end());
  if (blocks != nullptr) *blocks = cubes.size();
  const std::vector<int> cube_fold = cv_fold_assignment(cubes.size(), folds, seed);
  for (std::size_t i = 0; i < points_em.size(); ++i) {
    const auto it = std::lower_bound(cubes.begin(), cubes.end(), key[i]);
    fold[i] = cube_fold[static_cast<std::size_t>(it - cubes.begin())];
  }
  return fold;
}

bool FitReport::usable() const {
  const bool rotation_consistent = std::isnan(rotation_residual_rms_deg) == std::isnan(rotation_cv_rms_deg) &&
                                   !std::isinf(rotation_residual_rms_deg) && !std::isinf(rotation_cv_rms_deg);
  return samples > 0 && folds >= 2 && std::isfinite(residual_rms_mm) && std::isfinite(residual_max_mm) &&
         std::isfinite(cv_rms_mm) && std::isfinite(cv_max_mm) && std::isfinite(cv_p95_mm) && std::isfinite(coverage) &&
         rotation_consistent;
}

Result<FitReport> cross_validate(const FieldSamples& samples, int folds, std::uint64_t seed, const FieldFitter& fit,
                                 double block_mm, const FieldModel* fitted_on_all, std::vector<double>* held_out_mm) {
  if (Result<void> ok = check_samples(samples); !ok) return std::unexpected(ok.error());
  const std::size_t n = samples.size();
  if (folds < 2 || static_cast<std::size_t>(folds) > n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("cross-validation needs 2 <= folds <= samples, got {} folds for {} samples", folds, n));
  }
  if (!fit) return fail(ErrorCode::InvalidArgument, "cross-validation was given no fit function");
  const bool with_rotation = samples.has_orientation();
  if (!std::isfinite(block_mm) || block_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("cross-validation block size {} mm is not a finite value >= 0", block_mm));
  }
  std::vector<int> fold_of;
  if (block_mm > 0.0) {
    std::size_t blocks = 0;
    fold_of = cv_block_fold_assignment(samples.p_measured_em, block_mm, folds, seed, &blocks);
    if (blocks < static_cast<std::size_t>(folds)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("blocked cross-validation: the samples occupy {} cubes of {} mm, fewer than {} folds",
                              blocks, block_mm, folds));
    }
  } else {
    fold_of = cv_fold_assignment(n, folds, seed);
  }

  std::vector<double> held_out(n, 0.0);
  std::vector<double> held_out_rotation;
  if (with_rotation) held_out_rotation.assign(n, 0.0);
  for (int f = 0; f < folds; ++f) {
    FieldSamples train;
    std::vector<std::size_t> test;
    for (std::size_t i = 0; i < n; ++i) {
      if (fold_of[i] == f) {
        test.push_back(i);
      } else {
        append_sample(samples, i, train);
      }
    }
    Result<std::unique_ptr<FieldModel>> model = fit(train);
    if (!model) {
      return std::unexpected(model.error().with_context(
          fmt::format("cross-validation fold {} of {} ({} training samples)", f + 1, folds, train.size())));
    }
    for (const std::size_t i : test) {
      const auto [e, r] = sample_error(**model, samples, i, with_rotation);
      held_out[i] = e;
      if (with_rotation) held_out_rotation[i] = r;
    }
  }

  std::unique_ptr<FieldModel> own;
  if (fitted_on_all == nullptr) {
    Result<std::unique_ptr<FieldModel>> full = fit(samples);
    if (!full) return std::unexpected(full.error().with_context(fmt::format("fit on all {} samples", n)));
    own = std::move(*full);
  }
  const FieldModel& model = fitted_on_all != nullptr ? *fitted_on_all : *own;
  std::vector<double> residual(n, 0.0);
  std::vector<double> residual_rotation;
  if (with_rotation) residual_rotation.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const auto [e, r] = sample_error(model, samples, i, with_rotation);
    residual[i] = e;
    if (with_rotation) residual_rotation[i] = r;
  }

  FitReport report;
  report.method = std::string(model.method());
  report.samples = n;
  report.folds = folds;
  report.cv_block_mm = block_mm;
  report.residual_rms_mm = rms(residual);
  report.residual_max_mm = *std::max_element(residual.begin(), residual.end());
  report.cv_rms_mm = rms(held_out);
  report.cv_max_mm = *std::max_element(held_out.begin(), held_out.end());
  std::vector<double> sorted = held_out;
  std::sort(sorted.begin(), sorted.end());
  const auto rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(n)));
  report.cv_p95_mm = sorted[std::max<std::size_t>(rank, 1) - 1];
  if (with_rotation) {
    report.rotation_residual_rms_deg = rms(residual_rotation);
    report.rotation_cv_rms_deg = rms(held_out_rotation);
  }
  report.coverage = volume_coverage(samples.p_measured_em, model.volume(), 5);
  if (held_out_mm != nullptr) *held_out_mm = std::move(held_out);
  if (const auto* described = dynamic_cast<const DescribesParameters*>(&model)) {
    report.parameters = described->parameters();
  }
  return report;
}

}  // namespace hybridtrack::field
