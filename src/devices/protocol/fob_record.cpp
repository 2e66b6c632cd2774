#include "hybridtrack/devices/protocol/fob_record.hpp"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <string_view>

namespace hybridtrack::devices {
namespace {

constexpr double kWordsPerUnit = 32768.0;
/// Word steps of a unit value: one step is 4 in word units, so n = round(v * 8192).
constexpr double kStepsPerUnit = kWordsPerUnit / 4.0;
constexpr long kMinSteps = -8192;
constexpr long kMaxSteps = 8191;
constexpr double kUnitSlack = 1e-6;

/// Checks that `record` is one whole record of `layout`: length and phasing bits.
Result<void> check_framing(std::span<const std::uint8_t> record, const FobRecordLayout& layout) {
  if (record.size() != layout.bytes()) {
    return fail(ErrorCode::Parse, fmt::format("FOB record is {} bytes, {}{}{} needs {}", record.size(),
                                              to_string(layout.format), layout.button_mode ? " with button byte" : "",
                                              layout.group_mode ? " in group mode" : "", layout.bytes()));
  }
  if ((record[0] & kFobPhasingBit) == 0) {
    return fail(ErrorCode::Parse, fmt::format("FOB record byte 0 lacks the phasing bit (0x{:02X}): record rejected",
                                              static_cast<unsigned>(record[0])));
  }
  for (std::size_t i = 1; i < record.size(); ++i) {
    if ((record[i] & kFobPhasingBit) != 0) {
      return fail(ErrorCode::Parse,
                  fmt::format("FOB record byte {} has the phasing bit set (0x{:02X}): record rejected", i,
                              static_cast<unsigned>(record[i])));
    }
  }
  return {};
}

/// The word steps of `value` in units of `unit` (value / unit in [-1, 1)), rounded.
long to_steps(double value, double unit) {
  return std::lround(value / unit * kStepsPerUnit);
}

std::int16_t word_of_steps(long steps) {
  return static_cast<std::int16_t>(steps * 4);
}

/// A unit quantity (matrix element, quaternion component) as a word; +1 saturates at the
/// largest word. `name` names it in errors.
Result<std::int16_t> unit_word(double value, std::string_view name) {
  if (!std::isfinite(value)) return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} is not finite", name));
  if (std::abs(value) > 1.0 + kUnitSlack) {
    return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} = {} is outside [-1, 1]", name, value));
  }
  return word_of_steps(std::clamp(to_steps(value, 1.0), kMinSteps, kMaxSteps));
}

/// An angle (deg) as a word, wrapped into [-180, 180).
Result<std::int16_t> angle_word(double deg, std::string_view name) {
  if (!std::isfinite(deg)) return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} is not finite", name));
  long steps = to_steps(deg, 180.0);
  steps = ((steps - kMinSteps) % 16384 + 16384) % 16384 + kMinSteps;  // wrap: 180 deg is -180 deg
  return word_of_steps(steps);
}

/// A position component (mm) as a word at `scale`.
Result<std::int16_t> position_word(double mm, FobPositionScale scale, std::string_view name) {
  if (!std::isfinite(mm)) return fail(ErrorCode::InvalidArgument, fmt::format("FOB {} is not finite", name));
  const long steps = to_steps(mm, fob_full_scale_mm(scale));
  if (steps < kMinSteps || steps > kMaxSteps) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB {} = {:.3f} mm is outside the {:.0f} in ({:.1f} mm) full scale", name, mm,
                            fob_full_scale_in(scale), fob_full_scale_mm(scale)));
  }
  return word_of_steps(steps);
}

double wrap_deg(double deg) {
  double w = std::fmod(deg + 180.0, 360.0);
  if (w < 0.0) w += 360.0;
  return w - 180.0;
}

}  // namespace

