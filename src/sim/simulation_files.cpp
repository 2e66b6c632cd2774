#include "hybridtrack/sim/simulation_files.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <limits>
#include <memory>
#include <string_view>
#include <variant>

#include <fmt/format.h>

namespace hybridtrack::sim {
namespace {

/// A CSV file written through a buffer; errors are kept and reported at `close`.
class CsvWriter {
 public:
  Result<void> open(const std::filesystem::path& path, std::string_view header) {
    path_ = path;
    file_.reset(std::fopen(path.c_str(), "wb"));
    if (!file_) return fail(ErrorCode::Io, fmt::format("{}: cannot open for writing: {}", path.string(), std::strerror(errno)));
    buffer_.reserve(1 << 20);
    buffer_.append(header);
    buffer_.push_back('\n');
    return {};
  }
  std::string& buffer() { return buffer_; }
  void maybe_flush() {
    if (buffer_.size() > (1u << 20) - 4096) flush();
  }
  Result<void> close() {
    flush();
    const bool ok = ok_ && std::fclose(file_.release()) == 0;
    if (!ok) return fail(ErrorCode::Io, fmt::format("{}: write error: {}", path_.string(), std::strerror(errno)));
    return {};
  }

 private:
  void flush() {
    if (file_ && !buffer_.empty() && std::fwrite(buffer_.data(), 1, buffer_.size(), file_.get()) != buffer_.size()) {
      ok_ = false;
    }
    buffer_.clear();
  }
  struct Closer {
    void operator()(std::FILE* f) const {
      if (f != nullptr) std::fclose(f);
    }
  };
  std::filesystem::path path_;
  std::unique_ptr<std::FILE, Closer> file_;
  std::string buffer_;
  bool ok_ = true;
};

void append_pose(std::string& out, const Pose& p) {
  const Eigen::Vector3d& t = p.translation();
  const Eigen::Quaterniond& q = p.rotation();
  fmt::format_to(std::back_inserter(out), "{:.4f},{:.4f},{:.4f},{:.7f},{:.7f},{:.7f},{:.7f}", t.x(), t.y(), t.z(),
                 q.w(), q.x(), q.y(), q.z());
}

/// Running mean of poses (translation mean, sign-aligned quaternion mean).
struct PoseMean {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector4d q = Eigen::Vector4d::Zero();
  std::size_t n = 0;
  void add(const Pose& p) {
    t += p.translation();
    Eigen::Vector4d c = p.rotation().coeffs();
    if (n > 0 && c.dot(q) < 0.0) c = -c;
    q += c;
    ++n;
  }
  [[nodiscard]] Pose mean() const {
    const Eigen::Vector4d c = q.normalized();
    return *Pose::from_quaternion(Eigen::Quaterniond(c(3), c(0), c(1), c(2)), t / static_cast<double>(n));
  }
};

/// Accumulates the EM and optical readings of one dwell of one tool.
struct DwellAccumulator {
  std::size_t tool = 0;
  const Dwell* dwell = nullptr;
  std::vector<PoseMean> em;      // per sensor of the tool
  std::vector<PoseMean> em_true; // per sensor of the tool
  PoseMean optical;
};

constexpr double kDwellMargin = 0.1;  // ignore the first and last 10 % of a dwell

bool inside(const Dwell& d, double t) {
  const double margin = kDwellMargin * (d.t_end_s - d.t_begin_s);
  return t >= d.t_begin_s + margin && t <= d.t_end_s - margin;
}

/// Longest `freehand_speed_span_s` accepted (s): it sets the size of the waiting rings.
constexpr double kMaxSpeedSpanS = 10.0;

/// The optical reference of an EM sensor's point: the optical tool pose T_opt_tool composed
/// with the sensor's design offset on the tool, T_opt_sensor = T_opt_tool * T_tool_sensor
/// (pairs.csv and freehand.csv).
Pose sensor_reference(const Pose& T_opt_tool, const EmSensorSpec& sensor) {
  return T_opt_tool * sensor.T_tool_sensor;
}

/// Appends "em_*,opt_*" (14 values) of one calibration pair.
void append_pair(std::string& out, const Pose& T_em_sensor, const Pose& T_opt_sensor) {
  append_pose(out, T_em_sensor);
  out.push_back(',');
  append_pose(out, T_opt_sensor);
}

/// True while `trajectory` moves at `t_s`: inside its segments, not in a hold segment and
/// not within `tolerance_s` of a dwell. No allocation (binary searches).
bool trajectory_moves(const Trajectory& trajectory, double t_s, double tolerance_s) {
  const std::vector<TrajectorySegment>& segments = trajectory.segments();
  if (segments.empty() || !(t_s > segments.front().t_begin_s) || !(t_s < segments.back().t_end_s)) return false;
  const auto segment = std::upper_bound(segments.begin(), segments.end(), t_s,
                                        [](double t, const TrajectorySegment& s) { return t < s.t_begin_s; });
  if (std::holds_alternative<Pose>((segment - 1)->motion)) return false;
  const std::vector<Dwell>& dwells = trajectory.dwells();
  // The first dwell that begins after t_s + tolerance; the one before it must have ended.
  const auto dwell = std::upper_bound(dwells.begin(), dwells.end(), t_s + tolerance_s,
                                      [](double t, const Dwell& d) { return t < d.t_begin_s; });
  return dwell == dwells.begin() || t_s > (dwell - 1)->t_end_s + tolerance_s;
}

/// Fails unless `value` is finite and in (0, max] (or [0, max] with `zero_ok`), naming the option.
Result<void> check_option(std::string_view name, double value, bool zero_ok,
                          double max = std::numeric_limits<double>::infinity()) {
  if (std::isfinite(value) && (value > 0.0 || (zero_ok && value == 0.0)) && value <= max) return {};
  return fail(ErrorCode::InvalidArgument,
              fmt::format("SimulationFileOptions::{} = {} must be {}{}", name, value, zero_ok ? ">= 0" : "> 0",
                          std::isfinite(max) ? fmt::format(" and <= {}", max) : ""));
}

/// Checks the freehand options of `options` (see `SimulationFileOptions`).
Result<void> validate_freehand_options(const SimulationFileOptions& options) {
  if (auto r = check_option("freehand_max_speed_mm_s", options.freehand_max_speed_mm_s, false); !r) return r;
  if (auto r = check_option("freehand_max_angular_speed_deg_s", options.freehand_max_angular_speed_deg_s, false); !r) {
    return r;
  }
  if (auto r = check_option("freehand_min_interval_s", options.freehand_min_interval_s, true); !r) return r;
  return check_option("freehand_speed_span_s", options.freehand_speed_span_s, true, kMaxSpeedSpanS);
}

/// Collects freehand.csv: pairs an Ok EM sample of a sensor on a tool with LEDs with the
/// tool's optical pose at the same instant, interpolated between the two Ok optical frames
/// that bracket it, and keeps the pair when the tool moves slowly. Times are measurement
/// instants on the host clock, `host_s - latency_s` of each device. EM samples wait in a
/// fixed ring per sensor until the optical frame that decides them has arrived; nothing
/// is allocated per sample.
class FreehandCollector {
 public:
  FreehandCollector(const SimulatedWorld& world, const SimulationFileOptions& options)
      : world_(world), options_(options) {
    const Scene& scene = world.scene();
    if (world.optical_tools().empty()) return;
    optical_dt_ = world.optical_period_s();
    // Smallest m with (2 m + 1) periods >= the span (less a rounding tolerance).
    const double half = 0.5 * (options.freehand_speed_span_s / optical_dt_ - 1.0) - 1e-9;
    margin_frames_ = half > 0.0 ? static_cast<std::size_t>(std::ceil(half)) : 0;
    ring_frames_ = 2 * margin_frames_ + 3;
    std::vector<std::size_t> slot_of_tool(scene.tools.size(), SIZE_MAX);
    for (std::size_t k = 0; k < world.optical_tools().size(); ++k) slot_of_tool[world.optical_tools()[k]] = k;
    frames_.resize(world.optical_tools().size() * ring_frames_);
    // A bracket holds at most ceil(optical / EM period) + 1 EM samples; margin + 2 brackets wait.
    const double per_bracket = std::ceil(optical_dt_ / world.em_period_s()) + 1.0;
    pending_capacity_ = (margin_frames_ + 2) * static_cast<std::size_t>(per_bracket);
    sensors_.resize(world.em_sensors().size());
    for (std::size_t i = 0; i < sensors_.size(); ++i) {
      const EmSensorRef& ref = world.em_sensors()[i];
      SensorState& s = sensors_[i];
      // A tool that is not moved for calibration (ToolSpec::freehand_pairs) gives no rows.
      s.slot = scene.tools[ref.tool_index].freehand_pairs ? slot_of_tool[ref.tool_index] : SIZE_MAX;
      s.spec = &scene.tools[ref.tool_index].em_sensors[ref.sensor_in_tool];
      if (s.slot != SIZE_MAX) {
        s.pending.resize(pending_capacity_);
        any_ = true;
      }
    }
  }

