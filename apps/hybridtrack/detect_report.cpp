#include "detect_report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <vector>

#include "hybridtrack/experiments/detection_metrics.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

using experiments::DetectionExperiment;
using experiments::DetectionRecord;
using experiments::kDetectorCount;
using experiments::kDetectorNames;

/// The targets for the combination.
constexpr double kTargetFalseAlarm = 0.02;
constexpr double kTargetDetection1mmOptical = 0.90;
constexpr double kTargetDetection2mmNoOptical = 0.90;

/// The false-alarm rates the ROC curves are sampled at.
constexpr std::array<double, 12> kRocRates = {0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.8};

nlohmann::json detection_json(const experiments::Rate& r) {
  return {{"hits", r.hits}, {"total", r.total}, {"rate", finite_or_null(r.value())}};
}

nlohmann::json detection_json(const experiments::DetectorPerformance& p) {
  return {{"detector", p.name},
          {"evaluated", detection_json(p.evaluated)},
          {"false_alarm", detection_json(p.false_alarm)},
          {"detected_above_1mm", detection_json(p.detected_1mm)},
          {"detected_above_2mm", detection_json(p.detected_2mm)},
          {"alarm_at_or_below_1mm", detection_json(p.alarm_below_1mm)},
          {"missed_above_2mm", p.missed_2mm},
          {"max_missed_error_mm", p.max_missed_error_mm}};
}

nlohmann::json detection_json(const std::vector<experiments::DistanceBin>& bins) {
  nlohmann::json a = nlohmann::json::array();
  for (const experiments::DistanceBin& b : bins) {
    a.push_back({{"from_mm", b.from_mm},
                 {"to_mm", b.to_mm},
                 {"n", b.n},
                 {"share", b.share},
                 {"error_mean_mm", finite_or_null(b.error_mean_mm)},
                 {"error_sd_mm", finite_or_null(b.error_sd_mm)},
                 {"delta_mean_mm", finite_or_null(b.delta_mean_mm)},
                 {"delta_sd_mm", finite_or_null(b.delta_sd_mm)}});
  }
  return a;
}

/// The performance of every detector on `body`, the combination and the paper's check, over
/// the records `filter` keeps.
nlohmann::json performance_group(const DetectionExperiment& e, std::size_t body, const std::string& group,
                                 const experiments::RecordFilter& filter) {
  const experiments::RecordFilter of_body = [body, &filter](const DetectionRecord& r) {
    return r.body == body && filter(r);
  };
  nlohmann::json rows = nlohmann::json::array();
  const experiments::ExperimentBody& b = e.bodies[body];
  if (b.body.sensors.size() >= 2) {
    rows.push_back(detection_json(experiments::performance(
        "paper (eq. 4, 1.0 mm)", e.records, of_body, [](const DetectionRecord& r) { return r.paper.fired; },
        [](const DetectionRecord& r) { return r.paper.evaluated; })));
  }
  for (std::size_t k = 0; k < kDetectorCount; ++k) {
    if (!(b.active & (1u << k))) continue;
    rows.push_back(detection_json(experiments::performance(
        std::string(kDetectorNames[k]), e.records, of_body,
        [k](const DetectionRecord& r) { return r.outcome[k].fired; },
        [k](const DetectionRecord& r) { return r.outcome[k].evaluated; })));
  }
  rows.push_back(detection_json(
      experiments::performance("combined", e.records, of_body, [](const DetectionRecord& r) { return r.distorted; })));
  return {{"body", b.body.name}, {"group", group}, {"detectors", rows}};
}

void append_roc(std::string& csv, const DetectionExperiment& e, std::size_t body, const std::string& name,
                const std::function<float(const DetectionRecord&)>& score) {
  const auto sets = experiments::score_sets(
      e.records, [body](const DetectionRecord& r) { return r.body == body && !r.emitter_moved; }, score);
  for (const experiments::RocPoint& p : experiments::roc_curve(sets, kRocRates)) {
    fmt::format_to(std::back_inserter(csv), "{},{},{:.6g},{:.6f},{},{}\n", e.bodies[body].body.name, name, p.scale,
                   p.false_alarm_rate, std::isfinite(p.detection_1mm) ? fmt::format("{:.6f}", p.detection_1mm) : "",
                   std::isfinite(p.detection_2mm) ? fmt::format("{:.6f}", p.detection_2mm) : "");
  }
}

