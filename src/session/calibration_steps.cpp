#include "hybridtrack/session/calibration_steps.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/registration/hand_eye.hpp"

namespace hybridtrack::session {
namespace {

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

ToolSensorCalibration calibrate_tool_sensors(const std::vector<ToolDefinition>& tools,
                                             const std::vector<DwellRecord>& records, std::string_view provenance) {
  ToolSensorCalibration out;
  out.tools = tools;
  for (ToolDefinition& tool : out.tools) {
    if (!tool.has_optical() || !tool.has_em()) continue;
    bool tool_ok = true;
    for (ToolSensor& sensor : tool.sensors) {
      std::vector<Pose> A, B;
      for (const DwellRecord& r : records) {
        if (r.tool == tool.name && r.sensor == sensor.name) {
          A.push_back(r.T_opt_tool);
          B.push_back(r.T_em_sensor);
        }
      }
      const auto problem = [&](std::string what) {
        out.problems.push_back(fmt::format("{}/{}: {}", tool.name, sensor.name, what));
        tool_ok = false;
      };
      if (sensor.dof != 6) {
        problem("5-DOF sensors are not calibrated by this command yet");
        continue;
      }
      if (A.size() < 3) {
        problem(fmt::format("{} dwells, hand-eye calibration needs at least 3 (collect more)", A.size()));
        continue;
      }
      auto he = registration::solve_hand_eye(A, B);
      if (!he) {
        problem(he.error().message);
        continue;
      }
      SensorHandEye s;
      s.tool = tool.name;
      s.sensor = sensor.name;
      s.dwells = A.size();
      s.rejected = he->rejected.size();
      s.position_residual_rms_mm = he->position_residual_rms_mm;
      s.position_residual_max_mm = he->position_residual_max_mm;
      if (!he->rotation_residuals_deg.empty()) s.rotation_residual_median_deg = summarize(he->rotation_residuals_deg).median;
      s.rotation_spread_deg = he->rotation_spread_deg;
      s.usable = he->usable();
      s.degeneracy = he->degeneracy();
      out.sensors.push_back(s);
      if (!s.usable) {
        problem(fmt::format("hand-eye calibration not usable: {}", s.degeneracy));
        continue;
      }
      sensor.T_tool_sensor = he->T_marker_sensor;
      sensor.orientation_known = true;
      sensor.measured = true;
      sensor.provenance = fmt::format("{}: hand-eye over {} dwells, {:.3f} mm RMS", provenance, A.size(),
                                      he->position_residual_rms_mm);
      out.T_tool_sensor[tool.name + "/" + sensor.name] = he->T_marker_sensor;
    }
    if (tool_ok) out.calibrated_tools.push_back(tool.name);
  }
  return out;
}

io::CalibrationPairs dwell_calibration_pairs(const std::vector<DwellRecord>& records,
                                             const ToolSensorCalibration& calibrated, std::vector<std::size_t>* record) {
  io::CalibrationPairs pairs;
  if (record != nullptr) record->clear();
  for (std::size_t i = 0; i < records.size(); ++i) {
    const DwellRecord& r = records[i];
    const auto x = calibrated.T_tool_sensor.find(r.tool + "/" + r.sensor);
    if (x == calibrated.T_tool_sensor.end() || !contains(calibrated.calibrated_tools, r.tool)) continue;
    const Pose T_opt_sensor = r.T_opt_tool * x->second;
    pairs.p_em.push_back(r.T_em_sensor.translation());
    pairs.q_em.push_back(r.T_em_sensor.rotation());
    pairs.p_opt.push_back(T_opt_sensor.translation());
    pairs.q_opt.push_back(T_opt_sensor.rotation());
    pairs.sensor.push_back(r.tool + "/" + r.sensor);
    pairs.line.push_back(i + 2);  // after the header line
    if (record != nullptr) record->push_back(i);
  }
  return pairs;
}

std::vector<CellCheck> held_out_cells(const io::CalibrationPairs& pairs, const field::CalibrateOptions& options,
                                      double cell_mm) {
  std::map<std::tuple<int, int, int>, std::vector<std::size_t>> cells;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const Eigen::Vector3d& p = pairs.p_opt[i];
    cells[{static_cast<int>(std::floor(p.x() / cell_mm)), static_cast<int>(std::floor(p.y() / cell_mm)),
           static_cast<int>(std::floor(p.z() / cell_mm))}]
        .push_back(i);
  }
  std::vector<CellCheck> checks;
  if (cells.size() < 3) return checks;
  field::CalibrateOptions held_out = options;
  held_out.robust = false;
  std::vector<std::uint8_t> in_cell(pairs.size(), 0);
  for (const auto& [cell, members] : cells) {
    std::fill(in_cell.begin(), in_cell.end(), 0);
    for (const std::size_t i : members) in_cell[i] = 1;
    io::CalibrationPairs rest;
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      if (in_cell[i]) continue;
      rest.p_em.push_back(pairs.p_em[i]);
      if (pairs.has_orientation()) {
        rest.q_em.push_back(pairs.q_em[i]);
        rest.q_opt.push_back(pairs.q_opt[i]);
      }
      rest.p_opt.push_back(pairs.p_opt[i]);
      rest.line.push_back(pairs.line[i]);
    }
    CellCheck check;
    check.cell = cell;
    check.centre_mm = (Eigen::Vector3d(std::get<0>(cell), std::get<1>(cell), std::get<2>(cell)) +
                       Eigen::Vector3d::Constant(0.5)) *
                      cell_mm;
    check.pairs = members.size();
    auto without = field::calibrate(rest, held_out);
    if (without && without->usable()) {
      const field::EmCorrector corrector(without->calibration);
      std::vector<double> errors;
      for (const std::size_t i : members) {
        const field::CorrectedReading r = corrector.correct(pairs.p_em[i]);
        if (r.status == TrackingStatus::Ok && r.position_corrected) errors.push_back((r.p_opt_mm - pairs.p_opt[i]).norm());
      }
      check.predicted = errors.size();
      if (!errors.empty()) {
        const Summary s = summarize(errors);
        check.mean_mm = s.mean;
        check.max_mm = s.max;
      }
    }
    checks.push_back(check);
  }
  std::stable_sort(checks.begin(), checks.end(), [](const CellCheck& x, const CellCheck& y) {
    const double a = std::isfinite(x.max_mm) ? x.max_mm : -1.0;
    const double b = std::isfinite(y.max_mm) ? y.max_mm : -1.0;
    return a > b;
  });
  return checks;
}