  /// True when some EM sensor sits on a tool with LEDs (freehand.csv is written).
  [[nodiscard]] bool wanted() const { return any_; }
  [[nodiscard]] std::size_t rows() const { return rows_; }

  /// An EM reading taken after `frames_done` optical frames (0 .. frames_done - 1).
  void add_em(const EmReading& r, std::size_t frames_done) {
    if (!any_) return;
    SensorState& s = sensors_[r.sensor_index];
    const Sample& sample = r.sample;
    if (s.slot == SIZE_MAX || sample.status != TrackingStatus::Ok || frames_done == 0) return;
    const double t = sample.time.host_s - world_.scene().em.latency_s;
    // The scripted phases: no rows in dwells (pairs.csv has those) or while the tool lies
    // still, 1 us (the resolution of the written t) clear of them.
    const std::size_t tool = world_.em_sensors()[r.sensor_index].tool_index;
    if (!trajectory_moves(world_.scene().tools[tool].T_world_tool, t, 1e-6)) return;
    if (s.count == pending_capacity_) pop(s);  // cannot happen with the capacity above; keep the newest
    s.pending[(s.head + s.count) % pending_capacity_] = PendingEm{t, frames_done, sample.pose, r.T_em_sensor_true};
    ++s.count;
  }

  /// Optical frame number `frame` (one reading per optical tool); writes the EM samples it
  /// decides into `out`.
  void add_optical_frame(std::size_t frame, const std::vector<OpticalReading>& readings, std::string& out) {
    const double latency = world_.scene().optical.latency_s;
    for (std::size_t k = 0; k < readings.size(); ++k) {
      const Sample& sample = readings[k].measurement.sample;
      frames_[k * ring_frames_ + frame % ring_frames_] =
          OpticalFrame{frame, sample.time.host_s - latency, sample.status == TrackingStatus::Ok, sample.pose};
    }
    for (std::size_t i = 0; i < sensors_.size(); ++i) {
      SensorState& s = sensors_[i];
      while (s.count > 0 && s.pending[s.head].bracket_end + margin_frames_ <= frame) {
        decide(i, s, s.pending[s.head], out);
        pop(s);
      }
    }
  }

