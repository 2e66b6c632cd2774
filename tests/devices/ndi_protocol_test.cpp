// NDI Combined API codec: CRC known answers, command and reply framing, the golden BX frame of
// PROTOCOLS.md byte for byte, TX / GX known text from the real captures, round trips over every
// reply option, and malformed input (bad CRCs, truncation, garbage) that must never decode.
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "support/allocation_probe.hpp"
#include "support/golden_frames.hpp"
#include "support/hex_bytes.hpp"

namespace hybridtrack::devices {
namespace {

using hybridtrack::testing::bytes_of;
using hybridtrack::testing::from_hex;
using hybridtrack::testing::kGoldenBx;

using Bytes = std::vector<std::uint8_t>;

/// A BX:0001 reply of polaris_stream_08_31_2005_NDICommandInterpreter.txt (entry 51): handle 1
/// missing, handle 2 valid.
const Bytes kCapturedBx = from_hex(
    "c4a537003b23020102310000003101000002011cdb103fb1731c3f1d39c13e1849cf3ecfe4b2c20a132443c48709c5"
    "8887543d310000003001000000002b0a");

/// A TX:0001 reply of aurora_stream_multichan_11_11_2005.txt (entry 35): two 5-DOF sensors.
constexpr std::string_view kCapturedTx =
    "020A+08157-00068+05783+00000-004931+005713-015905+000000000003F00000018\n"
    "0B+07041+07100-00058+00000+005135+000874-024557+000000000003F00000018\n"
    "0000DF96\r";

/// A GX reply of aurora_stream_03_30_2005_1.txt: port 1 valid, ports 2 and 3 disabled.
constexpr std::string_view kCapturedGx =
    "+07238-00176-06896+00000-013657+007508-028175+39137\nDISABLED\nDISABLED\n0000003F\n2B67\r";

Bytes with_crcs(Bytes frame) {
  const std::uint16_t header = ndi_crc16(std::span<const std::uint8_t>(frame).first(4));
  frame[4] = static_cast<std::uint8_t>(header & 0xFF);
  frame[5] = static_cast<std::uint8_t>(header >> 8);
  const std::size_t n = frame.size() - 8;
  const std::uint16_t body = ndi_crc16(std::span<const std::uint8_t>(frame).subspan(6, n));
  frame[frame.size() - 2] = static_cast<std::uint8_t>(body & 0xFF);
  frame[frame.size() - 1] = static_cast<std::uint8_t>(body >> 8);
  return frame;
}

NdiHandleReport valid_handle(std::uint8_t handle) {
  NdiHandleReport h;
  h.handle = handle;
  h.status = NdiHandleStatus::Valid;
  h.has_pose = true;
  h.q = {0.5, -0.5, 0.5, -0.5};
  h.t_mm = {10.5, -20.25, 300.0};
  h.error = 0.125;
  h.port_status = 0x31;
  h.frame_number = 0x1234;
  return h;
}

/// A reply that uses every field of every option (values on both wire grids).
NdiTrackingReply full_reply() {
  NdiTrackingReply reply;
  NdiHandleReport a = valid_handle(0x01);
  NdiToolInfo info;
  info.tool = 0x12;
  for (std::size_t k = 0; k < info.markers.size(); ++k) info.markers[k] = static_cast<std::uint8_t>(k % 6);
  a.tool_info = info;
  a.active_stray = NdiActiveStray{0x01, std::array<double, 3>{1.25, -2.5, -1000.0}};
  for (int m = 0; m < 6; ++m) {
    a.tool_markers.push_back({{1.0 * m, -2.0 * m, 0.5 * m}, m % 2 == 1});
  }
  NdiHandleReport b;
  b.handle = 0x0A;
  b.status = NdiHandleStatus::Missing;
  b.port_status = 0x71;
  b.frame_number = 0xFFFFFFFF;
  b.tool_info = NdiToolInfo{};
  b.active_stray = NdiActiveStray{0x02, std::nullopt};
  NdiHandleReport c;
  c.handle = 0x0B;
  c.status = NdiHandleStatus::Disabled;
  reply.handles = {a, b, c};
  for (int m = 0; m < 9; ++m) reply.passive_strays.push_back({{100.25 * m, -3.5, -2000.0}, m == 0 || m == 8});
  reply.system_status = 0x0030;
  return reply;
}

void expect_same(const NdiTrackingReply& a, const NdiTrackingReply& b, double tolerance) {
  ASSERT_EQ(a.handles.size(), b.handles.size());
  EXPECT_EQ(a.system_status, b.system_status);
  for (std::size_t i = 0; i < a.handles.size(); ++i) {
    SCOPED_TRACE("handle index " + std::to_string(i));
    const NdiHandleReport& x = a.handles[i];
    const NdiHandleReport& y = b.handles[i];
    EXPECT_EQ(x.handle, y.handle);
    EXPECT_EQ(x.status, y.status);
    EXPECT_EQ(x.has_pose, y.has_pose);
    EXPECT_EQ(x.port_status, y.port_status);
    EXPECT_EQ(x.frame_number, y.frame_number);
    if (x.status == NdiHandleStatus::Valid) {
      for (std::size_t k = 0; k < 4; ++k) EXPECT_NEAR(x.q[k], y.q[k], tolerance);
      for (std::size_t k = 0; k < 3; ++k) EXPECT_NEAR(x.t_mm[k], y.t_mm[k], tolerance);
      EXPECT_NEAR(x.error, y.error, tolerance);
    }
    ASSERT_EQ(x.tool_info.has_value(), y.tool_info.has_value());
    if (x.tool_info) {
      EXPECT_EQ(x.tool_info->tool, y.tool_info->tool);
      EXPECT_EQ(x.tool_info->markers, y.tool_info->markers);
    }
    ASSERT_EQ(x.active_stray.has_value(), y.active_stray.has_value());
    if (x.active_stray) {
      EXPECT_EQ(x.active_stray->status, y.active_stray->status);
      ASSERT_EQ(x.active_stray->p_mm.has_value(), y.active_stray->p_mm.has_value());
      if (x.active_stray->p_mm) {
        for (std::size_t k = 0; k < 3; ++k)
          EXPECT_NEAR((*x.active_stray->p_mm)[k], (*y.active_stray->p_mm)[k], tolerance);
      }
    }
    ASSERT_EQ(x.tool_markers.size(), y.tool_markers.size());
    for (std::size_t m = 0; m < x.tool_markers.size(); ++m) {
      EXPECT_EQ(x.tool_markers[m].out_of_volume, y.tool_markers[m].out_of_volume);
      for (std::size_t k = 0; k < 3; ++k) EXPECT_NEAR(x.tool_markers[m].p_mm[k], y.tool_markers[m].p_mm[k], tolerance);
    }
  }
  ASSERT_EQ(a.passive_strays.size(), b.passive_strays.size());
  for (std::size_t m = 0; m < a.passive_strays.size(); ++m) {
    EXPECT_EQ(a.passive_strays[m].out_of_volume, b.passive_strays[m].out_of_volume);
    for (std::size_t k = 0; k < 3; ++k)
      EXPECT_NEAR(a.passive_strays[m].p_mm[k], b.passive_strays[m].p_mm[k], tolerance);
  }
}

/// Every option combination the codecs know (0x0001 with and without the others).
std::vector<std::uint16_t> all_options() {
  std::vector<std::uint16_t> out;
  for (std::uint16_t bits = 0; bits < 64; ++bits) {
    std::uint16_t option = bits & 0x0F;
    if ((bits & 0x10) != 0) option |= ndi_reply_option::kAllTransforms;
    if ((bits & 0x20) != 0) option |= ndi_reply_option::kPassiveStrays;
    out.push_back(option);
  }
  return out;
}

/// `full_reply` cut down to what `option` can carry.
NdiTrackingReply reply_for(std::uint16_t option, bool binary) {
  NdiTrackingReply reply = full_reply();
  for (NdiHandleReport& h : reply.handles) {
    if ((option & ndi_reply_option::kTransforms) == 0) {
      if (!binary) h.status = NdiHandleStatus::NotReported;
      h.has_pose = false;
      h.q = {1.0, 0.0, 0.0, 0.0};
      h.t_mm = {0.0, 0.0, 0.0};
      h.error = 0.0;
      h.port_status = 0;
      h.frame_number = 0;
    }
    const bool ends = h.status == NdiHandleStatus::Disabled;
    if ((option & ndi_reply_option::kToolInfo) == 0 || ends) {
      h.tool_info.reset();
    } else if (!h.tool_info) {
      h.tool_info = NdiToolInfo{};
    }
    if ((option & ndi_reply_option::kActiveStray) == 0 || ends) {
      h.active_stray.reset();
    } else if (!h.active_stray) {
      h.active_stray = NdiActiveStray{};
    }
    if ((option & ndi_reply_option::kToolMarkers) == 0 || ends) h.tool_markers.clear();
  }
  if ((option & ndi_reply_option::kPassiveStrays) == 0) reply.passive_strays.clear();
  return reply;
}

// ---- CRC

TEST(NdiCrc, KnownAnswers) {
  EXPECT_EQ(ndi_crc16("123456789"), 0xBB3D);
  EXPECT_EQ(ndi_crc16(""), 0x0000);
  EXPECT_EQ(ndi_crc16("INIT:"), 0xE3A5);
  EXPECT_EQ(ndi_crc16("OKAY"), 0xA896);
  EXPECT_EQ(ndi_crc16("RESET"), 0xBE6F);
  EXPECT_EQ(ndi_crc16("VER:0"), 0x65EE);
  EXPECT_EQ(ndi_crc16("TSTART:"), 0x5423);
  EXPECT_EQ(ndi_crc16("TSTOP:"), 0x2C14);
  EXPECT_EQ(ndi_crc16("BX:0801"), 0x00EC);
  EXPECT_EQ(ndi_crc16("PHSR:00"), 0x20FF);
  const Bytes digits = bytes_of("123456789");
  EXPECT_EQ(ndi_crc16(std::span<const std::uint8_t>(digits)), 0xBB3D);
}

TEST(NdiCrc, GoldenBxFrameCrcs) {
  const std::span<const std::uint8_t> frame(kGoldenBx);
  EXPECT_EQ(ndi_crc16(frame.first(4)), 0x233B);
  EXPECT_EQ(ndi_crc16(frame.subspan(6, frame.size() - 8)), 0x9014);
}

// ---- commands

TEST(NdiCommand, FormatsBothStyles) {
  EXPECT_EQ(format_ndi_command("BX", "0801"), "BX:080100EC\r");
  EXPECT_EQ(format_ndi_command("INIT"), "INIT:E3A5\r");
  EXPECT_EQ(format_ndi_command("PHSR", "00"), "PHSR:0020FF\r");
  EXPECT_EQ(format_ndi_command("COMM", "50000"), "COMM:500000048\r");
  EXPECT_EQ(format_ndi_command("COMM", "40000", NdiCommandStyle::Space), "COMM 40000\r");
  EXPECT_EQ(format_ndi_command("INIT", "", NdiCommandStyle::Space), "INIT\r");
}

TEST(NdiCommand, BuildersMatchTheCapturedCommands) {
  // Every expected string below was sent by a real host in ../shared/realdata/igstk/Input.
  EXPECT_EQ(ndi_pinit_command(0x0A), "PINIT:0AD5EB\r");
  EXPECT_EQ(ndi_pinit_command(0x01), "PINIT:0131EA\r");
  EXPECT_EQ(ndi_pena_command(0x0A, NdiToolPriority::Dynamic), "PENA:0ADAD1E\r");
  EXPECT_EQ(ndi_pena_command(0x01, NdiToolPriority::Dynamic), "PENA:01D6D3B\r");
  EXPECT_EQ(ndi_phf_command(0x01), "PHF:01CF0C\r");
  EXPECT_EQ(ndi_phf_command(0x02), "PHF:02CE4C\r");
  EXPECT_EQ(ndi_phsr_command(0x00), "PHSR:0020FF\r");
  EXPECT_EQ(ndi_phsr_command(0x01), "PHSR:01E03E\r");
  EXPECT_EQ(ndi_phsr_command(0x02), "PHSR:02E17E\r");
  EXPECT_EQ(ndi_phsr_command(0x03), "PHSR:0321BF\r");
  EXPECT_EQ(ndi_tx_command(0x0801), "TX:0801C19B\r");
  EXPECT_EQ(ndi_tx_command(0x0001), "TX:0001031A\r");
  EXPECT_EQ(ndi_tx_command(0x1000), "TX:10003FDA\r");
  EXPECT_EQ(ndi_bx_command(0x0001), "BX:0001C26D\r");
  EXPECT_EQ(ndi_bx_command(0x1000), "BX:1000FEAD\r");
  NdiPhrqRequest phrq;
  phrq.port = "0A";
  const Result<std::string> request = ndi_phrq_command(phrq);
  ASSERT_TRUE(request) << request.error().message;
  EXPECT_EQ(*request, "PHRQ:**********0A**62D3\r");
  phrq.port = "0AB";
  const Result<std::string> bad = ndi_phrq_command(phrq);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(bad.error().message.find("'0AB'"), std::string::npos) << bad.error().message;
}

TEST(NdiCommand, ParsesBothStyles) {
  const Result<NdiCommand> tx = parse_ndi_command("TX:0801C19B\r");
  ASSERT_TRUE(tx) << tx.error().message;
  EXPECT_EQ(tx->name, "TX");
  EXPECT_EQ(tx->parameters, "0801");
  EXPECT_EQ(tx->style, NdiCommandStyle::Crc);
  EXPECT_EQ(tx->crc, 0xC19B);

  const Result<NdiCommand> gx = parse_ndi_command("GX:C60B");  // CR dropped, as logs do
  ASSERT_TRUE(gx) << gx.error().message;
  EXPECT_EQ(gx->name, "GX");
  EXPECT_EQ(gx->parameters, "");

  const Result<NdiCommand> comm = parse_ndi_command("COMM 40000");
  ASSERT_TRUE(comm) << comm.error().message;
  EXPECT_EQ(comm->name, "COMM");
  EXPECT_EQ(comm->parameters, "40000");
  EXPECT_EQ(comm->style, NdiCommandStyle::Space);
  EXPECT_FALSE(comm->crc.has_value());

  const Result<NdiCommand> init = parse_ndi_command("INIT \r");
  ASSERT_TRUE(init) << init.error().message;
  EXPECT_EQ(init->name, "INIT");
  EXPECT_EQ(init->parameters, "");

  const Result<NdiCommand> phrq = parse_ndi_command("PHRQ:**********0A**62D3\r");
  ASSERT_TRUE(phrq) << phrq.error().message;
  EXPECT_EQ(phrq->parameters, "**********0A**");
}

TEST(NdiCommand, RejectsBadCrcAndGarbage) {
  const Result<NdiCommand> bad = parse_ndi_command("TX:0801C19C\r");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::Parse);
  EXPECT_EQ(bad.error().message, "NDI command 'TX:0801' CRC 0xC19C != computed 0xC19B");
  for (const std::string_view text :
       {std::string_view(""), std::string_view("\r"), std::string_view("tx:0801C19B"), std::string_view("TX:01"),
        std::string_view("TX:0801ZZZZ"), std::string_view("\x01\x02", 2), std::string_view("TX:08\n01C19B")}) {
    const Result<NdiCommand> r = parse_ndi_command(text);
    EXPECT_FALSE(r) << "'" << text << "' parsed";
    if (!r) {
      EXPECT_EQ(r.error().code, ErrorCode::Parse);
    }
  }
}

TEST(NdiCommand, ReplyOptions) {
  const auto option = [](std::string_view text) {
    const Result<NdiCommand> command = parse_ndi_command(text);
    EXPECT_TRUE(command) << text;
    return ndi_reply_option_of(*command);
  };
  EXPECT_EQ(option("TX:0801C19B"), 0x0801);
  EXPECT_EQ(option("GX:C60B"), 0x0001);
  EXPECT_EQ(option(format_ndi_command("BX", "1000")), 0x1000);
  EXPECT_FALSE(option(format_ndi_command("TX", "08")));
  const Result<std::uint16_t> unsupported = option(format_ndi_command("BX", "2001"));
  ASSERT_FALSE(unsupported);
  EXPECT_NE(unsupported.error().message.find("0x2000"), std::string::npos) << unsupported.error().message;
}

TEST(NdiComm, BaudCodesBothWays) {
  const std::vector<std::pair<char, std::uint32_t>> table = {{'0', 9600},   {'1', 14400},   {'2', 19200},
                                                             {'3', 38400},  {'4', 57600},   {'5', 115200},
                                                             {'6', 921600}, {'7', 1228739}, {'A', 230400}};
  for (const auto& [code, baud] : table) {
    EXPECT_EQ(ndi_baud_code(baud), code);
    EXPECT_EQ(ndi_baud_rate(code), baud);
  }
  EXPECT_EQ(ndi_baud_rate('a'), 230400U);
  const Result<char> none = ndi_baud_code(12345);
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(none.error().message.find("12345"), std::string::npos);
  EXPECT_FALSE(ndi_baud_rate('8'));
  EXPECT_FALSE(ndi_baud_rate('B'));
}

TEST(NdiComm, ParametersRoundTrip) {
  const Result<NdiCommSettings> fast = parse_comm_parameters("50000");
  ASSERT_TRUE(fast) << fast.error().message;
  EXPECT_EQ(fast->baud, 115200U);
  EXPECT_EQ(fast->data_bits, 8);
  EXPECT_EQ(fast->parity, NdiParity::None);
  EXPECT_EQ(fast->stop_bits, 1);
  EXPECT_FALSE(fast->handshake);
  const Result<NdiCommSettings> odd = parse_comm_parameters("31211");
  ASSERT_TRUE(odd) << odd.error().message;
  EXPECT_EQ(odd->baud, 38400U);
  EXPECT_EQ(odd->data_bits, 7);
  EXPECT_EQ(odd->parity, NdiParity::Even);
  EXPECT_EQ(odd->stop_bits, 2);
  EXPECT_TRUE(odd->handshake);
  for (const std::string_view text : {"00000", "40000", "50000", "A1101", "70010", "31211"}) {
    const Result<NdiCommSettings> settings = parse_comm_parameters(text);
    ASSERT_TRUE(settings) << text;
    EXPECT_EQ(format_comm_parameters(*settings), std::string(text));
  }
  const Result<NdiCommSettings> parity = parse_comm_parameters("50300");
  ASSERT_FALSE(parity);
  EXPECT_NE(parity.error().message.find("parity digit '3'"), std::string::npos) << parity.error().message;
  EXPECT_FALSE(parse_comm_parameters("5000"));
  EXPECT_FALSE(parse_comm_parameters("90000"));
  NdiCommSettings nine;
  nine.data_bits = 9;
  EXPECT_FALSE(format_comm_parameters(nine));
}

TEST(NdiPvwr, ChunksAddressesAndPadding) {
  Bytes rom(100);
  for (std::size_t k = 0; k < rom.size(); ++k) rom[k] = static_cast<std::uint8_t>(k * 7 + 1);
  const Result<std::vector<std::string>> commands = ndi_pvwr_commands(0x0A, rom);
  ASSERT_TRUE(commands) << commands.error().message;
  ASSERT_EQ(commands->size(), 2U);
  for (std::size_t c = 0; c < commands->size(); ++c) {
    const std::string& text = (*commands)[c];
    EXPECT_EQ(text.size(), 144U);  // as in the captures: PVWR: + 2 + 4 + 128 + CRC + CR
    const Result<NdiCommand> command = parse_ndi_command(text);
    ASSERT_TRUE(command) << command.error().message;
    EXPECT_EQ(command->name, "PVWR");
    const Result<NdiPvwrChunk> chunk = parse_pvwr_parameters(command->parameters);
    ASSERT_TRUE(chunk) << chunk.error().message;
    EXPECT_EQ(chunk->handle, 0x0A);
    EXPECT_EQ(chunk->address, c * 64);
    for (std::size_t k = 0; k < 64; ++k) {
      const std::size_t at = c * 64 + k;
      EXPECT_EQ(chunk->bytes[k], at < rom.size() ? rom[at] : 0) << "byte " << at;
    }
  }
  EXPECT_FALSE(ndi_pvwr_commands(0x01, Bytes{}));
  EXPECT_FALSE(ndi_pvwr_commands(0x01, Bytes(0x10001, 0)));
}

TEST(NdiPvwr, CapturedCommandReads) {
  // aurora_stream_09_28_2005.txt, entry 8: the chunk at 0x0100 holds "Mednetix" and "5DK".
  const std::string text =
      "PVWR:0A01000000000000000000000000000000000000000000000000000000000000000000000000004D65646E657469780000"
      "000035444B0000000000000000000000000092D7\r";
  const Result<NdiCommand> command = parse_ndi_command(text);
  ASSERT_TRUE(command) << command.error().message;
  const Result<NdiPvwrChunk> chunk = parse_pvwr_parameters(command->parameters);
  ASSERT_TRUE(chunk) << chunk.error().message;
  EXPECT_EQ(chunk->handle, 0x0A);
  EXPECT_EQ(chunk->address, 0x0100);
  EXPECT_EQ(std::string(chunk->bytes.begin() + 36, chunk->bytes.begin() + 44), "Mednetix");
  EXPECT_EQ(format_ndi_command("PVWR", command->parameters), text);
  EXPECT_FALSE(parse_pvwr_parameters(command->parameters.substr(1)));
}

// ---- replies

TEST(NdiReply, RecognisesKinds) {
  const Result<NdiReply> okay = parse_ndi_reply("OKAYA896\r");
  ASSERT_TRUE(okay) << okay.error().message;
  EXPECT_EQ(okay->kind, NdiReplyKind::Okay);
  EXPECT_EQ(okay->body, "OKAY");
  const Result<NdiReply> reset = parse_ndi_reply("RESETBE6F\r");
  ASSERT_TRUE(reset);
  EXPECT_EQ(reset->kind, NdiReplyKind::Reset);
  const Result<NdiReply> data = parse_ndi_reply("001414\r");
  ASSERT_TRUE(data);
  EXPECT_EQ(data->kind, NdiReplyKind::Data);
  EXPECT_EQ(data->body, "00");
  const Result<NdiReply> warning = parse_ndi_reply(format_ndi_reply("WARNING02"));
  ASSERT_TRUE(warning);
  EXPECT_EQ(warning->kind, NdiReplyKind::Warning);
  EXPECT_EQ(warning->code, 0x02);
  EXPECT_EQ(format_ndi_reply("OKAY"), "OKAYA896\r");
}

TEST(NdiReply, ErrorRepliesCarryTheirCodeAndMeaning) {
  // aurora_stream_multichan_11_11_2005.txt, entry 48: the reply to PINIT:0A.
  const Result<NdiReply> reply = parse_ndi_reply("ERROR133A42\r");
  ASSERT_TRUE(reply) << reply.error().message;
  EXPECT_EQ(reply->kind, NdiReplyKind::Error);
  EXPECT_EQ(reply->code, 0x13);
  EXPECT_EQ(ndi_reply_error(*reply).message, "device replied ERROR13 (unable to initialise the tool in its port)");
  EXPECT_EQ(ndi_error_description(0x04), "invalid CRC calculated for command");
  EXPECT_EQ(ndi_error_description(0x0D), "no tool assigned to the selected port handle");
  EXPECT_EQ(ndi_error_description(0x00), "unknown error code");
  EXPECT_EQ(ndi_error_description(0x26), "unknown error code");
  EXPECT_EQ(ndi_error_description(0xFF), "unknown error code");

  EXPECT_TRUE(expect_ndi_okay("OKAYA896\r"));
  EXPECT_TRUE(expect_ndi_okay(format_ndi_reply("WARNING04")));
  const Result<void> error = expect_ndi_okay("ERROR133A42\r");
  ASSERT_FALSE(error);
  EXPECT_NE(error.error().message.find("ERROR13"), std::string::npos);
  EXPECT_FALSE(expect_ndi_okay("001414\r"));
  EXPECT_FALSE(expect_ndi_okay("RESETBE6F\r"));
}

TEST(NdiReply, BadFramesNameTheProblem) {
  const Result<NdiReply> crc = parse_ndi_reply("OKAYA897\r");
  ASSERT_FALSE(crc);
  EXPECT_EQ(crc.error().code, ErrorCode::Parse);
  EXPECT_EQ(crc.error().message, "reply CRC 0xA897 != computed 0xA896 (body 'OKAY')");
  const Result<NdiReply> no_cr = parse_ndi_reply("OKAYA896");
  ASSERT_FALSE(no_cr);
  EXPECT_NE(no_cr.error().message.find("does not end with CR"), std::string::npos);
  const Result<NdiReply> control = parse_ndi_reply(format_ndi_reply(std::string("OK\x07Y", 4)));
  ASSERT_FALSE(control);
  EXPECT_NE(control.error().message.find("0x07 at offset 2"), std::string::npos) << control.error().message;
  for (const std::string_view text : {"", "\r", "A89\r", "OKAYZZZZ\r", "OKAY\rA896\r"}) {
    EXPECT_FALSE(parse_ndi_reply(text)) << "'" << text << "'";
  }
}

/// `ndi_reply_extent` that must succeed (0 stands for a failure, reported).
std::optional<std::size_t> extent(std::span<const std::uint8_t> stream) {
  const Result<std::optional<std::size_t>> r = ndi_reply_extent(stream);
  EXPECT_TRUE(r) << r.error().message;
  return r ? *r : std::optional<std::size_t>(0);
}

TEST(NdiReply, ExtentInAStream) {
  Bytes stream = kGoldenBx;
  const Bytes tail = bytes_of("OKAYA896\rRES");
  stream.insert(stream.end(), tail.begin(), tail.end());
  const std::span<const std::uint8_t> s(stream);
  EXPECT_EQ(extent(s), std::optional<std::size_t>(63));
  EXPECT_EQ(extent(s.subspan(63)), std::optional<std::size_t>(9));
  EXPECT_EQ(extent(s.subspan(72)), std::optional<std::size_t>());
  EXPECT_EQ(extent(s.first(1)), std::optional<std::size_t>());
  EXPECT_EQ(extent(s.first(5)), std::optional<std::size_t>());
  EXPECT_EQ(extent(s.first(62)), std::optional<std::size_t>());
  EXPECT_EQ(extent({}), std::optional<std::size_t>());
  Bytes corrupt = kGoldenBx;
  corrupt[2] = 0x38;  // length 56: the header CRC no longer matches
  const auto bad = ndi_reply_extent(corrupt);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message, "BX header CRC 0x233b != computed 0xd33e");
  EXPECT_FALSE(ndi_reply_extent(from_hex("c8a5 0000 0000 0000")));
}

