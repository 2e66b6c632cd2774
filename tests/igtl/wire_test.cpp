// OpenIGTLink wire format: the golden TRANSFORM of PROTOCOLS.md byte for byte, the CRC check
// value, round trips through libopenigtlink's own message classes (CRC checked), the header
// checks, timestamps, names, and the decoders' size errors.
#include "hybridtrack/igtl/wire.hpp"
#include "support/hex_bytes.hpp"

#include <gtest/gtest.h>
#include <igtlMessageHeader.h>
#include <igtlQuaternionTrackingDataMessage.h>
#include <igtlStatusMessage.h>
#include <igtlTrackingDataMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>
#include <igtl_tdata.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace hybridtrack::igtl {
namespace {

using hybridtrack::testing::from_hex;

using Bytes = std::vector<std::uint8_t>;

Pose make_pose(double angle_rad, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  return *Pose::from_quaternion(Eigen::Quaterniond(Eigen::AngleAxisd(angle_rad, axis.normalized())), t);
}

std::span<const std::uint8_t, kHeaderBytes> header_of(const Bytes& message, std::size_t offset = 0) {
  return std::span<const std::uint8_t, kHeaderBytes>(message.data() + offset, kHeaderBytes);
}

std::span<const std::uint8_t> body_of(const Bytes& message, std::size_t offset = 0) {
  return std::span<const std::uint8_t>(message).subspan(offset + kHeaderBytes);
}

/// Unpacks `bytes` (one whole message) with libopenigtlink's class `M`, checking the CRC;
/// `body_unpacked` is false when Unpack(1) did not accept the body.
template <class M>
typename M::Pointer library_unpack(const Bytes& bytes, bool& body_unpacked) {
  ::igtl::MessageHeader::Pointer header = ::igtl::MessageHeader::New();
  header->InitPack();
  std::memcpy(header->GetPackPointer(), bytes.data(), IGTL_HEADER_SIZE);
  header->Unpack();
  typename M::Pointer message = M::New();
  message->SetMessageHeader(header);
  message->AllocatePack();
  EXPECT_EQ(static_cast<std::size_t>(message->GetPackBodySize()), bytes.size() - kHeaderBytes);
  std::memcpy(message->GetPackBodyPointer(), bytes.data() + kHeaderBytes, bytes.size() - kHeaderBytes);
  const int result = message->Unpack(1);
  body_unpacked = (result & ::igtl::MessageBase::UNPACK_BODY) != 0;
  return message;
}

void expect_matrix_near(::igtl::Matrix4x4& m, const Pose& pose) {
  const Eigen::Matrix4d T = pose.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(m[r][c], T(r, c), 1e-4) << "entry " << r << "," << c;
  }
}

void expect_pose_near(const Pose& a, const Pose& b) {
  EXPECT_LT(translation_distance_mm(a, b), 1e-4);
  EXPECT_LT(rotation_distance_rad(a, b), 1e-6);
}

TEST(Wire, TransformMatchesTheGoldenBytes) {
  const Bytes golden = from_hex(
      "0001 5452414e53464f524d000000 547261636b6572 00000000000000000000000000 6553f10080000000"
      "0000000000000030 dcd28e1f46e9e6f7 3f800000 00000000 00000000 00000000 3f800000"
      "00000000 00000000 00000000 3f800000 41200000 41a00000 41f00000");
  ASSERT_EQ(golden.size(), 106u);
  Bytes out;
  const Pose pose = *Pose::from_rotation(Eigen::Matrix3d::Identity(), Eigen::Vector3d(10, 20, 30));
  append_transform(out, "Tracker", to_igtl_timestamp(1700000000.5), pose);
  EXPECT_EQ(out, golden);
}

TEST(Wire, BodyCrcHasTheEcma182CheckValue) {
  const std::string check = "123456789";
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(check.data()), check.size());
  EXPECT_EQ(body_crc(bytes), 0x6C40DF5F0B497347u);
  EXPECT_EQ(body_crc({}), 0u);
}