 private:
  struct PendingEm {
    double t_s = 0.0;             ///< measurement instant (host clock)
    std::size_t bracket_end = 0;  ///< the first optical frame at or after it
    Pose T_em_sensor;             ///< device output
    Pose T_em_sensor_true;
  };
  struct OpticalFrame {
    std::size_t index = SIZE_MAX;
    double t_s = 0.0;  ///< measurement instant (host clock)
    bool ok = false;
    Pose T_opt_tool;
  };
  struct SensorState {
    std::size_t slot = SIZE_MAX;  ///< optical slot of the sensor's tool; SIZE_MAX: no LEDs
    const EmSensorSpec* spec = nullptr;
    std::vector<PendingEm> pending;  ///< ring of `pending_capacity_`
    std::size_t head = 0, count = 0;
    double last_row_s = -std::numeric_limits<double>::infinity();
  };

  void pop(SensorState& s) {
    s.head = (s.head + 1) % pending_capacity_;
    --s.count;
  }

  /// Frame `index` of optical slot `slot` when it is still in the ring and Ok.
  [[nodiscard]] const OpticalFrame* ok_frame(std::size_t slot, std::size_t index) const {
    const OpticalFrame& f = frames_[slot * ring_frames_ + index % ring_frames_];
    return f.index == index && f.ok ? &f : nullptr;
  }

