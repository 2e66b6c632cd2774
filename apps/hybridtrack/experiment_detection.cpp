// table2 (detection of errors > 1 mm against the threshold, paper Table 2), fig5 and fig6
// (paper Figs. 5-6) and the ROC curves, in the simulated paper-lab, from one `detect` run:
// its per-cycle decisions give the paper's two-sensor check at every threshold and our
// combined detector at the same false-alarm rate (the fair comparison: a detector that
// fires more often detects more), its report the figures, its roc.csv the curves.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>

#include "experiment.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

constexpr std::array<const char*, 4> kThresholds{"0.5", "1.0", "1.5", "2.0"};
/// The paper's Table 2 (%): detection of errors > 1 mm at each threshold; 0.5 mm was not given.
const std::map<std::string, double> kPaperTable2{{"1.0", 0.67}, {"1.5", 0.39}, {"2.0", 0.28}};
constexpr const char* kBody = "Plate";
/// The tuning run's noise seed is the report run's plus this: thresholds are chosen there.
constexpr std::uint64_t kTuningSeedOffset = 1000;

/// The plate's entry of a detect report's paper_experiment.
Result<nlohmann::json> plate_experiment(const nlohmann::json& report, const std::filesystem::path& path) {
  for (const auto& p : report["paper_experiment"]) {
    if (p["body"] == kBody) return p;
  }
  return fail(ErrorCode::NotFound, fmt::format("{}: no paper experiment of body {}", path.string(), kBody));
}

/// The plate's judged cycles of a detections.csv: the paper's eq. 4 statistic and the
/// combination's score (the largest statistic / threshold of its detectors: > 1 fires).
struct PlateCycles {
  std::vector<double> positive_delta, positive_score;  ///< dwell measurements, sensor-1 error > 1 mm
  std::vector<double> negative_delta, negative_score;  ///< nothing moved since the calibration
};

Result<PlateCycles> plate_cycles(const std::filesystem::path& detections) {
  auto t = io::CsvTable::read(detections);
  if (!t) return std::unexpected(t.error());
  std::vector<std::size_t> k;
  for (const char* name : {"tool", "as_calibrated", "first_error_mm", "distorter_dwell", "paper_delta_mm"}) {
    auto i = t->require_column(name);
    if (!i) return std::unexpected(i.error());
    k.push_back(*i);
  }
  std::vector<std::pair<std::size_t, std::size_t>> detectors;  // statistic, threshold columns
  for (std::size_t col = 0; col + 1 < t->columns().size(); ++col) {
    const std::string& name = t->columns()[col];
    if (name.ends_with("_statistic") && t->columns()[col + 1].ends_with("_threshold"))
      detectors.emplace_back(col, col + 1);
  }
  PlateCycles out;
  for (std::size_t row = 0; row < t->row_count(); ++row) {
    if (t->cell(row, k[0]) != kBody) continue;
    const std::optional<double> error = io::parse_number(t->cell(row, k[2]));
    const std::optional<double> delta = io::parse_number(t->cell(row, k[4]));
    if (!error || !delta) continue;  // not judged by the paper's check this cycle
    double score = -std::numeric_limits<double>::infinity();
    for (const auto& [sc, tc] : detectors) {
      const std::optional<double> stat = io::parse_number(t->cell(row, sc));
      const std::optional<double> thr = io::parse_number(t->cell(row, tc));
      if (stat && thr && *thr > 0.0) score = std::max(score, *stat / *thr);
    }
    if (t->cell(row, k[1]) == "1") {
      out.negative_delta.push_back(*delta);
      out.negative_score.push_back(score);
    }
    const std::optional<double> dwell = io::parse_number(t->cell(row, k[3]));
    if (dwell && *dwell >= 0 && *error > 1.0) {
      out.positive_delta.push_back(*delta);
      out.positive_score.push_back(score);
    }
  }
  if (out.positive_delta.empty() || out.negative_delta.empty()) {
    return fail(ErrorCode::NotFound, fmt::format("{}: the plate has no {} cycles", detections.string(),
                                                 out.positive_delta.empty() ? "distorted dwell" : "undisturbed"));
  }
  return out;
}

std::size_t above(const std::vector<double>& v, double threshold) {
  return static_cast<std::size_t>(std::count_if(v.begin(), v.end(), [threshold](double x) { return x > threshold; }));
}