/// Rows of figures.csv: the Fig. 5 or Fig. 6 bins of one body.
void append_figure(std::string& csv, const std::string& body, const char* figure,
                   const std::vector<experiments::DistanceBin>& bins) {
  for (const experiments::DistanceBin& b : bins) {
    fmt::format_to(std::back_inserter(csv), "{},{},{:.0f},{:.0f},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f}\n", body, figure,
                   b.from_mm, b.to_mm, b.n, b.share, b.error_mean_mm, b.error_sd_mm, b.delta_mean_mm, b.delta_sd_mm);
  }
}

std::string cell(float v, int decimals = 4) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, decimals) : (std::isinf(v) ? "inf" : "");
}

std::string detections_csv(const DetectionExperiment& e) {
  std::string csv =
      "t,tool,valid_sensors,optical,as_calibrated,emitter_moved,error_mm,first_error_mm,total_error_mm,distorter_to_"
      "sensor_mm,"
      "distorter_to_emitter_mm,distorter_dwell,distorted,reasons,paper_delta_mm,paper_fired";
  for (const std::string_view name : kDetectorNames) {
    fmt::format_to(std::back_inserter(csv), ",{0}_statistic,{0}_threshold,{0}_fired", name);
  }
  csv += '\n';
  for (const DetectionRecord& r : e.records) {
    std::string reasons;
    for (std::size_t k = 0; k < kDetectorCount; ++k) {
      if (!(r.reasons & (1u << k))) continue;
      if (!reasons.empty()) reasons += '+';
      reasons += kDetectorNames[k];
    }
    fmt::format_to(std::back_inserter(csv), "{:.6f},{},{},{:d},{:d},{:d},{},{},{},{},{},{},{:d},{},{},{}", r.t_s,
                   e.bodies[r.body].body.name, r.valid_sensors, r.optical ? 1 : 0, r.as_calibrated ? 1 : 0,
                   r.emitter_moved ? 1 : 0, cell(r.error_mm), cell(r.first_error_mm), cell(r.total_error_mm),
                   cell(r.distorter_to_sensor_mm, 1), cell(r.distorter_to_emitter_mm, 1), r.distorter_dwell,
                   r.distorted ? 1 : 0, reasons, r.paper.evaluated ? cell(r.paper.statistic) : "",
                   r.paper.evaluated ? (r.paper.fired ? "1" : "0") : "");
    for (const experiments::DetectorOutcome& o : r.outcome) {
      if (o.evaluated) {
        fmt::format_to(std::back_inserter(csv), ",{},{},{:d}", cell(o.statistic, 5), cell(o.threshold, 5),
                       o.fired ? 1 : 0);
      } else {
        csv += ",,,";
      }
    }
    csv += '\n';
  }
  return csv;
}

