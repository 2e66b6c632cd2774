#include "hybridtrack/experiments/detection_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

namespace hybridtrack::experiments {
namespace {

bool judged(const DetectionRecord& r) {
  return std::isfinite(r.error_mm);
}

/// Share of `scores` strictly above `scale` (NaN for an empty set).
double share_above(const std::vector<float>& scores, double scale) {
  if (scores.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto n = std::count_if(scores.begin(), scores.end(), [scale](float s) { return s > scale; });
  return static_cast<double>(n) / static_cast<double>(scores.size());
}

/// Mean and sample standard deviation.
std::pair<double, double> mean_sd(const std::vector<double>& v) {
  if (v.empty()) return {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  double sum = 0.0;
  for (const double x : v) sum += x;
  const double mean = sum / static_cast<double>(v.size());
  if (v.size() < 2) return {mean, 0.0};
  double ss = 0.0;
  for (const double x : v) ss += (x - mean) * (x - mean);
  return {mean, std::sqrt(ss / static_cast<double>(v.size() - 1))};
}

/// Bins the records `keep` selects by `distance`, in bins of `bin_mm` from 0.
std::vector<DistanceBin> bin_by(const DetectionExperiment& experiment, std::size_t body, double bin_mm,
                                const std::function<bool(const DetectionRecord&)>& keep,
                                const std::function<float(const DetectionRecord&)>& distance) {
  if (!(bin_mm > 0.0) || !std::isfinite(bin_mm)) return {};
  std::vector<std::vector<double>> errors, deltas;
  std::size_t total = 0;
  for (const DetectionRecord& r : experiment.records) {
    if (r.body != body || r.distorter_dwell < 0 || !judged(r) || !r.paper.evaluated || !keep(r)) continue;
    const double d = distance(r);
    if (!std::isfinite(d)) continue;
    const auto bin = static_cast<std::size_t>(d / bin_mm);
    if (bin >= errors.size()) {
      errors.resize(bin + 1);
      deltas.resize(bin + 1);
    }
    errors[bin].push_back(r.first_error_mm);
    deltas[bin].push_back(r.paper.statistic);
    ++total;
  }
  std::vector<DistanceBin> bins;
  for (std::size_t b = 0; b < errors.size(); ++b) {
    if (errors[b].empty()) continue;
    DistanceBin out;
    out.from_mm = static_cast<double>(b) * bin_mm;
    out.to_mm = out.from_mm + bin_mm;
    out.n = errors[b].size();
    std::tie(out.error_mean_mm, out.error_sd_mm) = mean_sd(errors[b]);
    std::tie(out.delta_mean_mm, out.delta_sd_mm) = mean_sd(deltas[b]);
    out.share = static_cast<double>(out.n) / static_cast<double>(total);
    bins.push_back(out);
  }
  return bins;
}

}  // namespace

DetectorPerformance performance(std::string name, std::span<const DetectionRecord> records, const RecordFilter& filter,
                                const FiredFn& fired, const FiredFn& judged_by) {
  DetectorPerformance p;
  p.name = std::move(name);
  for (const DetectionRecord& r : records) {
    if (!judged(r) || !filter(r)) continue;
    const bool f = fired(r);
    ++p.evaluated.total;
    bool any = false;
    if (judged_by) {
      any = judged_by(r);
    } else {
      for (const DetectorOutcome& o : r.outcome) any = any || o.evaluated;
    }
    if (any) ++p.evaluated.hits;
    if (r.as_calibrated) {
      ++p.false_alarm.total;
      if (f) ++p.false_alarm.hits;
    }
    if (r.error_mm > 1.0) {
      ++p.detected_1mm.total;
      if (f) ++p.detected_1mm.hits;
    } else {
      ++p.alarm_below_1mm.total;
      if (f) ++p.alarm_below_1mm.hits;
    }
    if (r.error_mm > 2.0) {
      ++p.detected_2mm.total;
      if (f) {
        ++p.detected_2mm.hits;
      } else {
        ++p.missed_2mm;
      }
    }
    if (!f) p.max_missed_error_mm = std::max(p.max_missed_error_mm, static_cast<double>(r.error_mm));
  }
  return p;
}

PaperExperiment paper_experiment(const DetectionExperiment& experiment, std::size_t body,
                                 std::span<const double> thresholds_mm) {
  PaperExperiment out;
  out.body = body;
  std::vector<float> deltas_positive, deltas_negative;
  for (const DetectionRecord& r : experiment.records) {
    if (r.body != body || !r.paper.evaluated || !std::isfinite(r.first_error_mm)) continue;
    if (r.as_calibrated) deltas_negative.push_back(r.paper.statistic);
    if (r.distorter_dwell < 0) continue;
    ++out.measurements;
    ++out.error_above_1mm.total;
    if (r.first_error_mm > 1.0) {
      ++out.error_above_1mm.hits;
      deltas_positive.push_back(r.paper.statistic);
    }
  }
  for (const double threshold : thresholds_mm) {
    PaperThresholdRow row;
    row.threshold_mm = threshold;
    row.detected.total = deltas_positive.size();
    row.detected.hits = static_cast<std::size_t>(
        std::count_if(deltas_positive.begin(), deltas_positive.end(), [threshold](float d) { return d > threshold; }));
    row.false_alarm.total = deltas_negative.size();
    row.false_alarm.hits = static_cast<std::size_t>(
        std::count_if(deltas_negative.begin(), deltas_negative.end(), [threshold](float d) { return d > threshold; }));
    out.table2.push_back(row);
  }
  return out;
}

std::vector<DistanceBin> figure5(const DetectionExperiment& experiment, std::size_t body, double bin_mm) {
  return bin_by(
      experiment, body, bin_mm, [](const DetectionRecord&) { return true; },
      [](const DetectionRecord& r) { return r.distorter_to_sensor_mm; });
}

std::vector<DistanceBin> figure6(const DetectionExperiment& experiment, std::size_t body, double bin_mm) {
  return bin_by(
      experiment, body, bin_mm, [](const DetectionRecord& r) { return r.first_error_mm > 1.0 && !r.paper.fired; },
      [](const DetectionRecord& r) { return r.distorter_to_emitter_mm; });
}

ScoreSets score_sets(std::span<const DetectionRecord> records, const RecordFilter& filter,
                     const std::function<float(const DetectionRecord&)>& score) {
  ScoreSets sets;
  for (const DetectionRecord& r : records) {
    if (!judged(r) || !filter(r)) continue;
    float s = score(r);
    if (std::isnan(s)) s = -std::numeric_limits<float>::infinity();
    if (r.as_calibrated) sets.negative.push_back(s);
    if (r.error_mm > 1.0) sets.above_1mm.push_back(s);
    if (r.error_mm > 2.0) sets.above_2mm.push_back(s);
  }
  return sets;
}

std::vector<RocPoint> roc_curve(const ScoreSets& scores, std::span<const double> target_false_alarm_rates) {
  std::vector<RocPoint> curve;
  if (scores.negative.empty()) return curve;
  std::vector<float> sorted = scores.negative;
  std::sort(sorted.begin(), sorted.end());
  std::vector<double> scales{1.0};
  for (const double f : target_false_alarm_rates) {
    if (!(f >= 0.0 && f <= 1.0)) continue;
    // The smallest scale with at most a share f of negatives above it: the (1 - f) quantile.
    const double rank = std::ceil((1.0 - f) * static_cast<double>(sorted.size()));
    const auto index = static_cast<std::size_t>(std::clamp(rank, 1.0, static_cast<double>(sorted.size()))) - 1;
    const double scale = sorted[index];
    if (std::isfinite(scale)) scales.push_back(scale);
  }
  std::sort(scales.begin(), scales.end());
  scales.erase(std::unique(scales.begin(), scales.end()), scales.end());
  for (const double scale : scales) {
    curve.push_back(RocPoint{scale, share_above(scores.negative, scale), share_above(scores.above_1mm, scale),
                             share_above(scores.above_2mm, scale)});
  }
  std::sort(curve.begin(), curve.end(),
            [](const RocPoint& a, const RocPoint& b) { return a.false_alarm_rate < b.false_alarm_rate; });
  return curve;
}

float combined_score(const DetectionRecord& record) {
  float best = -std::numeric_limits<float>::infinity();
  for (const DetectorOutcome& o : record.outcome) {
    if (o.evaluated && std::isfinite(o.score)) best = std::max(best, o.score);
  }
  return best;
}

}  // namespace hybridtrack::experiments
