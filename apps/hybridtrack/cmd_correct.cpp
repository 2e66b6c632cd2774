// `hybridtrack correct`: applies a calibration file to EM readings (paper eq. 3), writing
// positions (and orientations) in the optical frame with a status per row.
#include <iterator>
#include <memory>
#include <string>

#include <fmt/core.h>

#include "commands.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {
namespace {

struct CorrectArgs {
  std::string calibration_path;
  std::string in_path;
  std::string out_path;
  std::string expect_em_device;
  std::string expect_optical_device;
};

int run_correct(const CorrectArgs& a) {
  auto cal = field::read_calibration_file(a.calibration_path, {a.expect_em_device, a.expect_optical_device});
  if (!cal) {
    fmt::print(stderr, "error: {}\n", cal.error().message);
    return kExitInputError;
  }
  auto readings = io::read_em_readings(a.in_path);
  if (!readings) {
    fmt::print(stderr, "error: {}\n", readings.error().message);
    return kExitInputError;
  }
  const bool with_q = !readings->q_em.empty();
  const field::EmCorrector corrector(*cal);
  std::string out = with_q ? "t,x,y,z,qw,qx,qy,qz,status,corrected\n" : "t,x,y,z,status,corrected\n";
  std::size_t ok = 0, outside = 0, invalid = 0;
  for (std::size_t i = 0; i < readings->p_em.size(); ++i) {
    const field::CorrectedReading r =
        corrector.correct(readings->p_em[i], with_q ? &readings->q_em[i] : nullptr);
    auto it = std::back_inserter(out);
    fmt::format_to(it, "{:.6f},", readings->t_s[i]);
    if (r.has_position) {
      fmt::format_to(it, "{:.4f},{:.4f},{:.4f},", r.p_opt_mm.x(), r.p_opt_mm.y(), r.p_opt_mm.z());
    } else {
      out += ",,,";
    }
    if (with_q) {
      if (r.has_orientation) {
        const Eigen::Quaterniond& q = r.q_opt_sensor;
        fmt::format_to(it, "{:.7f},{:.7f},{:.7f},{:.7f},", q.w(), q.x(), q.y(), q.z());
      } else {
        out += ",,,,";
      }
    }
    fmt::format_to(it, "{},{}\n", to_string(r.status), r.position_corrected ? 1 : 0);
    ok += r.status == TrackingStatus::Ok ? 1 : 0;
    outside += r.status == TrackingStatus::OutOfVolume ? 1 : 0;
    invalid += r.status == TrackingStatus::Invalid ? 1 : 0;
  }
  if (auto w = io::write_text_file_atomic(a.out_path, out); !w) {
    fmt::print(stderr, "error: {}\n", w.error().message);
    return kExitInputError;
  }
  fmt::print("calibration:   {} ({} model, EM device '{}', created {})\n", a.calibration_path, cal->method(),
             cal->em_device, cal->created_utc);
  fmt::print("readings:      {} from {}\n", readings->p_em.size(), a.in_path);
  fmt::print("OK:            {}{}\n", ok, cal->model ? "" : " (registered only: the file has no field model)");
  fmt::print("OUT_OF_VOLUME: {} ({})\n", outside,
             cal->out_of_volume == field::OutOfVolumePolicy::Drop ? "dropped" : "passed uncorrected");
  fmt::print("INVALID:       {}\n", invalid);
  if (with_q && cal->model && !cal->model->corrects_orientation()) {
    fmt::print("note:          orientations are registered but not corrected (the model has no orientation part)\n");
  }
  fmt::print("written:       {}\n", a.out_path);
  return kExitOk;
}

}  // namespace

void add_correct_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<CorrectArgs>();
  CLI::App* cmd = app.add_subcommand("correct", "Correct EM readings with a calibration file (paper eq. 3)");
  cmd->add_option("--calibration", a->calibration_path, "Calibration file from `hybridtrack calibrate`")->required();
  cmd->add_option("--in", a->in_path, "CSV with t,em_x,em_y,em_z (s, mm, EM frame) [+ em_qw,em_qx,em_qy,em_qz]")
      ->required();
  cmd->add_option("--out", a->out_path, "CSV to write: t,x,y,z[,qw,qx,qy,qz],status,corrected (optical frame)")
      ->required();
  cmd->add_option("--expect-em-device", a->expect_em_device, "Refuse a calibration made for another EM device");
  cmd->add_option("--expect-optical-device", a->expect_optical_device,
                  "Refuse a calibration made for another optical device");
  cmd->callback([a, &exit_code] { exit_code = run_correct(*a); });
}

}  // namespace hybridtrack::app
