#include "hybridtrack/field/grid_lut.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::field {

struct GridLut::Data {
  Eigen::Vector3d origin_em_mm = Eigen::Vector3d::Zero();
  double spacing_mm = 0.0;
  double inv_spacing = 0.0;
  GridCounts counts{};
  std::vector<Eigen::Vector3d> p_mag_em_mm;
  std::vector<Eigen::Vector3d> delta_em_mm;
  std::vector<Eigen::Vector3d> rotation_correction_em_rad;
  Volume volume;
  double max_placement_mm = 0.0;
  std::size_t filled_node_count = 0;
};

namespace {

/// Largest lattice coordinate accepted from input, far beyond any real grid; keeps the
/// index arithmetic exact and free of overflow.
constexpr double kMaxLatticeCoordinate = 1e6;

std::string fmt_vec(const Eigen::Vector3d& v) {
  return fmt::format("({:.3f}, {:.3f}, {:.3f})", v.x(), v.y(), v.z());
}

std::string fmt_node(const std::array<std::size_t, 3>& ijk) {
  return fmt::format("({}, {}, {})", ijk[0], ijk[1], ijk[2]);
}

bool finite_quaternion(const Eigen::Quaterniond& q) {
  return q.coeffs().allFinite();
}

/// log(q) as a rotation vector (rad), along the shorter arc (angle in [0, pi]).
Eigen::Vector3d rotation_vector(const Eigen::Quaterniond& q_unit) {
  const Eigen::Quaterniond q = q_unit.w() < 0.0 ? Eigen::Quaterniond(-q_unit.coeffs()) : q_unit;
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v;  // first order, exact to O(angle^3)
  const double angle = 2.0 * std::atan2(s, q.w());
  return (angle / s) * v;
}

/// Lattice coordinate of `p_em` along each axis, clamped to [0, n - 1].
Eigen::Vector3d clamped_lattice_coordinate(const GridLut::Data& d, const Eigen::Vector3d& p_em) {
  Eigen::Vector3d u = (p_em - d.origin_em_mm) * d.inv_spacing;
  for (int a = 0; a < 3; ++a) u(a) = std::clamp(u(a), 0.0, static_cast<double>(d.counts[a] - 1));
  return u;
}

std::size_t linear_index(const GridCounts& n, std::size_t i, std::size_t j, std::size_t k) {
  return i + n[0] * (j + n[1] * k);
}

std::size_t nearest_index(const GridLut::Data& d, const Eigen::Vector3d& p_em) {
  const Eigen::Vector3d u = clamped_lattice_coordinate(d, p_em);
  return linear_index(d.counts, static_cast<std::size_t>(std::lround(u.x())),
                      static_cast<std::size_t>(std::lround(u.y())), static_cast<std::size_t>(std::lround(u.z())));
}

/// Trilinear interpolation of a per-node field over the cell holding `p_em` (clamped).
Eigen::Vector3d trilinear_value(const GridLut::Data& d, const std::vector<Eigen::Vector3d>& field,
                                const Eigen::Vector3d& p_em) {
  const Eigen::Vector3d u = clamped_lattice_coordinate(d, p_em);
  std::array<std::size_t, 3> i0{};
  Eigen::Vector3d t;
  for (int a = 0; a < 3; ++a) {
    // Cell index in [0, n - 2]; t in [0, 1] (t = 1 on the upper border).
    const std::size_t cell = std::min(static_cast<std::size_t>(std::floor(u(a))), d.counts[a] - 2);
    i0[a] = cell;
    t(a) = u(a) - static_cast<double>(cell);
  }
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (std::size_t dk = 0; dk < 2; ++dk) {
    const double wk = dk == 0 ? 1.0 - t.z() : t.z();
    for (std::size_t dj = 0; dj < 2; ++dj) {
      const double wj = dj == 0 ? 1.0 - t.y() : t.y();
      for (std::size_t di = 0; di < 2; ++di) {
        const double wi = di == 0 ? 1.0 - t.x() : t.x();
        out += (wi * wj * wk) * field[linear_index(d.counts, i0[0] + di, i0[1] + dj, i0[2] + dk)];
      }
    }
  }
  return out;
}

/// Fills the nodes not `known` in rounds: each gets the mean of its known 6-neighbours
/// (Delta, rotation correction) and its lattice position as P_mag; nodes filled in a round
/// count as known from the next round on. Needs at least one known node.
void fill_missing(const GridCounts& n, double spacing, const Eigen::Vector3d& origin, std::vector<bool>& known,
                  std::vector<Eigen::Vector3d>& p_mag, std::vector<Eigen::Vector3d>& delta,
                  std::vector<Eigen::Vector3d>& rotation) {
  std::vector<std::size_t> round;
  for (;;) {
    round.clear();
    for (std::size_t k = 0; k < n[2]; ++k) {
      for (std::size_t j = 0; j < n[1]; ++j) {
        for (std::size_t i = 0; i < n[0]; ++i) {
          const std::size_t l = linear_index(n, i, j, k);
          if (known[l]) continue;
          Eigen::Vector3d sum_delta = Eigen::Vector3d::Zero();
          Eigen::Vector3d sum_rotation = Eigen::Vector3d::Zero();
          int count = 0;
          const auto visit = [&](std::size_t ii, std::size_t jj, std::size_t kk) {
            const std::size_t m = linear_index(n, ii, jj, kk);
            if (!known[m]) return;
            sum_delta += delta[m];
            if (!rotation.empty()) sum_rotation += rotation[m];
            ++count;
          };
          if (i > 0) visit(i - 1, j, k);
          if (i + 1 < n[0]) visit(i + 1, j, k);
          if (j > 0) visit(i, j - 1, k);
          if (j + 1 < n[1]) visit(i, j + 1, k);
          if (k > 0) visit(i, j, k - 1);
          if (k + 1 < n[2]) visit(i, j, k + 1);
          if (count == 0) continue;
          delta[l] = sum_delta / count;
          if (!rotation.empty()) rotation[l] = sum_rotation / count;
          p_mag[l] = origin + spacing * Eigen::Vector3d(static_cast<double>(i), static_cast<double>(j),
                                                        static_cast<double>(k));
          round.push_back(l);
        }
      }
    }
    if (round.empty()) return;
    for (std::size_t l : round) known[l] = true;
  }
}

Eigen::Vector3d nan_vector() {
  return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
}

}  // namespace

