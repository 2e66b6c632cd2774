#pragma once
/// Flock of Birds data records (../shared/PROTOCOLS.md section 1) to and from values: the
/// position (mm), azimuth/elevation/roll (deg), the Bird's matrix, the quaternion, and the
/// project's `Pose`. The encoder is the exact inverse up to the 14-bit quantisation, for
/// emulators and tests.
///
/// Conventions (device frame = transmitter, sensor frame = receiver):
///  - position word w: w * FS / 32768 in, FS = 36 or 72 (POSITION SCALING), times 25.4 mm;
///  - angle word w: w * 180 / 32768 deg; azimuth about Z, elevation about Y, roll about X,
///    and R_device_sensor = Rz(azimuth) * Ry(elevation) * Rx(roll) (the Bird manual's
///    order; IGSTK's MatrixFromAngles computes the same matrix);
///  - matrix words M11 M21 M31 M12 M22 M32 M13 M23 M33 (column by column), element
///    word / 32768. M is the manual's matrix, M = R_device_sensor^T = R_sensor_device (it
///    maps transmitter-frame vectors into the sensor frame). Checked on the real captures:
///    a POSITION/MATRIX record and the POSITION/ANGLES record after it, of a sensor at
///    rest, agree under this relation to 0.04 deg (flockofbirds_stream_05_31_2006) and
///    0.16 deg (06_06, a bird still settling); read untransposed they differ by 174 and
///    110 deg (tests/devices/fob_protocol_test.cpp);
///  - quaternion words q0 q1 q2 q3 (q0 the scalar), each word / 32768, read as the
///    rotation R_device_sensor (the same rotation as the angles, M = R(q)^T, as the
///    manual's relation between the quaternion and the matrix has it). The captures here
///    hold no record pair that could tell q from its conjugate: this one relation is
///    taken from the manual, not checked on data.
///
/// Resolution (a word keeps 14 bits, step 2^-13 of full scale): position 0.1116 mm at
/// 36 in (0.2232 mm at 72 in), angle 0.02197 deg, matrix element and quaternion component
/// 1.22e-4. A value of +1 saturates at 1 - 2^-13 = 0.99988 (the golden vector's q0).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"

