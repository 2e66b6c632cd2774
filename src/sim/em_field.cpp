#include "hybridtrack/sim/em_field.hpp"

#include <fmt/format.h>

#include <cassert>
#include <cmath>
#include <string>

namespace hybridtrack::sim {
namespace {

bool finite_vec(const Eigen::Vector3d& v) {
  return v.allFinite();
}

bool positive_finite(double x) {
  return std::isfinite(x) && x > 0.0;
}

/// Sum of the fields at `p` of the dipoles that `primary` (a field as a function of the
/// position, emitter frame) induces in every distorter. First order: no distorter-distorter
/// coupling.
template <class PrimaryField>
Eigen::Vector3d induced_field(const EmEnvironment& environment, const Eigen::Vector3d& p, const PrimaryField& primary) {
  Eigen::Vector3d h = Eigen::Vector3d::Zero();
  for (const InducedSphere& sphere : environment.spheres) {
    const Eigen::Vector3d m = sphere_moment(sphere, primary(sphere.center_mm));
    h += dipole_field(m, p - sphere.center_mm);
  }
  for (const InducedRod& rod : environment.rods) {
    for (int i = 0; i < rod.segments; ++i) {
      const Eigen::Vector3d c = rod_segment_center(rod, i);
      const Eigen::Vector3d m = rod_segment_moment(rod, primary(c));
      h += dipole_field(m, p - c);
    }
  }
  return h;
}

}  // namespace

Eigen::Vector3d dipole_field(const Eigen::Vector3d& moment, const Eigen::Vector3d& r_mm) {
  const double r2 = r_mm.squaredNorm();
  const double r = std::sqrt(r2);
  const double inv_r3 = 1.0 / (r2 * r);
  // 3 r^ (m . r^) = 3 r (m . r) / r^2
  const Eigen::Vector3d h = (3.0 * moment.dot(r_mm) / r2) * r_mm - moment;
  return (kDipoleConstant * inv_r3) * h;
}

Eigen::Matrix3d coil_matrix_with_errors(const Eigen::Vector3d& gain_error, const Eigen::Vector3d& tilt_rad) {
  Eigen::Matrix3d C;
  C.col(0) = (1.0 + gain_error(0)) * Eigen::Vector3d(std::cos(tilt_rad(0)), std::sin(tilt_rad(0)), 0.0);
  C.col(1) = (1.0 + gain_error(1)) * Eigen::Vector3d(0.0, std::cos(tilt_rad(1)), std::sin(tilt_rad(1)));
  C.col(2) = (1.0 + gain_error(2)) * Eigen::Vector3d(std::sin(tilt_rad(2)), 0.0, std::cos(tilt_rad(2)));
  return C;
}

Eigen::Matrix3d coil_matrix_with_gains(const Eigen::Matrix3d& coil_directions, const Eigen::Vector3d& gain_error) {
  Eigen::Matrix3d C;
  for (int j = 0; j < 3; ++j) C.col(j) = (1.0 + gain_error(j)) * coil_directions.col(j);
  return C;
}

Result<void> validate(const EmEnvironment& environment) {
  if (!finite_vec(environment.earth_field)) {
    return fail(ErrorCode::InvalidArgument, "earth field has a NaN or Inf entry");
  }
  for (std::size_t i = 0; i < environment.spheres.size(); ++i) {
    const InducedSphere& s = environment.spheres[i];
    if (!finite_vec(s.center_mm)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("sphere {}: centre has a NaN or Inf entry", i));
    }
    if (!positive_finite(s.radius_mm)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("sphere {}: radius {} mm is not positive", i, s.radius_mm));
    }
    if (!positive_finite(s.mu_r)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("sphere {}: mu_r {} is not positive", i, s.mu_r));
    }
  }
  for (std::size_t i = 0; i < environment.rods.size(); ++i) {
    const InducedRod& r = environment.rods[i];
    if (!finite_vec(r.center_mm) || !finite_vec(r.axis)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("rod {}: centre or axis has a NaN or Inf entry", i));
    }
    if (std::abs(r.axis.norm() - 1.0) > 1e-6) {
      return fail(ErrorCode::InvalidArgument, fmt::format("rod {}: axis norm {:.9g} is not 1", i, r.axis.norm()));
    }
    if (!positive_finite(r.length_mm) || !positive_finite(r.diameter_mm)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("rod {}: length {} mm and diameter {} mm must be positive", i,
                                                          r.length_mm, r.diameter_mm));
    }
    if (!positive_finite(r.mu_r)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("rod {}: mu_r {} is not positive", i, r.mu_r));
    }
    if (r.segments < 1) {
      return fail(ErrorCode::InvalidArgument, fmt::format("rod {}: segments {} is less than 1", i, r.segments));
    }
  }
  return {};
}

double axial_demagnetizing_factor(double aspect_ratio) {
  assert(aspect_ratio > 0.0);
  const double c = aspect_ratio;
  if (std::abs(c - 1.0) < 1e-6) return 1.0 / 3.0;  // sphere (both branches tend to 1/3)
  if (c > 1.0) {
    const double e2 = 1.0 - 1.0 / (c * c);
    const double e = std::sqrt(e2);
    return (1.0 - e2) / (2.0 * e2 * e) * (std::log((1.0 + e) / (1.0 - e)) - 2.0 * e);
  }
  const double s = std::sqrt(1.0 - c * c);
  return (1.0 - c * std::acos(c) / s) / (1.0 - c * c);
}

