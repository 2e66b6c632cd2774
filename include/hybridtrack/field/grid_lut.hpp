#pragma once
/// The paper's lookup table (paper 2.4, eqs. 2-3): a regular grid of calibration nodes in
/// the EM frame, each holding the offset Delta_ijk = R^T (P_opt - T) - P_mag (eq. 2) found
/// by placing the stylus at the node. A reading is corrected with the Delta of the closest
/// node ("nearest") or with the trilinear interpolation of the Delta of the eight corners
/// of its lattice cell ("trilinear", the paper's "refined by linear interpolation").
///
/// Node order everywhere (arrays, files): i fastest, then j, then k; the node (i, j, k)
/// sits at index i + n_i * (j + n_j * k), and its lattice position is
/// origin + spacing * (i, j, k) in the EM frame (mm).

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <memory>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field {

class NearestNodeModel;
class TrilinearModel;

/// Options of `fit_grid_lut`.
struct GridLutOptions {
  /// Lattice pitch (mm), the same along the three EM axes. The paper uses 50 mm.
  double spacing_mm = 50.0;
  /// Largest accepted distance (mm) of a measured sample position from its lattice node;
  /// a sample farther away is refused. 0: spacing / 4. The paper places within +-1.5 mm.
  double max_node_distance_mm = 0.0;
  /// Fill nodes of the index box that have no sample instead of failing: in rounds, each
  /// empty node with a filled 6-neighbour gets the mean Delta (and rotation correction) of
  /// its filled 6-neighbours and its lattice position as P_mag. Cross-validation uses it
  /// (a held-out node is a hole); `GridLut::filled_node_count()` says how many were filled.
  bool fill_missing_nodes = false;
};

/// Node counts along the EM x, y and z axes (i, j, k).
using GridCounts = std::array<std::size_t, 3>;

/// A fitted lookup table: an axis-aligned lattice in the EM frame with, per node, the
/// measured position P_mag, the offset Delta (eq. 2) and, when orientations were given,
/// the rotation correction. Immutable and cheap to copy (the node data is shared);
/// built by `fit_grid_lut` or, from stored node arrays, by `from_nodes`.
class GridLut {
 public:
  /// Builds a table from its node arrays, in i-fastest order (see the file comment):
  /// lattice origin (EM frame, mm), pitch (mm), node counts, the measured position P_mag
  /// of each node (EM, mm), its offset Delta (EM, mm, eq. 2) and its rotation correction
  /// (EM, rotation vector, rad; empty when orientation is not corrected), and how many of
  /// the nodes were filled from neighbours rather than measured. Fails on NaN/Inf,
  /// a pitch <= 0, fewer than 2 nodes along an axis, or arrays whose sizes differ from
  /// n_i * n_j * n_k.
  [[nodiscard]] static Result<GridLut> from_nodes(const Eigen::Vector3d& origin_em_mm, double spacing_mm,
                                                  const GridCounts& counts, std::vector<Eigen::Vector3d> p_mag_em_mm,
                                                  std::vector<Eigen::Vector3d> delta_em_mm,
                                                  std::vector<Eigen::Vector3d> rotation_correction_em_rad,
                                                  std::size_t filled_node_count = 0);

  /// Lattice position of node (0, 0, 0) (EM frame, mm).
  [[nodiscard]] const Eigen::Vector3d& origin_em_mm() const;
  /// Lattice pitch (mm).
  [[nodiscard]] double spacing_mm() const;
  /// Node counts along x, y, z (each >= 2).
  [[nodiscard]] const GridCounts& counts() const;
  /// n_i * n_j * n_k.
  [[nodiscard]] std::size_t node_count() const;
  /// Array index of node (i, j, k): i + n_i * (j + n_j * k). Indices must be in range.
  [[nodiscard]] std::size_t node_index(std::size_t i, std::size_t j, std::size_t k) const;
  /// Lattice position of node (i, j, k): origin + spacing * (i, j, k) (EM frame, mm).
  [[nodiscard]] Eigen::Vector3d node_position_em_mm(std::size_t i, std::size_t j, std::size_t k) const;

  /// Measured position P_mag of every node (EM frame, mm), i-fastest.
  [[nodiscard]] std::span<const Eigen::Vector3d> p_mag_em_mm() const;
  /// Offset Delta_ijk = R^T (P_opt - T) - P_mag of every node (EM frame, mm, eq. 2), i-fastest.
  [[nodiscard]] std::span<const Eigen::Vector3d> delta_em_mm() const;
  /// Rotation correction r_ijk = log(q_reference * q_measured^-1) of every node (EM frame,
  /// rotation vector, rad), i-fastest; empty when orientation is not corrected.
  [[nodiscard]] std::span<const Eigen::Vector3d> rotation_correction_em_rad() const;
  /// Nodes filled from their neighbours (see `GridLutOptions::fill_missing_nodes`), not measured.
  [[nodiscard]] std::size_t filled_node_count() const;
  /// Whether the nodes carry rotation corrections.
  [[nodiscard]] bool corrects_orientation() const;

  /// The box spanned by the lattice node positions (EM frame, mm), not grown.
  [[nodiscard]] const Volume& volume() const;
  /// Largest distance of a node's measured position P_mag from its lattice position (mm):
  /// the placement error the table carries (a trilinear reading attributes Delta to the
  /// lattice position).
  [[nodiscard]] double max_placement_mm() const;

  /// The nearest-node model over this table (eq. 3 with the closest node).
  [[nodiscard]] NearestNodeModel nearest() const;
  /// The trilinear model over this table (eq. 3, Delta interpolated within the lattice cell).
  [[nodiscard]] TrilinearModel trilinear() const;

  /// Shared node data; defined in the implementation.
  struct Data;

 private:
  friend class NearestNodeModel;
  friend class TrilinearModel;
  explicit GridLut(std::shared_ptr<const Data> data) : data_(std::move(data)) {}
  std::shared_ptr<const Data> data_;
};

/// Builds the paper's lookup table from calibration samples taken with the stylus at the
/// nodes of a regular grid in the EM frame (paper 2.4). The lattice is inferred: axis-aligned
/// in the EM frame with pitch `options.spacing_mm`; node indices by rounding
/// (p_measured - min) / spacing, with min the componentwise minimum of the measured
/// positions; the origin (node (0, 0, 0)) is then the mean of p_measured - spacing * index
/// over the samples. Per node it stores the sample's own measured position P_mag, Delta =
/// p_reference - p_measured (eq. 2, p_reference = R^T (P_opt - T)) and, with orientations,
/// r = log(q_reference * q_measured^-1). Fails, naming the value, on: no samples, arrays of
/// different sizes, NaN/Inf, a non-unit quaternion, bad options, fewer than 2 nodes along an
/// axis, a sample farther than the limit from its node, two samples on one node, or (unless
/// `fill_missing_nodes`) a node of the bounding index box without a sample.
[[nodiscard]] Result<GridLut> fit_grid_lut(const FieldSamples& samples, const GridLutOptions& options = {});

/// The paper's plain lookup ("nearest"): Delta and rotation correction of the node whose
/// lattice position is closest to p (eq. 3). Outside the lattice the closest border node is
/// used. A NaN input gives NaN. Allocates nothing.
class NearestNodeModel final : public FieldModel {
 public:
  /// The model over `lut` (shares its node data).
  explicit NearestNodeModel(GridLut lut) : lut_(std::move(lut)) {}

  /// "nearest".
  [[nodiscard]] std::string_view method() const override { return "nearest"; }
  /// Delta of the closest node (EM frame, mm).
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d& p_em) const override;
  /// True iff the table was fitted with orientations.
  [[nodiscard]] bool corrects_orientation() const override { return lut_.corrects_orientation(); }
  /// Rotation correction of the closest node (EM frame, rad); zero without orientations.
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d& p_em) const override;
  /// The lattice box (EM frame, mm).
  [[nodiscard]] const Volume& volume() const override { return lut_.volume(); }
  /// The table it reads.
  [[nodiscard]] const GridLut& lut() const { return lut_; }

 private:
  GridLut lut_;
};