TEST(NdiReply, PhsrAndPhrq) {
  // polaris_stream_08_31_2005_NDICommandInterpreter.txt, entry 31.
  const Result<std::vector<NdiHandleInfo>> two = decode_phsr_reply("020100102001C741\r");
  ASSERT_TRUE(two) << two.error().message;
  ASSERT_EQ(two->size(), 2U);
  EXPECT_EQ((*two)[0].handle, 0x01);
  EXPECT_EQ((*two)[0].status, 0x001);
  EXPECT_EQ((*two)[1].handle, 0x02);
  // aurora_stream_03_30_2005_2.txt, entry 14: handle 0A occupied, switches, initialised.
  const Result<std::vector<NdiHandleInfo>> one = decode_phsr_reply("010A01F77F4\r");
  ASSERT_TRUE(one) << one.error().message;
  ASSERT_EQ(one->size(), 1U);
  EXPECT_EQ((*one)[0].handle, 0x0A);
  EXPECT_EQ((*one)[0].status, 0x01F);
  const Result<std::vector<NdiHandleInfo>> none = decode_phsr_reply("001414\r");
  ASSERT_TRUE(none);
  EXPECT_TRUE(none->empty());

  const auto short_list = decode_phsr_reply(format_ndi_reply("020100102"));
  ASSERT_FALSE(short_list);
  EXPECT_NE(short_list.error().message.find("9 characters for 2 handles, expected 12"), std::string::npos)
      << short_list.error().message;
  const auto error = decode_phsr_reply("ERROR133A42\r");
  ASSERT_FALSE(error);
  EXPECT_EQ(error.error().message, "PHSR reply: device replied ERROR13 (unable to initialise the tool in its port)");
  EXPECT_FALSE(decode_phsr_reply(format_ndi_reply("01GG001")));

  EXPECT_EQ(decode_phrq_reply("01D4D5\r"), std::uint8_t{0x01});
  EXPECT_FALSE(decode_phrq_reply(format_ndi_reply("1")));
  EXPECT_FALSE(decode_phrq_reply("OKAYA896\r"));
}