nlohmann::json rates(std::size_t detected, std::size_t positives, std::size_t alarms, std::size_t negatives) {
  return {{"detection_rate", double(detected) / double(positives)},
          {"false_alarm_rate", double(alarms) / double(negatives)},
          {"detected", detected},
          {"positives", positives},
          {"false_alarms", alarms},
          {"negatives", negatives}};
}

/// The score threshold that lets at most `rate` of the negatives fire.
double threshold_at_rate(std::vector<double> negatives, double rate) {
  std::sort(negatives.begin(), negatives.end(), std::greater<>());
  const auto allowed = static_cast<std::size_t>(std::floor(rate * static_cast<double>(negatives.size())));
  return allowed >= negatives.size() ? -std::numeric_limits<double>::infinity() : negatives[allowed];
}

std::string pct(const nlohmann::json& v) {
  return v.is_number() ? fmt::format("{:.1f} %", 100.0 * v.get<double>()) : "-";
}

Result<void> finish_table2(const ExperimentContext& c) {
  const auto noise = c.work_dir / "detect";
  auto report = read_json_file(noise / "report.json");
  if (!report) return std::unexpected(report.error());
  auto plate = plate_experiment(*report, noise / "report.json");
  if (!plate) return std::unexpected(plate.error());
  auto cycles = plate_cycles(noise / "detections.csv");
  if (!cycles) return std::unexpected(cycles.error());
  auto tuning_cycles = plate_cycles(c.work_dir / "detect-tuning" / "detections.csv");
  if (!tuning_cycles) return std::unexpected(tuning_cycles.error());
  const PlateCycles& y = *cycles;
  const PlateCycles& tune = *tuning_cycles;
  const std::size_t P = y.positive_delta.size(), N = y.negative_delta.size();
  nlohmann::json out;
  for (const char* t : kThresholds) {
    const double mm = std::stod(t);
    out["paper"][t] = rates(above(y.positive_delta, mm), P, above(y.negative_delta, mm), N);
    // The combination's threshold is chosen on the tuning run (another noise seed): the score
    // at which it fires on as many of that run's undisturbed cycles as the paper's check does
    // there; both are then judged on this run, where neither was chosen.
    const double tuning_rate =
        double(above(tune.negative_delta, mm)) / double(tune.negative_delta.size());
    const double s = threshold_at_rate(tune.negative_score, tuning_rate);
    out["combined"][t] = rates(above(y.positive_score, s), P, above(y.negative_score, s), N);
    out["combined"][t]["score_threshold"] = std::isfinite(s) ? nlohmann::json(s) : nlohmann::json(nullptr);
    out["combined"][t]["tuning_false_alarm_rate"] = tuning_rate;
  }
  out["combined_noise_model"] = rates(above(y.positive_score, 1.0), P, above(y.negative_score, 1.0), N);
  out["combined_noise_model"]["false_alarm_rate_design"] = (*report)["thresholds"]["false_alarm_rate"];
  nlohmann::json published;
  for (const auto& [k, v] : kPaperTable2) published[k] = {{"detection_rate", v}};
  out["paper_published"] = published;
  out["errors_above_1mm_share"] = (*plate)["error_above_1mm"]["rate"];
  out["setup"] = {{"scenario", "paper-lab"},
                  {"body", kBody},
                  {"positives", "the plate's 100 dwell measurements (one per rod position) with sensor-1 error > 1 mm"},
                  {"negatives", "the plate's EM cycles with nothing moved since the calibration"},
                  {"paper", "eq. 4 on the first two sensors, fires when Delta_det > threshold"},
                  {"combined",
                   "every detector that applies to the plate, its score threshold chosen on the tuning run "
                   "so that it fires there on no more undisturbed cycles than the paper's check at that "
                   "threshold; both judged on this run"},
                  {"seed", c.seed},
                  {"tuning_seed", c.seed + kTuningSeedOffset}};
  if (auto w = write_json_file(c.out_dir / "table2.json", out); !w) return w;

  std::string md = "## table2: detection of errors > 1 mm (paper Table 2)\n\n";
  md += fmt::format(
      "Simulated paper-lab, the steel rod at 100 poses around the plate; {} of the measurements have a "
      "sensor-1 error > 1 mm (paper: 77 %). Detection rate among those, false alarms among the cycles "
      "with nothing moved (noise seed {}). The combination's thresholds were chosen on another run (noise "
      "seed {}): there it fires on as many undisturbed cycles as the paper's check; here neither was "
      "tuned.\n\n",
      pct(out["errors_above_1mm_share"]), c.seed, c.seed + kTuningSeedOffset);
  md +=
      "| threshold (mm) | paper, published | paper's check (eq. 4): detected | false alarms | combined at the paper's "
      "false alarms of the tuning run: detected | false alarms |\n|---|---|---|---|---|---|\n";
  for (const char* t : kThresholds) {
    md += fmt::format("| {} | {} | {} | {} | {} | {} |\n", t,
                      kPaperTable2.contains(t) ? fmt::format("{:.0f} %", 100.0 * kPaperTable2.at(t)) : "-",
                      pct(out["paper"][t]["detection_rate"]), pct(out["paper"][t]["false_alarm_rate"]),
                      pct(out["combined"][t]["detection_rate"]), pct(out["combined"][t]["false_alarm_rate"]));
  }
  md += fmt::format("| combined as it runs (noise-model thresholds, {} design) | | | | {} | {} |\n",
                    pct(out["combined_noise_model"]["false_alarm_rate_design"]),
                    pct(out["combined_noise_model"]["detection_rate"]),
                    pct(out["combined_noise_model"]["false_alarm_rate"]));
  md += "\nData: [table2.json](table2.json). ROC curves (every cycle, errors > 1 mm): ![ROC](roc.png)\n";
  c.add_section("table2", md);

  // ROC: the plate's detectors from the noise-model run, a gnuplot block per detector.
  auto roc = io::CsvTable::read(noise / "roc.csv");
  if (!roc) return std::unexpected(roc.error());
  std::map<std::string, std::string> blocks;
  std::vector<std::string> order;
  for (std::size_t r = 0; r < roc->row_count(); ++r) {
    if (roc->cell(r, 0) != kBody) continue;
    const std::string& d = roc->cell(r, 1);
    if (!blocks.contains(d)) order.push_back(d);
    blocks[d] += fmt::format("{} {}\n", roc->cell(r, 3), roc->cell(r, 4));
  }
  std::string data;
  for (const std::string& d : order) data += blocks[d] + "\n\n";
  if (auto w = io::write_text_file_atomic(c.out_dir / "roc.dat", data); !w) return w;
  std::string plots;
  for (std::size_t i = 0; i < order.size(); ++i) {
    plots += fmt::format("{}'{}' index {} using 1:2 with linespoints title '{}'", i ? ", " : "",
                         (c.out_dir / "roc.dat").string(), i, order[i]);
  }
  return gnuplot(c.out_dir, "roc",
                 "set title 'paper-lab, two-sensor plate, steel rod: ROC'\n"
                 "set xlabel 'false-alarm rate, nothing moved since calibration'\n"
                 "set ylabel 'share of errors > 1 mm detected'\nset logscale x\nset xrange [1e-4:1]\n"
                 "set yrange [0:1.02]\nset key bottom right\nset grid\nplot " +
                     plots + "\n");
}

