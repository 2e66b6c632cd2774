#include "hybridtrack/igtl/wire.hpp"

#include <fmt/format.h>
#include <igtl_header.h>
#include <igtl_qtdata.h>
#include <igtl_tdata.h>
#include <igtl_transform.h>
#include <igtl_util.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstring>

#include "printable.hpp"

namespace hybridtrack::igtl {
namespace {

static_assert(sizeof(igtl_header) == kHeaderBytes);
static_assert(sizeof(igtl_tdata_element) == kTdataElementBytes);
static_assert(sizeof(igtl_qtdata_element) == kQtdataElementBytes);
static_assert(sizeof(igtl_stt_tdata) == kSttBodyBytes);
static_assert(IGTL_TRANSFORM_SIZE == kTransformBodyBytes);

constexpr std::size_t kStatusFixedBytes = 30;  // code u16, subcode i64, error name char[20]
constexpr std::uint8_t kElementType6D = IGTL_TDATA_TYPE_6D;

/// Copies `text` into a fixed, NUL-padded field of `size` bytes, cut to `size` (no NUL is
/// needed when it fills the field, as the protocol allows).
void put_name(char* field, std::size_t size, std::string_view text) {
  std::memset(field, 0, size);
  std::memcpy(field, text.data(), std::min(size, text.size()));
}

/// The text of a fixed field up to its first NUL (or the whole field).
std::string_view field_text(const char* field, std::size_t size) {
  const char* end = std::find(field, field + size, '\0');
  return {field, static_cast<std::size_t>(end - field)};
}

void store_be(std::uint8_t* dst, std::uint64_t value, std::size_t bytes) {
  for (std::size_t k = 0; k < bytes; ++k) dst[k] = static_cast<std::uint8_t>(value >> (8 * (bytes - 1 - k)));
}

std::uint64_t load_be(const std::uint8_t* src, std::size_t bytes) {
  std::uint64_t value = 0;
  for (std::size_t k = 0; k < bytes; ++k) value = (value << 8) | src[k];
  return value;
}

/// Grows `out` by a whole message of `body_bytes` and returns where its body starts. Within
/// the capacity `resize` does not allocate.
std::uint8_t* open_message(std::vector<std::uint8_t>& out, std::size_t body_bytes) {
  const std::size_t begin = out.size();
  out.resize(begin + kHeaderBytes + body_bytes);
  return out.data() + begin + kHeaderBytes;
}

/// Writes the header in front of the body `open_message` returned, with the body's CRC.
void close_message(std::uint8_t* body, std::size_t body_bytes, std::string_view type, std::string_view device,
                   std::uint64_t timestamp) {
  igtl_header h{};
  h.version = kHeaderVersion;
  put_name(h.name, sizeof(h.name), type);
  put_name(h.device_name, sizeof(h.device_name), device);
  h.timestamp = timestamp;
  h.body_size = body_bytes;
  h.crc = crc64(body, body_bytes, 0);
  igtl_header_convert_byte_order(&h);
  std::memcpy(body - kHeaderBytes, &h, kHeaderBytes);
}

/// TRANSFORM's 12 floats: rotation column by column, then the translation (mm).
void put_matrix(igtl_float32* m, const Pose& pose) {
  const Eigen::Matrix3d R = pose.rotation_matrix();
  const Eigen::Vector3d& t = pose.translation();
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) m[3 * c + r] = static_cast<igtl_float32>(R(r, c));
  }
  for (int r = 0; r < 3; ++r) m[9 + r] = static_cast<igtl_float32>(t(r));
}

/// The pose of 12 host-order floats: a rotation within `kWireRotationTolerance` of
/// orthonormal, projected onto SO(3) (SVD) before it becomes a `Pose`.
Result<Pose> pose_of_matrix(const igtl_float32* m) {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) R(r, c) = static_cast<double>(m[3 * c + r]);
  }
  for (int r = 0; r < 3; ++r) t(r) = static_cast<double>(m[9 + r]);
  if (!R.allFinite() || !t.allFinite()) return fail(ErrorCode::Parse, "transform has a NaN or Inf entry");
  const double ortho_error = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (ortho_error > kWireRotationTolerance) {
    return fail(ErrorCode::Parse,
                fmt::format("transform rotation is not orthonormal: max |R^T R - I| = {:.3g} > {:.3g}", ortho_error,
                            kWireRotationTolerance));
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d R_proper = svd.matrixU() * svd.matrixV().transpose();
  auto pose = Pose::from_rotation(R_proper, t);
  if (!pose) return fail(ErrorCode::Parse, "transform: " + pose.error().message);
  return *pose;
}