// ---- TX

TEST(NdiTx, DecodesCapturedText) {
  const Result<NdiTrackingReply> reply = decode_tx_reply(kCapturedTx, 0x0001);
  ASSERT_TRUE(reply) << reply.error().message;
  ASSERT_EQ(reply->handles.size(), 2U);
  const NdiHandleReport& a = reply->handles[0];
  EXPECT_EQ(a.handle, 0x0A);
  EXPECT_EQ(a.status, NdiHandleStatus::Valid);
  EXPECT_DOUBLE_EQ(a.q[0], 0.8157);
  EXPECT_DOUBLE_EQ(a.q[1], -0.0068);
  EXPECT_DOUBLE_EQ(a.q[2], 0.5783);
  EXPECT_DOUBLE_EQ(a.q[3], 0.0);
  EXPECT_DOUBLE_EQ(a.t_mm[0], -49.31);
  EXPECT_DOUBLE_EQ(a.t_mm[1], 57.13);
  EXPECT_DOUBLE_EQ(a.t_mm[2], -159.05);
  EXPECT_DOUBLE_EQ(a.error, 0.0);
  EXPECT_EQ(a.port_status, 0x3FU);
  EXPECT_EQ(a.frame_number, 0x18U);
  EXPECT_EQ(reply->handles[1].handle, 0x0B);
  EXPECT_DOUBLE_EQ(reply->handles[1].t_mm[2], -245.57);
  EXPECT_EQ(reply->system_status, 0x0000);
  EXPECT_EQ(encode_tx_reply(*reply, 0x0001), std::string(kCapturedTx));
}

