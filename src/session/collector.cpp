#include "hybridtrack/session/collector.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <numbers>

#include "hybridtrack/core/numbers.hpp"

namespace hybridtrack::session {
namespace {

/// Entries a per-channel buffer may hold before the samples no hold can use are dropped.
constexpr std::size_t kPruneAbove = 4096;

/// Mean pose of `poses` in [t0, t1] and the jitter about it; count 0 when none.
struct MeanPose {
  std::size_t count = 0;
  Pose mean;
  double sd_mm = 0.0;           ///< RMS over the axes of the per-axis standard deviation
  double rotation_sd_deg = 0.0;  ///< RMS angle from the mean rotation
};

template <typename Timed>
MeanPose mean_pose(const std::vector<Timed>& poses, double t0, double t1) {
  MeanPose m;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
  Eigen::Quaterniond q_ref = Eigen::Quaterniond::Identity();
  for (const Timed& s : poses) {
    if (s.t_s < t0 || s.t_s > t1) continue;
    Eigen::Quaterniond q = s.pose.rotation();
    if (m.count == 0) q_ref = q;
    if (q.dot(q_ref) < 0.0) q.coeffs() = -q.coeffs();
    q_sum += q.coeffs();
    sum += s.pose.translation();
    ++m.count;
  }
  if (m.count == 0) return m;
  const double n = static_cast<double>(m.count);
  const Eigen::Vector3d p_mean = sum / n;
  Eigen::Quaterniond q_mean;
  q_mean.coeffs() = q_sum.normalized();
  m.mean = *Pose::from_quaternion(q_mean, p_mean);
  Eigen::Vector3d var = Eigen::Vector3d::Zero();
  double angle2 = 0.0;
  for (const Timed& s : poses) {
    if (s.t_s < t0 || s.t_s > t1) continue;
    const Eigen::Vector3d d = s.pose.translation() - p_mean;
    var += d.cwiseProduct(d);
    const double a = rotation_distance_deg(s.pose, m.mean);
    angle2 += a * a;
  }
  if (m.count > 1) var /= n - 1.0;
  m.sd_mm = std::sqrt(var.sum() / 3.0);
  m.rotation_sd_deg = std::sqrt(angle2 / n);
  return m;
}

/// Largest angle (deg) of `rotations` from their chordal mean; 0 for fewer than two.
double rotation_spread_deg(const std::vector<Eigen::Quaterniond>& rotations) {
  if (rotations.size() < 2) return 0.0;
  Eigen::Vector4d sum = Eigen::Vector4d::Zero();
  for (const Eigen::Quaterniond& q : rotations) sum += (q.dot(rotations[0]) < 0.0 ? -1.0 : 1.0) * q.coeffs();
  Eigen::Quaterniond mean;
  mean.coeffs() = sum.normalized();
  double spread = 0.0;
  for (const Eigen::Quaterniond& q : rotations) spread = std::max(spread, q.angularDistance(mean) * 180.0 / std::numbers::pi);
  return spread;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

template <typename Timed>
void prune_before(std::vector<Timed>& v, double t_keep_s) {
  if (v.size() <= kPruneAbove) return;
  const auto first_kept = std::find_if(v.begin(), v.end(), [t_keep_s](const Timed& s) { return s.t_s >= t_keep_s; });
  v.erase(v.begin(), first_kept);
}

}  // namespace

Result<Collector> Collector::create(std::vector<ToolDefinition> tools, const CollectOptions& options) {
  if (auto v = validate_tool_set(tools); !v) return std::unexpected(v.error());
  const bool any = std::any_of(tools.begin(), tools.end(),
                               [](const ToolDefinition& t) { return t.has_optical() && t.has_em(); });
  if (!any) {
    return fail(ErrorCode::InvalidArgument,
                "no tool has both an optical marker and an EM sensor: nothing to calibrate the EM tracker against");
  }
  const CollectTargets& g = options.targets;
  if (g.dwells == 0 || g.cells == 0 || !(std::isfinite(g.rotation_spread_deg) && g.rotation_spread_deg >= 0.0) ||
      !(std::isfinite(g.cell_mm) && g.cell_mm > 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("collect targets: dwells {} and cells {} must be >= 1, rotation spread {} deg >= 0 and cell "
                            "{} mm > 0",
                            g.dwells, g.cells, g.rotation_spread_deg, g.cell_mm));
  }
  const DwellOptions& d = options.dwell;
  if (!(d.trim_s >= 0.0 && d.min_duration_s > 2.0 * d.trim_s && d.max_translation_mm > 0.0 &&
        d.max_rotation_deg > 0.0 && d.max_gap_s > 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("dwell options: minimum duration {} s must exceed twice the trim {} s; limits {} mm, {} "
                            "deg and gap {} s must be > 0",
                            d.min_duration_s, d.trim_s, d.max_translation_mm, d.max_rotation_deg, d.max_gap_s));
  }
  Collector c;
  c.options_ = options;
  c.tools_ = std::move(tools);
  for (std::size_t k = 0; k < c.tools_.size(); ++k) {
    c.state_.push_back(ToolState{DwellDetector(options.dwell), {}, {}, 0});
    if (c.tools_[k].optical) c.tool_of_optical_[c.tools_[k].optical->channel] = k;
    for (const ToolSensor& s : c.tools_[k].sensors) c.em_[s.channel];
  }
  return c;
}

std::tuple<int, int, int> Collector::cell_of(const Eigen::Vector3d& p) const {
  const double e = options_.targets.cell_mm;
  return {static_cast<int>(std::floor(p.x() / e)), static_cast<int>(std::floor(p.y() / e)),
          static_cast<int>(std::floor(p.z() / e))};
}

void Collector::push(const Sample& sample) {
  const double t = sample.time.host_s;
  if (sample.source == Source::Em) {
    const auto it = em_.find(sample.sensor_id);
    if (it == em_.end() || sample.status != TrackingStatus::Ok || !std::isfinite(t)) return;
    it->second.push_back(Timed{t, sample.pose});
    return;
  }
  if (sample.source != Source::Optical) return;
  const auto it = tool_of_optical_.find(sample.sensor_id);
  if (it == tool_of_optical_.end()) return;
  const std::size_t k = it->second;
  ToolState& st = state_[k];
  const bool seen = sample.status == TrackingStatus::Ok && std::isfinite(t);
  if (seen) {
    st.optical.push_back(Timed{t, sample.pose});
    cells_.try_emplace(cell_of(sample.pose.translation()), 1);
  }
  if (const std::optional<Dwell> dwell = st.detector.push(t, sample.pose, seen)) close_dwell(k, *dwell);
  // Samples before the hold in progress can no longer be part of a dwell.
  const double keep = std::min(st.detector.hold_start_s(), t) - 1.0;
  prune_before(st.optical, keep);
  for (const ToolSensor& s : tools_[k].sensors) prune_before(em_[s.channel], keep);
}

void Collector::finish() {
  for (std::size_t k = 0; k < state_.size(); ++k) {
    if (const std::optional<Dwell> dwell = state_[k].detector.flush()) close_dwell(k, *dwell);
  }
}

void Collector::close_dwell(std::size_t k, const Dwell& dwell) {
  const ToolDefinition& tool = tools_[k];
  ToolState& st = state_[k];
  const MeanPose optical = mean_pose(st.optical, dwell.t_start_s, dwell.t_end_s);
  if (optical.count < options_.min_samples) return;
  bool any = false;
  for (const ToolSensor& s : tool.sensors) {
    const MeanPose em = mean_pose(em_[s.channel], dwell.t_start_s, dwell.t_end_s);
    if (em.count < options_.min_samples) continue;
    DwellRecord r;
    r.dwell = dwell_count_;
    r.tool = tool.name;
    r.sensor = s.name;
    r.t_start_s = dwell.t_start_s;
    r.t_end_s = dwell.t_end_s;
    r.em_samples = em.count;
    r.optical_samples = optical.count;
    r.T_em_sensor = em.mean;
    r.T_opt_tool = optical.mean;
    r.em_sd_mm = em.sd_mm;
    r.em_rotation_sd_deg = em.rotation_sd_deg;
    r.optical_sd_mm = optical.sd_mm;
    r.range_mm = em.mean.translation().norm();
    records_.push_back(std::move(r));
    any = true;
  }
  if (!any) return;
  ++dwell_count_;
  ++st.dwells;
  st.dwell_rotations.push_back(optical.mean.rotation());
  cells_[cell_of(optical.mean.translation())] = 2;
}

CollectProgress Collector::progress() const {
  CollectProgress p;
  const CollectTargets& g = options_.targets;
  p.dwells = std::numeric_limits<std::size_t>::max();
  p.rotation_spread_deg = std::numeric_limits<double>::infinity();
  std::string missing;
  for (std::size_t k = 0; k < tools_.size(); ++k) {
    p.holding = p.holding || state_[k].detector.holding();
    if (!tools_[k].has_optical() || !tools_[k].has_em()) continue;
    p.dwells = std::min(p.dwells, state_[k].dwells);
    const double spread = rotation_spread_deg(state_[k].dwell_rotations);
    p.rotation_spread_deg = std::min(p.rotation_spread_deg, spread);
    if (state_[k].dwells < g.dwells) {
      missing += fmt::format("{}{}: {} more dwells", missing.empty() ? "" : "; ", tools_[k].name,
                             g.dwells - state_[k].dwells);
    }
    if (spread < g.rotation_spread_deg) {
      missing += fmt::format("{}{}: rotate it more ({:.0f} of {:.0f} deg)", missing.empty() ? "" : "; ",
                             tools_[k].name, spread, g.rotation_spread_deg);
    }
  }
  p.cells = static_cast<std::size_t>(
      std::count_if(cells_.begin(), cells_.end(), [](const auto& c) { return c.second == 2; }));
  if (p.cells < g.cells) {
    missing += fmt::format("{}{} more cells of the volume ({:.0f} mm) with a dwell", missing.empty() ? "" : "; ",
                           g.cells - p.cells, g.cell_mm);
  }
  std::vector<double> em_sd, optical_sd;
  for (const DwellRecord& r : records_) {
    em_sd.push_back(r.em_sd_mm);
    optical_sd.push_back(r.optical_sd_mm);
  }
  p.em_jitter_median_mm = median_of(std::move(em_sd));
  p.optical_jitter_median_mm = median_of(std::move(optical_sd));
  const auto ratio = [](double have, double want) { return want > 0.0 ? std::min(1.0, have / want) : 1.0; };
  p.share = std::min({ratio(static_cast<double>(p.dwells), static_cast<double>(g.dwells)),
                      ratio(static_cast<double>(p.cells), static_cast<double>(g.cells)),
                      ratio(p.rotation_spread_deg, g.rotation_spread_deg)});
  p.missing = std::move(missing);
  return p;
}

std::string Collector::coverage_map() const {
  if (cells_.empty()) return "  (no tool seen yet)\n";
  int lo[3] = {1 << 30, 1 << 30, 1 << 30};
  int hi[3] = {-(1 << 30), -(1 << 30), -(1 << 30)};
  for (const auto& [cell, state] : cells_) {
    const int c[3] = {std::get<0>(cell), std::get<1>(cell), std::get<2>(cell)};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], c[a]);
      hi[a] = std::max(hi[a], c[a]);
    }
  }
  // Keep the maps small: at most 24 cells a side (the rest is not drawn).
  for (int a = 0; a < 3; ++a) hi[a] = std::min(hi[a], lo[a] + 23);
  const auto view = [&](int second, const char* title) {
    std::string out = fmt::format("  {} (x across, {} down; {:.0f} mm cells)\n", title, second == 1 ? "y" : "z",
                                  options_.targets.cell_mm);
    for (int v = hi[second]; v >= lo[second]; --v) {
      out += "  |";
      for (int x = lo[0]; x <= hi[0]; ++x) {
        int best = 0;
        for (const auto& [cell, state] : cells_) {
          const int c[3] = {std::get<0>(cell), std::get<1>(cell), std::get<2>(cell)};
          if (c[0] == x && c[second] == v) best = std::max(best, state);
        }
        out += best == 2 ? '#' : best == 1 ? '.' : ' ';
      }
      out += "|\n";
    }
    return out;
  };
  return view(1, "from above") + view(2, "from the side");
}

}  // namespace hybridtrack::session