TEST(Wire, AppendKeepsWhatIsThereAndDoesNotReallocateWithinCapacity) {
  Bytes out = {1, 2, 3};
  out.reserve(4096);
  const std::uint8_t* data = out.data();
  const Pose pose = make_pose(0.3, {1, 2, 3}, {4, 5, 6});
  const std::vector<TrackingElement> elements{{"A", pose}, {"B", pose}};
  append_transform(out, "T", 1, pose);
  append_tdata(out, "T", 1, elements);
  append_qtdata(out, "T", 1, elements);
  append_status(out, "T", 1, StatusCode::Ok, 0, "OK", "fine");
  append_rts(out, "RTS_TDATA", "T", 1, 0);
  EXPECT_EQ(out.data(), data);
  EXPECT_EQ(out.capacity(), 4096u);
  EXPECT_EQ(out[0], 1);
  EXPECT_EQ(out[2], 3);
  const std::size_t expected = 3 + (58 + 48) + (58 + 140) + (58 + 100) + (58 + 30 + 5) + (58 + 1);
  EXPECT_EQ(out.size(), expected);
  // The second message's header starts right after the first message.
  auto second = decode_header(header_of(out, 3 + 106));
  ASSERT_TRUE(second) << second.error().message;
  EXPECT_EQ(second->type, "TDATA");
  EXPECT_EQ(second->body_size, 140u);
}

TEST(Wire, TransformRoundTripsThroughLibopenigtlink) {
  const Pose pose = make_pose(2.1, {0.3, -1.0, 0.5}, {-120.5, 33.25, 1500.0});
  Bytes out;
  const std::uint64_t stamp = to_igtl_timestamp(1700000123.25);
  append_transform(out, "StylusToReference", stamp, pose);
  bool ok = false;
  auto message = library_unpack<::igtl::TransformMessage>(out, ok);
  ASSERT_TRUE(ok) << "libopenigtlink rejected the body (CRC)";
  EXPECT_STREQ(message->GetDeviceName(), "StylusToReference");
  EXPECT_STREQ(message->GetDeviceType(), "TRANSFORM");
  unsigned int sec = 0, frac = 0;
  message->GetTimeStamp(&sec, &frac);
  EXPECT_EQ((std::uint64_t{sec} << 32) | frac, stamp);
  ::igtl::Matrix4x4 m;
  message->GetMatrix(m);
  expect_matrix_near(m, pose);

  auto decoded = decode_transform(body_of(out));
  ASSERT_TRUE(decoded) << decoded.error().message;
  expect_pose_near(*decoded, pose);
}

TEST(Wire, LibopenigtlinkRejectsACorruptedBody) {
  Bytes out;
  append_transform(out, "X", 0, make_pose(0.5, {1, 0, 0}, {1, 2, 3}));
  out[kHeaderBytes + 5] ^= 0x01;
  bool ok = true;
  (void)library_unpack<::igtl::TransformMessage>(out, ok);
  EXPECT_FALSE(ok);
  EXPECT_NE(body_crc(body_of(out)), decode_header(header_of(out))->crc);
}

TEST(Wire, LibopenigtlinkTransformDecodes) {
  const Pose pose = make_pose(-0.7, {0.0, 0.2, 1.0}, {5.0, -6.0, 7.5});
  ::igtl::TransformMessage::Pointer message = ::igtl::TransformMessage::New();
  message->SetDeviceName("ProbeToTracker");
  ::igtl::Matrix4x4 m;
  const Eigen::Matrix4d T = pose.matrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) m[r][c] = static_cast<float>(T(r, c));
  }
  message->SetMatrix(m);
  message->Pack();
  const auto* bytes = static_cast<const std::uint8_t*>(message->GetPackPointer());
  const Bytes packed(bytes, bytes + message->GetPackSize());
  auto header = decode_header(header_of(packed));
  ASSERT_TRUE(header) << header.error().message;
  EXPECT_EQ(header->type, "TRANSFORM");
  EXPECT_EQ(header->device, "ProbeToTracker");
  EXPECT_EQ(header->crc, body_crc(body_of(packed)));
  auto decoded = decode_transform(body_of(packed));
  ASSERT_TRUE(decoded) << decoded.error().message;
  expect_pose_near(*decoded, pose);
}