/// The paper's lookup refined by linear interpolation ("trilinear"): Delta and the
/// rotation-vector field interpolated trilinearly over the eight nodes of the lattice cell
/// holding p (eq. 3). Outside the lattice the cell and the cell coordinates are clamped, so
/// the value is that of the closest point of the lattice box (no extrapolation). A NaN input
/// gives NaN. Exact for a field linear in p when the nodes were measured on their lattice
/// positions. Allocates nothing.
class TrilinearModel final : public FieldModel {
 public:
  /// The model over `lut` (shares its node data).
  explicit TrilinearModel(GridLut lut) : lut_(std::move(lut)) {}

  /// "trilinear".
  [[nodiscard]] std::string_view method() const override { return "trilinear"; }
  /// Trilinearly interpolated Delta (EM frame, mm).
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d& p_em) const override;
  /// True iff the table was fitted with orientations.
  [[nodiscard]] bool corrects_orientation() const override { return lut_.corrects_orientation(); }
  /// Trilinearly interpolated rotation vector (EM frame, rad); zero without orientations.
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d& p_em) const override;
  /// The lattice box (EM frame, mm).
  [[nodiscard]] const Volume& volume() const override { return lut_.volume(); }
  /// The table it reads.
  [[nodiscard]] const GridLut& lut() const { return lut_; }

 private:
  GridLut lut_;
};

}  // namespace hybridtrack::field