TEST(NdiTx, MissingDisabledUnoccupied) {
  const Result<NdiTrackingReply> missing = decode_tx_reply("010AMISSING0000003F00000000\n0000581F\r", 0x0801);
  ASSERT_TRUE(missing) << missing.error().message;
  ASSERT_EQ(missing->handles.size(), 1U);
  EXPECT_EQ(missing->handles[0].status, NdiHandleStatus::Missing);
  EXPECT_EQ(missing->handles[0].port_status, 0x3FU);

  // aurora_stream_multichan_11_11_2005.txt, entry 53: DISABLED is followed by nothing.
  const Result<NdiTrackingReply> disabled = decode_tx_reply("010ADISABLED\n0000B1B4\r", 0x0001);
  ASSERT_TRUE(disabled) << disabled.error().message;
  EXPECT_EQ(disabled->handles[0].status, NdiHandleStatus::Disabled);
  EXPECT_EQ(encode_tx_reply(*disabled, 0x0001), "010ADISABLED\n0000B1B4\r");

  const Result<NdiTrackingReply> unoccupied = decode_tx_reply(format_ndi_reply("0201UNOCCUPIED\n02DISABLED\n0000"), 1);
  ASSERT_TRUE(unoccupied) << unoccupied.error().message;
  EXPECT_EQ(unoccupied->handles[0].status, NdiHandleStatus::Unoccupied);
  EXPECT_EQ(unoccupied->handles[1].status, NdiHandleStatus::Disabled);
}