TEST(Wire, TdataRoundTripsThroughLibopenigtlink) {
  const std::vector<TrackingElement> elements{{"StylusToReference", make_pose(0.4, {1, 1, 0}, {10, 20, 30})},
                                              {"AVeryLongToolNameThatIsCut", make_pose(1.4, {0, 1, 0}, {-10, 0, 300})},
                                              {"Probe", Pose::identity()}};
  Bytes out;
  append_tdata(out, "hybridtrack", to_igtl_timestamp(1700000000.0), elements);
  ASSERT_EQ(out.size(), kHeaderBytes + 3 * kTdataElementBytes);
  bool ok = false;
  auto message = library_unpack<::igtl::TrackingDataMessage>(out, ok);
  ASSERT_TRUE(ok);
  ASSERT_EQ(message->GetNumberOfTrackingDataElements(), 3);
  // Element names are cut to 19 characters: libopenigtlink reads one of 20 as empty.
  const char* names[] = {"StylusToReference", "AVeryLongToolNameTh", "Probe"};
  for (int k = 0; k < 3; ++k) {
    ::igtl::TrackingDataElement::Pointer e;
    message->GetTrackingDataElement(k, e);
    EXPECT_STREQ(e->GetName(), names[k]);
    EXPECT_EQ(e->GetType(), IGTL_TDATA_TYPE_6D);
    ::igtl::Matrix4x4 m;
    e->GetMatrix(m);
    expect_matrix_near(m, elements[static_cast<std::size_t>(k)].pose);
  }
  auto decoded = decode_tdata(body_of(out));
  ASSERT_TRUE(decoded) << decoded.error().message;
  ASSERT_EQ(decoded->size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ((*decoded)[k].name, names[k]);
    EXPECT_EQ((*decoded)[k].type, 2);
    expect_pose_near((*decoded)[k].pose, elements[k].pose);
  }
}

TEST(Wire, EmptyTdataHasAnEmptyBody) {
  Bytes out;
  append_tdata(out, "hybridtrack", 7, {});
  ASSERT_EQ(out.size(), kHeaderBytes);
  auto header = decode_header(header_of(out));
  ASSERT_TRUE(header);
  EXPECT_EQ(header->body_size, 0u);
  EXPECT_EQ(header->crc, 0u);
  EXPECT_TRUE(decode_tdata({})->empty());
}

TEST(Wire, QtdataRoundTripsThroughLibopenigtlink) {
  const std::vector<TrackingElement> elements{{"Stylus", make_pose(2.9, {1, -2, 0.5}, {1.5, -2.5, 1000})},
                                              {"Reference", make_pose(0.01, {0, 0, 1}, {0, 0, 0})}};
  Bytes out;
  append_qtdata(out, "hybridtrack", 99, elements);
  bool ok = false;
  auto message = library_unpack<::igtl::QuaternionTrackingDataMessage>(out, ok);
  ASSERT_TRUE(ok);
  ASSERT_EQ(message->GetNumberOfQuaternionTrackingDataElements(), 2);
  for (int k = 0; k < 2; ++k) {
    ::igtl::QuaternionTrackingDataElement::Pointer e;
    message->GetQuaternionTrackingDataElement(k, e);
    const TrackingElement& expected = elements[static_cast<std::size_t>(k)];
    EXPECT_EQ(std::string(e->GetName()), expected.name);
    float p[3], q[4];
    e->GetPosition(p);
    e->GetQuaternion(q);
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(p[r], expected.pose.translation()(r), 1e-3);
    EXPECT_NEAR(q[0], expected.pose.rotation().x(), 1e-6);
    EXPECT_NEAR(q[1], expected.pose.rotation().y(), 1e-6);
    EXPECT_NEAR(q[2], expected.pose.rotation().z(), 1e-6);
    EXPECT_NEAR(q[3], expected.pose.rotation().w(), 1e-6);
  }
  auto decoded = decode_qtdata(body_of(out));
  ASSERT_TRUE(decoded) << decoded.error().message;
  ASSERT_EQ(decoded->size(), 2u);
  expect_pose_near((*decoded)[0].pose, elements[0].pose);
  expect_pose_near((*decoded)[1].pose, elements[1].pose);
}