Result<Pose> pose_of_quaternion(const igtl_float32* position, const igtl_float32* q_xyzw) {
  const Eigen::Quaterniond q(static_cast<double>(q_xyzw[3]), static_cast<double>(q_xyzw[0]),
                             static_cast<double>(q_xyzw[1]), static_cast<double>(q_xyzw[2]));
  const Eigen::Vector3d t(static_cast<double>(position[0]), static_cast<double>(position[1]),
                          static_cast<double>(position[2]));
  auto pose = Pose::from_quaternion(q, t, kWireRotationTolerance);
  if (!pose) return fail(ErrorCode::Parse, "quaternion: " + pose.error().message);
  return *pose;
}

}  // namespace

StatusCode status_code_of(TrackingStatus status) noexcept {
  switch (status) {
    case TrackingStatus::Ok:
      return StatusCode::Ok;
    case TrackingStatus::Stale:
      return StatusCode::TimeOut;
    case TrackingStatus::Missing:
      return StatusCode::NotPresent;
    case TrackingStatus::OutOfVolume:
      return StatusCode::Overflow;
    case TrackingStatus::Uncertain:
      return StatusCode::NotReady;
    case TrackingStatus::Distorted:
    case TrackingStatus::Invalid:
      return StatusCode::UnknownError;
  }
  return StatusCode::UnknownError;
}

std::uint64_t to_igtl_timestamp(double utc_s) noexcept {
  constexpr double kTwo32 = 4294967296.0;
  if (!(utc_s > 0.0)) return 0;  // also NaN
  if (utc_s >= kTwo32) return ~std::uint64_t{0};
  const double seconds = std::floor(utc_s);
  auto sec = static_cast<std::uint64_t>(seconds);
  auto frac = static_cast<std::uint64_t>(std::llround((utc_s - seconds) * kTwo32));
  if (frac >= (std::uint64_t{1} << 32)) {  // rounded up to the next second
    frac = 0;
    ++sec;
    if (sec >= (std::uint64_t{1} << 32)) return ~std::uint64_t{0};
  }
  return (sec << 32) | frac;
}

double from_igtl_timestamp(std::uint64_t timestamp) noexcept {
  return static_cast<double>(timestamp >> 32) + static_cast<double>(timestamp & 0xFFFFFFFFu) / 4294967296.0;
}

std::string transform_device_name(std::string_view from, std::string_view to) {
  std::string name;
  name.reserve(from.size() + 2 + to.size());
  name.append(from).append("To").append(to);
  if (name.size() > kNameBytes) name.resize(kNameBytes);
  return name;
}

Result<MessageHeader> decode_header(std::span<const std::uint8_t, kHeaderBytes> bytes) {
  igtl_header h;
  std::memcpy(&h, bytes.data(), kHeaderBytes);
  igtl_header_convert_byte_order(&h);
  if (h.version != 1 && h.version != 2) {
    return fail(ErrorCode::Parse, fmt::format("header version {} (expected 1 or 2)", h.version));
  }
  const std::string_view type = field_text(h.name, sizeof(h.name));
  if (type.empty()) return fail(ErrorCode::Parse, "header type is empty");
  if (!detail::printable(type)) return fail(ErrorCode::Parse, "header type has a byte outside printable ASCII");
  const std::string_view device = field_text(h.device_name, sizeof(h.device_name));
  if (!detail::printable(device))
    return fail(ErrorCode::Parse, "header device name has a byte outside printable ASCII");
  MessageHeader out;
  out.version = h.version;
  out.type.assign(type);
  out.device.assign(device);
  out.timestamp = h.timestamp;
  out.body_size = h.body_size;
  out.crc = h.crc;
  return out;
}

std::uint64_t body_crc(std::span<const std::uint8_t> body) noexcept {
  if (body.empty()) return 0;
  // crc64 takes a non-const pointer but only reads.
  return crc64(const_cast<std::uint8_t*>(body.data()), body.size(), 0);
}