TEST(NdiTx, DecodesCapturedStraysAndToolInformation) {
  // polaris_stream_08_31_2005_NDICommandInterpreter.txt, entry 242 (TX:1000).
  const std::string strays = "0201\n02\n030+015360+030698-223261+015173+022199-225596+007159+026725-2274150000CA2A\r";
  const Result<NdiTrackingReply> s = decode_tx_reply(strays, 0x1000);
  ASSERT_TRUE(s) << s.error().message;
  ASSERT_EQ(s->handles.size(), 2U);
  EXPECT_EQ(s->handles[0].status, NdiHandleStatus::NotReported);
  ASSERT_EQ(s->passive_strays.size(), 3U);
  EXPECT_DOUBLE_EQ(s->passive_strays[0].p_mm[0], 153.60);
  EXPECT_DOUBLE_EQ(s->passive_strays[2].p_mm[2], -2274.15);
  EXPECT_FALSE(s->passive_strays[1].out_of_volume);
  EXPECT_EQ(encode_tx_reply(*s, 0x1000), strays);

  // Entry 342 (TX:0003): tool information and marker states; markers A, F, K of handle 02 used.
  const std::string info =
      "0201MISSING000000310000040D0200000000000000000000\n"
      "02+05036+04469+04825+05601-005056+010437-202772+00180000000310000040C0000000000030000300003\n"
      "0000C1F0\r";
  const Result<NdiTrackingReply> i = decode_tx_reply(info, 0x0003);
  ASSERT_TRUE(i) << i.error().message;
  ASSERT_TRUE(i->handles[0].tool_info.has_value());
  EXPECT_EQ(i->handles[0].tool_info->tool, 0x02);
  const NdiToolInfo& tool = *i->handles[1].tool_info;
  EXPECT_EQ(tool.markers[0], 3);
  EXPECT_EQ(tool.markers[5], 3);
  EXPECT_EQ(tool.markers[10], 3);
  EXPECT_EQ(tool.markers[1], 0);
  EXPECT_EQ(encode_tx_reply(*i, 0x0003), info);

  // Entry 292 (TX:0005): a stray active marker status 00 (none defined), no position.
  const std::string stray =
      "0201MISSING000000310000037700\n02+04985+04691+04244+05926-007836+009627-209044+00509000000310000037600\n"
      "00007AFB\r";
  const Result<NdiTrackingReply> a = decode_tx_reply(stray, 0x0005);
  ASSERT_TRUE(a) << a.error().message;
  ASSERT_TRUE(a->handles[1].active_stray.has_value());
  EXPECT_EQ(a->handles[1].active_stray->status, 0x00);
  EXPECT_FALSE(a->handles[1].active_stray->p_mm.has_value());
  EXPECT_EQ(encode_tx_reply(*a, 0x0005), stray);
}

TEST(NdiTx, RoundTripsEveryOption) {
  for (const std::uint16_t option : all_options()) {
    SCOPED_TRACE("option " + std::to_string(option));
    const NdiTrackingReply reply = reply_for(option, false);
    const Result<std::string> text = encode_tx_reply(reply, option);
    ASSERT_TRUE(text) << text.error().message;
    const Result<NdiTrackingReply> back = decode_tx_reply(*text, option);
    ASSERT_TRUE(back) << back.error().message << "\n" << *text;
    expect_same(reply, *back, 1e-9);
    EXPECT_EQ(encode_tx_reply(*back, option), *text);
  }
}

TEST(NdiTx, FieldErrorsNameTheValue) {
  const Result<NdiTrackingReply> letter = decode_tx_reply(
      format_ndi_reply("010A+1O000+00000+00000+00000+000000+000000+000000+000000000003F00000000\n0000"), 0x0001);
  ASSERT_FALSE(letter);
  EXPECT_EQ(letter.error().code, ErrorCode::Parse);
  EXPECT_EQ(letter.error().message, "TX handle 0A: quaternion field '+1O000' is not a number");

  const Result<NdiTrackingReply> port = decode_tx_reply(format_ndi_reply("010AMISSING0000G03F00000000\n0000"), 0x0001);
  ASSERT_FALSE(port);
  EXPECT_EQ(port.error().message, "TX handle 0A: port status field '0000G03F' is not 8 hex digits");

  const Result<NdiTrackingReply> extra =
      decode_tx_reply(format_ndi_reply("010AMISSING0000003F00000000X\n0000"), 0x0001);
  ASSERT_FALSE(extra);
  EXPECT_EQ(extra.error().message, "TX handle 0A: 'X\\n0000' where the line feed should end the entry");

  const Result<NdiTrackingReply> tail = decode_tx_reply(format_ndi_reply("010ADISABLED\n00000"), 0x0001);
  ASSERT_FALSE(tail);
  EXPECT_EQ(tail.error().message, "TX reply: '0' after the system status");

  const Result<NdiTrackingReply> error = decode_tx_reply("ERROR133A42\r", 0x0001);
  ASSERT_FALSE(error);
  EXPECT_NE(error.error().message.find("ERROR13"), std::string::npos);

  const Result<NdiTrackingReply> crc = decode_tx_reply("010ADISABLED\n0000B1B5\r", 0x0001);
  ASSERT_FALSE(crc);
  EXPECT_NE(crc.error().message.find("CRC 0xB1B5 != computed 0xB1B4"), std::string::npos) << crc.error().message;
}