/// The targets over all bodies, on the cycles with the emitter where it was
/// calibrated (a moved emitter is a lost registration, reported apart).
nlohmann::json targets(const DetectionExperiment& e) {
  const auto all = [](const DetectionRecord& r) { return !r.emitter_moved; };
  const auto combined = [](const DetectionRecord& r) { return r.distorted; };
  const auto fa = experiments::performance("combined", e.records, all, combined);
  const auto with_optical = experiments::performance(
      "combined", e.records, [](const DetectionRecord& r) { return !r.emitter_moved && r.optical; }, combined);
  const auto without_optical = experiments::performance(
      "combined", e.records,
      [&e](const DetectionRecord& r) {
        return !r.emitter_moved && !r.optical && e.bodies[r.body].body.sensors.size() >= 3;
      },
      combined);
  const auto target = [](const std::string& what, const experiments::Rate& rate, double limit, bool at_most) {
    const double v = rate.value();
    return nlohmann::json{
        {"target", what},
        {"measured", detection_json(rate)},
        {"limit", limit},
        {"met", std::isfinite(v) ? nlohmann::json(at_most ? v <= limit : v >= limit) : nlohmann::json(nullptr)}};
  };
  nlohmann::json t = nlohmann::json::array();
  t.push_back(
      target("combined false alarms with no distorter moved, at most", fa.false_alarm, kTargetFalseAlarm, true));
  t.push_back(target("errors > 1 mm detected while the optical cross-check is available, at least",
                     with_optical.detected_1mm, kTargetDetection1mmOptical, false));
  t.push_back({{"target", "undetected errors > 2 mm while the optical cross-check is available"},
               {"measured", with_optical.missed_2mm},
               {"limit", 0},
               {"max_missed_error_mm", with_optical.max_missed_error_mm},
               {"met", with_optical.detected_2mm.total == 0 ? nlohmann::json(nullptr)
                                                            : nlohmann::json(with_optical.missed_2mm == 0)}});
  t.push_back(target("errors > 2 mm detected without optical on bodies of >= 3 sensors, at least",
                     without_optical.detected_2mm, kTargetDetection2mmNoOptical, false));
  return t;
}

}  // namespace

Result<nlohmann::json> write_detect_report(const std::filesystem::path& out_dir, const DetectionExperiment& e,
                                           const DetectReportContext& context) {
  nlohmann::json report = context.setup;
  nlohmann::json bodies = nlohmann::json::array();
  nlohmann::json perf = nlohmann::json::array();
  nlohmann::json paper = nlohmann::json::array();
  std::string roc = "body,detector,scale,false_alarm_rate,detection_above_1mm,detection_above_2mm\n";
  std::string figures = "body,figure,from_mm,to_mm,n,share,error_mean_mm,error_sd_mm,delta_mean_mm,delta_sd_mm\n";
  const std::array<double, 4> thresholds{0.5, 1.0, 1.5, 2.0};
  for (std::size_t b = 0; b < e.bodies.size(); ++b) {
    const experiments::ExperimentBody& body = e.bodies[b];
    nlohmann::json active = nlohmann::json::array();
    nlohmann::json shares = nlohmann::json::object();
    for (std::size_t k = 0; k < kDetectorCount; ++k) {
      if (!(body.active & (1u << k))) continue;
      active.push_back(kDetectorNames[k]);
      shares[std::string(kDetectorNames[k])] = body.false_alarm_share[k];
    }
    std::size_t records = 0;
    for (const DetectionRecord& r : e.records) records += r.body == b ? 1 : 0;
    bodies.push_back({{"name", body.body.name},
                      {"sensors", body.body.sensors},
                      {"optical", body.tool.has_optical()},
                      {"detectors", active},
                      {"false_alarm_share", shares},
                      {"records", records}});

    // Distortion (the emitter where it was calibrated) apart from a moved emitter (a tilted
    // table: the registration is lost, which no EM-only check can see).
    perf.push_back(performance_group(e, b, "all", [](const DetectionRecord& r) { return !r.emitter_moved; }));
    if (body.tool.has_optical()) {
      perf.push_back(performance_group(e, b, "optical available",
                                       [](const DetectionRecord& r) { return !r.emitter_moved && r.optical; }));
      perf.push_back(performance_group(e, b, "no optical",
                                       [](const DetectionRecord& r) { return !r.emitter_moved && !r.optical; }));
    }
    const bool any_moved = std::any_of(e.records.begin(), e.records.end(),
                                       [b](const DetectionRecord& r) { return r.body == b && r.emitter_moved; });
    if (any_moved) {
      perf.push_back(
          performance_group(e, b, "emitter moved", [](const DetectionRecord& r) { return r.emitter_moved; }));
    }

    if (body.body.sensors.size() >= 2) {
      const experiments::PaperExperiment p = experiments::paper_experiment(e, b, thresholds);
      if (p.measurements > 0) {
        nlohmann::json table = nlohmann::json::array();
        for (const experiments::PaperThresholdRow& row : p.table2) {
          table.push_back({{"threshold_mm", row.threshold_mm},
                           {"detected", detection_json(row.detected)},
                           {"false_alarm", detection_json(row.false_alarm)}});
        }
        const auto fig5 = experiments::figure5(e, b);
        const auto fig6 = experiments::figure6(e, b);
        append_figure(figures, body.body.name, "5", fig5);
        append_figure(figures, body.body.name, "6", fig6);
        paper.push_back({{"body", body.body.name},
                         {"sensor", body.body.sensors[0]},
                         {"measurements", p.measurements},
                         {"error_above_1mm", detection_json(p.error_above_1mm)},
                         {"table2", table},
                         {"figure5", detection_json(fig5)},
                         {"figure6", detection_json(fig6)}});
      }
      append_roc(roc, e, b, "paper (eq. 4)", [](const DetectionRecord& r) {
        return r.paper.evaluated ? r.paper.statistic / r.paper.threshold : -std::numeric_limits<float>::infinity();
      });
    }
    for (std::size_t k = 0; k < kDetectorCount; ++k) {
      if (!(body.active & (1u << k))) continue;
      append_roc(roc, e, b, std::string(kDetectorNames[k]), [k](const DetectionRecord& r) {
        return r.outcome[k].evaluated ? r.outcome[k].score : -std::numeric_limits<float>::infinity();
      });
    }
    append_roc(roc, e, b, "combined", experiments::combined_score);
  }
  report["bodies"] = bodies;
  report["performance"] = perf;
  report["paper_experiment"] = paper;
  report["targets"] = targets(e);

  if (auto w = io::write_text_file_atomic(out_dir / "detections.csv", detections_csv(e)); !w) {
    return std::unexpected(w.error());
  }
  if (auto w = io::write_text_file_atomic(out_dir / "roc.csv", roc); !w) return std::unexpected(w.error());
  if (auto w = io::write_text_file_atomic(out_dir / "figures.csv", figures); !w) return std::unexpected(w.error());
  if (auto w = write_json_file(out_dir / "report.json", report); !w) return std::unexpected(w.error());
  if (auto w = io::write_text_file_atomic(out_dir / "report.md", detect_report_markdown(report)); !w) {
    return std::unexpected(w.error());
  }
  return report;
}

