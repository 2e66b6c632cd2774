#include "hybridtrack/devices/protocol/fob_protocol.hpp"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/devices/protocol/capture_decoder.hpp"
#include "hybridtrack/devices/protocol/capture_log.hpp"
#include "hybridtrack/devices/protocol/fob_command.hpp"
#include "hybridtrack/devices/protocol/fob_examine.hpp"
#include "hybridtrack/devices/protocol/fob_framer.hpp"
#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "support/allocation_probe.hpp"
#include "support/golden_frames.hpp"

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::kIgstkCaptures;

using ::testing::ElementsAre;
using ::testing::ElementsAreArray;
using ::testing::HasSubstr;

using Bytes = std::vector<std::uint8_t>;

Bytes bytes_of(std::span<const std::uint8_t> s) {
  return {s.begin(), s.end()};
}
Bytes bytes_of(const FobCommand& c) {
  return bytes_of(c.bytes());
}

/// PROTOCOLS.md section 1: POSITION/QUATERNION, 36 in, group address 2.
constexpr std::array<std::uint8_t, 15> kGolden{0xe3, 0x11, 0x0e, 0x77, 0x00, 0x00, 0x7f, 0x3f,
                                               0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x02};
constexpr FobRecordLayout kGoldenLayout{FobRecordFormat::PositionQuaternion, false, true};

constexpr double kStep = kFobWordStep;  // 2^-13

// ---------------------------------------------------------------------------------------
// Words and sizes

TEST(FobWords, GoldenVectorDecodes) {
  const auto m = decode_fob_record(kGolden, kGoldenLayout, FobPositionScale::Inches36);
  ASSERT_TRUE(m.has_value()) << m.error().message;
  const Eigen::Vector3d p_in = m->p_sensor_in_device_mm / kMmPerInch;
  EXPECT_NEAR(p_in.x(), 9.9976, 5e-5);
  EXPECT_NEAR(p_in.y(), -5.0010, 5e-5);
  EXPECT_EQ(p_in.z(), 0.0);
  EXPECT_NEAR(m->q_device_sensor.w(), 0.99988, 5e-6);
  EXPECT_EQ(m->q_device_sensor.w(), 32764.0 / 32768.0);  // +1 saturated at the largest 14-bit word
  EXPECT_EQ(m->q_device_sensor.x(), 0.0);
  EXPECT_EQ(m->q_device_sensor.y(), 0.0);
  EXPECT_EQ(m->q_device_sensor.z(), 0.0);
  EXPECT_EQ(m->fbb_address, std::optional<std::uint8_t>(2));
  EXPECT_FALSE(m->button.has_value());

  const auto pose = fob_pose(*m);
  ASSERT_TRUE(pose.has_value()) << pose.error().message;
  EXPECT_LT(rotation_distance_rad(*pose, Pose::identity()), 1e-12);
  EXPECT_NEAR(pose->translation().x(), 9.9976 * 25.4, 2e-3);

  // And back: the same 15 bytes.
  const auto encoded = encode_fob_record(*m, kGoldenLayout, FobPositionScale::Inches36);
  ASSERT_TRUE(encoded.has_value()) << encoded.error().message;
  EXPECT_THAT(bytes_of(encoded->bytes()), ElementsAreArray(kGolden));
}

TEST(FobWords, PackingKnownAnswersAndEveryWordRoundTrips) {
  EXPECT_EQ(fob_unpack_word(0x63, 0x11), 9100);
  EXPECT_EQ(fob_unpack_word(0x0e, 0x77), -4552);
  EXPECT_EQ(fob_unpack_word(0x7f, 0x3f), 32764);
  EXPECT_EQ(fob_unpack_word(0x00, 0x40), -32768);
  EXPECT_EQ(fob_unpack_word(0xe3, 0x11), 9100);  // bit 7 (the phasing bit) is not data
  for (int w = -32768; w <= 32764; w += 4) {
    const auto b = fob_pack_word(static_cast<std::int16_t>(w));
    ASSERT_EQ(b[0] & 0x80, 0);
    ASSERT_EQ(b[1] & 0x80, 0);
    ASSERT_EQ(fob_unpack_word(b[0], b[1]), w);
  }
  // The two low bits are lost.
  EXPECT_EQ(fob_unpack_word(fob_pack_word(1003)[0], fob_pack_word(1003)[1]), 1000);
}

TEST(FobWords, RecordSizes) {
  const std::array<std::size_t, 7> words{3, 3, 9, 6, 12, 4, 7};
  for (std::size_t i = 0; i < kFobRecordFormats.size(); ++i) {
    const FobRecordFormat f = kFobRecordFormats[i];
    SCOPED_TRACE(std::string(to_string(f)));
    EXPECT_EQ(fob_record_words(f), words[i]);
    EXPECT_EQ(fob_record_bytes(f, false), 2 * words[i]);
    EXPECT_EQ(fob_record_bytes(f, true), 2 * words[i] + 1);
    EXPECT_EQ(fob_record_bytes(f, true, true), 2 * words[i] + 2);
    EXPECT_EQ((FobRecordLayout{f, true, false}.bytes()), 2 * words[i] + 1);
    EXPECT_EQ(fob_format_from_command(fob_format_command(f)), f);
  }
  EXPECT_EQ(fob_record_bytes(FobRecordFormat::PositionQuaternion, false), 14u);
  EXPECT_EQ(kFobMaxRecordBytes, 26u);
  EXPECT_EQ(fob_format_command(FobRecordFormat::Quaternion), 0x5C);
  EXPECT_EQ(fob_format_command(FobRecordFormat::PositionQuaternion), 0x5D);
  EXPECT_EQ(fob_format_from_command('B'), std::nullopt);
  EXPECT_DOUBLE_EQ(fob_full_scale_mm(FobPositionScale::Inches36), 914.4);
  EXPECT_DOUBLE_EQ(fob_full_scale_mm(FobPositionScale::Inches72), 1828.8);
  EXPECT_NEAR(fob_position_step_mm(FobPositionScale::Inches36), 0.1116, 1e-4);
}

// ---------------------------------------------------------------------------------------
// Commands