TEST(NdiTx, TruncatedAndGarbageNeverDecode) {
  const std::string body(kCapturedTx.substr(0, kCapturedTx.size() - 5));
  for (std::size_t n = 0; n < body.size(); ++n) {
    // A prefix with a correct CRC: only the framing is right.
    EXPECT_FALSE(decode_tx_reply(format_ndi_reply(body.substr(0, n)), 0x0001)) << "prefix of " << n;
    // A cut of the framed text: the CRC or the CR is gone.
    EXPECT_FALSE(decode_tx_reply(kCapturedTx.substr(0, n), 0x0001)) << "cut at " << n;
  }
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> printable(0x20, 0x7E);
  for (int trial = 0; trial < 2000; ++trial) {
    std::string noise(static_cast<std::size_t>(trial % 90), '\0');
    for (char& c : noise) c = static_cast<char>(trial % 2 == 0 ? byte(rng) : printable(rng));
    EXPECT_FALSE(decode_tx_reply(noise + "\r", 0x0801));
    EXPECT_FALSE(decode_tx_reply(format_ndi_reply(noise), 0x0801)) << noise;
  }
}

TEST(NdiTx, EncoderRejectsWhatTheFieldsCannotHold) {
  NdiTrackingReply reply;
  reply.handles.push_back(valid_handle(1));
  reply.handles[0].t_mm[1] = 12345.0;
  const Result<std::string> far = encode_tx_reply(reply, 0x0001);
  ASSERT_FALSE(far);
  EXPECT_EQ(far.error().code, ErrorCode::InvalidArgument);
  EXPECT_EQ(far.error().message, "TX handle 01: translation 12345 mm does not fit sign + 6 digits x 0.01");
  reply.handles[0] = valid_handle(1);
  reply.handles[0].q[0] = std::nan("");
  EXPECT_FALSE(encode_tx_reply(reply, 0x0001));
  reply.handles[0] = valid_handle(1);
  reply.handles[0].status = NdiHandleStatus::NotReported;
  EXPECT_FALSE(encode_tx_reply(reply, 0x0001));
  reply.handles[0].status = NdiHandleStatus::Valid;
  EXPECT_FALSE(encode_tx_reply(reply, 0x1000));  // a state needs option 0x0001
  reply.handles[0].status = NdiHandleStatus::Valid;
  EXPECT_FALSE(encode_tx_reply(reply, 0x0003));  // option 0x0002 without tool_info
}

// ---- BX

TEST(NdiBx, DecodesTheGoldenFrame) {
  const Result<NdiTrackingReply> reply = decode_bx_reply(kGoldenBx, 0x0001);
  ASSERT_TRUE(reply) << reply.error().message;
  ASSERT_EQ(reply->handles.size(), 2U);
  const NdiHandleReport& a = reply->handles[0];
  EXPECT_EQ(a.handle, 1);
  EXPECT_EQ(a.status, NdiHandleStatus::Valid);
  EXPECT_TRUE(a.has_pose);
  EXPECT_EQ(a.q, (std::array<double, 4>{1.0, 0.0, 0.0, 0.0}));
  EXPECT_EQ(a.t_mm, (std::array<double, 3>{10.5, -20.25, 300.0}));
  EXPECT_EQ(a.error, 0.125);
  EXPECT_EQ(a.port_status, 0x31U);
  EXPECT_EQ(a.frame_number, 1U);
  const NdiHandleReport& b = reply->handles[1];
  EXPECT_EQ(b.handle, 2);
  EXPECT_EQ(b.status, NdiHandleStatus::Missing);
  EXPECT_EQ(b.port_status, 0x31U);
  EXPECT_EQ(b.frame_number, 1U);
  EXPECT_EQ(reply->system_status, 0);
}

TEST(NdiBx, EncodesTheGoldenFrameByteForByte) {
  NdiTrackingReply reply;
  NdiHandleReport a;
  a.handle = 1;
  a.status = NdiHandleStatus::Valid;
  a.q = {1.0, 0.0, 0.0, 0.0};
  a.t_mm = {10.5, -20.25, 300.0};
  a.error = 0.125;
  a.port_status = 0x31;
  a.frame_number = 1;
  NdiHandleReport b;
  b.handle = 2;
  b.status = NdiHandleStatus::Missing;
  b.port_status = 0x31;
  b.frame_number = 1;
  reply.handles = {a, b};
  const Result<Bytes> frame = encode_bx_reply(reply, 0x0001);
  ASSERT_TRUE(frame) << frame.error().message;
  EXPECT_EQ(*frame, kGoldenBx);
}

TEST(NdiBx, DecodesACapturedFrame) {
  const Result<NdiTrackingReply> reply = decode_bx_reply(kCapturedBx, 0x0001);
  ASSERT_TRUE(reply) << reply.error().message;
  ASSERT_EQ(reply->handles.size(), 2U);
  EXPECT_EQ(reply->handles[0].status, NdiHandleStatus::Missing);
  EXPECT_EQ(reply->handles[0].frame_number, 0x131U);
  const NdiHandleReport& b = reply->handles[1];
  EXPECT_EQ(b.status, NdiHandleStatus::Valid);
  EXPECT_EQ(b.port_status, 0x31U);
  EXPECT_EQ(b.frame_number, 0x130U);
  const double norm = std::sqrt(b.q[0] * b.q[0] + b.q[1] * b.q[1] + b.q[2] * b.q[2] + b.q[3] * b.q[3]);
  EXPECT_NEAR(norm, 1.0, 1e-6);
  EXPECT_EQ(b.t_mm[0], -89.44689178466797);  // float bytes cf e4 b2 c2
  EXPECT_EQ(b.t_mm[2], -2200.4853515625);    // float bytes c4 87 09 c5
  EXPECT_EQ(b.error, 0.051887065172195435);
  EXPECT_EQ(encode_bx_reply(*reply, 0x0001), kCapturedBx);
}

TEST(NdiBx, HeaderAndBodyErrorsNameTheCrcs) {
  Bytes header = kGoldenBx;
  header[4] = 0x34;
  header[5] = 0x12;
  const Result<NdiTrackingReply> h = decode_bx_reply(header, 0x0001);
  ASSERT_FALSE(h);
  EXPECT_EQ(h.error().code, ErrorCode::Parse);
  EXPECT_EQ(h.error().message, "BX header CRC 0x1234 != computed 0x233b");
  Bytes body = kGoldenBx;
  body[20] ^= 0x40;
  const Result<NdiTrackingReply> b = decode_bx_reply(body, 0x0001);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().message.find("BX body CRC 0x9014 != computed"), std::string::npos) << b.error().message;
  Bytes longer = kGoldenBx;
  longer.push_back(0);
  const Result<NdiTrackingReply> l = decode_bx_reply(longer, 0x0001);
  ASSERT_FALSE(l);
  EXPECT_EQ(l.error().message, "BX reply has 64 bytes; its header announces 55 + 8 = 63");
}

TEST(NdiBx, EverySingleBitErrorAndEveryCutIsCaught) {
  for (std::size_t k = 0; k < kGoldenBx.size(); ++k) {
    for (int bit = 0; bit < 8; ++bit) {
      Bytes corrupt = kGoldenBx;
      corrupt[k] = static_cast<std::uint8_t>(corrupt[k] ^ (1U << bit));
      EXPECT_FALSE(decode_bx_reply(corrupt, 0x0001)) << "byte " << k << " bit " << bit;
    }
    EXPECT_FALSE(decode_bx_reply(std::span<const std::uint8_t>(kGoldenBx).first(k), 0x0001)) << "cut at " << k;
  }
}