// ---------------------------------------------------------------------------------------
// GridLut

Result<GridLut> GridLut::from_nodes(const Eigen::Vector3d& origin_em_mm, double spacing_mm, const GridCounts& counts,
                                    std::vector<Eigen::Vector3d> p_mag_em_mm, std::vector<Eigen::Vector3d> delta_em_mm,
                                    std::vector<Eigen::Vector3d> rotation_correction_em_rad,
                                    std::size_t filled_node_count) {
  if (!origin_em_mm.allFinite()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("grid origin {} has a NaN or Inf entry", fmt_vec(origin_em_mm)));
  }
  if (!std::isfinite(spacing_mm) || spacing_mm <= 0.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("grid spacing {} mm is not a positive number", spacing_mm));
  }
  static constexpr std::array<char, 3> kAxis{'x', 'y', 'z'};
  for (std::size_t a = 0; a < 3; ++a) {
    if (counts[a] < 2) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("grid has {} node(s) along {} (needs at least 2)", counts[a], kAxis[a]));
    }
    if (static_cast<double>(counts[a]) > kMaxLatticeCoordinate) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("grid has {} nodes along {} (at most {})", counts[a], kAxis[a], kMaxLatticeCoordinate));
    }
  }
  const std::size_t n = counts[0] * counts[1] * counts[2];
  if (p_mag_em_mm.size() != n || delta_em_mm.size() != n ||
      (!rotation_correction_em_rad.empty() && rotation_correction_em_rad.size() != n)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("grid of {} x {} x {} = {} nodes has {} measured positions, {} offsets and {} rotation "
                            "corrections (need {} each; rotation corrections may be empty)",
                            counts[0], counts[1], counts[2], n, p_mag_em_mm.size(), delta_em_mm.size(),
                            rotation_correction_em_rad.size(), n));
  }
  const auto check_finite = [](const std::vector<Eigen::Vector3d>& v, std::string_view what) -> Result<void> {
    for (std::size_t l = 0; l < v.size(); ++l) {
      if (!v[l].allFinite()) {
        return fail(ErrorCode::InvalidArgument, fmt::format("{} of node {} is {}: NaN or Inf", what, l, fmt_vec(v[l])));
      }
    }
    return {};
  };
  if (Result<void> r = check_finite(p_mag_em_mm, "measured position"); !r) return std::unexpected(r.error());
  if (Result<void> r = check_finite(delta_em_mm, "offset"); !r) return std::unexpected(r.error());
  if (Result<void> r = check_finite(rotation_correction_em_rad, "rotation correction"); !r) {
    return std::unexpected(r.error());
  }

  if (filled_node_count >= n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} of the {} grid nodes are marked filled (at least one must be measured)",
                            filled_node_count, n));
  }
  auto d = std::make_shared<Data>();
  d->filled_node_count = filled_node_count;
  d->origin_em_mm = origin_em_mm;
  d->spacing_mm = spacing_mm;
  d->inv_spacing = 1.0 / spacing_mm;
  d->counts = counts;
  d->volume.min_mm = origin_em_mm;
  d->volume.max_mm = origin_em_mm + spacing_mm * Eigen::Vector3d(static_cast<double>(counts[0] - 1),
                                                                 static_cast<double>(counts[1] - 1),
                                                                 static_cast<double>(counts[2] - 1));
  for (std::size_t k = 0; k < counts[2]; ++k) {
    for (std::size_t j = 0; j < counts[1]; ++j) {
      for (std::size_t i = 0; i < counts[0]; ++i) {
        const Eigen::Vector3d lattice =
            origin_em_mm +
            spacing_mm * Eigen::Vector3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
        d->max_placement_mm =
            std::max(d->max_placement_mm, (p_mag_em_mm[linear_index(counts, i, j, k)] - lattice).norm());
      }
    }
  }
  d->p_mag_em_mm = std::move(p_mag_em_mm);
  d->delta_em_mm = std::move(delta_em_mm);
  d->rotation_correction_em_rad = std::move(rotation_correction_em_rad);
  return GridLut(std::move(d));
}

