#pragma once
/// Static EM field-distortion models (paper 2.4). All work in the EM frame, on positions
/// as the EM device reports them. Following the paper's eq. (2), the training target of a
/// sample is the offset from the measured position to the reference position mapped back
/// into the EM frame by the EM-to-optical registration (R, T):
///     Delta_i = R^T (P_opt,i - T) - P_mag,i,
/// and a reading is corrected by eq. (3): P'_mag = R (P_mag + Delta(P_mag)) + T.
/// A model here provides Delta(p) (and, where supported, an orientation correction); the
/// registration (R, T) lives beside it in the calibration.

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::field {

/// The volume a model was calibrated for (EM frame, mm): an axis-aligned box and, for
/// models fitted to scattered samples, a support mask over it. With the mask the box is
/// divided into cubic cells of `cell_mm` from `min_mm` (`cells` per axis, the last ones
/// reaching past `max_mm`), and a point counts as inside only when its cell is supported,
/// i.e. holds a calibration sample, touches a cell that does, or lies between such cells
/// along all three axes (see `supported_volume`): a bounding box alone would claim the empty
/// corners of a free-hand sweep, and the sampled cells alone would leave holes between the
/// samples of a sparse one.
struct Volume {
  Eigen::Vector3d min_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_mm = Eigen::Vector3d::Zero();
  double cell_mm = 0.0;                   ///< > 0 with a support mask, 0 for the box alone
  std::array<std::size_t, 3> cells{};     ///< mask cells along x, y, z
  std::vector<std::uint8_t> supported;    ///< 1 per supported cell, index i + n_x (j + n_y k)

  /// True when `p_em` lies inside the box grown by `margin_mm` on every side and, with a
  /// mask, the cell holding it (clamped into the box) is supported. NaN is outside.
  [[nodiscard]] bool contains(const Eigen::Vector3d& p_em, double margin_mm = 0.0) const {
    if (!((p_em.array() >= min_mm.array() - margin_mm).all() && (p_em.array() <= max_mm.array() + margin_mm).all())) {
      return false;
    }
    if (supported.empty()) return true;
    std::size_t index = 0;
    std::size_t stride = 1;
    for (int a = 0; a < 3; ++a) {
      const std::size_t n = cells[static_cast<std::size_t>(a)];
      const double u = (p_em(a) - min_mm(a)) / cell_mm;
      const std::size_t c = u <= 0.0 ? 0 : std::min(static_cast<std::size_t>(u), n - 1);
      index += c * stride;
      stride *= n;
    }
    return supported[index] != 0;
  }

  /// Share of the mask's cells that are supported (1 without a mask).
  [[nodiscard]] double supported_share() const {
    if (supported.empty()) return 1.0;
    std::size_t k = 0;
    for (const std::uint8_t s : supported) k += s;
    return static_cast<double>(k) / static_cast<double>(supported.size());
  }
};

/// Calibration samples in the EM frame: the measured EM positions (and orientations) and
/// the reference positions (and orientations) of the same points, mapped into the EM frame
/// by the registration: p_reference = R^T (P_opt - T) (eq. 2). Orientations are optional:
/// empty, or one per sample.
struct FieldSamples {
  std::vector<Eigen::Vector3d> p_measured_em;
  std::vector<Eigen::Vector3d> p_reference_em;
  std::vector<Eigen::Quaterniond> q_measured_em;   ///< sensor orientation as measured (R_em_sensor)
  std::vector<Eigen::Quaterniond> q_reference_em;  ///< true sensor orientation in the EM frame

  [[nodiscard]] std::size_t size() const { return p_measured_em.size(); }
  [[nodiscard]] bool has_orientation() const { return !q_measured_em.empty(); }
};

/// A fitted static-distortion model. Immutable; evaluation allocates nothing and is
/// thread-safe.
class FieldModel {
 public:
  virtual ~FieldModel() = default;

  /// The method name as in files and on the command line: "nearest", "trilinear", "poly", "rbf".
  [[nodiscard]] virtual std::string_view method() const = 0;

  /// Delta(p): the position offset (EM frame, mm) to add to a measured position `p_em`
  /// (eq. 3). Defined everywhere; callers check `volume()` first and do not extrapolate.
  [[nodiscard]] virtual Eigen::Vector3d position_offset(const Eigen::Vector3d& p_em) const = 0;

  /// Whether `rotation_correction` is fitted (false: it returns zero).
  [[nodiscard]] virtual bool corrects_orientation() const = 0;

  /// The orientation correction at `p_em` as a rotation vector r (EM frame, rad): the
  /// corrected sensor orientation is exp(r) * R_measured.
  [[nodiscard]] virtual Eigen::Vector3d rotation_correction(const Eigen::Vector3d& p_em) const = 0;

  /// The volume it was calibrated for (EM frame, mm).
  [[nodiscard]] virtual const Volume& volume() const = 0;
};

}  // namespace hybridtrack::field