TEST(FobCommands, KnownAnswers) {
  EXPECT_THAT(bytes_of(fob_point()), ElementsAre('B'));
  EXPECT_THAT(bytes_of(fob_stream()), ElementsAre('@'));
  EXPECT_THAT(bytes_of(fob_run()), ElementsAre('F'));
  EXPECT_THAT(bytes_of(fob_sleep()), ElementsAre('G'));
  EXPECT_THAT(bytes_of(fob_fbb_reset()), ElementsAre('/'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::Position)), ElementsAre('V'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::Angles)), ElementsAre('W'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::Matrix)), ElementsAre('X'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::PositionAngles)), ElementsAre('Y'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::PositionMatrix)), ElementsAre('Z'));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::Quaternion)), ElementsAre(0x5C));
  EXPECT_THAT(bytes_of(fob_select_format(FobRecordFormat::PositionQuaternion)), ElementsAre(0x5D));
  EXPECT_THAT(bytes_of(fob_report_rate(FobReportRate::Every1)), ElementsAre('Q'));
  EXPECT_THAT(bytes_of(fob_report_rate(FobReportRate::Every2)), ElementsAre('R'));
  EXPECT_THAT(bytes_of(fob_report_rate(FobReportRate::Every8)), ElementsAre('S'));
  EXPECT_THAT(bytes_of(fob_report_rate(FobReportRate::Every32)), ElementsAre('T'));
  EXPECT_THAT(bytes_of(fob_button_mode(true)), ElementsAre('M', 0x01));
  EXPECT_THAT(bytes_of(fob_examine_value(FobParameter::Revision)), ElementsAre('O', 0x01));
  EXPECT_THAT(bytes_of(fob_examine_value(FobParameter::FbbSystemStatus)), ElementsAre('O', '$'));
  EXPECT_THAT(bytes_of(fob_examine_value(FobParameter::ModelId)), ElementsAre('O', 0x0F));
  // The captures' CHANGE VALUE commands (flockofbirds_stream_06_06_2006.txt).
  EXPECT_THAT(bytes_of(*fob_autoconfig(2)), ElementsAre('P', '2', 0x02));
  EXPECT_THAT(bytes_of(fob_change_group_mode(true)), ElementsAre('P', '#', 0x01));
  EXPECT_THAT(bytes_of(fob_change_hemisphere(FobHemisphere::Aft)), ElementsAre('P', 0x16, 0x00, 0x01));
  EXPECT_THAT(bytes_of(fob_change_position_scaling(FobPositionScale::Inches72)), ElementsAre('P', 0x03, 0x01, 0x00));
  // Data words LSB first.
  EXPECT_THAT(bytes_of(*fob_change_value(FobParameter::RateCount, 0x1234)), ElementsAre('P', 0x06, 0x34, 0x12));
  EXPECT_THAT(bytes_of(*fob_change_value(FobParameter::GroupMode, 0)), ElementsAre('P', 0x23, 0x00));
  EXPECT_THAT(bytes_of(*fob_rs232_to_fbb(1)), ElementsAre(0xF1));
  EXPECT_THAT(bytes_of(*fob_rs232_to_fbb(15)), ElementsAre(0xFF));
}

TEST(FobCommands, HemisphereBytesTable) {
  struct Row {
    FobHemisphere h;
    std::uint8_t axis, sign;
  };
  constexpr std::array<Row, 6> kTable{{{FobHemisphere::Forward, 0x00, 0x00},
                                       {FobHemisphere::Aft, 0x00, 0x01},
                                       {FobHemisphere::Right, 0x06, 0x00},
                                       {FobHemisphere::Left, 0x06, 0x01},
                                       {FobHemisphere::Lower, 0x0C, 0x00},
                                       {FobHemisphere::Upper, 0x0C, 0x01}}};
  for (const Row& row : kTable) {
    SCOPED_TRACE(std::string(to_string(row.h)));
    EXPECT_THAT(bytes_of(fob_hemisphere(row.h)), ElementsAre('L', row.axis, row.sign));
    EXPECT_EQ(fob_hemisphere_from_bytes(row.axis, row.sign), row.h);
    const auto decoded = decode_fob_hemisphere(std::array<std::uint8_t, 2>{row.axis, row.sign});
    ASSERT_TRUE(decoded.has_value());
    EXPECT_EQ(*decoded, row.h);
  }
  EXPECT_EQ(fob_hemisphere_from_bytes(0x06, 0x02), std::nullopt);
  EXPECT_EQ(fob_hemisphere_from_bytes(0x01, 0x00), std::nullopt);
}