void append_transform(std::vector<std::uint8_t>& out, std::string_view device, std::uint64_t timestamp,
                      const Pose& T_to_from) {
  std::uint8_t* body = open_message(out, kTransformBodyBytes);
  igtl_float32 m[12];
  put_matrix(m, T_to_from);
  igtl_transform_convert_byte_order(m);
  std::memcpy(body, m, kTransformBodyBytes);
  close_message(body, kTransformBodyBytes, "TRANSFORM", device, timestamp);
}

void append_tdata(std::vector<std::uint8_t>& out, std::string_view device, std::uint64_t timestamp,
                  std::span<const TrackingElement> elements) {
  const std::size_t body_bytes = elements.size() * kTdataElementBytes;
  std::uint8_t* body = open_message(out, body_bytes);
  for (std::size_t k = 0; k < elements.size(); ++k) {
    igtl_tdata_element e{};
    put_name(e.name, sizeof(e.name), elements[k].name.substr(0, kElementNameChars));
    e.type = kElementType6D;
    // The library's element structs are packed: their float arrays are not aligned, so the
    // floats are made in an aligned array and copied in (and out again when decoding).
    igtl_float32 m[12];
    put_matrix(m, elements[k].pose);
    std::memcpy(e.transform, m, sizeof m);
    igtl_tdata_convert_byte_order(&e, 1);
    std::memcpy(body + k * kTdataElementBytes, &e, kTdataElementBytes);
  }
  close_message(body, body_bytes, "TDATA", device, timestamp);
}

void append_qtdata(std::vector<std::uint8_t>& out, std::string_view device, std::uint64_t timestamp,
                   std::span<const TrackingElement> elements) {
  const std::size_t body_bytes = elements.size() * kQtdataElementBytes;
  std::uint8_t* body = open_message(out, body_bytes);
  for (std::size_t k = 0; k < elements.size(); ++k) {
    igtl_qtdata_element e{};
    put_name(e.name, sizeof(e.name), elements[k].name.substr(0, kElementNameChars));
    e.type = kElementType6D;
    const Eigen::Quaterniond& q = elements[k].pose.rotation();
    const Eigen::Vector3d& t = elements[k].pose.translation();
    const igtl_float32 position[3] = {static_cast<igtl_float32>(t(0)), static_cast<igtl_float32>(t(1)),
                                      static_cast<igtl_float32>(t(2))};
    const igtl_float32 quaternion[4] = {static_cast<igtl_float32>(q.x()), static_cast<igtl_float32>(q.y()),
                                        static_cast<igtl_float32>(q.z()), static_cast<igtl_float32>(q.w())};
    std::memcpy(e.position, position, sizeof position);  // packed struct: see append_tdata
    std::memcpy(e.quaternion, quaternion, sizeof quaternion);
    igtl_qtdata_convert_byte_order(&e, 1);
    std::memcpy(body + k * kQtdataElementBytes, &e, kQtdataElementBytes);
  }
  close_message(body, body_bytes, "QTDATA", device, timestamp);
}

void append_status(std::vector<std::uint8_t>& out, std::string_view device, std::uint64_t timestamp, StatusCode code,
                   std::int64_t subcode, std::string_view error_name, std::string_view message) {
  message = message.substr(0, std::min(message.size(), message.find('\0')));
  const std::size_t body_bytes = kStatusFixedBytes + message.size() + 1;
  std::uint8_t* body = open_message(out, body_bytes);
  store_be(body, static_cast<std::uint16_t>(code), 2);
  store_be(body + 2, static_cast<std::uint64_t>(subcode), 8);
  // 19 characters and a NUL: libopenigtlink 1.11 copies the field as a C string and reads
  // past a name that fills all 20 bytes.
  put_name(reinterpret_cast<char*>(body + 10), kNameBytes, error_name.substr(0, kElementNameChars));
  std::memcpy(body + kStatusFixedBytes, message.data(), message.size());
  body[body_bytes - 1] = 0;
  close_message(body, body_bytes, "STATUS", device, timestamp);
}

void append_rts(std::vector<std::uint8_t>& out, std::string_view type, std::string_view device, std::uint64_t timestamp,
                std::uint8_t status) {
  std::uint8_t* body = open_message(out, 1);
  body[0] = status;
  close_message(body, 1, type, device, timestamp);
}