TEST(Wire, StatusRoundTripsThroughLibopenigtlink) {
  Bytes out;
  append_status(out, "StylusToReference", 5, StatusCode::NotReady, -42, "UNCERTAIN_AND_A_LONG_NAME",
                "source=fused bound_mm=3.125 flags=occluded");
  bool ok = false;
  auto message = library_unpack<::igtl::StatusMessage>(out, ok);
  ASSERT_TRUE(ok);
  EXPECT_EQ(message->GetCode(), 13);
  EXPECT_EQ(message->GetSubCode(), -42);
  // Cut to 19 and NUL-terminated: the library reads a full 20-byte field past its end.
  EXPECT_EQ(std::string(message->GetErrorName()), "UNCERTAIN_AND_A_LON");
  EXPECT_STREQ(message->GetStatusString(), "source=fused bound_mm=3.125 flags=occluded");

  auto decoded = decode_status(body_of(out));
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded->code, StatusCode::NotReady);
  EXPECT_EQ(decoded->subcode, -42);
  EXPECT_EQ(decoded->error_name, "UNCERTAIN_AND_A_LON");
  EXPECT_EQ(decoded->message, "source=fused bound_mm=3.125 flags=occluded");
}

TEST(Wire, LibopenigtlinkStatusDecodes) {
  ::igtl::StatusMessage::Pointer message = ::igtl::StatusMessage::New();
  message->SetDeviceName("Tracker");
  message->SetCode(::igtl::StatusMessage::STATUS_NOT_FOUND);
  message->SetSubCode(123456789012LL);
  message->SetErrorName("NOT_FOUND");
  message->SetStatusString("nothing here");
  message->Pack();
  const auto* bytes = static_cast<const std::uint8_t*>(message->GetPackPointer());
  const Bytes packed(bytes, bytes + message->GetPackSize());
  auto decoded = decode_status(body_of(packed));
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded->code, StatusCode::NotFound);
  EXPECT_EQ(decoded->subcode, 123456789012LL);
  EXPECT_EQ(decoded->error_name, "NOT_FOUND");
  EXPECT_EQ(decoded->message, "nothing here");
}

TEST(Wire, RtsRoundTripsThroughLibopenigtlink) {
  Bytes out;
  append_rts(out, "RTS_TDATA", "hybridtrack", 0, 1);
  bool ok = false;
  auto tdata = library_unpack<::igtl::RTSTrackingDataMessage>(out, ok);
  ASSERT_TRUE(ok);
  EXPECT_STREQ(tdata->GetDeviceType(), "RTS_TDATA");
  EXPECT_EQ(tdata->GetStatus(), 1);
  out.clear();
  append_rts(out, "RTS_QTDATA", "hybridtrack", 0, 0);
  auto qtdata = library_unpack<::igtl::RTSQuaternionTrackingDataMessage>(out, ok);
  ASSERT_TRUE(ok);
  EXPECT_STREQ(qtdata->GetDeviceType(), "RTS_QTDATA");
  EXPECT_EQ(qtdata->GetStatus(), 0);
}