TEST(FobCommands, BadArgumentsNameTheValue) {
  const auto zero = fob_rs232_to_fbb(0);
  ASSERT_FALSE(zero.has_value());
  EXPECT_EQ(zero.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(zero.error().message, HasSubstr("address 0"));
  const auto sixteen = fob_rs232_to_fbb(16);
  ASSERT_FALSE(sixteen.has_value());
  EXPECT_THAT(sixteen.error().message, HasSubstr("address 16 is outside 1..15"));
  EXPECT_FALSE(fob_autoconfig(0).has_value());
  EXPECT_THAT(fob_autoconfig(15).error().message, HasSubstr("15 birds"));
  const auto read_only = fob_change_value(FobParameter::ModelId, 1);
  ASSERT_FALSE(read_only.has_value());
  EXPECT_THAT(read_only.error().message, HasSubstr("MODEL ID (15) can only be examined"));
  const auto too_big = fob_change_value(FobParameter::GroupMode, 256);
  ASSERT_FALSE(too_big.has_value());
  EXPECT_THAT(too_big.error().message, HasSubstr("value 256 does not fit"));
}

TEST(FobCommands, DecodeInvertsEveryEncoder) {
  std::vector<FobCommand> all{fob_point(),
                              fob_stream(),
                              fob_run(),
                              fob_sleep(),
                              fob_fbb_reset(),
                              fob_button_mode(false),
                              fob_button_mode(true),
                              fob_change_group_mode(true),
                              fob_change_position_scaling(FobPositionScale::Inches72),
                              *fob_autoconfig(3),
                              *fob_rs232_to_fbb(7),
                              *fob_change_value(FobParameter::Filter, 0xBEEF)};
  for (const auto f : kFobRecordFormats) all.push_back(fob_select_format(f));
  for (const auto r : {FobReportRate::Every1, FobReportRate::Every2, FobReportRate::Every8, FobReportRate::Every32}) {
    all.push_back(fob_report_rate(r));
  }
  for (const auto h : {FobHemisphere::Forward, FobHemisphere::Aft, FobHemisphere::Upper, FobHemisphere::Lower,
                       FobHemisphere::Left, FobHemisphere::Right}) {
    all.push_back(fob_hemisphere(h));
    all.push_back(fob_change_hemisphere(h));
  }
  for (const auto p : {FobParameter::Status, FobParameter::FbbSystemStatus, FobParameter::GroupMode}) {
    all.push_back(fob_examine_value(p));
  }
  for (const FobCommand& c : all) {
    SCOPED_TRACE(::testing::PrintToString(bytes_of(c)));
    // Followed by another command: only the first is read.
    Bytes stream = bytes_of(c);
    stream.push_back('B');
    const auto d = decode_fob_command(stream);
    ASSERT_TRUE(d.has_value()) << d.error().message;
    EXPECT_EQ(d->size, c.size());
  }
  const auto hemi = decode_fob_command(bytes_of(fob_hemisphere(FobHemisphere::Left)));
  EXPECT_EQ(hemi->kind, FobCommandKind::Hemisphere);
  EXPECT_EQ(hemi->hemisphere, FobHemisphere::Left);
  const auto change = decode_fob_command(bytes_of(*fob_change_value(FobParameter::Filter, 0xBEEF)));
  EXPECT_EQ(change->kind, FobCommandKind::ChangeValue);
  EXPECT_EQ(change->parameter, 4);
  EXPECT_EQ(change->value, 0xBEEF);
  const auto prefix = decode_fob_command(Bytes{0xF2, 'O', 0x01});
  EXPECT_EQ(prefix->kind, FobCommandKind::Rs232ToFbb);
  EXPECT_EQ(prefix->address, 2);
  EXPECT_EQ(prefix->size, 1u);
  const auto fmt = decode_fob_command(Bytes{']'});
  EXPECT_EQ(fmt->kind, FobCommandKind::SelectFormat);
  EXPECT_EQ(fmt->format, FobRecordFormat::PositionQuaternion);
}

TEST(FobCommands, DecodeErrorsNameTheByte) {
  EXPECT_THAT(decode_fob_command(Bytes{}).error().message, HasSubstr("no bytes"));
  EXPECT_THAT(decode_fob_command(Bytes{'k'}).error().message, HasSubstr("0x6B is not a command"));
  EXPECT_THAT(decode_fob_command(Bytes{'L', 0x00}).error().message, HasSubstr("needs 2 data byte(s), 1 given"));
  EXPECT_THAT(decode_fob_command(Bytes{'L', 0x07, 0x00}).error().message, HasSubstr("07 00 are none"));
  EXPECT_THAT(decode_fob_command(Bytes{'O'}).error().message, HasSubstr("EXAMINE VALUE"));
  EXPECT_THAT(decode_fob_command(Bytes{'M', 0x02}).error().message, HasSubstr("0x02 is neither 0 nor 1"));
  EXPECT_THAT(decode_fob_command(Bytes{'P', 0x05, 0x00}).error().message, HasSubstr("parameter 5"));
  EXPECT_THAT(decode_fob_command(Bytes{'P', 0x0F, 0x00}).error().message,
              HasSubstr("MODEL ID (15): that parameter can only be examined"));
  EXPECT_THAT(decode_fob_command(Bytes{'P', 0x16, 0x00}).error().message, HasSubstr("needs 3 data byte(s)"));
  EXPECT_THAT(decode_fob_command(Bytes{0xF0}).error().message, HasSubstr("address 0"));
  for (const auto& bad : {Bytes{}, Bytes{'k'}, Bytes{0xF0}}) {
    EXPECT_EQ(decode_fob_command(bad).error().code, ErrorCode::Parse);
  }
}

// ---------------------------------------------------------------------------------------
// EXAMINE replies

TEST(FobExamine, ReplyLengths) {
  const std::vector<std::pair<FobParameter, std::size_t>> table{
      {FobParameter::Status, 2},          {FobParameter::Revision, 2},        {FobParameter::CrystalSpeed, 2},
      {FobParameter::PositionScaling, 2}, {FobParameter::Filter, 2},          {FobParameter::RateCount, 2},
      {FobParameter::ErrorCode, 1},       {FobParameter::ModelId, 10},        {FobParameter::ExpandedError, 2},
      {FobParameter::FbbAddressMode, 1},  {FobParameter::Hemisphere, 2},      {FobParameter::SerialNumber, 2},
      {FobParameter::GroupMode, 1},       {FobParameter::FbbSystemStatus, 14}};
  for (const auto& [p, n] : table) {
    SCOPED_TRACE(std::string(to_string(p)));
    EXPECT_EQ(fob_examine_reply_bytes(p), n);
    EXPECT_EQ(fob_parameter_from_byte(static_cast<std::uint8_t>(p)), p);
  }
  EXPECT_EQ(fob_examine_reply_bytes(FobParameter::FbbSystemStatus, FobAddressMode::Expanded), 30u);
  EXPECT_EQ(fob_examine_reply_bytes(FobParameter::FbbSystemStatus, FobAddressMode::SuperExpanded), 126u);
  const auto autoconfig = fob_examine_reply_bytes(FobParameter::AutoConfig);
  ASSERT_FALSE(autoconfig.has_value());
  EXPECT_THAT(autoconfig.error().message, HasSubstr("AUTOCONFIG (50) can only be changed"));
}

TEST(FobExamine, StatusWordBits) {
  // 0xD108, the status the captures show before any format command: master, initialised,
  // running, no sync, POSITION/ANGLES (code 4), POINT mode.
  const auto s = decode_fob_status(Bytes{0x08, 0xD1});
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->word, 0xD108);
  EXPECT_TRUE(s->master);
  EXPECT_TRUE(s->initialized);
  EXPECT_FALSE(s->error);
  EXPECT_TRUE(s->running);
  EXPECT_FALSE(s->host_sync);
  EXPECT_FALSE(s->expanded_addressing);
  EXPECT_FALSE(s->crt_sync);
  EXPECT_TRUE(s->no_sync);
  EXPECT_FALSE(s->factory_test);
  EXPECT_FALSE(s->xoff);
  EXPECT_FALSE(s->sleeping);
  EXPECT_EQ(s->format, FobRecordFormat::PositionAngles);
  EXPECT_FALSE(s->streaming);
  // Every format code, and stream mode.
  const std::array<std::pair<unsigned, std::optional<FobRecordFormat>>, 10> codes{{
      {0, std::nullopt},
      {1, FobRecordFormat::Position},
      {2, FobRecordFormat::Angles},
      {3, FobRecordFormat::Matrix},
      {4, FobRecordFormat::PositionAngles},
      {5, FobRecordFormat::PositionMatrix},
      {6, std::nullopt},
      {7, FobRecordFormat::Quaternion},
      {8, FobRecordFormat::PositionQuaternion},
      {9, std::nullopt},
  }};
  for (const auto& [code, format] : codes) {
    const auto w = static_cast<std::uint8_t>((code << 1) | 1u);
    const auto st = decode_fob_status(Bytes{w, 0x20});
    EXPECT_EQ(st->format, format) << code;
    EXPECT_TRUE(st->streaming);
    EXPECT_TRUE(st->error);
  }
}

TEST(FobExamine, ValuesOfEachParameter) {
  const auto rev = decode_fob_revision(Bytes{0x03, 0x3C});
  EXPECT_EQ(*rev, (FobRevision{3, 60}));
  EXPECT_EQ(rev->number(), 3u * 256 + 60);
  EXPECT_THAT(decode_fob_revision(Bytes{0x03, 0xC8}).error().message, HasSubstr("200 is not hundredths"));

  EXPECT_EQ(*decode_fob_position_scaling(Bytes{0x00, 0x00}), FobPositionScale::Inches36);
  EXPECT_EQ(*decode_fob_position_scaling(Bytes{0x01, 0x00}), FobPositionScale::Inches72);
  const auto bad_scale = decode_fob_position_scaling(Bytes{0x02, 0x00});
  ASSERT_FALSE(bad_scale.has_value());
  EXPECT_EQ(bad_scale.error().code, ErrorCode::Parse);
  EXPECT_THAT(bad_scale.error().message, HasSubstr("word 0x0002 is neither 0 (36 in) nor 1 (72 in)"));

  EXPECT_EQ(decode_fob_word_value(FobParameter::SerialNumber, Bytes{0x06, 0x0D})->value, 3334);
  EXPECT_EQ(decode_fob_word_value(FobParameter::CrystalSpeed, Bytes{0x14, 0x00})->value, 20);
  EXPECT_EQ(decode_fob_word_value(FobParameter::Status, Bytes{0x00, 0x00}).error().code, ErrorCode::InvalidArgument);
  EXPECT_EQ(decode_fob_error_code(Bytes{0x0B})->code, 11);
  const auto expanded = decode_fob_expanded_error(Bytes{0x0D, 0x02});
  EXPECT_EQ(expanded->code, 13);
  EXPECT_EQ(expanded->detail, 2);

  const std::string model = "6DFOB     ";
  EXPECT_EQ(decode_fob_model_id(Bytes(model.begin(), model.end()))->text, "6DFOB");
  EXPECT_THAT(decode_fob_model_id(Bytes{'6', 'D', 0x01, ' ', ' ', ' ', ' ', ' ', ' ', ' '}).error().message,
              HasSubstr("byte 2 (0x01) is not printable"));

  EXPECT_EQ(*decode_fob_address_mode(Bytes{0}), FobAddressMode::Normal);
  EXPECT_EQ(*decode_fob_address_mode(Bytes{1}), FobAddressMode::Expanded);
  EXPECT_EQ(*decode_fob_address_mode(Bytes{3}), FobAddressMode::SuperExpanded);
  EXPECT_THAT(decode_fob_address_mode(Bytes{2}).error().message, HasSubstr("byte 2 is none of"));
  EXPECT_TRUE(decode_fob_group_mode(Bytes{1})->on);
  EXPECT_FALSE(decode_fob_group_mode(Bytes{0})->on);
  EXPECT_THAT(decode_fob_group_mode(Bytes{7}).error().message, HasSubstr("byte 7 is neither 0 nor 1"));

  Bytes fbb(14, 0x00);
  fbb[0] = 0xA1;  // flockofbirds_stream_06_06_2006.txt before AUTOCONFIG
  fbb[1] = 0xE0;
  const auto status = decode_fob_system_status(fbb);
  ASSERT_TRUE(status.has_value());
  ASSERT_EQ(status->devices.size(), 14u);
  EXPECT_EQ(status->accessible_count(), 2u);
  EXPECT_TRUE(status->devices[0].accessible());
  EXPECT_FALSE(status->devices[0].running());
  EXPECT_TRUE(status->devices[0].has_sensor());
  EXPECT_FALSE(status->devices[0].has_ert());
  EXPECT_EQ(status->devices[0].transmitters(), 1);
  EXPECT_TRUE(status->devices[1].running());
  EXPECT_EQ(status->devices[1].transmitters(), 0);

  // Wrong lengths name the parameter and both lengths.
  const auto short_reply = decode_fob_status(Bytes{0x08});
  ASSERT_FALSE(short_reply.has_value());
  EXPECT_EQ(short_reply.error().code, ErrorCode::Parse);
  EXPECT_THAT(short_reply.error().message, HasSubstr("STATUS (0) reply is 1 byte(s), expected 2"));
  EXPECT_THAT(decode_fob_system_status(Bytes(13, 0)).error().message, HasSubstr("expected 14"));

  // The generic decoder dispatches on the parameter.
  const auto generic = decode_fob_examine_reply(FobParameter::Revision, Bytes{0x03, 0x43});
  ASSERT_TRUE(generic.has_value());
  ASSERT_TRUE(std::holds_alternative<FobRevision>(*generic));
  EXPECT_EQ(std::get<FobRevision>(*generic), (FobRevision{3, 67}));
  EXPECT_FALSE(decode_fob_examine_reply(FobParameter::AutoConfig, Bytes{}).has_value());
}