TEST(NdiBx, StructuralErrorsWithGoodCrcs) {
  Bytes status = kGoldenBx;
  status[8] = 0x03;  // handle 1's status
  const Result<NdiTrackingReply> s = decode_bx_reply(with_crcs(status), 0x0001);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "BX handle 01: status 0x03 is none of valid 0x01, missing 0x02, disabled 0x04");

  Bytes count = kGoldenBx;
  count[6] = 0x03;  // three handles announced, two present
  const Result<NdiTrackingReply> c = decode_bx_reply(with_crcs(count), 0x0001);
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().message, "BX handle 00: status 0x00 is none of valid 0x01, missing 0x02, disabled 0x04");

  const Result<NdiTrackingReply> options = decode_bx_reply(kGoldenBx, 0x0003);  // wrong option: reads on
  EXPECT_FALSE(options);

  Bytes fewer = kGoldenBx;
  fewer[6] = 0x01;  // one handle announced: bytes left over
  const Result<NdiTrackingReply> f = decode_bx_reply(with_crcs(fewer), 0x0001);
  ASSERT_FALSE(f);
  EXPECT_EQ(f.error().message, "BX reply: 10 bytes of the 55-byte body left after the system status");
}

TEST(NdiBx, TextInsteadOfAFrame) {
  const Result<NdiTrackingReply> error = decode_bx_reply(bytes_of(format_ndi_reply("ERROR0D")), 0x0001);
  ASSERT_FALSE(error);
  EXPECT_EQ(error.error().message, "BX reply: device replied ERROR0D (no tool assigned to the selected port handle)");
  const Result<NdiTrackingReply> text = decode_bx_reply(bytes_of("001414\r"), 0x0001);
  ASSERT_FALSE(text);
  EXPECT_EQ(text.error().message, "BX reply is the text '00', not a binary frame");
  const Result<NdiTrackingReply> error13 = decode_bx_reply(bytes_of("ERROR133A42\r"), 0x0001);
  ASSERT_FALSE(error13);
  EXPECT_EQ(error13.error().message, "BX reply: device replied ERROR13 (unable to initialise the tool in its port)");
  const Result<NdiTrackingReply> bx2 = decode_bx_reply(from_hex("c8a5 0700 0000 0000 0000"), 0x0001);
  ASSERT_FALSE(bx2);
  EXPECT_NE(bx2.error().message.find("BX2"), std::string::npos);
  EXPECT_FALSE(decode_bx_reply(Bytes{}, 0x0001));
  EXPECT_FALSE(decode_bx_reply(from_hex("c4a5 3700"), 0x0001));
}

TEST(NdiBx, RoundTripsEveryOption) {
  for (const std::uint16_t option : all_options()) {
    SCOPED_TRACE("option " + std::to_string(option));
    const NdiTrackingReply reply = reply_for(option, true);
    const Result<Bytes> frame = encode_bx_reply(reply, option);
    ASSERT_TRUE(frame) << frame.error().message;
    const Result<NdiTrackingReply> back = decode_bx_reply(*frame, option);
    ASSERT_TRUE(back) << back.error().message;
    expect_same(reply, *back, 0.0);  // every value is exact in binary32
    EXPECT_EQ(encode_bx_reply(*back, option), *frame);
  }
}

TEST(NdiBx, StatusWithoutTransformsIsNoPose) {
  // polaris_stream_08_31_2005_NDICommandInterpreter.txt, entry 91 (BX:1000): handle 1 missing,
  // handle 2 "valid" without a transformation, three passive stray markers.
  const Bytes frame = from_hex(
      "c4a52d0030430201020201030098af1943607f9943708a0bc5b4cd174354005e43c1ff0cc5f5588f42eaa38543aa230ec5"
      "00004ce0");
  const Result<NdiTrackingReply> reply = decode_bx_reply(frame, 0x1000);
  ASSERT_TRUE(reply) << reply.error().message;
  ASSERT_EQ(reply->handles.size(), 2U);
  EXPECT_EQ(reply->handles[0].status, NdiHandleStatus::Missing);
  EXPECT_EQ(reply->handles[1].status, NdiHandleStatus::Valid);
  EXPECT_FALSE(reply->handles[1].has_pose);
  EXPECT_EQ(ndi_handle_sample(reply->handles[1], Source::Optical, 0, {}).status, TrackingStatus::Invalid);
  ASSERT_EQ(reply->passive_strays.size(), 3U);
  EXPECT_NEAR(reply->passive_strays[0].p_mm[0], 153.69, 0.01);
  EXPECT_NEAR(reply->passive_strays[0].p_mm[2], -2232.65, 0.01);
  EXPECT_EQ(encode_bx_reply(*reply, 0x1000), frame);
}

TEST(NdiBx, TruncatedBodyWithGoodCrcsNamesTheField) {
  Bytes frame(kGoldenBx.begin(), kGoldenBx.begin() + 6 + 50);                 // header + body up to handle 2's frame
  frame.insert(frame.end(), kGoldenBx.begin() + 59, kGoldenBx.begin() + 61);  // system status
  frame.insert(frame.end(), {0, 0});                                          // body CRC
  frame[2] = 52;
  const Result<NdiTrackingReply> reply = decode_bx_reply(with_crcs(frame), 0x0001);
  ASSERT_FALSE(reply);
  EXPECT_EQ(reply.error().message,
            "BX handle 02: the frame number needs 4 bytes, 3 left at byte 49 of the 52-byte body");
}

TEST(NdiBx, ActiveStrayOutOfVolumeHasAPositionOnlyWith0800) {
  NdiTrackingReply reply;
  reply.handles.push_back(valid_handle(1));
  reply.handles[0].active_stray = NdiActiveStray{0x08, std::array<double, 3>{1.0, 2.0, 3.0}};
  const Result<Bytes> with = encode_bx_reply(reply, 0x0805);
  ASSERT_TRUE(with) << with.error().message;
  const Result<NdiTrackingReply> back = decode_bx_reply(*with, 0x0805);
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_TRUE(back->handles[0].active_stray->p_mm.has_value());
  EXPECT_EQ((*back->handles[0].active_stray->p_mm)[2], 3.0);
  EXPECT_FALSE(encode_bx_reply(reply, 0x0005));  // without 0x0800 the status carries no position
  reply.handles[0].active_stray->p_mm.reset();
  const Result<Bytes> without = encode_bx_reply(reply, 0x0005);
  ASSERT_TRUE(without) << without.error().message;
  EXPECT_EQ(without->size() + 12, with->size());
  const Result<std::string> text = encode_tx_reply(reply, 0x0005);
  ASSERT_TRUE(text) << text.error().message;
  const Result<NdiTrackingReply> text_back = decode_tx_reply(*text, 0x0005);
  ASSERT_TRUE(text_back) << text_back.error().message;
  EXPECT_EQ(text_back->handles[0].active_stray->status, 0x08);
  EXPECT_FALSE(text_back->handles[0].active_stray->p_mm.has_value());
}

TEST(NdiBx, RandomBytesNeverDecode) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 3000; ++trial) {
    Bytes noise(static_cast<std::size_t>(trial % 80));
    for (std::uint8_t& b : noise) b = static_cast<std::uint8_t>(byte(rng));
    if (noise.size() >= 2 && trial % 3 == 0) {
      noise[0] = 0xC4;  // a plausible start, so that the CRCs are what rejects it
      noise[1] = 0xA5;
    }
    EXPECT_FALSE(decode_bx_reply(noise, 0x0801));
  }
}

TEST(NdiBx, DecodeIntoReusesTheReply) {
  NdiTrackingReply out;
  ASSERT_TRUE(decode_bx_reply(kGoldenBx, 0x0001, out));
  EXPECT_EQ(out.handles.size(), 2U);
  Bytes corrupt = kGoldenBx;
  corrupt.back() ^= 1;
  EXPECT_FALSE(decode_bx_reply(corrupt, 0x0001, out));
  EXPECT_TRUE(out.handles.empty());  // a failed decode leaves nothing to use
  ASSERT_TRUE(decode_bx_reply(kCapturedBx, 0x0001, out));
  EXPECT_EQ(out.handles[1].status, NdiHandleStatus::Valid);
}