TEST(Wire, LibopenigtlinkStartTrackingDataDecodes) {
  ::igtl::StartTrackingDataMessage::Pointer message = ::igtl::StartTrackingDataMessage::New();
  message->SetDeviceName("Client");
  message->SetResolution(50);
  message->SetCoordinateName("Reference");
  message->Pack();
  const auto* bytes = static_cast<const std::uint8_t*>(message->GetPackPointer());
  const Bytes packed(bytes, bytes + message->GetPackSize());
  auto header = decode_header(header_of(packed));
  ASSERT_TRUE(header);
  EXPECT_EQ(header->type, "STT_TDATA");
  auto start = decode_start_streaming(body_of(packed));
  ASSERT_TRUE(start) << start.error().message;
  EXPECT_EQ(start->resolution_ms, 50);
  EXPECT_EQ(start->coordinate_name, "Reference");
}

TEST(Wire, StartStreamingRejectsWrongSizesAndNegativeResolutions) {
  const Bytes short_body(35, 0);
  auto r = decode_start_streaming(short_body);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::Parse);
  EXPECT_NE(r.error().message.find("35"), std::string::npos);
  Bytes negative(36, 0);
  negative[0] = 0xFF;  // resolution -1 (big-endian)
  negative[1] = 0xFF;
  negative[2] = 0xFF;
  negative[3] = 0xFF;
  r = decode_start_streaming(negative);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("-1"), std::string::npos);
}

Bytes header_bytes(std::uint16_t version, std::string_view type, std::string_view device) {
  Bytes out;
  append_rts(out, type.empty() ? "X" : type, device, 0, 0);
  out[0] = static_cast<std::uint8_t>(version >> 8);
  out[1] = static_cast<std::uint8_t>(version & 0xFF);
  if (type.empty()) out[2] = 0;
  out.resize(kHeaderBytes);
  return out;
}

TEST(Wire, DecodeHeaderAcceptsVersionsOneAndTwo) {
  for (const std::uint16_t version : std::initializer_list<std::uint16_t>{1, 2}) {
    auto h = decode_header(header_of(header_bytes(version, "GET_STATUS", "Tool")));
    ASSERT_TRUE(h) << h.error().message;
    EXPECT_EQ(h->version, version);
    EXPECT_EQ(h->type, "GET_STATUS");
    EXPECT_EQ(h->device, "Tool");
    EXPECT_EQ(h->body_size, 1u);
  }
  // A device name filling all 20 bytes needs no NUL.
  auto full = decode_header(header_of(header_bytes(1, "STATUS", "ABCDEFGHIJKLMNOPQRST")));
  ASSERT_TRUE(full);
  EXPECT_EQ(full->device, "ABCDEFGHIJKLMNOPQRST");
}

TEST(Wire, DecodeHeaderRejectsBadVersionsAndTypeBytes) {
  for (const std::uint16_t version : std::initializer_list<std::uint16_t>{0, 3, 0x0100, 0xFFFF}) {
    auto h = decode_header(header_of(header_bytes(version, "GET_STATUS", "")));
    ASSERT_FALSE(h) << "version " << version;
    EXPECT_EQ(h.error().code, ErrorCode::Parse);
    EXPECT_NE(h.error().message.find("version"), std::string::npos);
  }
  auto empty = decode_header(header_of(header_bytes(1, "", "")));
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message.find("type"), std::string::npos);

  Bytes control = header_bytes(1, "GET_STATUS", "");
  control[4] = 0x01;
  auto bad_type = decode_header(header_of(control));
  ASSERT_FALSE(bad_type);
  EXPECT_NE(bad_type.error().message.find("type"), std::string::npos);

  Bytes high = header_bytes(1, "GET_STATUS", "Tool");
  high[14 + 1] = 0xC3;
  auto bad_device = decode_header(header_of(high));
  ASSERT_FALSE(bad_device);
  EXPECT_NE(bad_device.error().message.find("device"), std::string::npos);
}