/// fig5.json / fig6.json and their plots from the noise-model run's paper experiment.
Result<void> finish_figure(const ExperimentContext& c, int figure) {
  const auto path = c.work_dir / "detect" / "report.json";
  auto report = read_json_file(path);
  if (!report) return std::unexpected(report.error());
  auto plate = plate_experiment(*report, path);
  if (!plate) return std::unexpected(plate.error());
  const std::string name = fmt::format("fig{}", figure);
  const nlohmann::json& bins = (*plate)[figure == 5 ? "figure5" : "figure6"];
  nlohmann::json out = {
      {"bins", bins},
      {"bin_mm", 50.0},
      {"body", kBody},
      {"distance", figure == 5 ? "rod to sensor 1 (mm)" : "rod to emitter (mm)"},
      {"measurements", figure == 5
                           ? "the plate's 100 dwell measurements"
                           : "the dwell measurements with sensor-1 error > 1 mm the paper's check missed at 1.0 mm"}};
  if (auto w = write_json_file(c.out_dir / (name + ".json"), out); !w) return w;
  std::string data = "from_mm,to_mm,n,share,error_mean_mm,error_sd_mm,delta_mean_mm,delta_sd_mm\n";
  std::string table = figure == 5
                          ? "| rod to sensor (mm) | n | sensor-1 error (mm) | Delta_det (mm) |\n|---|---|---|---|\n"
                          : "| rod to emitter (mm) | undetected | share | mean error (mm) |\n|---|---|---|---|\n";
  for (const auto& b : bins) {
    const auto v = [&](const char* k) { return b[k].get<double>(); };
    data += fmt::format("{},{},{},{},{},{},{},{}\n", v("from_mm"), v("to_mm"), b["n"].get<std::size_t>(), v("share"),
                        v("error_mean_mm"), v("error_sd_mm"), v("delta_mean_mm"), v("delta_sd_mm"));
    table +=
        figure == 5
            ? fmt::format("| {:.0f}-{:.0f} | {} | {} | {} |\n", v("from_mm"), v("to_mm"), b["n"].get<std::size_t>(),
                          mean_sd(v("error_mean_mm"), v("error_sd_mm")), mean_sd(v("delta_mean_mm"), v("delta_sd_mm")))
            : fmt::format("| {:.0f}-{:.0f} | {} | {:.0f} % | {} |\n", v("from_mm"), v("to_mm"),
                          b["n"].get<std::size_t>(), 100.0 * v("share"), mean_sd(v("error_mean_mm"), v("error_sd_mm")));
  }
  const auto csv = c.out_dir / (name + ".csv");
  if (auto w = io::write_text_file_atomic(csv, data); !w) return w;
  const std::string script =
      figure == 5 ? fmt::format(
                        "set datafile separator ','\nset title 'Fig. 5: sensor-1 error and Delta_det (eq. 4) against "
                        "rod-to-sensor distance'\nset xlabel 'rod-to-sensor distance (mm)'\nset ylabel 'mm'\n"
                        "set logscale y\nset grid\nset key top right\n"
                        "plot '{0}' skip 1 using (($1+$2)/2):5:6 with yerrorlines title 'true error of sensor 1', "
                        "'' skip 1 using (($1+$2)/2):7:8 with yerrorlines title 'Delta_det'\n",
                        csv.string())
                  : fmt::format(
                        "set datafile separator ','\nset title 'Fig. 6: errors > 1 mm missed at 1.0 mm against "
                        "rod-to-emitter distance'\nset xlabel 'rod-to-emitter distance (mm)'\nset ylabel 'mean true "
                        "error (mm)'\nset y2label 'share of the undetected cases'\nset y2tics\nset ytics nomirror\n"
                        "set yrange [0:*]\nset y2range [0:1]\nset boxwidth 30\nset style fill solid 0.3\nset grid\n"
                        "plot '{0}' skip 1 using (($1+$2)/2):4 axes x1y2 with boxes title 'share', "
                        "'' skip 1 using (($1+$2)/2):5:6 with yerrorlines lw 2 title 'mean error'\n",
                        csv.string());
  if (auto p = gnuplot(c.out_dir, name, script); !p) return p;
  std::string md = figure == 5 ? "## fig5: error and Delta_det against rod-to-sensor distance (paper Fig. 5)\n\n"
                               : "## fig6: undetected distortions against rod-to-emitter distance (paper Fig. 6)\n\n";
  md += figure == 5
            ? "The paper: both fall with the distance; Delta_det falls faster, so far rods go unseen.\n\n"
            : "The paper: undetected errors are worst with the steel near the emitter (25 undetected cases).\n\n";
  md += table + fmt::format("\n![{0}]({0}.png) Data: [{0}.json]({0}.json).\n", name);
  c.add_section(name, md);
  return {};
}

}  // namespace