Result<FobMeasurement> decode_fob_record(std::span<const std::uint8_t> record, const FobRecordLayout& layout,
                                         FobPositionScale scale) {
  if (auto ok = check_framing(record, layout); !ok) return std::unexpected(ok.error());
  const std::size_t n_words = fob_record_words(layout.format);
  std::array<double, 12> w{};
  for (std::size_t i = 0; i < n_words; ++i) w[i] = fob_unpack_word(record[2 * i], record[2 * i + 1]);

  FobMeasurement m;
  m.format = layout.format;
  std::size_t next = 0;
  if (fob_has_position(layout.format)) {
    const double mm_per_word = fob_full_scale_mm(scale) / kWordsPerUnit;
    m.p_sensor_in_device_mm = Eigen::Vector3d(w[0], w[1], w[2]) * mm_per_word;
    next = 3;
  }
  if (fob_has_angles(layout.format)) {
    m.angles_deg = Eigen::Vector3d(w[next], w[next + 1], w[next + 2]) * (180.0 / kWordsPerUnit);
  } else if (fob_has_matrix(layout.format)) {
    for (std::size_t c = 0; c < 3; ++c) {
      for (std::size_t r = 0; r < 3; ++r) {
        m.R_sensor_device(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) =
            w[next + 3 * c + r] / kWordsPerUnit;
      }
    }
  } else if (fob_has_quaternion(layout.format)) {
    m.q_device_sensor = Eigen::Quaterniond(w[next] / kWordsPerUnit, w[next + 1] / kWordsPerUnit,
                                           w[next + 2] / kWordsPerUnit, w[next + 3] / kWordsPerUnit);
  }
  std::size_t tail = 2 * n_words;
  if (layout.button_mode) m.button = record[tail++];
  if (layout.group_mode) {
    const std::uint8_t address = record[tail];
    if (address == 0) {
      return fail(ErrorCode::Parse, fmt::format("FOB record byte {} is FBB address 0: record rejected", tail));
    }
    m.fbb_address = address;
  }
  return m;
}

Result<FobRecordBytes> encode_fob_record(const FobMeasurement& m, const FobRecordLayout& layout,
                                         FobPositionScale scale) {
  if (m.format != layout.format) {
    return fail(ErrorCode::InvalidArgument, fmt::format("FOB measurement is {} but the layout is {}",
                                                        to_string(m.format), to_string(layout.format)));
  }
  std::array<std::int16_t, 12> words{};
  std::size_t n = 0;
  const auto put = [&](Result<std::int16_t> word) -> Result<void> {
    if (!word) return std::unexpected(word.error());
    words[n++] = *word;
    return {};
  };
  constexpr std::array<std::string_view, 3> kAxes{"x", "y", "z"};
  if (fob_has_position(layout.format)) {
    for (std::size_t i = 0; i < 3; ++i) {
      const double v = m.p_sensor_in_device_mm(static_cast<Eigen::Index>(i));
      if (auto ok = put(position_word(v, scale, fmt::format("position {}", kAxes[i]))); !ok) {
        return std::unexpected(ok.error());
      }
    }
  }
  if (fob_has_angles(layout.format)) {
    constexpr std::array<std::string_view, 3> kNames{"azimuth", "elevation", "roll"};
    for (std::size_t i = 0; i < 3; ++i) {
      if (auto ok = put(angle_word(m.angles_deg(static_cast<Eigen::Index>(i)), kNames[i])); !ok) {
        return std::unexpected(ok.error());
      }
    }
  } else if (fob_has_matrix(layout.format)) {
    for (Eigen::Index c = 0; c < 3; ++c) {
      for (Eigen::Index r = 0; r < 3; ++r) {
        const auto name = fmt::format("matrix element M{}{}", r + 1, c + 1);
        if (auto ok = put(unit_word(m.R_sensor_device(r, c), name)); !ok) return std::unexpected(ok.error());
      }
    }
  } else if (fob_has_quaternion(layout.format)) {
    const std::array<double, 4> q{m.q_device_sensor.w(), m.q_device_sensor.x(), m.q_device_sensor.y(),
                                  m.q_device_sensor.z()};
    for (std::size_t i = 0; i < 4; ++i) {
      if (auto ok = put(unit_word(q[i], fmt::format("quaternion q{}", i))); !ok) return std::unexpected(ok.error());
    }
  }

  FobRecordBytes out;
  for (std::size_t i = 0; i < n; ++i) {
    const auto b = fob_pack_word(words[i]);
    out.data[2 * i] = b[0];
    out.data[2 * i + 1] = b[1];
  }
  std::size_t tail = 2 * n;
  if (layout.button_mode) {
    if (!m.button) return fail(ErrorCode::InvalidArgument, "FOB record in button mode needs a button byte");
    if ((*m.button & kFobPhasingBit) != 0) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("FOB button byte 0x{:02X} has bit 7 set", static_cast<unsigned>(*m.button)));
    }
    out.data[tail++] = *m.button;
  }
  if (layout.group_mode) {
    if (!m.fbb_address) return fail(ErrorCode::InvalidArgument, "FOB record in group mode needs an FBB address");
    if (*m.fbb_address == 0 || (*m.fbb_address & kFobPhasingBit) != 0) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("FOB FBB address {} is outside 1..127", static_cast<unsigned>(*m.fbb_address)));
    }
    out.data[tail++] = *m.fbb_address;
  }
  out.data[0] = static_cast<std::uint8_t>(out.data[0] | kFobPhasingBit);
  out.size = tail;
  return out;
}