Result<StartStreaming> decode_start_streaming(std::span<const std::uint8_t> body) {
  if (body.size() != kSttBodyBytes) {
    return fail(ErrorCode::Parse, fmt::format("STT_ body of {} bytes (expected {})", body.size(), kSttBodyBytes));
  }
  igtl_stt_tdata stt;
  std::memcpy(&stt, body.data(), kSttBodyBytes);
  igtl_stt_tdata_convert_byte_order(&stt);
  if (stt.resolution < 0)
    return fail(ErrorCode::Parse, fmt::format("STT_ resolution {} ms is negative", stt.resolution));
  StartStreaming out;
  out.resolution_ms = stt.resolution;
  out.coordinate_name.assign(field_text(stt.coord_name, sizeof(stt.coord_name)));
  return out;
}

Result<Pose> decode_transform(std::span<const std::uint8_t> body) {
  if (body.size() != kTransformBodyBytes) {
    return fail(ErrorCode::Parse,
                fmt::format("TRANSFORM body of {} bytes (expected {})", body.size(), kTransformBodyBytes));
  }
  igtl_float32 m[12];
  std::memcpy(m, body.data(), kTransformBodyBytes);
  igtl_transform_convert_byte_order(m);
  return pose_of_matrix(m);
}

Result<std::vector<DecodedElement>> decode_tdata(std::span<const std::uint8_t> body) {
  if (body.size() % kTdataElementBytes != 0) {
    return fail(ErrorCode::Parse,
                fmt::format("TDATA body of {} bytes (not a multiple of {})", body.size(), kTdataElementBytes));
  }
  std::vector<DecodedElement> out;
  out.reserve(body.size() / kTdataElementBytes);
  for (std::size_t offset = 0; offset < body.size(); offset += kTdataElementBytes) {
    igtl_tdata_element e;
    std::memcpy(&e, body.data() + offset, kTdataElementBytes);
    igtl_tdata_convert_byte_order(&e, 1);
    igtl_float32 m[12];
    std::memcpy(m, e.transform, sizeof m);  // packed struct: see append_tdata
    auto pose = pose_of_matrix(m);
    if (!pose) return fail(ErrorCode::Parse, fmt::format("TDATA element {}: {}", out.size(), pose.error().message));
    out.push_back(DecodedElement{std::string(field_text(e.name, sizeof(e.name))), e.type, *pose});
  }
  return out;
}

Result<std::vector<DecodedElement>> decode_qtdata(std::span<const std::uint8_t> body) {
  if (body.size() % kQtdataElementBytes != 0) {
    return fail(ErrorCode::Parse,
                fmt::format("QTDATA body of {} bytes (not a multiple of {})", body.size(), kQtdataElementBytes));
  }
  std::vector<DecodedElement> out;
  out.reserve(body.size() / kQtdataElementBytes);
  for (std::size_t offset = 0; offset < body.size(); offset += kQtdataElementBytes) {
    igtl_qtdata_element e;
    std::memcpy(&e, body.data() + offset, kQtdataElementBytes);
    igtl_qtdata_convert_byte_order(&e, 1);
    igtl_float32 position[3], quaternion[4];
    std::memcpy(position, e.position, sizeof position);  // packed struct: see append_tdata
    std::memcpy(quaternion, e.quaternion, sizeof quaternion);
    auto pose = pose_of_quaternion(position, quaternion);
    if (!pose) return fail(ErrorCode::Parse, fmt::format("QTDATA element {}: {}", out.size(), pose.error().message));
    out.push_back(DecodedElement{std::string(field_text(e.name, sizeof(e.name))), e.type, *pose});
  }
  return out;
}

Result<DecodedStatus> decode_status(std::span<const std::uint8_t> body) {
  if (body.size() < kStatusFixedBytes) {
    return fail(ErrorCode::Parse,
                fmt::format("STATUS body of {} bytes (expected at least {})", body.size(), kStatusFixedBytes));
  }
  DecodedStatus out;
  out.code = static_cast<StatusCode>(load_be(body.data(), 2));
  out.subcode = static_cast<std::int64_t>(load_be(body.data() + 2, 8));
  out.error_name.assign(field_text(reinterpret_cast<const char*>(body.data() + 10), kNameBytes));
  out.message.assign(
      field_text(reinterpret_cast<const char*>(body.data() + kStatusFixedBytes), body.size() - kStatusFixedBytes));
  return out;
}

}  // namespace hybridtrack::igtl
