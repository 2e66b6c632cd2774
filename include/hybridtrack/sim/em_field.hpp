#pragma once
/// Physics of a simulated DC-pulsed electromagnetic tracker (Ascension Flock of Birds class):
/// an emitter of three orthogonal dipole coils pulsed in turn, a three-axis field sensor,
/// first-order ferromagnetic distorters and a constant Earth field.
///
/// Units: lengths in mm; magnetic moments in "moment units" (A mm^2); fields in "field units"
/// (fu = A/mm, i.e. the H field). The dipole law is H = (1/4pi) (3 r^ (m . r^) - m) / |r|^3,
/// so `k = kDipoleConstant = 1/(4 pi)`; with this constant the induced-sphere moment
/// m = 4 pi a^3 (mu_r - 1)/(mu_r + 2) H reproduces the textbook exterior field of a sphere in a
/// uniform field. Frames: the emitter frame `emitter` (coils along its axes) and the sensor
/// frame `sensor`; `T_emitter_sensor` maps sensor-frame points into the emitter frame.
///
/// What the DC-pulsed principle implies for distortion (paper digest, "The system"):
/// - The device measures after the eddy currents of each pulse have decayed, so conductive
///   non-ferromagnetic metal (aluminium, titanium, copper) has NO effect and is not modelled.
/// - Ferromagnetic material is magnetised by each coil's field and adds the field of its
///   induced dipole(s) to what the sensor reads. The model is first order: every distorter is
///   magnetised by the emitter (or Earth) field alone; distorter-distorter coupling and the
///   distorters' reaction on each other are neglected, as is any remanence or hysteresis.
/// - Each cycle also measures with all coils off and subtracts that reading, which cancels a
///   constant background (Earth field and its induced part): see `measure_raw_cycle`.

#include <Eigen/Core>
#include <random>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::sim {

/// pi, for the dipole constant and spheroid formulas.
inline constexpr double kPi = 3.14159265358979323846;

/// k in H = k (3 r^ (m . r^) - m) / |r|^3 (fu mm^3 per moment unit): 1/(4 pi).
inline constexpr double kDipoleConstant = 1.0 / (4.0 * kPi);

/// Default moment of each emitter coil (A mm^2): 4 pi * 1e9, so k m = 1e9 fu mm^3 and the
/// on-axis field at 305 mm is 2e9 / 305^3 = 70.5 fu. The scale is arbitrary; only ratios matter.
inline constexpr double kDefaultCoilMoment = 4.0 * kPi * 1.0e9;

/// A typical Earth field, about 40 A/m, in fu (A/mm): 0.04.
inline constexpr double kTypicalEarthFieldFu = 0.04;

/// Field of a point dipole of moment `moment` (A mm^2) at offset `r_mm` from it (mm), in fu:
/// H = k (3 r^ (m . r^) - m) / |r|^3 (the standard static dipole field). On the axis this is
/// 2 k m / r^3, in the equatorial plane -k m / r^3. Undefined at r = 0 (returns non-finite).
[[nodiscard]] Eigen::Vector3d dipole_field(const Eigen::Vector3d& moment, const Eigen::Vector3d& r_mm);

/// The transmitter: three coils at the emitter origin, pulsed one after another.
/// Coil j has the moment `coil_moment * coil_matrix.col(j)` in the emitter frame. The ideal
/// emitter has `coil_matrix = I`; per-coil gain errors and non-orthogonality make it a fixed
/// 3x3 matrix near I (see `coil_matrix_with_errors`), which is the source of the device's small,
/// smooth intrinsic error when an ideal-model solver (`em_solver.hpp`) reads it.
struct EmEmitter {
  double coil_moment = kDefaultCoilMoment;                    ///< nominal moment per coil (A mm^2)
  Eigen::Matrix3d coil_matrix = Eigen::Matrix3d::Identity();  ///< col j: coil j direction x gain

  /// Moment of coil `coil` (0, 1, 2 = x, y, z) in the emitter frame (A mm^2).
  [[nodiscard]] Eigen::Vector3d moment(int coil) const { return coil_moment * coil_matrix.col(coil); }
};