// ---------------------------------------------------------------------------------------
// Records: conventions, round trips, errors

TEST(FobRecords, AngleConventionIsZYX) {
  const auto apply = [](double az, double el, double roll, const Eigen::Vector3d& v) -> Eigen::Vector3d {
    return fob_rotation_from_angles(Eigen::Vector3d(az, el, roll)) * v;
  };
  EXPECT_LT((apply(90, 0, 0, Eigen::Vector3d::UnitX()) - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_LT((apply(0, 90, 0, Eigen::Vector3d::UnitX()) + Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  EXPECT_LT((apply(0, 0, 90, Eigen::Vector3d::UnitY()) - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  // The manual's matrix M (rows) is the transpose: M11 = cE cA, M12 = cE sA, M13 = -sE,
  // M21 = -cR sA + sR sE cA, M23 = sR cE, M33 = cR cE.
  const double A = deg_to_rad(30), E = deg_to_rad(-20), R = deg_to_rad(65);
  const Eigen::Matrix3d M = fob_rotation_from_angles(Eigen::Vector3d(30, -20, 65)).transpose();
  EXPECT_NEAR(M(0, 0), std::cos(E) * std::cos(A), 1e-12);
  EXPECT_NEAR(M(0, 1), std::cos(E) * std::sin(A), 1e-12);
  EXPECT_NEAR(M(0, 2), -std::sin(E), 1e-12);
  EXPECT_NEAR(M(1, 0), -std::cos(R) * std::sin(A) + std::sin(R) * std::sin(E) * std::cos(A), 1e-12);
  EXPECT_NEAR(M(1, 2), std::sin(R) * std::cos(E), 1e-12);
  EXPECT_NEAR(M(2, 2), std::cos(R) * std::cos(E), 1e-12);
  // Angles back.
  const Eigen::Vector3d back = fob_angles_from_rotation(M.transpose());
  EXPECT_LT((back - Eigen::Vector3d(30, -20, 65)).norm(), 1e-9);
}

TEST(FobRecords, MatrixWordsAreColumnByColumn) {
  // Words 1..9 (x 4 x 8) in the order M11 M21 M31 M12 ...: M(r, c) = word 3c + r.
  Bytes record;
  for (int i = 0; i < 9; ++i) {
    const auto b = fob_pack_word(static_cast<std::int16_t>((i + 1) * 1024));
    record.push_back(b[0]);
    record.push_back(b[1]);
  }
  record[0] |= kFobPhasingBit;
  const auto d = decode_fob_record(record, FobRecordLayout{FobRecordFormat::Matrix}, FobPositionScale::Inches36);
  ASSERT_TRUE(d.has_value()) << d.error().message;
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) EXPECT_DOUBLE_EQ(d->R_sensor_device(r, c), (3 * c + r + 1) / 32.0);
  }
}

/// A random pose: uniform rotation, position within `fraction` of the full scale.
Pose random_pose(std::mt19937& rng, FobPositionScale scale, double fraction = 0.99) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  const double fs = fob_full_scale_mm(scale) * fraction;
  return *Pose::from_quaternion(q.normalized(), Eigen::Vector3d(u(rng) * fs, u(rng) * fs, u(rng) * fs));
}

/// The rotation error a format's quantisation allows (rad), derived in fob_record.hpp:
/// angles: three half steps; matrix: |E|_F <= 3 step, so <= 3 step / sqrt(2); quaternion:
/// |e| <= 1.5 step, angle <= 2 |e|.
double rotation_bound_rad(FobRecordFormat f) {
  if (fob_has_angles(f)) return deg_to_rad(1.5 * kFobAngleStepDeg) + 1e-9;
  if (fob_has_matrix(f)) return 3.0 * kStep;
  return 4.0 * kStep;
}

TEST(FobRecords, EncodeDecodeRoundTripsWithinTheQuantisation) {
  std::mt19937 rng(20060606);
  for (const auto scale : {FobPositionScale::Inches36, FobPositionScale::Inches72}) {
    for (const FobRecordFormat f : kFobRecordFormats) {
      SCOPED_TRACE(fmt::format("{} at {} in", to_string(f), fob_full_scale_in(scale)));
      double worst_p = 0.0;
      double worst_r = 0.0;
      for (int i = 0; i < 2000; ++i) {
        const Pose T = random_pose(rng, scale);
        FobMeasurement m = fob_measurement_from_pose(T, f);
        const FobRecordLayout layout{f, i % 2 == 0, i % 3 == 0};
        if (layout.button_mode) m.button = 0x10;
        if (layout.group_mode) m.fbb_address = static_cast<std::uint8_t>(1 + i % 14);
        const auto encoded = encode_fob_record(m, layout, scale);
        ASSERT_TRUE(encoded.has_value()) << encoded.error().message;
        ASSERT_EQ(encoded->size, layout.bytes());
        const auto d = decode_fob_record(encoded->bytes(), layout, scale);
        ASSERT_TRUE(d.has_value()) << d.error().message;
        EXPECT_EQ(d->button, m.button);
        EXPECT_EQ(d->fbb_address, m.fbb_address);
        if (fob_has_position(f)) {
          const double e = (d->p_sensor_in_device_mm - T.translation()).cwiseAbs().maxCoeff();
          worst_p = std::max(worst_p, e);
        }
        if (fob_has_orientation(f)) {
          const auto q = fob_orientation(*d);
          ASSERT_TRUE(q.has_value()) << q.error().message;
          worst_r =
              std::max(worst_r, rotation_distance_rad(*Pose::from_quaternion(*q, Eigen::Vector3d::Zero()),
                                                      *Pose::from_quaternion(T.rotation(), Eigen::Vector3d::Zero())));
        }
        if (fob_has_position(f) && fob_has_orientation(f)) {
          ASSERT_TRUE(fob_pose(*d).has_value());
        }
      }
      EXPECT_LE(worst_p, fob_position_step_mm(scale) / 2 + 1e-9);
      // Within the bound, and not trivially small: the quantisation is really there.
      if (fob_has_orientation(f)) {
        EXPECT_LE(worst_r, rotation_bound_rad(f));
        EXPECT_GT(worst_r, kStep / 10);
      }
      if (fob_has_position(f)) {
        EXPECT_GT(worst_p, fob_position_step_mm(scale) / 4);
      }
    }
  }
}

TEST(FobRecords, EveryFormatAgreesOnOnePose) {
  std::mt19937 rng(7);
  for (int i = 0; i < 200; ++i) {
    const Pose T = random_pose(rng, FobPositionScale::Inches36);
    for (const FobRecordFormat f :
         {FobRecordFormat::PositionAngles, FobRecordFormat::PositionMatrix, FobRecordFormat::PositionQuaternion}) {
      const FobMeasurement m = fob_measurement_from_pose(T, f);
      const auto pose = fob_pose(m);  // unquantised: only the conventions are under test
      ASSERT_TRUE(pose.has_value()) << pose.error().message;
      EXPECT_LT(rotation_distance_rad(*pose, T), 1e-9) << to_string(f);
      EXPECT_LT(translation_distance_mm(*pose, T), 1e-9);
    }
  }
}

TEST(FobRecords, DecodeEncodeIsExactOnAnyValidRecord) {
  // Random words (any 14-bit values, even a non-orthonormal matrix) survive decode + encode.
  std::mt19937 rng(36);
  std::uniform_int_distribution<int> byte(0, 127);
  for (int i = 0; i < 5000; ++i) {
    const FobRecordFormat f = kFobRecordFormats[static_cast<std::size_t>(i) % kFobRecordFormats.size()];
    const FobRecordLayout layout{f, i % 2 == 1, i % 4 < 2};
    const auto scale = i % 3 == 0 ? FobPositionScale::Inches72 : FobPositionScale::Inches36;
    Bytes record(layout.bytes());
    for (auto& b : record) b = static_cast<std::uint8_t>(byte(rng));
    record[0] |= kFobPhasingBit;
    if (layout.group_mode) record.back() = static_cast<std::uint8_t>(1 + byte(rng) % 14);
    const auto d = decode_fob_record(record, layout, scale);
    ASSERT_TRUE(d.has_value()) << d.error().message;
    const auto e = encode_fob_record(*d, layout, scale);
    ASSERT_TRUE(e.has_value()) << e.error().message;
    ASSERT_EQ(bytes_of(e->bytes()), record) << to_string(f);
  }
}

TEST(FobRecords, DecodeErrorsNameTheByte) {
  Bytes record(kGolden.begin(), kGolden.end());
  record[5] = 0x96;
  const auto phasing = decode_fob_record(record, kGoldenLayout, FobPositionScale::Inches36);
  ASSERT_FALSE(phasing.has_value());
  EXPECT_EQ(phasing.error().code, ErrorCode::Parse);
  EXPECT_EQ(phasing.error().message, "FOB record byte 5 has the phasing bit set (0x96): record rejected");

  record = Bytes(kGolden.begin(), kGolden.end());
  record[0] = 0x63;
  EXPECT_EQ(decode_fob_record(record, kGoldenLayout, FobPositionScale::Inches36).error().message,
            "FOB record byte 0 lacks the phasing bit (0x63): record rejected");

  record = Bytes(kGolden.begin(), kGolden.end());
  record.back() = 0;
  EXPECT_THAT(decode_fob_record(record, kGoldenLayout, FobPositionScale::Inches36).error().message,
              HasSubstr("byte 14 is FBB address 0"));

  const auto length = decode_fob_record(std::span(kGolden).first(14), kGoldenLayout, FobPositionScale::Inches36);
  ASSERT_FALSE(length.has_value());
  EXPECT_THAT(length.error().message, HasSubstr("14 bytes, POSITION/QUATERNION in group mode needs 15"));
}

TEST(FobRecords, EncodeErrorsNameTheValue) {
  FobMeasurement m = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::PositionAngles);
  const FobRecordLayout layout{FobRecordFormat::PositionAngles};
  m.p_sensor_in_device_mm = Eigen::Vector3d(0, 915.0, 0);
  const auto far = encode_fob_record(m, layout, FobPositionScale::Inches36);
  ASSERT_FALSE(far.has_value());
  EXPECT_EQ(far.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(far.error().message, HasSubstr("position y = 915.000 mm is outside the 36 in (914.4 mm) full scale"));
  EXPECT_TRUE(encode_fob_record(m, layout, FobPositionScale::Inches72).has_value());
  m.p_sensor_in_device_mm = Eigen::Vector3d(-914.4, 0, 0);  // -32768 is a word
  EXPECT_TRUE(encode_fob_record(m, layout, FobPositionScale::Inches36).has_value());
  m.p_sensor_in_device_mm.x() = std::nan("");
  EXPECT_THAT(encode_fob_record(m, layout, FobPositionScale::Inches36).error().message, HasSubstr("not finite"));

  EXPECT_THAT(
      encode_fob_record(m, FobRecordLayout{FobRecordFormat::Matrix}, FobPositionScale::Inches36).error().message,
      HasSubstr("is POSITION/ANGLES but the layout is MATRIX"));

  FobMeasurement q = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::Quaternion);
  q.q_device_sensor.x() = 1.5;
  EXPECT_THAT(
      encode_fob_record(q, FobRecordLayout{FobRecordFormat::Quaternion}, FobPositionScale::Inches36).error().message,
      HasSubstr("quaternion q1 = 1.5 is outside [-1, 1]"));
  q.q_device_sensor.x() = 0.0;
  EXPECT_THAT(
      encode_fob_record(q, FobRecordLayout{FobRecordFormat::Quaternion, false, true}, FobPositionScale::Inches36)
          .error()
          .message,
      HasSubstr("needs an FBB address"));
  EXPECT_THAT(
      encode_fob_record(q, FobRecordLayout{FobRecordFormat::Quaternion, true, false}, FobPositionScale::Inches36)
          .error()
          .message,
      HasSubstr("needs a button byte"));
}

TEST(FobRecords, OrientationAndPoseRefuseWhatTheRecordLacks) {
  FobMeasurement position = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::Position);
  EXPECT_THAT(fob_orientation(position).error().message, HasSubstr("POSITION record carries no orientation"));
  EXPECT_THAT(fob_pose(position).error().message, HasSubstr("has no orientation"));
  const FobMeasurement angles = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::Angles);
  EXPECT_TRUE(fob_orientation(angles).has_value());
  EXPECT_THAT(fob_pose(angles).error().message, HasSubstr("ANGLES record has no position"));

  // Beyond the 14-bit tolerances.
  FobMeasurement q = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::PositionQuaternion);
  q.q_device_sensor = Eigen::Quaterniond(1.0 - 6 * kStep, 0, 0, 0);
  const auto off = fob_pose(q);
  ASSERT_FALSE(off.has_value());
  EXPECT_EQ(off.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(off.error().message, HasSubstr("FOB POSITION/QUATERNION record: quaternion"));
  q.q_device_sensor = Eigen::Quaterniond(1.0 - 3 * kStep, 0, 0, 0);
  EXPECT_TRUE(fob_pose(q).has_value());

  FobMeasurement mx = fob_measurement_from_pose(Pose::identity(), FobRecordFormat::PositionMatrix);
  mx.R_sensor_device(0, 1) = 10 * kStep;
  EXPECT_THAT(fob_pose(mx).error().message, HasSubstr("FOB POSITION/MATRIX record: rotation is not orthonormal"));
  mx.R_sensor_device(0, 1) = 2 * kStep;
  EXPECT_TRUE(fob_pose(mx).has_value());
  mx.R_sensor_device = -Eigen::Matrix3d::Identity();
  EXPECT_THAT(fob_pose(mx).error().message, HasSubstr("reflection"));
}