TEST(NdiTracking, DecodingIntoAReusedReplyDoesNotAllocate) {
  const std::string strays = "0201\n02\n030+015360+030698-223261+015173+022199-225596+007159+026725-2274150000CA2A\r";
  NdiTrackingReply out;
  ASSERT_TRUE(decode_tx_reply(kCapturedTx, 0x0001, out));  // grows the storage once
  ASSERT_TRUE(decode_tx_reply(strays, 0x1000, out));
  ASSERT_TRUE(decode_bx_reply(kGoldenBx, 0x0001, out));
  const long before = testing::allocations.load();
  const bool tx = decode_tx_reply(kCapturedTx, 0x0001, out).has_value();
  const bool tx_strays = decode_tx_reply(strays, 0x1000, out).has_value();
  const bool bx = decode_bx_reply(kCapturedBx, 0x0001, out).has_value();
  const long after = testing::allocations.load();
  EXPECT_TRUE(tx && tx_strays && bx);
  EXPECT_EQ(after - before, 0);
  NdiTrackingReply fresh;  // the probe does count: a first decode allocates its handles
  const long fresh_before = testing::allocations.load();
  const bool first = decode_tx_reply(kCapturedTx, 0x0001, fresh).has_value();
  EXPECT_TRUE(first);
  EXPECT_GT(testing::allocations.load() - fresh_before, 0);
}

// ---- GX

TEST(NdiGx, DecodesCapturedText) {
  EXPECT_EQ(format_ndi_reply(kCapturedGx.substr(0, kCapturedGx.size() - 5)), std::string(kCapturedGx));
  const Result<NdiTrackingReply> reply = decode_gx_reply(kCapturedGx);
  ASSERT_TRUE(reply) << reply.error().message;
  ASSERT_EQ(reply->handles.size(), 3U);
  const NdiHandleReport& port1 = reply->handles[0];
  EXPECT_EQ(port1.handle, 1);
  EXPECT_EQ(port1.status, NdiHandleStatus::Valid);
  EXPECT_DOUBLE_EQ(port1.q[0], 0.7238);
  EXPECT_DOUBLE_EQ(port1.q[2], -0.6896);
  EXPECT_DOUBLE_EQ(port1.t_mm[0], -136.57);
  EXPECT_DOUBLE_EQ(port1.t_mm[2], -281.75);
  EXPECT_DOUBLE_EQ(port1.error, 3.9137);
  EXPECT_EQ(port1.port_status, 0x3FU);
  EXPECT_EQ(reply->handles[1].status, NdiHandleStatus::Disabled);
  EXPECT_EQ(reply->handles[2].status, NdiHandleStatus::Disabled);
  EXPECT_EQ(reply->handles[2].handle, 3);
  EXPECT_EQ(reply->system_status, 0);

  const Result<NdiTrackingReply> missing = decode_gx_reply("MISSING\nDISABLED\nDISABLED\n0000003F\n8087\r");
  ASSERT_TRUE(missing) << missing.error().message;
  EXPECT_EQ(missing->handles[0].status, NdiHandleStatus::Missing);
  const Result<NdiTrackingReply> status = decode_gx_reply(format_ndi_reply("MISSING\nMISSING\nMISSING\n31A2B3C4"));
  ASSERT_TRUE(status) << status.error().message;
  EXPECT_EQ(status->system_status, 0x31);
  EXPECT_EQ(status->handles[0].port_status, 0xC4U);
  EXPECT_EQ(status->handles[1].port_status, 0xB3U);
  EXPECT_EQ(status->handles[2].port_status, 0xA2U);

  EXPECT_FALSE(decode_gx_reply(kCapturedGx, 0x0801));
  EXPECT_FALSE(decode_gx_reply(format_ndi_reply("MISSING\nDISABLED\n0000003F\n")));
  EXPECT_FALSE(decode_gx_reply(format_ndi_reply("MISSING\nDISABLED\nDISABLED\n0000003F\nX")));
}

// ---- samples

TEST(NdiSample, StatusFromHandleAndPortBits) {
  const Timestamps time{1.5, 2.5};
  NdiHandleReport h = valid_handle(0x0A);
  Sample ok = ndi_handle_sample(h, Source::Em, 3, time);
  EXPECT_EQ(ok.status, TrackingStatus::Ok);
  EXPECT_EQ(ok.sensor_id, 0x0AU);
  EXPECT_EQ(ok.device_id, 3U);
  EXPECT_EQ(ok.source, Source::Em);
  EXPECT_EQ(ok.time.host_s, 2.5);
  EXPECT_EQ(ok.device_quality, 0.125);
  EXPECT_TRUE(std::isinf(ok.error_mm));
  EXPECT_NEAR((ok.pose.translation() - Eigen::Vector3d(10.5, -20.25, 300.0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR(std::abs(ok.pose.rotation().dot(Eigen::Quaterniond(0.5, -0.5, 0.5, -0.5))), 1.0, 1e-12);

  h.port_status = 0x71;  // out of volume (polaris_stream_03_31_2005_*: reported with TX:0801)
  EXPECT_EQ(ndi_handle_sample(h, Source::Optical, 0, time).status, TrackingStatus::OutOfVolume);
  h.port_status = 0xB1;  // partially out of volume
  EXPECT_EQ(ndi_handle_sample(h, Source::Optical, 0, time).status, TrackingStatus::OutOfVolume);

  NdiHandleReport missing = h;
  missing.status = NdiHandleStatus::Missing;
  const Sample m = ndi_handle_sample(missing, Source::Optical, 0, time);
  EXPECT_EQ(m.status, TrackingStatus::Missing);
  EXPECT_TRUE(std::isnan(m.device_quality));
  EXPECT_TRUE(m.pose.translation().isZero());
  for (const NdiHandleStatus s :
       {NdiHandleStatus::Disabled, NdiHandleStatus::Unoccupied, NdiHandleStatus::NotReported}) {
    NdiHandleReport other = h;
    other.status = s;
    EXPECT_EQ(ndi_handle_sample(other, Source::Em, 0, time).status, TrackingStatus::Invalid) << to_string(s);
  }
}

TEST(NdiSample, MalformedValuesAreNeverOk) {
  NdiHandleReport h = valid_handle(1);
  h.has_pose = false;  // "valid" without a transformation
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Invalid);
  h = valid_handle(1);
  h.q = {1.1, 0.0, 0.0, 0.0};
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Invalid);
  h.q = {0.0, 0.0, 0.0, 0.0};
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Invalid);
  h = valid_handle(1);
  h.t_mm[0] = std::nan("");
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Invalid);
  h = valid_handle(1);
  h.error = std::numeric_limits<double>::infinity();
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Invalid);
  h = valid_handle(1);
  h.q = {0.7238, -0.0176, -0.6896, 0.0};  // 1e-4 text resolution: accepted
  EXPECT_EQ(ndi_handle_sample(h, Source::Em, 0, {}).status, TrackingStatus::Ok);
}

TEST(NdiSample, CapturedGxBecomesAnEmSample) {
  const Result<NdiTrackingReply> reply = decode_gx_reply(kCapturedGx);
  ASSERT_TRUE(reply);
  const Sample s = ndi_handle_sample(reply->handles[0], Source::Em, 0, {});
  EXPECT_EQ(s.status, TrackingStatus::Ok);
  EXPECT_DOUBLE_EQ(s.device_quality, 3.9137);
  EXPECT_NEAR(s.pose.translation().x(), -136.57, 1e-9);
  EXPECT_EQ(ndi_handle_sample(reply->handles[1], Source::Em, 0, {}).status, TrackingStatus::Invalid);
}

}  // namespace
}  // namespace hybridtrack::devices