namespace {

std::string percent(const nlohmann::json& rate) {
  if (!rate.contains("rate") || rate["rate"].is_null()) return "n/a";
  return fmt::format("{:.1f} % ({}/{})", 100.0 * rate["rate"].get<double>(), rate["hits"].get<std::size_t>(),
                     rate["total"].get<std::size_t>());
}

std::string mean_sd(const nlohmann::json& bin, const char* mean, const char* sd) {
  if (bin[mean].is_null()) return "n/a";
  return fmt::format("{:.2f} +- {:.2f}", bin[mean].get<double>(), bin[sd].is_null() ? 0.0 : bin[sd].get<double>());
}

}  // namespace

std::string detect_report_markdown(const nlohmann::json& report) {
  std::string md = "# Distortion detection\n\n";
  const auto out = std::back_inserter(md);
  if (report.contains("scenario")) {
    fmt::format_to(out, "Scenario `{}`, calibration noise seed {}, evaluation noise seed {}.\n\n",
                   report["scenario"].get<std::string>(), report.value("seed_calibration", 0),
                   report.value("seed_evaluation", 0));
  }
  md +=
      "Error: the largest systematic error of a body's corrected readings (noise-free reading, corrected, "
      "against the truth in the optical frame). False alarms: cycles with no distorter moved since calibration.\n\n";
  for (const auto& p : report["paper_experiment"]) {
    fmt::format_to(out, "## The paper's experiment: {} ({} measurements, one per distorter position)\n\n",
                   p["body"].get<std::string>(), p["measurements"].get<std::size_t>());
    fmt::format_to(out, "Error of sensor `{}` above 1 mm: {} (paper: 77 %).\n\n", p["sensor"].get<std::string>(),
                   percent(p["error_above_1mm"]));
    md += "| threshold (mm) | errors > 1 mm detected | paper | false alarms |\n|---|---|---|---|\n";
    const std::map<double, std::string> paper_rates{{1.0, "67 %"}, {1.5, "39 %"}, {2.0, "28 %"}};
    for (const auto& row : p["table2"]) {
      const double thr = row["threshold_mm"].get<double>();
      fmt::format_to(out, "| {:.1f} | {} | {} | {} |\n", thr, percent(row["detected"]),
                     paper_rates.contains(thr) ? paper_rates.at(thr) : "-", percent(row["false_alarm"]));
    }
    md +=
        "\nFig. 5: error and Delta_det against distorter-to-sensor distance\n\n"
        "| distance (mm) | n | error (mm) | Delta_det (mm) |\n|---|---|---|---|\n";
    for (const auto& bin : p["figure5"]) {
      fmt::format_to(out, "| {:.0f}-{:.0f} | {} | {} | {} |\n", bin["from_mm"].get<double>(),
                     bin["to_mm"].get<double>(), bin["n"].get<std::size_t>(),
                     mean_sd(bin, "error_mean_mm", "error_sd_mm"), mean_sd(bin, "delta_mean_mm", "delta_sd_mm"));
    }
    md +=
        "\nFig. 6: errors > 1 mm missed at 1.0 mm, against distorter-to-emitter distance\n\n"
        "| distance (mm) | n | share | error (mm) |\n|---|---|---|---|\n";
    for (const auto& bin : p["figure6"]) {
      fmt::format_to(out, "| {:.0f}-{:.0f} | {} | {:.0f} % | {} |\n", bin["from_mm"].get<double>(),
                     bin["to_mm"].get<double>(), bin["n"].get<std::size_t>(), 100.0 * bin["share"].get<double>(),
                     mean_sd(bin, "error_mean_mm", "error_sd_mm"));
    }
    md += "\n";
  }
  md += "## Detectors, every EM cycle\n\n";
  for (const auto& g : report["performance"]) {
    fmt::format_to(out, "### {} ({})\n\n", g["body"].get<std::string>(), g["group"].get<std::string>());
    if (g["detectors"].empty() || g["detectors"][0]["evaluated"]["total"].get<std::size_t>() == 0) {
      md += "No cycle with a judged reading (every reading invalid or outside the calibrated volume).\n\n";
      continue;
    }
    md +=
        "| detector | judged | false alarms | errors > 1 mm detected | errors > 2 mm detected | alarms at <= 1 mm | "
        "missed > 2 mm | largest missed (mm) |\n|---|---|---|---|---|---|---|---|\n";
    for (const auto& d : g["detectors"]) {
      fmt::format_to(out, "| {} | {} | {} | {} | {} | {} | {} | {:.2f} |\n", d["detector"].get<std::string>(),
                     percent(d["evaluated"]), percent(d["false_alarm"]), percent(d["detected_above_1mm"]),
                     percent(d["detected_above_2mm"]), percent(d["alarm_at_or_below_1mm"]),
                     d["missed_above_2mm"].get<std::size_t>(), d["max_missed_error_mm"].get<double>());
    }
    md += "\n";
  }
  md +=
      "## Targets (combined detector, emitter where calibrated)\n\n| target | measured | limit | met "
      "|\n|---|---|---|---|\n";
  for (const auto& t : report["targets"]) {
    const std::string measured = t["measured"].is_object()
                                     ? percent(t["measured"])
                                     : fmt::format("{} (largest missed {:.2f} mm)", t["measured"].get<std::size_t>(),
                                                   t["max_missed_error_mm"].get<double>());
    const std::string met = t["met"].is_null() ? "n/a (no such cycles)" : (t["met"].get<bool>() ? "yes" : "**no**");
    fmt::format_to(out, "| {} | {} | {} | {} |\n", t["target"].get<std::string>(), measured, t["limit"].dump(), met);
  }
  return md;
}

}  // namespace hybridtrack::app