Eigen::Vector3d sphere_moment(const InducedSphere& sphere, const Eigen::Vector3d& h_fu) {
  const double a3 = sphere.radius_mm * sphere.radius_mm * sphere.radius_mm;
  const double k = (sphere.mu_r - 1.0) / (sphere.mu_r + 2.0);
  return (4.0 * kPi * a3 * k) * h_fu;
}

Eigen::Vector3d rod_segment_center(const InducedRod& rod, int index) {
  const double s = (static_cast<double>(index) + 0.5) / static_cast<double>(rod.segments) - 0.5;
  return rod.center_mm + (s * rod.length_mm) * rod.axis;
}

Eigen::Vector3d rod_segment_moment(const InducedRod& rod, const Eigen::Vector3d& h_fu) {
  const double chi = rod.mu_r - 1.0;
  const double n_axial = axial_demagnetizing_factor(rod.length_mm / rod.diameter_mm);
  const double n_transverse = 0.5 * (1.0 - n_axial);
  const double chi_axial = chi / (1.0 + n_axial * chi);
  const double chi_transverse = chi / (1.0 + n_transverse * chi);
  const double volume =
      kPi * 0.25 * rod.diameter_mm * rod.diameter_mm * rod.length_mm / static_cast<double>(rod.segments);
  const Eigen::Vector3d h_axial = rod.axis.dot(h_fu) * rod.axis;
  const Eigen::Vector3d h_transverse = h_fu - h_axial;
  return volume * (chi_axial * h_axial + chi_transverse * h_transverse);
}

Eigen::Vector3d coil_field(const EmEmitter& emitter, int coil, const Eigen::Vector3d& p_in_emitter) {
  assert(coil >= 0 && coil < 3);
  return dipole_field(emitter.moment(coil), p_in_emitter);
}

Eigen::Vector3d secondary_coil_field(const EmEmitter& emitter, const EmEnvironment& environment, int coil,
                                     const Eigen::Vector3d& p_in_emitter) {
  const Eigen::Vector3d m = emitter.moment(coil);
  return induced_field(environment, p_in_emitter, [&m](const Eigen::Vector3d& q) { return dipole_field(m, q); });
}

Eigen::Vector3d background_field(const EmEnvironment& environment, const Eigen::Vector3d& p_in_emitter) {
  const Eigen::Vector3d& earth = environment.earth_field;
  return earth + induced_field(environment, p_in_emitter, [&earth](const Eigen::Vector3d&) { return earth; });
}

EmRawCycle measure_raw_cycle(const EmEmitter& emitter, const EmEnvironment& environment, const Pose& T_emitter_sensor) {
  const Eigen::Matrix3d R_emitter_sensor = T_emitter_sensor.rotation_matrix();
  const Eigen::Vector3d& p = T_emitter_sensor.translation();
  const Eigen::Vector3d background = background_field(environment, p);
  EmRawCycle cycle;
  cycle.all_off = R_emitter_sensor.transpose() * background;
  for (int j = 0; j < 3; ++j) {
    const Eigen::Vector3d h = coil_field(emitter, j, p) + secondary_coil_field(emitter, environment, j, p) + background;
    cycle.coil_on.col(j) = R_emitter_sensor.transpose() * h;
  }
  return cycle;
}

Eigen::Matrix3d subtract_background(const EmRawCycle& cycle) {
  return cycle.coil_on.colwise() - cycle.all_off;
}

Eigen::Matrix3d coupling(const EmEmitter& emitter, const EmEnvironment& environment, const Pose& T_emitter_sensor) {
  const Eigen::Matrix3d R_emitter_sensor = T_emitter_sensor.rotation_matrix();
  const Eigen::Vector3d& p = T_emitter_sensor.translation();
  Eigen::Matrix3d H;
  for (int j = 0; j < 3; ++j) H.col(j) = coil_field(emitter, j, p) + secondary_coil_field(emitter, environment, j, p);
  return R_emitter_sensor.transpose() * H;
}

Eigen::Matrix3d coupling(const EmEmitter& emitter, const Pose& T_emitter_sensor) {
  const Eigen::Matrix3d R_emitter_sensor = T_emitter_sensor.rotation_matrix();
  const Eigen::Vector3d& p = T_emitter_sensor.translation();
  Eigen::Matrix3d H;
  for (int j = 0; j < 3; ++j) H.col(j) = coil_field(emitter, j, p);
  return R_emitter_sensor.transpose() * H;
}

void add_field_noise(Eigen::Matrix3d& S, double sigma_fu, std::mt19937_64& rng, double tail_dof) {
  assert(valid_noise_tail_dof(tail_dof));
  if (!(sigma_fu > 0.0)) return;
  if (tail_dof == 0.0) {
    std::normal_distribution<double> noise(0.0, sigma_fu);
    for (int i = 0; i < 9; ++i) S.data()[i] += noise(rng);
    return;
  }
  // A Student-t variable has variance nu / (nu - 2); scale it back to sigma.
  std::student_t_distribution<double> noise(tail_dof);
  const double scale = sigma_fu * std::sqrt((tail_dof - 2.0) / tail_dof);
  for (int i = 0; i < 9; ++i) S.data()[i] += scale * noise(rng);
}

bool valid_noise_tail_dof(double tail_dof) {
  return tail_dof == 0.0 || (std::isfinite(tail_dof) && tail_dof > 2.0);
}

}  // namespace hybridtrack::sim