// ---------------------------------------------------------------------------------------
// Framer

/// `count` golden records (addresses 1, 2, ...), each after `garbage` bytes.
Bytes golden_stream(int count, const Bytes& garbage = {}) {
  Bytes out;
  for (int i = 0; i < count; ++i) {
    out.insert(out.end(), garbage.begin(), garbage.end());
    out.insert(out.end(), kGolden.begin(), kGolden.end());
    out.back() = static_cast<std::uint8_t>(1 + i % 14);
  }
  return out;
}

std::vector<Bytes> frame_all(FobFramer& framer, std::span<const std::uint8_t> stream, std::size_t chunk) {
  std::vector<Bytes> records;
  for (std::size_t at = 0; at < stream.size(); at += chunk) {
    framer.feed(stream.subspan(at, std::min(chunk, stream.size() - at)),
                [&](std::span<const std::uint8_t> r) { records.emplace_back(r.begin(), r.end()); });
  }
  return records;
}

TEST(FobFramer, CleanStreamInEveryChunkSize) {
  const Bytes stream = golden_stream(6);
  for (std::size_t chunk = 1; chunk <= stream.size(); ++chunk) {
    FobFramer framer(kGoldenLayout);
    const auto records = frame_all(framer, stream, chunk);
    ASSERT_EQ(records.size(), 6u) << chunk;
    for (std::size_t i = 0; i < records.size(); ++i) {
      EXPECT_EQ(records[i].front(), 0xE3);
      EXPECT_EQ(static_cast<std::size_t>(records[i].back()), 1 + i);
      EXPECT_TRUE(decode_fob_record(records[i], kGoldenLayout, FobPositionScale::Inches36).has_value());
    }
    EXPECT_EQ(framer.counts().records, 6u);
    EXPECT_EQ(framer.counts().discarded_bytes, 0u);
    EXPECT_EQ(framer.counts().rejected(), 0u);
    EXPECT_EQ(framer.partial_bytes(), 0u);
  }
}