const Eigen::Vector3d& GridLut::origin_em_mm() const {
  return data_->origin_em_mm;
}
double GridLut::spacing_mm() const {
  return data_->spacing_mm;
}
const GridCounts& GridLut::counts() const {
  return data_->counts;
}
std::size_t GridLut::node_count() const {
  return data_->p_mag_em_mm.size();
}

std::size_t GridLut::node_index(std::size_t i, std::size_t j, std::size_t k) const {
  return linear_index(data_->counts, i, j, k);
}

Eigen::Vector3d GridLut::node_position_em_mm(std::size_t i, std::size_t j, std::size_t k) const {
  return data_->origin_em_mm +
         data_->spacing_mm * Eigen::Vector3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(k));
}

std::span<const Eigen::Vector3d> GridLut::p_mag_em_mm() const {
  return data_->p_mag_em_mm;
}
std::span<const Eigen::Vector3d> GridLut::delta_em_mm() const {
  return data_->delta_em_mm;
}
std::span<const Eigen::Vector3d> GridLut::rotation_correction_em_rad() const {
  return data_->rotation_correction_em_rad;
}
bool GridLut::corrects_orientation() const {
  return !data_->rotation_correction_em_rad.empty();
}
const Volume& GridLut::volume() const {
  return data_->volume;
}
std::size_t GridLut::filled_node_count() const {
  return data_->filled_node_count;
}
double GridLut::max_placement_mm() const {
  return data_->max_placement_mm;
}

NearestNodeModel GridLut::nearest() const {
  return NearestNodeModel(*this);
}
TrilinearModel GridLut::trilinear() const {
  return TrilinearModel(*this);
}

// ---------------------------------------------------------------------------------------
// fit_grid_lut