LatencyBetweenDwells em_latency_between_dwells(const std::vector<Sample>& optical, const std::vector<Sample>& em,
                                               const ToolSensorCalibration& calibrated) {
  LatencyBetweenDwells out;
  for (const ToolDefinition& tool : calibrated.tools) {
    if (!tool.has_optical() || !tool.has_em() || !contains(calibrated.calibrated_tools, tool.name)) continue;
    const ToolSensor& sensor = tool.sensors[0];
    std::vector<double> t_opt, t_em;
    std::vector<Eigen::Vector3d> p_opt, p_em;
    for (const Sample& s : optical) {
      if (s.sensor_id != tool.optical->channel || s.status != TrackingStatus::Ok) continue;
      if (!t_opt.empty() && s.time.host_s <= t_opt.back()) continue;
      t_opt.push_back(s.time.host_s);
      p_opt.push_back((s.pose * sensor.T_tool_sensor).translation());
    }
    for (const Sample& s : em) {
      if (s.sensor_id != sensor.channel || s.status != TrackingStatus::Ok) continue;
      if (!t_em.empty() && s.time.host_s <= t_em.back()) continue;
      t_em.push_back(s.time.host_s);
      p_em.push_back(s.pose.translation());
    }
    registration::ClockAlignmentOptions align;
    align.max_offset_s = 1.0;  // one host clock: the latency difference is small
    align.coarse_step_s = 0.01;
    align.coarse_speed_window_s = 0.2;
    align.refine.max_lag_s = 0.1;
    align.segments = 4;
    auto r = registration::align_clocks(t_opt, p_opt, t_em, p_em, align);
    if (!r) {
      out.why_not = r.error().message;
      continue;
    }
    if (!r->usable()) {
      out.why_not = r->degeneracy();
      continue;
    }
    if (!out.best || r->reference_speed_sd_mm_s > out.best->reference_speed_sd_mm_s) out.best = *r;
  }
  return out;
}

}  // namespace hybridtrack::session
