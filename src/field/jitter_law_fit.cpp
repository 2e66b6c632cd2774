#include "hybridtrack/field/jitter_law_fit.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace hybridtrack::field {
namespace {

double median_value(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

Result<JitterFitReport> fit_em_jitter_law(std::span<const double> range_mm, std::span<const double> sd_mm,
                                          std::span<const double> rotation_sd_deg, const JitterFitOptions& options) {
  if (range_mm.size() != sd_mm.size() || (!rotation_sd_deg.empty() && rotation_sd_deg.size() != sd_mm.size())) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("jitter fit: {} ranges, {} position spreads and {} orientation spreads differ in number",
                            range_mm.size(), sd_mm.size(), rotation_sd_deg.size()));
  }
  JitterFitReport report;
  std::vector<double> x, y, rot;  // log(r), log(sd), orientation spread
  for (std::size_t i = 0; i < sd_mm.size(); ++i) {
    if (!(std::isfinite(range_mm[i]) && range_mm[i] > 0.0 && std::isfinite(sd_mm[i]) && sd_mm[i] > 0.0)) continue;
    x.push_back(std::log(range_mm[i]));
    y.push_back(std::log(sd_mm[i]));
    if (!rotation_sd_deg.empty() && std::isfinite(rotation_sd_deg[i]) && rotation_sd_deg[i] > 0.0) {
      // An RMS angle of isotropic per-axis noise is sqrt(3) times the per-axis sigma.
      rot.push_back(std::log(rotation_sd_deg[i] / std::sqrt(3.0)) - std::log(range_mm[i]) * report.law.orientation_exponent);
    }
  }
  report.dwells = x.size();
  if (x.size() < 2) return report;
  report.range_min_mm = std::exp(*std::min_element(x.begin(), x.end()));
  report.range_max_mm = std::exp(*std::max_element(x.begin(), x.end()));
  EmJitterLaw& law = report.law;
  law.range_ref_mm = std::exp(median_value(x));
  const double x_ref = std::log(law.range_ref_mm);
  const double n = static_cast<double>(x.size());
  double k = law.exponent;
  if (report.range_max_mm / report.range_min_mm >= options.min_range_ratio &&
      x.size() >= options.min_dwells_for_exponent) {
    double mx = 0.0, my = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      mx += x[i] / n;
      my += y[i] / n;
    }
    double sxy = 0.0, sxx = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      sxy += (x[i] - mx) * (y[i] - my);
      sxx += (x[i] - mx) * (x[i] - mx);
    }
    k = std::clamp(sxy / sxx, 0.0, options.max_exponent);
    report.exponent_fitted = true;
  }
  // log sigma_ref: the mean of log sd - k (log r - log r_ref).
  double intercept = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) intercept += (y[i] - k * (x[i] - x_ref)) / n;
  double ss = 0.0;
  double sd_min = std::exp(y[0]);
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double e = y[i] - intercept - k * (x[i] - x_ref);
    ss += e * e;
    sd_min = std::min(sd_min, std::exp(y[i]));
  }
  report.log_residual_sd = std::sqrt(ss / std::max(1.0, n - 1.0));
  law.exponent = k;
  law.sigma_ref_mm = std::exp(intercept);
  law.floor_mm = std::min(law.floor_mm, 0.5 * sd_min);
  if (rot.size() >= 2) {
    double m = 0.0;
    for (const double v : rot) m += v / static_cast<double>(rot.size());
    law.orientation_sigma_ref_deg = std::exp(m + law.orientation_exponent * x_ref);
  }
  law.measured = true;
  law.dwells = x.size();
  return report;
}

}  // namespace hybridtrack::field