Result<GridLut> fit_grid_lut(const FieldSamples& samples, const GridLutOptions& options) {
  const double spacing = options.spacing_mm;
  if (!std::isfinite(spacing) || spacing <= 0.0) {
    return fail(ErrorCode::InvalidArgument, fmt::format("grid spacing {} mm is not a positive number", spacing));
  }
  if (!std::isfinite(options.max_node_distance_mm) || options.max_node_distance_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("largest node distance {} mm is not a number >= 0", options.max_node_distance_mm));
  }
  const double max_distance = options.max_node_distance_mm == 0.0 ? spacing / 4.0 : options.max_node_distance_mm;

  const std::size_t n = samples.size();
  if (n == 0) return fail(ErrorCode::InvalidArgument, "no calibration samples");
  if (samples.p_reference_em.size() != n) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} measured positions but {} reference positions", n, samples.p_reference_em.size()));
  }
  const bool with_orientation = samples.has_orientation() || !samples.q_reference_em.empty();
  if (with_orientation && (samples.q_measured_em.size() != n || samples.q_reference_em.size() != n)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} samples but {} measured and {} reference orientations (need none or {} each)", n,
                            samples.q_measured_em.size(), samples.q_reference_em.size(), n));
  }
  for (std::size_t s = 0; s < n; ++s) {
    if (!samples.p_measured_em[s].allFinite()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("measured position of sample {} is {}: NaN or Inf", s,
                                                          fmt_vec(samples.p_measured_em[s])));
    }
    if (!samples.p_reference_em[s].allFinite()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("reference position of sample {} is {}: NaN or Inf", s,
                                                          fmt_vec(samples.p_reference_em[s])));
    }
    if (!with_orientation) continue;
    for (const auto& [q, what] :
         {std::pair{&samples.q_measured_em[s], "measured"}, std::pair{&samples.q_reference_em[s], "reference"}}) {
      if (!finite_quaternion(*q)) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("{} orientation of sample {} has a NaN or Inf entry", what, s));
      }
      if (std::abs(q->norm() - 1.0) > kTextRotationTolerance) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("{} orientation of sample {} has norm {:.6g} (need 1 +- {})", what, s, q->norm(),
                                kTextRotationTolerance));
      }
    }
  }

  // Lattice indices by rounding from the componentwise minimum; all are >= 0 and each axis has an index 0.
  Eigen::Vector3d p_min = samples.p_measured_em[0];
  for (const Eigen::Vector3d& p : samples.p_measured_em) p_min = p_min.cwiseMin(p);
  std::vector<std::array<std::size_t, 3>> ijk(n);
  GridCounts counts{1, 1, 1};
  for (std::size_t s = 0; s < n; ++s) {
    const Eigen::Vector3d u = (samples.p_measured_em[s] - p_min) / spacing;
    if (u.maxCoeff() > kMaxLatticeCoordinate) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("sample {} at {} mm lies {:.3g} grid spacings from the smallest measured coordinates {}",
                              s, fmt_vec(samples.p_measured_em[s]), u.maxCoeff(), fmt_vec(p_min)));
    }
    for (std::size_t a = 0; a < 3; ++a) {
      ijk[s][a] = static_cast<std::size_t>(std::llround(u(static_cast<Eigen::Index>(a))));
      counts[a] = std::max(counts[a], ijk[s][a] + 1);
    }
  }
  static constexpr std::array<char, 3> kAxis{'x', 'y', 'z'};
  for (std::size_t a = 0; a < 3; ++a) {
    if (counts[a] < 2) {
      return fail(ErrorCode::Degenerate,
                  fmt::format("samples span {} grid node(s) along {} at spacing {} mm (need at least 2)", counts[a],
                              kAxis[a], spacing));
    }
  }

  // Origin: the lattice position of node (0, 0, 0) that best fits all samples.
  const auto index_vector = [&](const std::array<std::size_t, 3>& v) {
    return Eigen::Vector3d(static_cast<double>(v[0]), static_cast<double>(v[1]), static_cast<double>(v[2]));
  };
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (std::size_t s = 0; s < n; ++s) origin += samples.p_measured_em[s] - spacing * index_vector(ijk[s]);
  origin /= static_cast<double>(n);

  for (std::size_t s = 0; s < n; ++s) {
    const Eigen::Vector3d node = origin + spacing * index_vector(ijk[s]);
    const double distance = (samples.p_measured_em[s] - node).norm();
    if (distance > max_distance) {
      return fail(
          ErrorCode::InvalidArgument,
          fmt::format("sample {} at {} mm is {:.3f} mm from its grid node {} at {} mm (limit {:.3f} mm)", s,
                      fmt_vec(samples.p_measured_em[s]), distance, fmt_node(ijk[s]), fmt_vec(node), max_distance));
    }
  }

  // Exactly one sample per node of the bounding index box.
  const std::size_t box = counts[0] * counts[1] * counts[2];
  std::vector<std::pair<std::size_t, std::size_t>> order(n);  // (node index, sample)
  for (std::size_t s = 0; s < n; ++s) order[s] = {linear_index(counts, ijk[s][0], ijk[s][1], ijk[s][2]), s};
  std::sort(order.begin(), order.end());
  const auto unlinear = [&](std::size_t l) {
    return std::array<std::size_t, 3>{l % counts[0], (l / counts[0]) % counts[1], l / (counts[0] * counts[1])};
  };
  for (std::size_t r = 1; r < n; ++r) {
    const auto [node, s] = order[r];
    if (order[r - 1].first == node) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("samples {} and {} both fall on grid node {} at {} mm", order[r - 1].second, s,
                              fmt_node(ijk[s]), fmt_vec(origin + spacing * index_vector(ijk[s]))));
    }
  }
  if (n != box && !options.fill_missing_nodes) {
    // No duplicates and all indices inside the box, so n < box: the first gap is a missing node.
    std::size_t first_gap = 0;
    while (first_gap < n && order[first_gap].first == first_gap) ++first_gap;
    const std::array<std::size_t, 3> missing = unlinear(first_gap);
    return fail(ErrorCode::NotFound,
                fmt::format("grid node {} at {} mm has no sample ({} samples for a {} x {} x {} grid of {} nodes)",
                            fmt_node(missing), fmt_vec(origin + spacing * index_vector(missing)), n, counts[0],
                            counts[1], counts[2], box));
  }

  std::vector<Eigen::Vector3d> p_mag(box);
  std::vector<Eigen::Vector3d> delta(box);
  std::vector<Eigen::Vector3d> rotation(with_orientation ? box : 0);
  std::vector<bool> known(box, false);
  for (const auto& [node, s] : order) {
    known[node] = true;
    p_mag[node] = samples.p_measured_em[s];
    delta[node] = samples.p_reference_em[s] - samples.p_measured_em[s];  // eq. (2)
    if (with_orientation) {
      const Eigen::Quaterniond q_ref = samples.q_reference_em[s].normalized();
      const Eigen::Quaterniond q_meas = samples.q_measured_em[s].normalized();
      rotation[node] = rotation_vector(q_ref * q_meas.conjugate());
    }
  }
  fill_missing(counts, spacing, origin, known, p_mag, delta, rotation);
  return GridLut::from_nodes(origin, spacing, counts, std::move(p_mag), std::move(delta), std::move(rotation),
                             box - n);
}

