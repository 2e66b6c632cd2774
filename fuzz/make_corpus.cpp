// Writes the binary seed inputs of the fuzz targets (fuzz/corpus/<target>/) from the project's
// own encoders, the bytes the emulators send: Flock of Birds records of every layout, NDI BX
// and TX replies of every handle status, and OpenIGTLink messages of each type a client may
// send. Text seeds (configurations, scenes, CSV, sequence files, capture logs) are copied
// from the project's files by scripts/fuzz --seed.
//   make_corpus CORPUS_DIR
#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"
#include "hybridtrack/igtl/wire.hpp"

using namespace hybridtrack;
using namespace hybridtrack::devices;

namespace {

void write(const std::filesystem::path& dir, const std::string& name, const std::vector<std::uint8_t>& bytes) {
  std::filesystem::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

void fob_seeds(const std::filesystem::path& dir) {
  const FobRecordFormat formats[] = {FobRecordFormat::PositionAngles, FobRecordFormat::PositionMatrix,
                                     FobRecordFormat::PositionQuaternion};
  for (int f = 0; f < 3; ++f) {
    for (int group = 0; group < 2; ++group) {
      const std::uint8_t pick = static_cast<std::uint8_t>(f | (group ? 0x08 : 0));
      const FobRecordLayout layout{formats[f], false, group != 0};
      std::vector<std::uint8_t> bytes{pick};
      for (int k = 0; k < 4; ++k) {
        FobMeasurement m;
        m.format = formats[f];
        m.p_sensor_in_device_mm = Eigen::Vector3d(100.0 * k - 150.0, 40.0, -300.0);
        m.angles_deg = Eigen::Vector3d(10.0 * k, -20.0, 30.0);
        m.q_device_sensor = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * k, Eigen::Vector3d::UnitZ()));
        m.R_sensor_device = m.q_device_sensor.toRotationMatrix().transpose();
        if (group) m.fbb_address = static_cast<std::uint8_t>(k + 1);
        auto r = encode_fob_record(m, layout, FobPositionScale::Inches36);
        if (r) bytes.insert(bytes.end(), r->bytes().begin(), r->bytes().end());
      }
      write(dir, fmt::format("records-format{}-group{}", f, group), bytes);
    }
  }
}

void ndi_seeds(const std::filesystem::path& dir) {
  NdiTrackingReply reply;
  const NdiHandleStatus statuses[] = {NdiHandleStatus::Valid, NdiHandleStatus::Missing, NdiHandleStatus::Disabled,
                                      NdiHandleStatus::Valid};
  for (int h = 0; h < 4; ++h) {
    NdiHandleReport r;
    r.handle = static_cast<std::uint8_t>(h + 10);
    r.status = statuses[h];
    r.q = {0.5, 0.5, -0.5, 0.5};
    r.t_mm = {10.0 * h, -20.0, -1500.0};
    r.error = 0.2;
    r.port_status = h == 3 ? 0x71 : 0x31;
    r.frame_number = 1000 + static_cast<std::uint32_t>(h);
    reply.handles.push_back(r);
  }
  // The option byte: kOptions[(data[1] >> 5) & 7] in the target; 0 selects 0x0001, 0x20 0x0801.
  for (const auto& [option, code] : {std::pair<std::uint16_t, std::uint8_t>{0x0001, 0x00}, {0x0801, 0x20}}) {
    if (auto bx = encode_bx_reply(reply, option)) {
      std::vector<std::uint8_t> bytes{0, code};
      bytes.insert(bytes.end(), bx->begin(), bx->end());
      write(dir, fmt::format("bx-{:04x}", option), bytes);
    }
    if (auto tx = encode_tx_reply(reply, option)) {
      std::vector<std::uint8_t> bytes{1, code};
      bytes.insert(bytes.end(), tx->begin(), tx->end());
      write(dir, fmt::format("tx-{:04x}", option), bytes);
    }
  }
  const auto text = [&](const std::string& name, std::uint8_t which, const std::string& body) {
    std::vector<std::uint8_t> bytes{which, 0};
    bytes.insert(bytes.end(), body.begin(), body.end());
    write(dir, name, bytes);
  };
  text("phsr", 3, "030A0011B001C00145D2\r");
  text("phrq", 4, "0A1234\r");
  text("error", 1, "ERROR0C8F9B\r");
}

void igtl_seeds(const std::filesystem::path& dir) {
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(10.0, -20.0, 1500.0));
  std::vector<std::uint8_t> out;
  igtl::append_transform(out, "StylusToTracker", 1, T);
  write(dir, "transform", out);
  out.clear();
  const igtl::TrackingElement elements[] = {{"StylusToTracker", T}, {"ReferenceToTracker", T}};
  igtl::append_tdata(out, "Tracker", 2, elements);
  write(dir, "tdata", out);
  out.clear();
  igtl::append_qtdata(out, "Tracker", 3, elements);
  write(dir, "qtdata", out);
  out.clear();
  igtl::append_status(out, "Stylus", 4, igtl::status_code_of(TrackingStatus::Ok), 0, "", "OK optical");
  write(dir, "status", out);
  out.clear();
  igtl::append_rts(out, "RTS_TDATA", "Tracker", 5, 0);
  write(dir, "rts", out);
  // STT_TDATA: an RTS_ header retyped, with a 36-byte body (resolution 50 ms, coordinate
  // name), its body size and CRC (big-endian u64 at bytes 42 and 50) set to match.
  out.clear();
  igtl::append_rts(out, "STT_TDATA", "Tracker", 6, 0);
  out.resize(igtl::kHeaderBytes);
  std::vector<std::uint8_t> body(igtl::kSttBodyBytes, 0);
  body[3] = 50;
  std::copy_n("Tracker", 7, body.begin() + 4);
  const auto put_u64 = [&](std::size_t at, std::uint64_t v) {
    for (int i = 7; i >= 0; --i, v >>= 8) out[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v & 0xFF);
  };
  put_u64(42, body.size());
  put_u64(50, igtl::body_crc(body));
  out.insert(out.end(), body.begin(), body.end());
  write(dir, "stt_tdata", out);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    fmt::print(stderr, "usage: make_corpus CORPUS_DIR\n");
    return 2;
  }
  const std::filesystem::path corpus = argv[1];
  fob_seeds(corpus / "fob_records_fuzz");
  ndi_seeds(corpus / "ndi_reply_fuzz");
  igtl_seeds(corpus / "igtl_message_fuzz");
  return 0;
}
