#include "hybridtrack/registration/registered_time_offset.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <vector>

namespace hybridtrack::registration {
namespace {

/// The reference at time t, or false across a gap or outside the series.
bool reference_at(std::span<const double> t, std::span<const Eigen::Vector3d> p, double at, double max_gap,
                  Eigen::Vector3d& out) {
  const auto it = std::upper_bound(t.begin(), t.end(), at);
  if (it == t.begin() || it == t.end()) return false;
  const std::size_t b = static_cast<std::size_t>(it - t.begin());
  const std::size_t a = b - 1;
  const double gap = t[b] - t[a];
  if (gap > max_gap) return false;
  const double u = (at - t[a]) / gap;
  out = (1.0 - u) * p[a] + u * p[b];
  return true;
}

struct Fast {
  double t_s;
  Eigen::Vector3d p;
};

/// Trimmed mean squared residual at offset d over readings [from, to).
double cost(std::span<const double> rt, std::span<const Eigen::Vector3d> rp, const std::vector<Fast>& fast,
            std::size_t from, std::size_t to, double d, const RegisteredOffsetOptions& o, std::vector<double>& r2) {
  r2.clear();
  Eigen::Vector3d q;
  for (std::size_t i = from; i < to; ++i) {
    if (reference_at(rt, rp, fast[i].t_s - d, o.max_gap_s, q)) r2.push_back((fast[i].p - q).squaredNorm());
  }
  if (r2.empty()) return std::numeric_limits<double>::infinity();
  const std::size_t keep = std::max<std::size_t>(1, static_cast<std::size_t>((1.0 - o.trim_fraction) * static_cast<double>(r2.size())));
  std::nth_element(r2.begin(), r2.begin() + static_cast<std::ptrdiff_t>(keep - 1), r2.end());
  double sum = 0.0;
  for (std::size_t i = 0; i < keep; ++i) sum += r2[i];
  return sum / static_cast<double>(keep);
}

/// The grid minimum over [from, to), refined by a parabola; `edge` set at the search edge.
double minimise(std::span<const double> rt, std::span<const Eigen::Vector3d> rp, const std::vector<Fast>& fast,
                std::size_t from, std::size_t to, const RegisteredOffsetOptions& o, bool& edge, double& best_cost) {
  std::vector<double> r2;
  r2.reserve(to - from);
  const int n = static_cast<int>(std::ceil(o.search_s / o.step_s));
  std::vector<double> c(static_cast<std::size_t>(2 * n + 1));
  for (int k = -n; k <= n; ++k) {
    c[static_cast<std::size_t>(k + n)] = cost(rt, rp, fast, from, to, o.initial_offset_s + k * o.step_s, o, r2);
  }
  const std::size_t m = static_cast<std::size_t>(std::min_element(c.begin(), c.end()) - c.begin());
  best_cost = c[m];
  edge = m == 0 || m + 1 == c.size();
  double shift = 0.0;
  if (!edge) {
    const double den = c[m - 1] - 2.0 * c[m] + c[m + 1];
    if (den > 0.0) shift = 0.5 * (c[m - 1] - c[m + 1]) / den;
  }
  return o.initial_offset_s + (static_cast<double>(m) - n + shift) * o.step_s;
}

}  // namespace

std::string RegisteredOffsetReport::degeneracy() const {
  if (readings < min_readings) {
    return fmt::format("too little fast motion: {} readings faster than the limit, {} needed", readings, min_readings);
  }
  if (at_search_edge) return "the best offset lies at the edge of the search";
  if (!std::isfinite(uncertainty_s)) return fmt::format("only {} parts gave an offset (3 needed)", segments_used);
  return "";
}

Result<RegisteredOffsetReport> registered_time_offset(std::span<const double> reference_t_s,
                                                      std::span<const Eigen::Vector3d> reference_p_mm,
                                                      std::span<const double> moving_t_s,
                                                      std::span<const Eigen::Vector3d> moving_p_mm,
                                                      const RegisteredOffsetOptions& o) {
  if (!(o.search_s > 0.0) || !(o.step_s > 0.0) || o.step_s > o.search_s) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("search_s {} and step_s {} must be > 0 with step_s <= search_s", o.search_s, o.step_s));
  }
  if (!(o.trim_fraction >= 0.0 && o.trim_fraction < 0.5) || o.segments < 3 || !(o.max_gap_s > 0.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("trim_fraction {} must be in [0, 0.5), segments {} >= 3, max_gap_s {} > 0", o.trim_fraction,
                            o.segments, o.max_gap_s));
  }
  if (reference_t_s.size() != reference_p_mm.size() || moving_t_s.size() != moving_p_mm.size()) {
    return fail(ErrorCode::InvalidArgument, "times and positions of a series differ in length");
  }
  for (const auto& [t, name] : {std::pair{reference_t_s, "reference"}, std::pair{moving_t_s, "moving"}}) {
    for (std::size_t i = 1; i < t.size(); ++i) {
      if (!(t[i] > t[i - 1])) {
        return fail(ErrorCode::InvalidArgument, fmt::format("{} times do not increase at index {}", name, i));
      }
    }
  }
  // The moving readings while the reference point moves fast (at the start offset).
  std::vector<Fast> fast;
  fast.reserve(moving_t_s.size());
  Eigen::Vector3d a, b;
  constexpr double kHalfSpan = 0.025;  // s: the speed over 50 ms of the reference
  for (std::size_t i = 0; i < moving_t_s.size(); ++i) {
    const double t = moving_t_s[i] - o.initial_offset_s;
    if (!reference_at(reference_t_s, reference_p_mm, t - kHalfSpan, o.max_gap_s, a) ||
        !reference_at(reference_t_s, reference_p_mm, t + kHalfSpan, o.max_gap_s, b)) {
      continue;
    }
    if ((b - a).norm() / (2.0 * kHalfSpan) >= o.min_speed_mm_s) fast.push_back(Fast{moving_t_s[i], moving_p_mm[i]});
  }
  RegisteredOffsetReport report;
  report.readings = fast.size();
  if (fast.size() < report.min_readings) return report;

  double best_cost = 0.0;
  report.offset_s = minimise(reference_t_s, reference_p_mm, fast, 0, fast.size(), o, report.at_search_edge, best_cost);
  report.residual_rms_mm = std::sqrt(best_cost);
  std::vector<double> parts;
  for (std::size_t s = 0; s < o.segments; ++s) {
    const std::size_t from = s * fast.size() / o.segments, to = (s + 1) * fast.size() / o.segments;
    if (to - from < report.min_readings / o.segments) continue;
    bool edge = false;
    double c = 0.0;
    const double d = minimise(reference_t_s, reference_p_mm, fast, from, to, o, edge, c);
    if (!edge && std::isfinite(c)) parts.push_back(d);
  }
  report.segments_used = parts.size();
  if (parts.size() >= 3) {
    double mean = 0.0;
    for (const double d : parts) mean += d;
    mean /= static_cast<double>(parts.size());
    double var = 0.0;
    for (const double d : parts) var += (d - mean) * (d - mean);
    var /= static_cast<double>(parts.size() - 1);
    report.uncertainty_s = std::sqrt(var / static_cast<double>(parts.size()));
  }
  return report;
}

}  // namespace hybridtrack::registration
