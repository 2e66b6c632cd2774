// One handle of a tracking reply as the project's `Sample`.
#include <cmath>

#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace hybridtrack::devices {

Sample ndi_handle_sample(const NdiHandleReport& report, Source source, std::uint32_t device_id, Timestamps time) {
  Sample sample;  // Invalid, identity pose, no quality
  sample.device_id = device_id;
  sample.sensor_id = report.handle;
  sample.source = source;
  sample.time = time;
  switch (report.status) {
    case NdiHandleStatus::Missing:
      sample.status = TrackingStatus::Missing;
      return sample;
    case NdiHandleStatus::Disabled:
    case NdiHandleStatus::Unoccupied:
    case NdiHandleStatus::NotReported:
      return sample;
    case NdiHandleStatus::Valid:
      break;
  }
  if (!report.has_pose) return sample;  // "valid" without a transformation (BX without 0x0001)
  const Eigen::Quaterniond q(report.q[0], report.q[1], report.q[2], report.q[3]);
  const Eigen::Vector3d t(report.t_mm[0], report.t_mm[1], report.t_mm[2]);
  const Result<Pose> pose = Pose::from_quaternion(q, t, kNdiQuaternionTolerance);
  if (!pose || !std::isfinite(report.error)) return sample;  // malformed values: stays Invalid
  sample.pose = *pose;
  sample.device_quality = report.error;
  constexpr std::uint32_t kOutOfVolumeBits = ndi_port_status::kOutOfVolume | ndi_port_status::kPartiallyOutOfVolume;
  sample.status = (report.port_status & kOutOfVolumeBits) != 0 ? TrackingStatus::OutOfVolume : TrackingStatus::Ok;
  return sample;
}

}  // namespace hybridtrack::devices
