// Per-record and per-frame costs of the tracker protocols: decoding a Flock of Birds record
// (each format) and an NDI BX reply (2 and 8 handles, storage reused as the driver does).
#include <benchmark/benchmark.h>

#include <cstdint>
#include <vector>

#include "hybridtrack/devices/protocol/fob_record.hpp"
#include "hybridtrack/devices/protocol/ndi_protocol.hpp"

namespace {

using namespace hybridtrack;
using namespace hybridtrack::devices;

void BM_FobDecodeRecord(benchmark::State& state, FobRecordFormat format) {
  FobMeasurement m;
  m.format = format;
  m.p_sensor_in_device_mm = Eigen::Vector3d(123.4, -56.7, 301.2);
  m.angles_deg = Eigen::Vector3d(12.0, -30.0, 45.0);
  m.q_device_sensor = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  m.R_sensor_device = m.q_device_sensor.toRotationMatrix().transpose();
  m.fbb_address = 3;
  const FobRecordLayout layout{format, false, true};
  const auto record = encode_fob_record(m, layout, FobPositionScale::Inches36);
  if (!record) {
    state.SkipWithError(record.error().message.c_str());
    return;
  }
  for (auto _ : state) {
    auto decoded = decode_fob_record(record->bytes(), layout, FobPositionScale::Inches36);
    benchmark::DoNotOptimize(decoded);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK_CAPTURE(BM_FobDecodeRecord, angles, FobRecordFormat::PositionAngles);
BENCHMARK_CAPTURE(BM_FobDecodeRecord, matrix, FobRecordFormat::PositionMatrix);
BENCHMARK_CAPTURE(BM_FobDecodeRecord, quaternion, FobRecordFormat::PositionQuaternion);

void BM_NdiDecodeBx(benchmark::State& state) {
  NdiTrackingReply reply;
  for (int h = 0; h < state.range(0); ++h) {
    NdiHandleReport r;
    r.handle = static_cast<std::uint8_t>(h + 1);
    r.status = NdiHandleStatus::Valid;
    r.q = {0.5, 0.5, -0.5, 0.5};
    r.t_mm = {10.0 * h, -20.0, -1500.0};
    r.error = 0.2;
    r.port_status = 0x31;
    r.frame_number = 1000;
    reply.handles.push_back(r);
  }
  const auto frame = encode_bx_reply(reply, ndi_reply_option::kTransforms);
  if (!frame) {
    state.SkipWithError(frame.error().message.c_str());
    return;
  }
  NdiTrackingReply out;
  for (auto _ : state) {
    auto ok = decode_bx_reply(*frame, ndi_reply_option::kTransforms, out);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(out.handles.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_NdiDecodeBx)->Arg(2)->Arg(8);

}  // namespace