// ---------------------------------------------------------------------------------------
// Models

Eigen::Vector3d NearestNodeModel::position_offset(const Eigen::Vector3d& p_em) const {
  if (p_em.hasNaN()) return nan_vector();
  const GridLut::Data& d = *lut_.data_;
  return d.delta_em_mm[nearest_index(d, p_em)];
}

Eigen::Vector3d NearestNodeModel::rotation_correction(const Eigen::Vector3d& p_em) const {
  const GridLut::Data& d = *lut_.data_;
  if (d.rotation_correction_em_rad.empty()) return Eigen::Vector3d::Zero();
  if (p_em.hasNaN()) return nan_vector();
  return d.rotation_correction_em_rad[nearest_index(d, p_em)];
}

Eigen::Vector3d TrilinearModel::position_offset(const Eigen::Vector3d& p_em) const {
  if (p_em.hasNaN()) return nan_vector();
  const GridLut::Data& d = *lut_.data_;
  return trilinear_value(d, d.delta_em_mm, p_em);
}

Eigen::Vector3d TrilinearModel::rotation_correction(const Eigen::Vector3d& p_em) const {
  const GridLut::Data& d = *lut_.data_;
  if (d.rotation_correction_em_rad.empty()) return Eigen::Vector3d::Zero();
  if (p_em.hasNaN()) return nan_vector();
  return trilinear_value(d, d.rotation_correction_em_rad, p_em);
}

}  // namespace hybridtrack::field