TEST(FobFramer, ResynchronisesOnGarbageWithoutThePhasingBit) {
  const Bytes stream = golden_stream(4, Bytes{0x00, 0x7F, 0x42});
  for (const std::size_t chunk : {1u, 2u, 5u, 16u, 100u}) {
    FobFramer framer(kGoldenLayout);
    EXPECT_EQ(frame_all(framer, stream, chunk).size(), 4u);
    EXPECT_EQ(framer.counts().discarded_bytes, 12u);
    EXPECT_EQ(framer.counts().rejected(), 0u);
  }
  // Starting in the middle of a record: its tail is discarded.
  const Bytes mid(stream.begin() + 3 + 6, stream.end());
  FobFramer framer(kGoldenLayout);
  EXPECT_EQ(frame_all(framer, mid, 3).size(), 3u);
  EXPECT_EQ(framer.counts().discarded_bytes, 9u + 9u);  // the record's tail, then the garbage
}

TEST(FobFramer, RejectsARecordWithAMisplacedPhasingBit) {
  Bytes stream = golden_stream(3);
  stream[15 + 5] = 0x96;  // the second record's byte 5
  for (const std::size_t chunk : {1u, 4u, 15u, 45u}) {
    FobFramer framer(kGoldenLayout);
    const auto records = frame_all(framer, stream, chunk);
    // Record 2 is lost twice over: its bytes 0-4, then the 10 bytes from the 0x96 on,
    // which the next record's phasing byte interrupts.
    ASSERT_EQ(records.size(), 2u);
    EXPECT_EQ(records[0].back(), 1);
    EXPECT_EQ(records[1].back(), 3);
    EXPECT_EQ(framer.counts().rejected_phasing, 2u);
    EXPECT_EQ(framer.counts().rejected_address, 0u);
    ASSERT_TRUE(framer.counts().last_rejection.has_value());
    EXPECT_EQ(framer.counts().last_rejection->byte_index, 10u);
    EXPECT_EQ(framer.counts().last_rejection->byte, 0xE3);
  }
  // The first rejection, as an error.
  Bytes first(stream.begin(), stream.begin() + 21);
  FobFramer framer(kGoldenLayout);
  frame_all(framer, first, 1);
  ASSERT_TRUE(framer.counts().last_rejection.has_value());
  EXPECT_EQ(framer.counts().last_rejection->reason, FobRejectReason::PhasingBitInRecord);
  EXPECT_EQ(to_error(*framer.counts().last_rejection).message,
            "FOB record byte 5 has the phasing bit set (0x96): record rejected");
}

TEST(FobFramer, RejectsALostByteAtTheNextRecord) {
  Bytes stream = golden_stream(3);
  stream.erase(stream.begin() + 15 + 7);  // the second record loses a byte
  FobFramer framer(kGoldenLayout);
  const auto records = frame_all(framer, stream, 7);
  ASSERT_EQ(records.size(), 2u);
  EXPECT_EQ(records[1].back(), 3);
  EXPECT_EQ(framer.counts().rejected_phasing, 1u);
  EXPECT_EQ(framer.counts().last_rejection->byte_index, 14u);
}

TEST(FobFramer, GroupAddressByte) {
  Bytes stream = golden_stream(3);
  stream[14] = 0;   // address 0
  stream[29] = 15;  // above 14
  FobFramer framer(kGoldenLayout);
  const auto records = frame_all(framer, stream, 2);
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(records[0].back(), 3);
  EXPECT_EQ(framer.counts().rejected_address, 2u);
  EXPECT_EQ(framer.counts().last_rejection->reason, FobRejectReason::BadGroupAddress);
  EXPECT_EQ(to_error(*framer.counts().last_rejection).message,
            "FOB record byte 14 is FBB address 15, outside 1..14: record rejected");
  // With expanded addressing 15 is fine.
  FobFramer expanded(kGoldenLayout, 30);
  EXPECT_EQ(frame_all(expanded, stream, 2).size(), 2u);
}

