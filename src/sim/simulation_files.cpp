#include "hybridtrack/sim/simulation_files.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <memory>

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

}  // namespace

Result<SimulationSummary> write_simulation(SimulatedWorld& world, const SimulationFileOptions& options) {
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
        if (s.status == TrackingStatus::Ok && pairs_wanted(tool)) {
          if (DwellAccumulator* acc = dwell_at(tool, t)) {
            acc->em[world.em_sensors()[r.sensor_index].sensor_in_tool].add(s.pose);
            acc->em_true[world.em_sensors()[r.sensor_index].sensor_in_tool].add(r.T_em_sensor_true);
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
          if (DwellAccumulator* acc = dwell_at(r.tool_index, t)) acc->optical.add(s.pose);
        }
      }
      summary.optical_rows += opt.size();
      ++summary.optical_frames;
      opt_csv.maybe_flush();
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
    if (auto r = open(pairs_csv, "pairs.csv",
                      "t,sensor,dwell,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,"
                      "opt_qz,em_samples,opt_samples,true_em_x,true_em_y,true_em_z,true_em_qw,true_em_qx,true_em_qy,"
                      "true_em_qz");
        !r)
      return std::unexpected(r.error());
    for (const DwellAccumulator& acc : finished) {
      const ToolSpec& tool = scene.tools[acc.tool];
      for (std::size_t k = 0; k < acc.em.size(); ++k) {
        if (acc.em[k].n == 0 || acc.optical.n == 0) {
          ++summary.dwells_skipped;
          continue;
        }
        // The optical reference of the sensor point: the averaged optical tool pose and the
        // sensor's design offset on the tool.
        const Pose T_opt_sensor = acc.optical.mean() * tool.em_sensors[k].T_tool_sensor;
        std::string& out = pairs_csv.buffer();
        fmt::format_to(std::back_inserter(out), "{:.6f},{},{},", 0.5 * (acc.dwell->t_begin_s + acc.dwell->t_end_s),
                       tool.em_sensors[k].name, acc.dwell->index);
        append_pose(out, acc.em[k].mean());
        out.push_back(',');
        append_pose(out, T_opt_sensor);
        fmt::format_to(std::back_inserter(out), ",{},{},", acc.em[k].n, acc.optical.n);
        append_pose(out, acc.em_true[k].mean());
        out.push_back('\n');
        ++summary.pairs;
      }
    }
    if (auto r = pairs_csv.close(); !r) return std::unexpected(r.error());
  }
  for (CsvWriter* w : {&em_csv, &opt_csv, &frames_csv, &events_csv}) {
    if (auto r = w->close(); !r) return std::unexpected(r.error());
  }
  return summary;
}

}  // namespace hybridtrack::sim