  void decide(std::size_t sensor, SensorState& s, const PendingEm& p, std::string& out) {
    const std::size_t b = p.bracket_end;
    if (b < margin_frames_ + 1) return;
    const OpticalFrame* fa = ok_frame(s.slot, b - 1);
    const OpticalFrame* fb = ok_frame(s.slot, b);
    const OpticalFrame* f0 = ok_frame(s.slot, b - 1 - margin_frames_);
    const OpticalFrame* f1 = ok_frame(s.slot, b + margin_frames_);
    if (fa == nullptr || fb == nullptr || f0 == nullptr || f1 == nullptr) return;
    const double gap = fb->t_s - fa->t_s;
    constexpr double kTimeTolerance = 1e-9;  // s: rounding of the latency correction
    if (!(gap > 0.0) || gap > 1.5 * optical_dt_ || p.t_s < fa->t_s - kTimeTolerance ||
        p.t_s > fb->t_s + kTimeTolerance) {
      return;
    }
    if (p.t_s < s.last_row_s + options_.freehand_min_interval_s - kTimeTolerance) return;
    const double span = f1->t_s - f0->t_s;
    const Eigen::Vector3d& p_sensor_in_tool = s.spec->T_tool_sensor.translation();
    const double speed = (f1->T_opt_tool * p_sensor_in_tool - f0->T_opt_tool * p_sensor_in_tool).norm() / span;
    const double angular = rad_to_deg(rotation_distance_rad(f0->T_opt_tool, f1->T_opt_tool)) / span;
    if (!(speed < options_.freehand_max_speed_mm_s) || !(angular < options_.freehand_max_angular_speed_deg_s)) return;

    const double u = std::clamp((p.t_s - fa->t_s) / gap, 0.0, 1.0);
    const Pose T_opt_sensor = sensor_reference(interpolate(fa->T_opt_tool, fb->T_opt_tool, u), *s.spec);
    fmt::format_to(std::back_inserter(out), "{:.6f},{},", p.t_s, world_.em_sensors()[sensor].name);
    append_pair(out, p.T_em_sensor, T_opt_sensor);
    fmt::format_to(std::back_inserter(out), ",{:.4f},{:.4f},", speed, angular);
    append_pose(out, p.T_em_sensor_true);
    out.push_back('\n');
    s.last_row_s = p.t_s;
    ++rows_;
  }