TEST(FobFramer, LayoutChangeDropsThePartialRecord) {
  FobFramer framer(kGoldenLayout);
  const Bytes stream = golden_stream(1);
  frame_all(framer, std::span(stream).first(8), 8);
  EXPECT_EQ(framer.partial_bytes(), 8u);
  framer.set_layout(FobRecordLayout{FobRecordFormat::PositionQuaternion});
  EXPECT_EQ(framer.partial_bytes(), 0u);
  EXPECT_EQ(framer.counts().rejected(), 0u);
  const auto records = frame_all(framer, std::span(stream).first(14), 3);
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(records[0].size(), 14u);
}

TEST(FobFramer, NoAllocationPerRecordOnceWarm) {
  const Bytes stream = golden_stream(200, Bytes{0x01});
  FobFramer framer(kGoldenLayout);
  std::size_t seen = 0;
  double sum_x = 0.0;
  const auto on_record = [&](std::span<const std::uint8_t> r) {
    ++seen;
    const auto m = decode_fob_record(r, kGoldenLayout, FobPositionScale::Inches36);
    if (m) sum_x += m->p_sensor_in_device_mm.x();
  };
  framer.feed(std::span(stream).first(40), on_record);  // warm up
  const long before = ::hybridtrack::testing::allocations.load();
  framer.feed(std::span(stream).subspan(40), on_record);
  const long allocated = ::hybridtrack::testing::allocations.load() - before;
  EXPECT_EQ(allocated, 0);
  EXPECT_EQ(seen, 200u);
  EXPECT_NEAR(sum_x, 200 * 9100 * 914.4 / 32768, 1e-6);
}

// ---------------------------------------------------------------------------------------
// The real Flock of Birds captures: every `receive` decoded in the context the host's
// commands set up. Skipped when the folder is absent.

struct SeenRecord {
  FobMeasurement m;
  unsigned bird = 1;
  std::size_t line = 0;
};

struct ExamineReply {
  FobParameter parameter;
  unsigned bird;
  FobExamineValue value;
};

/// Follows one log with the library's walker: the commands set the state, and each receive
/// is decoded as the reply the last command asked for. Every problem is a test failure.
struct CaptureWalk : FobCaptureWalker {
  std::vector<SeenRecord> records;
  std::vector<ExamineReply> examines;

  void on_record(const FobCaptureRecord& r) override {
    SCOPED_TRACE(fmt::format("line {}", r.line));
    EXPECT_GE(r.bird, 1u);
    EXPECT_LE(r.bird, flock_size());
    ASSERT_TRUE(r.measurement.has_value()) << r.measurement.error().message;
    records.push_back(SeenRecord{*r.measurement, r.bird, r.line});
  }
  void on_examine(FobParameter parameter, unsigned bird, const FobExamineValue& value, const CaptureEntry&) override {
    examines.push_back(ExamineReply{parameter, bird, value});
  }
  void on_problem(std::size_t line, std::string message) override { ADD_FAILURE() << "line " << line << ": " << message; }

  template <class T>
  std::vector<T> examined(FobParameter p) const {
    std::vector<T> out;
    for (const auto& e : examines) {
      if (e.parameter == p) out.push_back(std::get<T>(e.value));
    }
    return out;
  }
};

/// Figures of one log, printed for the record and checked.
struct Figures {
  std::map<FobRecordFormat, std::size_t> per_format;
  double max_q_norm_error = 0.0;
  double max_matrix_error = 0.0;                                            // over the matrices within the tolerance
  std::vector<std::size_t> rejected_matrix_lines;                           // matrices beyond the tolerance
  std::map<unsigned, std::pair<Eigen::Vector3d, Eigen::Vector3d>> p_range;  // per bird: min, max (mm)
};