/// A coil matrix with gain errors and non-orthogonality (dimensionless, rad):
/// col 0 = (1 + g0)(cos t0 x + sin t0 y), col 1 = (1 + g1)(cos t1 y + sin t1 z),
/// col 2 = (1 + g2)(cos t2 z + sin t2 x): the x coil leans towards y by t0, y towards z by t1,
/// z towards x by t2, so the coil pairs (x,y), (y,z), (z,x) are 90 deg - t0, t1, t2 apart
/// (to first order in the tilts).
[[nodiscard]] Eigen::Matrix3d coil_matrix_with_errors(const Eigen::Vector3d& gain_error,
                                                      const Eigen::Vector3d& tilt_rad);

/// The coil matrix with per-coil gain errors `gain_error` (dimensionless) applied to
/// `coil_directions`, the unit coil directions (`coil_matrix_with_errors(0, tilt_rad)`):
/// col j = (1 + g_j) coil_directions.col(j). Bit for bit `coil_matrix_with_errors(gain_error,
/// tilt_rad)`, without its trigonometry: for gains that change every cycle (slow drift).
[[nodiscard]] Eigen::Matrix3d coil_matrix_with_gains(const Eigen::Matrix3d& coil_directions,
                                                     const Eigen::Vector3d& gain_error);

/// A ferromagnetic sphere, magnetised to first order by the field at its centre:
/// m = 4 pi a^3 (mu_r - 1)/(mu_r + 2) H (sphere in a uniform field, demagnetising factor 1/3).
struct InducedSphere {
  Eigen::Vector3d center_mm = Eigen::Vector3d::Zero();  ///< centre in the emitter frame (mm)
  double radius_mm = 1.0;                               ///< radius a (mm), > 0
  double mu_r = 1.0;                                    ///< relative permeability, > 0
};

/// A ferromagnetic rod (e.g. a steel instrument) as a chain of `segments` equal dipole elements
/// along its axis. Each element is magnetised like a piece of a prolate spheroid with the
/// aspect ratio of the WHOLE rod (length / diameter): axial demagnetising factor N_a from
/// `axial_demagnetizing_factor`, transverse N_t = (1 - N_a)/2, effective susceptibility
/// chi/(1 + N chi) per direction, chi = mu_r - 1; moment = V_segment chi_eff H(segment centre),
/// V_segment = pi d^2 L / (4 segments) (the cylinder's volume shared out).
struct InducedRod {
  Eigen::Vector3d center_mm = Eigen::Vector3d::Zero();  ///< midpoint in the emitter frame (mm)
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();      ///< unit axis in the emitter frame
  double length_mm = 150.0;                             ///< total length L (mm), > 0
  double diameter_mm = 10.0;                            ///< diameter d (mm), > 0
  double mu_r = 100.0;                                  ///< relative permeability, > 0
  int segments = 8;                                     ///< number of dipole elements, >= 1
};

/// What surrounds the emitter and sensor. Built once (allocates); the per-sample functions
/// below only read it.
struct EmEnvironment {
  std::vector<InducedSphere> spheres;                     ///< ferromagnetic spheres
  std::vector<InducedRod> rods;                           ///< ferromagnetic rods
  Eigen::Vector3d earth_field = Eigen::Vector3d::Zero();  ///< constant background, emitter frame (fu)
};

/// Checks the domains documented on the distorter types (finite values, positive sizes and
/// permeabilities, unit rod axes within 1e-6, segments >= 1). The per-sample functions assume a
/// valid environment. Fails with InvalidArgument naming the distorter and the value.
[[nodiscard]] Result<void> validate(const EmEnvironment& environment);

/// Axial demagnetising factor of a spheroid with aspect ratio c = polar / equatorial diameter
/// (dimensionless, in (0, 1)). Prolate (c > 1), e = sqrt(1 - 1/c^2):
/// N_a = (1 - e^2)/(2 e^3) (ln((1 + e)/(1 - e)) - 2 e) (Osborn 1945); 1/3 at c = 1; oblate
/// (c < 1): N_a = (1 - c cos^-1(c)/sqrt(1 - c^2))/(1 - c^2). Requires c > 0.
[[nodiscard]] double axial_demagnetizing_factor(double aspect_ratio);

/// First-order induced moment of a sphere in the applied field `h_fu` at its centre (A mm^2):
/// m = 4 pi a^3 (mu_r - 1)/(mu_r + 2) H.
[[nodiscard]] Eigen::Vector3d sphere_moment(const InducedSphere& sphere, const Eigen::Vector3d& h_fu);

/// Centre of segment `index` (0 .. segments-1) of a rod, emitter frame (mm).
[[nodiscard]] Eigen::Vector3d rod_segment_center(const InducedRod& rod, int index);