TEST(Wire, TimestampsRoundTrip) {
  EXPECT_EQ(to_igtl_timestamp(1700000000.5), 0x6553F10080000000u);
  EXPECT_EQ(from_igtl_timestamp(0x6553F10080000000u), 1700000000.5);
  for (const double t : {0.0, 1.0, 1234567.000001, 1700000000.123456, 4294967295.25}) {
    EXPECT_NEAR(from_igtl_timestamp(to_igtl_timestamp(t)), t, 1e-6) << t;
  }
  // The fraction rounds; a fraction that rounds to a whole second carries.
  EXPECT_EQ(to_igtl_timestamp(10.0 + 0.49 / 4294967296.0), std::uint64_t{10} << 32);
  EXPECT_EQ(to_igtl_timestamp(std::nextafter(11.0, 0.0)), std::uint64_t{11} << 32);
  // Clamped outside 1970..2106.
  EXPECT_EQ(to_igtl_timestamp(-5.0), 0u);
  EXPECT_EQ(to_igtl_timestamp(std::nan("")), 0u);
  EXPECT_EQ(to_igtl_timestamp(4294967296.0), ~std::uint64_t{0});
  EXPECT_EQ(to_igtl_timestamp(1e300), ~std::uint64_t{0});
}

TEST(Wire, TransformDeviceNamesArePlusStyleAndCutTo20) {
  EXPECT_EQ(transform_device_name("Stylus", "Reference"), "StylusToReference");
  EXPECT_EQ(transform_device_name("LongerToolName", "Reference"), "LongerToolNameToRefe");
  EXPECT_EQ(transform_device_name("LongerToolName", "Reference").size(), kNameBytes);
}

TEST(Wire, StatusCodesFollowTheTable) {
  EXPECT_EQ(status_code_of(TrackingStatus::Ok), StatusCode::Ok);
  EXPECT_EQ(status_code_of(TrackingStatus::Stale), StatusCode::TimeOut);
  EXPECT_EQ(status_code_of(TrackingStatus::Missing), StatusCode::NotPresent);
  EXPECT_EQ(status_code_of(TrackingStatus::OutOfVolume), StatusCode::Overflow);
  EXPECT_EQ(status_code_of(TrackingStatus::Uncertain), StatusCode::NotReady);
  EXPECT_EQ(status_code_of(TrackingStatus::Distorted), StatusCode::UnknownError);
  EXPECT_EQ(status_code_of(TrackingStatus::Invalid), StatusCode::UnknownError);
}

TEST(Wire, DecodersNameTheWrongSize) {
  const Bytes b47(47, 0);
  auto t = decode_transform(b47);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, ErrorCode::Parse);
  EXPECT_NE(t.error().message.find("47"), std::string::npos);
  auto td = decode_tdata(Bytes(71, 0));
  ASSERT_FALSE(td);
  EXPECT_NE(td.error().message.find("71"), std::string::npos);
  auto qd = decode_qtdata(Bytes(49, 0));
  ASSERT_FALSE(qd);
  EXPECT_NE(qd.error().message.find("49"), std::string::npos);
  auto st = decode_status(Bytes(29, 0));
  ASSERT_FALSE(st);
  EXPECT_NE(st.error().message.find("29"), std::string::npos);
}

TEST(Wire, DecodeTransformRejectsAMatrixThatIsNoRotation) {
  // 48 zero bytes: a zero rotation matrix.
  auto zero = decode_transform(Bytes(48, 0));
  ASSERT_FALSE(zero);
  EXPECT_NE(zero.error().message.find("orthonormal"), std::string::npos);
  // A rotation scaled by 1.001.
  Bytes out;
  append_transform(out, "X", 0, Pose::identity());
  out[kHeaderBytes + 3] = 0x83;  // R11: 0x3f800000 -> 0x3f800083 (1 + 1.6e-5)
  auto scaled = decode_transform(body_of(out));
  ASSERT_FALSE(scaled);
  // Float rounding of a real rotation is accepted and re-orthonormalised.
  const Pose pose = make_pose(1.0, {1, 2, 3}, {0, 0, 0});
  out.clear();
  append_transform(out, "X", 0, pose);
  auto decoded = decode_transform(body_of(out));
  ASSERT_TRUE(decoded) << decoded.error().message;
  const Eigen::Matrix3d R = decoded->rotation_matrix();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
}

}  // namespace
}  // namespace hybridtrack::igtl