class FobRealCaptures : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real data in " << kIgstkCaptures;
  }

  /// Walks the log, checks every record and returns its figures.
  Figures walk(std::string_view name, CaptureWalk& w) {
    const auto log = read_capture_log(kIgstkCaptures / name);
    EXPECT_TRUE(log.has_value()) << (log ? "" : log.error().message);
    if (!log) return {};
    w.walk(*log);
    Figures f;
    for (const SeenRecord& r : w.records) {
      SCOPED_TRACE(fmt::format("line {}, bird {}", r.line, r.bird));
      const FobMeasurement& m = r.m;
      ++f.per_format[m.format];
      bool usable = true;
      if (fob_has_quaternion(m.format)) {
        // Unit within the 14-bit resolution: kFobQuaternionNormTolerance (4 steps, 4.9e-4).
        const double e = std::abs(m.q_device_sensor.norm() - 1.0);
        f.max_q_norm_error = std::max(f.max_q_norm_error, e);
        EXPECT_LE(e, kFobQuaternionNormTolerance);
      }
      if (fob_has_matrix(m.format)) {
        const Eigen::Matrix3d& M = m.R_sensor_device;
        const double e = (M.transpose() * M - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
        EXPECT_GT(M.determinant(), 0.9);
        if (e <= kFobMatrixOrthonormalityTolerance) {
          f.max_matrix_error = std::max(f.max_matrix_error, e);
        } else {
          // Beyond the quantisation: the record must be refused, with the error named.
          f.rejected_matrix_lines.push_back(r.line);
          usable = false;
          const auto pose = fob_pose(m);
          EXPECT_FALSE(pose.has_value());
          if (pose) continue;
          EXPECT_THAT(pose.error().message, HasSubstr("rotation is not orthonormal"));
          std::printf("[ FOB log  ] %s line %zu (bird %u): matrix |M^T M - I| = %.4f, refused: %s\n",
                      std::string(name).c_str(), r.line, r.bird, e, pose.error().message.c_str());
        }
      }
      if (fob_has_position(m.format)) {
        const Eigen::Vector3d& p = m.p_sensor_in_device_mm;
        auto [range, inserted] = f.p_range.try_emplace(r.bird, p, p);
        range->second.first = range->second.first.cwiseMin(p);
        range->second.second = range->second.second.cwiseMax(p);
        // Plausible: inside the full scale, not saturated, not inside the transmitter.
        const FobPositionScale scale = w.bird(r.bird).scale;
        EXPECT_LT(p.cwiseAbs().maxCoeff(), fob_full_scale_mm(scale) - fob_position_step_mm(scale));
        EXPECT_GT(p.norm(), 50.0);
        if (usable) {
          const auto pose = fob_pose(m);
          EXPECT_TRUE(pose.has_value()) << (pose ? "" : pose.error().message);
        }
      }
      if (m.button) {
        EXPECT_THAT((std::array<int, 4>{0x00, 0x10, 0x30, 0x70}), ::testing::Contains(int{*m.button}));
      }
    }
    std::string formats;
    for (const auto& [format, n] : f.per_format) formats += fmt::format(" {} x{}", to_string(format), n);
    std::printf("[ FOB log  ] %s: %zu records:%s; max |‖q‖-1| %.3g; max |M^T M - I| %.3g (%zu matrix refused)\n",
                std::string(name).c_str(), w.records.size(), formats.c_str(), f.max_q_norm_error, f.max_matrix_error,
                f.rejected_matrix_lines.size());
    for (const auto& [bird, range] : f.p_range) {
      const auto& [lo, hi] = range;
      std::printf("[ FOB log  ]   bird %u position mm: x [%.1f, %.1f] y [%.1f, %.1f] z [%.1f, %.1f]\n", bird, lo.x(),
                  hi.x(), lo.y(), hi.y(), lo.z(), hi.z());
    }
    return f;
  }

  struct Agreement {
    double deg = 1e9;             // matrix record vs the next angles record of the bird
    double deg_transposed = 1e9;  // the same, had the matrix been R_device_sensor itself
    double mm = 1e9;
  };

  /// A matrix record against the angles record after it, for one bird.
  static Agreement matrix_vs_angles(const CaptureWalk& w, unsigned bird) {
    const SeenRecord* matrix = nullptr;
    const SeenRecord* angles = nullptr;
    for (const auto& r : w.records) {
      if (r.bird != bird) continue;
      if (!matrix && fob_has_matrix(r.m.format)) matrix = &r;
      if (matrix && !angles && fob_has_angles(r.m.format)) angles = &r;
    }
    if (!matrix || !angles) return {};
    const auto a = fob_pose(matrix->m);
    const auto b = fob_pose(angles->m);
    if (!a || !b) return {};
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(matrix->m.R_sensor_device, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const auto other = Pose::from_rotation(svd.matrixU() * svd.matrixV().transpose(), a->translation());
    return {rotation_distance_deg(*a, *b), rotation_distance_deg(*other, *b), translation_distance_mm(*a, *b)};
  }
};

TEST_F(FobRealCaptures, PositionQuaternionLog_03_21_2006) {
  CaptureWalk w;
  const Figures f = walk("flockofbirds_stream_03_21_2006.txt", w);
  EXPECT_EQ(w.records.size(), 10u);
  EXPECT_EQ(f.per_format.at(FobRecordFormat::PositionQuaternion), 10u);
  EXPECT_GT(f.max_q_norm_error, 0.0);  // the quantisation shows
  const auto revisions = w.examined<FobRevision>(FobParameter::Revision);
  ASSERT_EQ(revisions.size(), 1u);
  EXPECT_EQ(revisions[0], (FobRevision{3, 60}));
  const auto scales = w.examined<FobPositionScale>(FobParameter::PositionScaling);
  ASSERT_EQ(scales.size(), 1u);
  EXPECT_EQ(scales[0], FobPositionScale::Inches36);
  const auto status = w.examined<FobStatus>(FobParameter::Status);
  ASSERT_EQ(status.size(), 1u);
  EXPECT_EQ(status[0].word, 0xD108);
  EXPECT_EQ(status[0].format, FobRecordFormat::PositionAngles);  // before the host's `]`
  // A sensor at rest: every record within a few word steps of the first.
  const Pose first = *fob_pose(w.records.front().m);
  for (const auto& r : w.records) {
    const Pose p = *fob_pose(r.m);
    EXPECT_LT(translation_distance_mm(p, first), 5 * fob_position_step_mm(FobPositionScale::Inches36));
    EXPECT_LT(rotation_distance_deg(p, first), 0.1);
  }
  EXPECT_NEAR(first.translation().x(), 9816 * 914.4 / 32768, 1e-9);
}

TEST_F(FobRealCaptures, PositionMatrixThenAnglesWithButtons_05_31_2006) {
  CaptureWalk w;
  const Figures f = walk("flockofbirds_stream_05_31_2006.txt", w);
  EXPECT_EQ(w.records.size(), 11u);
  EXPECT_EQ(f.per_format.at(FobRecordFormat::PositionMatrix), 1u);
  EXPECT_EQ(f.per_format.at(FobRecordFormat::PositionAngles), 10u);
  for (const auto& r : w.records) EXPECT_EQ(r.m.button, std::optional<std::uint8_t>(0));
  const auto models = w.examined<FobModelId>(FobParameter::ModelId);
  ASSERT_EQ(models.size(), 1u);
  EXPECT_EQ(models[0].text, "6DFOB");
  const auto bus = w.examined<FobSystemStatus>(FobParameter::FbbSystemStatus);
  ASSERT_EQ(bus.size(), 1u);
  EXPECT_EQ(bus[0].accessible_count(), 0u);  // a standalone bird
  // The matrix convention, checked on data: the sensor is at rest, so the MATRIX record
  // and the ANGLES record 8 ms later describe one rotation.
  const Agreement a = matrix_vs_angles(w, 1);
  std::printf("[ FOB log  ] matrix vs angles, bird 1: %.3f deg, %.3f mm (untransposed matrix: %.1f deg)\n", a.deg, a.mm,
              a.deg_transposed);
  EXPECT_LT(a.deg, 0.1);
  EXPECT_GT(a.deg_transposed, 10.0);  // the other reading of the matrix is plainly wrong
  EXPECT_LT(a.mm, 1.0);
  EXPECT_TRUE(f.rejected_matrix_lines.empty());
}

TEST_F(FobRealCaptures, GroupModeTwoBirds_06_06_2006) {
  CaptureWalk w;
  const Figures f = walk("flockofbirds_stream_06_06_2006.txt", w);
  EXPECT_TRUE(w.group_mode());
  EXPECT_EQ(w.flock_size(), 2u);
  EXPECT_EQ(w.records.size(), 22u);
  EXPECT_EQ(f.per_format.at(FobRecordFormat::PositionMatrix), 2u);
  EXPECT_EQ(f.per_format.at(FobRecordFormat::PositionAngles), 20u);
  // Records alternate between the two birds.
  for (std::size_t i = 0; i < w.records.size(); ++i) {
    EXPECT_EQ(w.records[i].bird, 1 + i % 2) << i;
    EXPECT_EQ(w.records[i].m.fbb_address, std::optional<std::uint8_t>(static_cast<std::uint8_t>(1 + i % 2)));
  }
  const auto serials = w.examined<FobWordValue>(FobParameter::SerialNumber);
  ASSERT_EQ(serials.size(), 2u);
  EXPECT_EQ(serials[0].value, 3334);
  EXPECT_EQ(serials[1].value, 5207);
  const auto hemispheres = w.examined<FobHemisphere>(FobParameter::Hemisphere);
  EXPECT_THAT(hemispheres, ElementsAre(FobHemisphere::Forward, FobHemisphere::Aft, FobHemisphere::Forward));
  const auto bus = w.examined<FobSystemStatus>(FobParameter::FbbSystemStatus);
  ASSERT_EQ(bus.size(), 1u);
  EXPECT_EQ(bus[0].accessible_count(), 2u);
  EXPECT_EQ(bus[0].devices[0].transmitters(), 1);  // the master drives the transmitter
  const auto revisions = w.examined<FobRevision>(FobParameter::Revision);
  ASSERT_EQ(revisions.size(), 3u);
  for (const auto& r : revisions) EXPECT_EQ(r, (FobRevision{3, 67}));
  // Bird 1 is nearly at rest (its azimuth drifts 0.35 deg over the ten angle records, as
  // after a reset): its matrix and the angles 85 ms later agree within that drift.
  const Agreement a = matrix_vs_angles(w, 1);
  std::printf("[ FOB log  ] matrix vs angles, bird 1: %.3f deg, %.3f mm (untransposed matrix: %.1f deg)\n", a.deg, a.mm,
              a.deg_transposed);
  EXPECT_LT(a.deg, 0.3);
  EXPECT_GT(a.deg_transposed, 10.0);
  EXPECT_LT(a.mm, 1.0);
  // Bird 2's first records are not settled: its position jumps ~400 mm within 40 ms before
  // it comes to rest, and its matrix record (line 54) is 2-4 % off orthonormal, far beyond
  // the 14-bit quantisation. The codec refuses that one record; every other record passes.
  EXPECT_THAT(f.rejected_matrix_lines, ElementsAre(54u));
}

}  // namespace
}  // namespace hybridtrack::devices