/// Induced moment of ONE segment of a rod in the applied field `h_fu` at the segment centre
/// (A mm^2): V_seg (chi_a (a . H) a + chi_t (H - (a . H) a)), chi_x = chi/(1 + N_x chi).
[[nodiscard]] Eigen::Vector3d rod_segment_moment(const InducedRod& rod, const Eigen::Vector3d& h_fu);

/// Primary field of emitter coil `coil` (0..2) at `p_in_emitter` (mm), emitter frame (fu).
[[nodiscard]] Eigen::Vector3d coil_field(const EmEmitter& emitter, int coil, const Eigen::Vector3d& p_in_emitter);

/// Field of all distorters' induced dipoles at `p_in_emitter` when coil `coil` is on,
/// emitter frame (fu). First order: each distorter sees the coil's primary field only.
[[nodiscard]] Eigen::Vector3d secondary_coil_field(const EmEmitter& emitter, const EmEnvironment& environment, int coil,
                                                   const Eigen::Vector3d& p_in_emitter);

/// Background with all coils off at `p_in_emitter`: the Earth field plus the field of the
/// dipoles it induces in the distorters, emitter frame (fu).
[[nodiscard]] Eigen::Vector3d background_field(const EmEnvironment& environment, const Eigen::Vector3d& p_in_emitter);

/// The raw readings of one DC measurement cycle, sensor frame (fu).
struct EmRawCycle {
  Eigen::Matrix3d coil_on = Eigen::Matrix3d::Zero();  ///< col j: reading while coil j is on (incl. background)
  Eigen::Vector3d all_off = Eigen::Vector3d::Zero();  ///< reading with all coils off (background)
};

/// Simulates one cycle at sensor pose `T_emitter_sensor`: three readings with one coil on each
/// (primary + secondary + background) and one with all coils off, each rotated into the sensor
/// frame: reading = R_emitter_sensor^T H(p), p = T_emitter_sensor.translation().
[[nodiscard]] EmRawCycle measure_raw_cycle(const EmEmitter& emitter, const EmEnvironment& environment,
                                           const Pose& T_emitter_sensor);

/// The coupling matrix the device forms from a raw cycle: col j = coil_on.col(j) - all_off (fu).
[[nodiscard]] Eigen::Matrix3d subtract_background(const EmRawCycle& cycle);

/// Coupling (field) matrix S at `T_emitter_sensor` (fu): column j is the field of coil j
/// (primary + first-order secondary) at the sensor position expressed in the sensor frame,
/// S = R_emitter_sensor^T [H_0 H_1 H_2]. Background-free: equal to
/// `subtract_background(measure_raw_cycle(...))` up to rounding.
[[nodiscard]] Eigen::Matrix3d coupling(const EmEmitter& emitter, const EmEnvironment& environment,
                                       const Pose& T_emitter_sensor);

/// Coupling matrix in free space (no distorters), fu.
[[nodiscard]] Eigen::Matrix3d coupling(const EmEmitter& emitter, const Pose& T_emitter_sensor);

/// Adds independent zero-mean noise of standard deviation `sigma_fu` to each of the nine
/// entries of `S` (fu), the sensor's measurement noise; sigma <= 0 leaves S unchanged (and
/// draws nothing). `tail_dof` picks the distribution: 0 (the default) Gaussian; nu > 2 a
/// Student-t with nu degrees of freedom scaled by sqrt((nu - 2) / nu) so that its standard
/// deviation is still `sigma_fu` (heavier tails, same sigma: about 1.4 % of the entries
/// beyond 3 sigma at nu = 3 against 0.27 % for a Gaussian). The Gaussian case draws exactly
/// what it always did. nu in (0, 2] has no finite sigma and is a precondition violation
/// (asserted; `SimulatedWorld::create` and the scene file refuse it). No allocation. For a
/// sigma that matches the Flock of Birds resolution see `field_noise_sigma` in `em_solver.hpp`.
void add_field_noise(Eigen::Matrix3d& S, double sigma_fu, std::mt19937_64& rng, double tail_dof = 0.0);

/// True when `tail_dof` is a valid `add_field_noise` distribution choice: 0 (Gaussian) or a
/// finite number of degrees of freedom > 2 (a Student-t with a finite standard deviation).
[[nodiscard]] bool valid_noise_tail_dof(double tail_dof);

}  // namespace hybridtrack::sim
