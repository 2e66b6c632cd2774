#include "hybridtrack/session/receive_jitter.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <vector>

#include "hybridtrack/core/statistics.hpp"

namespace hybridtrack::session {
namespace {

constexpr std::size_t kMinIntervals = 20;
constexpr double kMadToSd = 1.4826;  ///< sd over MAD of a normal distribution

}  // namespace

field::DeviceFigure receive_jitter_s(std::span<const Sample> samples) {
  std::map<std::uint32_t, std::vector<double>> host_by_sensor;
  for (const Sample& s : samples) host_by_sensor[s.sensor_id].push_back(s.time.host_s);
  const std::vector<double>* times = nullptr;
  for (const auto& [sensor, t] : host_by_sensor) {
    if (times == nullptr || t.size() > times->size()) times = &t;
  }
  field::DeviceFigure out;
  if (times == nullptr || times->size() < kMinIntervals + 1) return out;

  std::vector<double> intervals;
  intervals.reserve(times->size() - 1);
  for (std::size_t k = 1; k < times->size(); ++k) {
    const double dt = (*times)[k] - (*times)[k - 1];
    if (std::isfinite(dt)) intervals.push_back(dt);
  }
  if (intervals.size() < kMinIntervals) return out;
  const double period = upper_median_in_place(intervals);
  if (!(period > 0.0)) return out;
  std::vector<double> deviations;
  deviations.reserve(intervals.size());
  for (const double dt : intervals) {
    if (std::abs(dt - period) <= 0.5 * period) deviations.push_back(std::abs(dt - period));
  }
  if (deviations.size() < kMinIntervals) return out;
  out.value = kMadToSd * upper_median_in_place(deviations) / std::numbers::sqrt2;
  out.measured = true;
  out.samples = intervals.size();
  return out;
}

}  // namespace hybridtrack::session