  const SimulatedWorld& world_;
  const SimulationFileOptions& options_;
  double optical_dt_ = std::numeric_limits<double>::infinity();
  std::size_t margin_frames_ = 0;  ///< m: the speed frames are m before / after the bracket
  std::size_t ring_frames_ = 0;    ///< optical frames kept per tool
  std::size_t pending_capacity_ = 0;
  std::vector<OpticalFrame> frames_;  ///< per optical slot, a ring of `ring_frames_`
  std::vector<SensorState> sensors_;  ///< per EM sensor of the world
  std::size_t rows_ = 0;
  bool any_ = false;
};

}  // namespace

Result<SimulationSummary> write_simulation(SimulatedWorld& world, const SimulationFileOptions& options) {
  if (auto r = validate_freehand_options(options); !r) return std::unexpected(r.error());
  const Scene& scene = world.scene();
  std::error_code ec;
  std::filesystem::create_directories(options.out_dir, ec);
  if (ec) return fail(ErrorCode::Io, fmt::format("{}: cannot create folder: {}", options.out_dir.string(), ec.message()));

  CsvWriter em_csv, opt_csv, frames_csv, pairs_csv, events_csv;
  const auto open = [&](CsvWriter& w, const char* name, std::string_view header) {
    return w.open(options.out_dir / name, header);
  };
  if (auto r = open(em_csv, "em.csv",
                    "t,device_t,host_t,sensor,x,y,z,qw,qx,qy,qz,status,error_mm,field_residual,"
                    "true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,"
                    "s00,s01,s02,s10,s11,s12,s20,s21,s22");
      !r)
    return std::unexpected(r.error());
  if (auto r = open(opt_csv, "optical.csv",
                    "t,device_t,host_t,tool,x,y,z,qw,qx,qy,qz,status,error_mm,visible_leds,fre_mm,"
                    "true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz");
      !r)
    return std::unexpected(r.error());
  if (auto r = open(frames_csv, "frames.csv", "t,transform,x,y,z,qw,qx,qy,qz"); !r) return std::unexpected(r.error());
  if (auto r = open(events_csv, "events.csv", "t,what"); !r) return std::unexpected(r.error());

  FreehandCollector freehand(world, options);
  CsvWriter freehand_csv;
  if (freehand.wanted()) {
    if (auto r = open(freehand_csv, "freehand.csv",
                      "t,sensor,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz,"
                      "speed_mm_s,angular_speed_deg_s,true_em_x,true_em_y,true_em_z,true_em_qw,true_em_qx,"
                      "true_em_qy,true_em_qz");
        !r)
      return std::unexpected(r.error());
  }

  SimulationSummary summary;
  summary.duration_s = options.duration_s > 0.0 ? options.duration_s : scene.duration_s;
  summary.em_rate_hz = 1.0 / world.em_period_s();
  summary.optical_rate_hz = world.optical_tools().empty() ? 0.0 : 1.0 / world.optical_period_s();
  for (const std::size_t t : world.optical_tools()) summary.optical_tool_names.push_back(scene.tools[t].name);
  std::vector<std::size_t> missing(world.optical_tools().size(), 0);
  std::vector<std::size_t> optical_slot(scene.tools.size(), SIZE_MAX);
  for (std::size_t k = 0; k < world.optical_tools().size(); ++k) optical_slot[world.optical_tools()[k]] = k;
  std::vector<std::vector<std::size_t>> sensors_of_tool(scene.tools.size());
  for (std::size_t i = 0; i < world.em_sensors().size(); ++i) {
    sensors_of_tool[world.em_sensors()[i].tool_index].push_back(i);
  }

  // Calibration dwells: tools with LEDs and EM sensors; the cursor walks each tool's dwells in time.
  std::vector<DwellAccumulator> finished;
  std::vector<std::size_t> cursor(scene.tools.size(), 0);
  std::vector<DwellAccumulator> current(scene.tools.size());
  const auto pairs_wanted = [&](std::size_t tool) {
    return scene.tools[tool].optical.has_value() && !sensors_of_tool[tool].empty() &&
           !scene.tools[tool].T_world_tool.dwells().empty();
  };
  const auto dwell_at = [&](std::size_t tool, double t) -> DwellAccumulator* {
    const auto& dwells = scene.tools[tool].T_world_tool.dwells();
    std::size_t& c = cursor[tool];
    while (c < dwells.size() && dwells[c].t_end_s < t) {
      if (current[tool].dwell == &dwells[c]) {
        finished.push_back(std::move(current[tool]));
        current[tool] = DwellAccumulator{};
      }
      ++c;
    }
    if (c >= dwells.size() || !inside(dwells[c], t)) return nullptr;
    DwellAccumulator& acc = current[tool];
    if (acc.dwell != &dwells[c]) {
      acc = DwellAccumulator{tool, &dwells[c], std::vector<PoseMean>(sensors_of_tool[tool].size()),
                             std::vector<PoseMean>(sensors_of_tool[tool].size()), {}};
    }
    return &acc;
  };

  for (const SceneEvent& e : scene.events) fmt::format_to(std::back_inserter(events_csv.buffer()), "{:.6f},{}\n", e.t_s, e.what);

  std::vector<EmReading> em;
  std::vector<OpticalReading> opt;
  std::size_t i_em = 0, i_opt = 0, i_frame = 0;
  const double em_dt = world.em_period_s();
  const double opt_dt = world.optical_tools().empty() ? INFINITY : world.optical_period_s();
  double next_progress = 0.0;
  for (;;) {
    const double t_em = static_cast<double>(i_em) * em_dt;
    const double t_opt = static_cast<double>(i_opt) * opt_dt;
    const double t_frame = static_cast<double>(i_frame) * 0.1;
    const double t = std::min({t_em, t_opt, t_frame});
    if (t >= summary.duration_s) break;
    if (options.progress && t >= next_progress) {
      options.progress(t, summary.duration_s);
      next_progress = t + summary.duration_s / 100.0;
    }
    if (t == t_frame) {
      std::string& out = frames_csv.buffer();
      fmt::format_to(std::back_inserter(out), "{:.6f},EmTrackerToOptical,", t);
      append_pose(out, world.T_opt_em(t));
      out.push_back('\n');
      frames_csv.maybe_flush();
      ++i_frame;
      continue;
    }
    if (t == t_em) {
      world.em_cycle(t, em);
      std::string& out = em_csv.buffer();
      for (const EmReading& r : em) {
        const Sample& s = r.sample;
        fmt::format_to(std::back_inserter(out), "{:.6f},{:.6f},{:.6f},{},", t, s.time.device_s, s.time.host_s,
                       world.em_sensors()[r.sensor_index].name);
        append_pose(out, s.pose);
        fmt::format_to(std::back_inserter(out), ",{},{:.4f},{:.6f},", to_string(s.status), s.error_mm, s.device_quality);
        append_pose(out, r.T_em_sensor_true);
        const Eigen::Matrix3d& S = r.coupling;
        fmt::format_to(std::back_inserter(out), ",{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g}\n",
                       S(0, 0), S(0, 1), S(0, 2), S(1, 0), S(1, 1), S(1, 2), S(2, 0), S(2, 1), S(2, 2));
        const std::size_t tool = world.em_sensors()[r.sensor_index].tool_index;
        freehand.add_em(r, i_opt);
        if (s.status == TrackingStatus::Ok && pairs_wanted(tool)) {
          if (DwellAccumulator* acc = dwell_at(tool, t)) {
            const std::size_t k = world.em_sensors()[r.sensor_index].sensor_in_tool;
            if (options.dwell_readings == 0 || acc->em[k].n < options.dwell_readings) {
              acc->em[k].add(s.pose);
              acc->em_true[k].add(r.T_em_sensor_true);
            }
          }
        }
      }
      summary.em_rows += em.size();
      ++summary.em_cycles;
      em_csv.maybe_flush();
      ++i_em;
    }
    if (t == t_opt) {
      world.optical_frame(t, opt);
      std::string& out = opt_csv.buffer();
      for (std::size_t k = 0; k < opt.size(); ++k) {
        const OpticalReading& r = opt[k];
        const Sample& s = r.measurement.sample;
        fmt::format_to(std::back_inserter(out), "{:.6f},{:.6f},{:.6f},{},", t, s.time.device_s, s.time.host_s,
                       scene.tools[r.tool_index].name);
        append_pose(out, s.pose);
        fmt::format_to(std::back_inserter(out), ",{},{:.4f},{},{:.4f},", to_string(s.status), s.error_mm,
                       r.measurement.visible_count, r.measurement.fre_rms_mm);
        append_pose(out, r.T_opt_tool_true);
        out.push_back('\n');
        if (s.status != TrackingStatus::Ok) ++missing[optical_slot[r.tool_index]];
        if (s.status == TrackingStatus::Ok && pairs_wanted(r.tool_index)) {
          if (DwellAccumulator* acc = dwell_at(r.tool_index, t)) {
            if (options.dwell_readings == 0 || acc->optical.n < options.dwell_readings) acc->optical.add(s.pose);
          }
        }
      }
      summary.optical_rows += opt.size();
      ++summary.optical_frames;
      opt_csv.maybe_flush();
      if (freehand.wanted()) {
        freehand.add_optical_frame(i_opt, opt, freehand_csv.buffer());
        freehand_csv.maybe_flush();
      }
      ++i_opt;
    }
  }
  for (std::size_t tool = 0; tool < scene.tools.size(); ++tool) {
    if (current[tool].dwell != nullptr) finished.push_back(std::move(current[tool]));
  }
  for (std::size_t k = 0; k < missing.size(); ++k) {
    summary.optical_missing_share.push_back(
        summary.optical_frames == 0 ? 0.0 : static_cast<double>(missing[k]) / static_cast<double>(summary.optical_frames));
  }

  if (!finished.empty()) {
    CsvWriter handeye_csv;
    if (auto r = open(pairs_csv, "pairs.csv",
                      "t,sensor,dwell,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,"
                      "opt_qz,em_samples,opt_samples,true_em_x,true_em_y,true_em_z,true_em_qw,true_em_qx,true_em_qy,"
                      "true_em_qz");
        !r)
      return std::unexpected(r.error());
    if (auto r = open(handeye_csv, "handeye.csv",
                      "t,sensor,dwell,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,"
                      "opt_qz,em_samples,opt_samples");
        !r)
      return std::unexpected(r.error());
    for (const DwellAccumulator& acc : finished) {
      const ToolSpec& tool = scene.tools[acc.tool];
      for (std::size_t k = 0; k < acc.em.size(); ++k) {
        if (acc.em[k].n == 0 || acc.optical.n == 0) {
          ++summary.dwells_skipped;
          continue;
        }
        const Pose T_em_sensor = acc.em[k].mean();
        const Pose T_opt_tool = acc.optical.mean();
        const double t_mid = 0.5 * (acc.dwell->t_begin_s + acc.dwell->t_end_s);
        // pairs.csv: the optical reference of the sensor point.
        std::string& out = pairs_csv.buffer();
        fmt::format_to(std::back_inserter(out), "{:.6f},{},{},", t_mid, tool.em_sensors[k].name, acc.dwell->index);
        append_pair(out, T_em_sensor, sensor_reference(T_opt_tool, tool.em_sensors[k]));
        fmt::format_to(std::back_inserter(out), ",{},{},", acc.em[k].n, acc.optical.n);
        append_pose(out, acc.em_true[k].mean());
        out.push_back('\n');
        ++summary.pairs;
        // handeye.csv: the same readings with the marker (tool) pose itself: A X = Y B.
        std::string& he = handeye_csv.buffer();
        fmt::format_to(std::back_inserter(he), "{:.6f},{},{},", t_mid, tool.em_sensors[k].name, acc.dwell->index);
        append_pair(he, T_em_sensor, T_opt_tool);
        fmt::format_to(std::back_inserter(he), ",{},{}\n", acc.em[k].n, acc.optical.n);
        ++summary.handeye_rows;
      }
    }
    if (auto r = pairs_csv.close(); !r) return std::unexpected(r.error());
    if (auto r = handeye_csv.close(); !r) return std::unexpected(r.error());
  }
  if (freehand.wanted()) {
    if (auto r = freehand_csv.close(); !r) return std::unexpected(r.error());
    summary.freehand_rows = freehand.rows();
  }
  for (CsvWriter* w : {&em_csv, &opt_csv, &frames_csv, &events_csv}) {
    if (auto r = w->close(); !r) return std::unexpected(r.error());
  }
  return summary;
}

}  // namespace hybridtrack::sim