Eigen::Matrix3d fob_rotation_from_angles(const Eigen::Vector3d& angles_deg) {
  return (Eigen::AngleAxisd(deg_to_rad(angles_deg.x()), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(deg_to_rad(angles_deg.y()), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(deg_to_rad(angles_deg.z()), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Vector3d fob_angles_from_rotation(const Eigen::Matrix3d& R) {
  const double cos_el = std::hypot(R(0, 0), R(1, 0));
  const double el = std::atan2(-R(2, 0), cos_el);
  double az = 0.0;
  double roll = 0.0;
  if (cos_el > 1e-9) {
    az = std::atan2(R(1, 0), R(0, 0));
    roll = std::atan2(R(2, 1), R(2, 2));
  } else {
    // Gimbal lock: only azimuth - roll (el = +90) or azimuth + roll (el = -90) is defined.
    az = std::atan2(-R(0, 1), R(1, 1));
  }
  return {rad_to_deg(az), rad_to_deg(el), rad_to_deg(roll)};
}

FobMeasurement fob_measurement_from_pose(const Pose& T_device_sensor, FobRecordFormat format) {
  FobMeasurement m;
  m.format = format;
  const Eigen::Matrix3d R_device_sensor = T_device_sensor.rotation_matrix();
  m.p_sensor_in_device_mm = T_device_sensor.translation();
  const Eigen::Vector3d angles = fob_angles_from_rotation(R_device_sensor);
  m.angles_deg = Eigen::Vector3d(wrap_deg(angles.x()), angles.y(), wrap_deg(angles.z()));
  m.R_sensor_device = R_device_sensor.transpose();
  m.q_device_sensor = T_device_sensor.rotation();
  return m;
}

Result<Eigen::Quaterniond> fob_orientation(const FobMeasurement& m) {
  if (fob_has_angles(m.format)) {
    return Eigen::Quaterniond(fob_rotation_from_angles(m.angles_deg)).normalized();
  }
  const auto context = [&m] { return fmt::format("FOB {} record", to_string(m.format)); };  // errors only: no heap per record
  if (fob_has_matrix(m.format)) {
    const Eigen::Matrix3d R_device_sensor = m.R_sensor_device.transpose();
    // The checks (finite, orthonormal within the tolerance, no reflection) ...
    const auto checked =
        Pose::from_rotation(R_device_sensor, Eigen::Vector3d::Zero(), kFobMatrixOrthonormalityTolerance);
    if (!checked) return std::unexpected(checked.error().with_context(context()));
    // ... then the nearest rotation (polar decomposition).
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R_device_sensor, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Eigen::Matrix3d nearest = svd.matrixU() * svd.matrixV().transpose();
    return Eigen::Quaterniond(nearest).normalized();
  }
  if (fob_has_quaternion(m.format)) {
    const auto checked = Pose::from_quaternion(m.q_device_sensor, Eigen::Vector3d::Zero(), kFobQuaternionNormTolerance);
    if (!checked) return std::unexpected(checked.error().with_context(context()));
    return checked->rotation();
  }
  return fail(ErrorCode::InvalidArgument, context() + " carries no orientation");
}

Result<Pose> fob_pose(const FobMeasurement& m) {
  if (!fob_has_position(m.format) || !fob_has_orientation(m.format)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("FOB {} record has no {}: no pose without both a position and an orientation",
                            to_string(m.format), fob_has_position(m.format) ? "orientation" : "position"));
  }
  const auto q = fob_orientation(m);
  if (!q) return std::unexpected(q.error());
  return Pose::from_quaternion(*q, m.p_sensor_in_device_mm);
}

}  // namespace hybridtrack::devices