void add_detection_jobs(const ExperimentContext& c, bool table2, bool fig5, bool fig6,
                        std::vector<ExperimentJob>& jobs) {
  if (!table2 && !fig5 && !fig6) return;
  const std::string w = c.work_dir.string();
  jobs.push_back(
      ExperimentJob{"detect paper-lab",
                    {},
                    {c.step("detect paper-lab", {"detect", "--scenario", "paper-lab", "--seed", std::to_string(c.seed),
                                                 "--quiet", "--out", w + "/detect"})},
                    {}});
  if (fig5) jobs.push_back(ExperimentJob{"fig5", {"detect paper-lab"}, {}, [c] { return finish_figure(c, 5); }});
  if (fig6) jobs.push_back(ExperimentJob{"fig6", {"detect paper-lab"}, {}, [c] { return finish_figure(c, 6); }});
  if (table2) {
    jobs.push_back(ExperimentJob{"detect paper-lab (tuning)",
                                 {},
                                 {c.step("detect paper-lab (tuning)",
                                         {"detect", "--scenario", "paper-lab", "--seed",
                                          std::to_string(c.seed + kTuningSeedOffset), "--quiet", "--out",
                                          w + "/detect-tuning"})},
                                 {}});
    jobs.push_back(ExperimentJob{
        "table2", {"detect paper-lab", "detect paper-lab (tuning)"}, {}, [c] { return finish_table2(c); }});
  }
}

}  // namespace hybridtrack::app