namespace hybridtrack::devices {

/// Resolution of an angle (deg): 180 * 2^-13.
inline constexpr double kFobAngleStepDeg = 180.0 * kFobWordStep;

/// |‖q‖ - 1| accepted when a quaternion record becomes a rotation: 4 word steps
/// (4.9e-4). Why: each of the 4 components is off by at most one step δ = 2^-13 (rounded or
/// truncated by the Bird), so ‖q‖ is off by at most |Δq| <= 2δ = 2.4e-4; twice that leaves
/// room for the Bird's own fixed-point arithmetic. The real captures reach 1.9e-4.
inline constexpr double kFobQuaternionNormTolerance = 4.0 * kFobWordStep;

/// Largest |M^T M - I| entry accepted when a matrix record becomes a rotation: 8 word steps
/// (9.8e-4). Why: each element is off by at most δ = 2^-13, so an entry of M^T M is off by
/// at most 2 δ (|m_1| + |m_2| + |m_3|) <= 2 sqrt(3) δ = 4.2e-4 for unit columns; twice that
/// for the Bird's arithmetic. The real captures reach 4.3e-4, except one record of a bird
/// that had not settled (flockofbirds_stream_06_06_2006 line 54: 3.6e-2), which is refused.
/// The rotation kept is the nearest one (re-orthonormalised by SVD).
inline constexpr double kFobMatrixOrthonormalityTolerance = 8.0 * kFobWordStep;

/// The values of one record. Only the fields its `format` carries are meaningful; the
/// others keep their defaults (zero position and angles, identity matrix and quaternion).
struct FobMeasurement {
  FobRecordFormat format = FobRecordFormat::PositionAngles;
  /// Sensor origin in the transmitter (device) frame (mm).
  Eigen::Vector3d p_sensor_in_device_mm = Eigen::Vector3d::Zero();
  /// Azimuth, elevation, roll (deg), in [-180, 180).
  Eigen::Vector3d angles_deg = Eigen::Vector3d::Zero();
  /// The Bird's matrix M (M(r, c) = element M_{r+1, c+1}); not exactly orthonormal once decoded.
  Eigen::Matrix3d R_sensor_device = Eigen::Matrix3d::Identity();
  /// q0 (w) q1 (x) q2 (y) q3 (z) as sent; not exactly unit once decoded.
  Eigen::Quaterniond q_device_sensor = Eigen::Quaterniond::Identity();
  /// The button byte in button mode (0x00 none, 0x10 left, 0x30 middle, 0x70 right).
  std::optional<std::uint8_t> button;
  /// The bird's FBB address in group mode.
  std::optional<std::uint8_t> fbb_address;
};

/// The bytes of one encoded record (inline: no heap).
struct FobRecordBytes {
  std::array<std::uint8_t, kFobMaxRecordBytes> data{};
  std::size_t size = 0;
  [[nodiscard]] std::span<const std::uint8_t> bytes() const noexcept { return {data.data(), size}; }
};

/// Decodes one whole record of `layout` (as `FobFramer` yields it) at position scale
/// `scale`. `Parse` errors: a length other than `layout.bytes()`, a first byte without the
/// phasing bit, a later byte with it ("FOB record byte 5 has the phasing bit set (0x96):
/// record rejected"; bytes count from 0), a group address of 0. No heap allocation.
[[nodiscard]] Result<FobMeasurement> decode_fob_record(std::span<const std::uint8_t> record,
                                                       const FobRecordLayout& layout, FobPositionScale scale);

/// Encodes `m` in `layout` at `scale`, rounding every value to the nearest word step
/// (matrix elements and quaternion components of +1 saturate at 1 - 2^-13; angles are
/// wrapped into [-180, 180)). `InvalidArgument` errors name the value: `m.format` other
/// than `layout.format`, a position component beyond the full scale, a matrix element or
/// quaternion component beyond [-1, 1] (by more than 1e-6), a non-finite value, a missing
/// button byte (button mode) or FBB address (group mode), a button byte or address with
/// bit 7 set, or an address of 0.
[[nodiscard]] Result<FobRecordBytes> encode_fob_record(const FobMeasurement& m, const FobRecordLayout& layout,
                                                       FobPositionScale scale);

/// R_device_sensor = Rz(azimuth) Ry(elevation) Rx(roll), angles in degrees.
[[nodiscard]] Eigen::Matrix3d fob_rotation_from_angles(const Eigen::Vector3d& angles_deg);

/// Azimuth, elevation, roll (deg) of a rotation R_device_sensor: elevation in [-90, 90],
/// azimuth and roll in (-180, 180]. At elevation +-90 (gimbal lock) roll is set to 0.
[[nodiscard]] Eigen::Vector3d fob_angles_from_rotation(const Eigen::Matrix3d& R_device_sensor);

/// Every representation of a pose, for encoding in any `format`: position, angles,
/// matrix and quaternion of T_device_sensor. The button and address stay empty.
[[nodiscard]] FobMeasurement fob_measurement_from_pose(const Pose& T_device_sensor, FobRecordFormat format);

/// The orientation of a decoded record as the unit quaternion of R_device_sensor: from the
/// angles (exact), the matrix (transposed; `kFobMatrixOrthonormalityTolerance`) or the
/// quaternion (`kFobQuaternionNormTolerance`). `InvalidArgument` for POSITION records,
/// which carry none, and for a matrix or quaternion outside its tolerance (the message
/// gives the error and the tolerance); a reflection fails too.
[[nodiscard]] Result<Eigen::Quaterniond> fob_orientation(const FobMeasurement& m);

/// T_device_sensor of a POSITION/ANGLES, POSITION/MATRIX or POSITION/QUATERNION record
/// (translation in mm). `InvalidArgument` for the formats without both a position and an
/// orientation (no zero translation or identity rotation is made up), and as
/// `fob_orientation`.
[[nodiscard]] Result<Pose> fob_pose(const FobMeasurement& m);

}  // namespace hybridtrack::devices
