// table1 (EM error against the OTS, paper Table 1), table3 (the plate's sensor distance,
// paper Table 3) and the static field before and after correction, in the simulated
// paper-lab: one run calibrates (the 5 x 5 x 5 grid, dwell-averaged) and gives the held-out
// test points (the plate's two sensors at 100 random poses, off the grid); a second run with
// the next seed re-measures the grid with single readings (on-grid test points).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <span>

#include "experiment.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

constexpr std::array<const char*, 4> kMethods{"nearest", "trilinear", "poly", "rbf"};
constexpr std::array<const char*, 2> kTestSets{"on_grid", "held_out"};

/// The paper's Table 1 (mm) and Table 3 (mm).
const nlohmann::json kPaperTable1 = {{"uncorrected",
                                      {{"dx_mean_mm", 1.1},
                                       {"dx_sd_mm", 1.0},
                                       {"dy_mean_mm", 2.0},
                                       {"dy_sd_mm", 1.0},
                                       {"dz_mean_mm", 2.8},
                                       {"dz_sd_mm", 0.8},
                                       {"euclidean_mean_mm", 3.9},
                                       {"euclidean_sd_mm", 0.9}}},
                                     {"corrected",
                                      {{"dx_mean_mm", 0.7},
                                       {"dx_sd_mm", 0.9},
                                       {"dy_mean_mm", 1.1},
                                       {"dy_sd_mm", 0.8},
                                       {"dz_mean_mm", 1.4},
                                       {"dz_sd_mm", 0.9},
                                       {"euclidean_mean_mm", 2.2},
                                       {"euclidean_sd_mm", 1.0}}}};
const nlohmann::json kPaperTable3 = {
    {"uncorrected", {{"mean_mm", 102.7}, {"sd_mm", 1.0}, {"min_mm", 100.9}, {"max_mm", 105.2}}},
    {"corrected", {{"mean_mm", 103.1}, {"sd_mm", 0.6}, {"min_mm", 102.0}, {"max_mm", 104.0}}}};

/// The keys table1.json keeps of an `evaluate` set (plus their sd's and the count).
nlohmann::json table1_cell(const nlohmann::json& set) {
  nlohmann::json out;
  for (const char* k :
       {"euclidean_mean_mm", "euclidean_sd_mm", "euclidean_p95_mm", "euclidean_max_mm", "dx_mean_mm", "dx_sd_mm",
        "dy_mean_mm", "dy_sd_mm", "dz_mean_mm", "dz_sd_mm", "orientation_mean_deg", "orientation_sd_deg", "count"}) {
    out[k] = set.contains(k) ? set[k] : nlohmann::json(nullptr);
  }
  return out;
}

double num(const nlohmann::json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : std::nan("");
}

/// table1.json from the evaluations; the best model is the one with the lowest held-out mean.
/// table1.json and its section; the best model's name.
Result<std::string> finish_table1(const ExperimentContext& c) {
  nlohmann::json t;
  for (const char* m : kMethods) {
    for (const char* set : kTestSets) {
      auto e = read_json_file(c.work_dir / fmt::format("eval-{}-{}.json", m, set));
      if (!e) return std::unexpected(e.error());
      t[m][set] = table1_cell((*e)["corrected"]);
      if (std::string(m) == "nearest") t["uncorrected"][set] = table1_cell((*e)["uncorrected"]);
    }
  }
  std::string best = "trilinear";
  for (const char* m : {"trilinear", "poly", "rbf"}) {
    if (num(t[m]["held_out"], "euclidean_mean_mm") < num(t[best]["held_out"], "euclidean_mean_mm")) best = m;
  }
  nlohmann::json out = t;
  out["paper"] = kPaperTable1;
  out["best_method"] = best;
  out["setup"] = {
      {"scenario", "paper-lab"},
      {"calibration", "the 5 x 5 x 5 grid (N = 125, stylus sensor, dwell-averaged), seed " + std::to_string(c.seed)},
      {"on_grid", "the grid re-measured with single readings, seed " + std::to_string(c.seed + 1)},
      {"held_out", "the plate's two sensors at 100 random poses (off the grid), dwell-averaged"}};
  if (auto w = write_json_file(c.out_dir / "table1.json", out); !w) return std::unexpected(w.error());

  const auto row = [&](const std::string& label, const nlohmann::json& cell) {
    return fmt::format("| {} | {} | {} | {} | {} | {} |\n", label,
                       mean_sd(num(cell, "dx_mean_mm"), num(cell, "dx_sd_mm")),
                       mean_sd(num(cell, "dy_mean_mm"), num(cell, "dy_sd_mm")),
                       mean_sd(num(cell, "dz_mean_mm"), num(cell, "dz_sd_mm")),
                       mean_sd(num(cell, "euclidean_mean_mm"), num(cell, "euclidean_sd_mm")),
                       mean_sd(num(cell, "orientation_mean_deg"), num(cell, "orientation_sd_deg")));
  };
  std::string md = "## table1: EM error against the OTS (paper Table 1)\n\n";
  md +=
      "Simulated paper-lab, calibrated on the 5 x 5 x 5 grid. Errors in the optical frame, mean ± sd: |dx|, |dy|, "
      "|dz|, euclidean (mm) and orientation (deg).\n\n";
  for (const char* set : kTestSets) {
    md += fmt::format("**{}** ({})\n\n", set,
                      std::string(set) == "on_grid" ? "the 125 grid nodes re-measured, single readings"
                                                    : "200 off-grid points the fit never saw");
    md += "| readings | abs dx | abs dy | abs dz | euclidean | orientation (deg) |\n|---|---|---|---|---|---|\n";
    if (std::string(set) == "on_grid") {
      md += row("paper, uncorrected (published)", kPaperTable1["uncorrected"]);
      md += row("paper, corrected (published)", kPaperTable1["corrected"]);
    }
    md += row("uncorrected (eq. 1 only)", t["uncorrected"][set]);
    for (const char* m : kMethods) {
      md += row(
          fmt::format("{}{}", m, std::string(m) == "nearest" ? " (the paper's LUT)" : (m == best ? " (our best)" : "")),
          t[m][set]);
    }
    md += "\n";
  }
  md += "Data: [table1.json](table1.json). Field before and after correction: ![field](field.png)\n";
  c.add_section("table1", md);
  return best;
}

/// One row of a simulator pairs.csv: measured and true EM positions (EM frame), the optical
/// reference (optical frame), mm.
struct PairRow {
  std::string sensor, dwell;
  Eigen::Vector3d em, true_em, opt;
};

/// The rows of `sensors` in a pairs.csv; errors name the file, line and column.
Result<std::vector<PairRow>> read_pair_rows(const std::filesystem::path& path, std::span<const std::string> sensors) {
  auto table = io::CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  std::vector<std::size_t> k;
  for (const char* name :
       {"sensor", "dwell", "em_x", "em_y", "em_z", "true_em_x", "true_em_y", "true_em_z", "opt_x", "opt_y", "opt_z"}) {
    auto i = table->require_column(name);
    if (!i) return std::unexpected(i.error());
    k.push_back(*i);
  }
  std::vector<PairRow> rows;
  for (std::size_t r = 0; r < table->row_count(); ++r) {
    const std::string& sensor = table->cell(r, k[0]);
    if (std::find(sensors.begin(), sensors.end(), sensor) == sensors.end()) continue;
    PairRow row{sensor, table->cell(r, k[1]), {}, {}, {}};
    for (int a = 0; a < 3; ++a) {
      for (auto [v, col] : {std::pair{&row.em, k[2 + a]}, {&row.true_em, k[5 + a]}, {&row.opt, k[8 + a]}}) {
        auto x = table->number(r, col);
        if (!x) return std::unexpected(x.error());
        (*v)[a] = *x;
      }
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

struct Distances {
  std::vector<double> uncorrected, truth;
  std::map<std::string, std::vector<double>> corrected;  ///< by method
  std::size_t outside = 0;                               ///< pose pairs a correction left out (out of volume)
};

nlohmann::json distance_summary(const std::vector<double>& d) {
  const Summary s = summarize(d);
  const double min = d.empty() ? std::nan("") : *std::min_element(d.begin(), d.end());
  return {{"mean_mm", finite_or_null(s.mean)},
          {"sd_mm", finite_or_null(s.sd)},
          {"min_mm", finite_or_null(min)},
          {"max_mm", finite_or_null(s.max)},
          {"count", s.count}};
}

/// The plate's two sensors per dwell: the EM distance uncorrected, and corrected by each model.
Result<Distances> plate_distances(const ExperimentContext& c) {
  const std::string plate[] = {"plate.s1", "plate.s2"};
  auto rows = read_pair_rows(c.work_dir / "paper-lab" / "pairs.csv", plate);
  if (!rows) return std::unexpected(rows.error());
  std::map<std::string, std::pair<Eigen::Vector3d, Eigen::Vector3d>> s1, s2;  // by dwell: measured, true
  for (const PairRow& r : *rows) (r.sensor == plate[0] ? s1 : s2)[r.dwell] = {r.em, r.true_em};
  Distances d;
  std::vector<std::pair<std::string, field::EmCorrector>> correctors;
  std::vector<field::Calibration> calibrations;
  calibrations.reserve(kMethods.size());
  for (const char* m : kMethods) {
    auto cal = field::read_calibration_file(c.work_dir / fmt::format("cal-{}.json", m));
    if (!cal) return std::unexpected(cal.error());
    calibrations.push_back(std::move(*cal));
  }
  for (std::size_t i = 0; i < kMethods.size(); ++i)
    correctors.emplace_back(kMethods[i], field::EmCorrector(calibrations[i]));
  for (const auto& [dwell, a] : s1) {
    const auto b = s2.find(dwell);
    if (b == s2.end()) continue;
    d.uncorrected.push_back((a.first - b->second.first).norm());
    d.truth.push_back((a.second - b->second.second).norm());
    for (auto& [name, corrector] : correctors) {
      const field::CorrectedReading ra = corrector.correct(a.first, nullptr);
      const field::CorrectedReading rb = corrector.correct(b->second.first, nullptr);
      if (ra.status != TrackingStatus::Ok || rb.status != TrackingStatus::Ok) {
        ++d.outside;
        continue;
      }
      d.corrected[name].push_back((ra.p_opt_mm - rb.p_opt_mm).norm());
    }
  }
  if (d.uncorrected.empty()) return fail(ErrorCode::NotFound, "table3: no dwell has both plate sensors in pairs.csv");
  return d;
}

Result<void> finish_table3(const ExperimentContext& c) {
  auto d = plate_distances(c);
  if (!d) return std::unexpected(d.error());
  nlohmann::json out;
  out["uncorrected"] = distance_summary(d->uncorrected);
  out["corrected"] = distance_summary(d->corrected["nearest"]);  // the paper's method
  for (const char* m : kMethods) out["corrected_by_method"][m] = distance_summary(d->corrected[m]);
  out["true_distance"] = distance_summary(d->truth);
  out["poses"] = d->uncorrected.size();
  out["paper"] = kPaperTable3;
  out["setup"] = {{"scenario", "paper-lab"},
                  {"corrected", "the paper's LUT (nearest), fitted on the grid; corrected_by_method has every model"}};
  if (auto w = write_json_file(c.out_dir / "table3.json", out); !w) return w;

  const auto row = [](const std::string& label, const nlohmann::json& s) {
    return fmt::format("| {} | {} | {} | {} |\n", label, mean_sd(num(s, "mean_mm"), num(s, "sd_mm")),
                       std::isfinite(num(s, "max_mm")) ? fmt::format("{:.1f}", num(s, "max_mm")) : "-",
                       std::isfinite(num(s, "min_mm")) ? fmt::format("{:.1f}", num(s, "min_mm")) : "-");
  };
  std::string md = "## table3: distance of the plate's two sensors (paper Table 3)\n\n";
  md += fmt::format(
      "Simulated paper-lab, {} random plate poses; true distance {:.2f} mm (the paper's plate: about "
      "103 mm). mm.\n\n",
      d->uncorrected.size(), summarize(d->truth).mean);
  md += "| readings | mean ± sd | max | min |\n|---|---|---|---|\n";
  md += row("paper, uncorrected (published)", kPaperTable3["uncorrected"]);
  md += row("paper, corrected (published)", kPaperTable3["corrected"]);
  md += row("uncorrected", out["uncorrected"]);
  for (const char* m : kMethods) {
    md += row(fmt::format("corrected, {}{}", m, std::string(m) == "nearest" ? " (the paper's LUT)" : ""),
              out["corrected_by_method"][m]);
  }
  md += "\nData: [table3.json](table3.json).\n";
  c.add_section("table3", md);
  return {};
}

/// field.csv and field.png/svg: at the grid nodes of the middle layer, the EM position's error
/// against the optical reference (optical frame, as table1 measures it) before correction
/// (eq. 1 only) and after the best model's (eq. 3), drawn in the EM frame's axes.
Result<void> finish_field(const ExperimentContext& c, const std::string& best) {
  const std::string grid[] = {"stylus"};
  auto rows = read_pair_rows(c.work_dir / "paper-lab-single" / "pairs.csv", grid);
  if (!rows) return std::unexpected(rows.error());
  const std::vector<PairRow>& nodes = *rows;
  auto cal = field::read_calibration_file(c.work_dir / fmt::format("cal-{}.json", best));
  if (!cal) return std::unexpected(cal.error());
  const field::EmCorrector corrector(*cal);
  const Eigen::Matrix3d R_em_opt = cal->T_opt_em.inverse().rotation().toRotationMatrix();
  if (nodes.empty()) return fail(ErrorCode::NotFound, "field: no grid node in paper-lab-single/pairs.csv");
  std::vector<double> zs;
  zs.reserve(nodes.size());
  for (const PairRow& n : nodes) zs.push_back(n.true_em.z());
  std::nth_element(zs.begin(), zs.begin() + static_cast<long>(zs.size() / 2), zs.end());
  const double z_mid = zs[zs.size() / 2];
  std::string csv =
      "x_mm,y_mm,z_mm,before_dx_mm,before_dy_mm,before_dz_mm,before_mm,after_dx_mm,after_dy_mm,"
      "after_dz_mm,after_mm\n";
  for (const PairRow& n : nodes) {
    if (std::abs(n.true_em.z() - z_mid) > 1.0) continue;
    const Eigen::Vector3d before = R_em_opt * (cal->T_opt_em * n.em - n.opt);
    const field::CorrectedReading r = corrector.correct(n.em, nullptr);
    const Eigen::Vector3d after = r.status == TrackingStatus::Ok ? Eigen::Vector3d(R_em_opt * (r.p_opt_mm - n.opt))
                                                                 : Eigen::Vector3d::Constant(std::nan(""));
    csv += fmt::format("{:.3f},{:.3f},{:.3f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f}\n", n.true_em.x(),
                       n.true_em.y(), n.true_em.z(), before.x(), before.y(), before.z(), before.norm(), after.x(),
                       after.y(), after.z(), after.norm());
  }
  if (auto w = io::write_text_file_atomic(c.out_dir / "field.csv", csv); !w) return w;
  const std::string script =
      fmt::format(R"(set datafile separator ','
set multiplot layout 1,2 title 'EM error against the optical reference at the grid nodes, z = {:.0f} mm (EM frame axes; arrows x 20, single readings)'
set size ratio -1
set xlabel 'x (mm)'
set ylabel 'y (mm)'
set cblabel 'error (mm)'
set cbrange [0:*]
set xrange [-230:80]
set yrange [-130:130]
set palette rgbformulae 33,13,10
set key off
set title 'before correction (eq. 1 only)'
plot '{}' skip 1 using 1:2:(20*$4):(20*$5):7 with vectors head filled size 3,20 lc palette lw 2, \
     '' skip 1 using 1:2:7 with points pt 7 ps 1.2 lc palette
set title 'after correction ({})'
plot '{}' skip 1 using 1:2:(20*$8):(20*$9):11 with vectors head filled size 3,20 lc palette lw 2, \
     '' skip 1 using 1:2:11 with points pt 7 ps 1.2 lc palette
unset multiplot
)",
                  z_mid, (c.out_dir / "field.csv").string(), best, (c.out_dir / "field.csv").string());
  return gnuplot(c.out_dir, "field", script, 1200, 560);
}

}  // namespace

void add_accuracy_jobs(const ExperimentContext& c, bool table1, bool table3, std::vector<ExperimentJob>& jobs) {
  if (!table1 && !table3) return;
  const std::string w = c.work_dir.string();
  ExperimentJob sim{"paper-lab simulation", {}, {}, {}};
  sim.steps.push_back(c.step("simulate paper-lab", {"simulate", "--scenario", "paper-lab", "--out", w + "/paper-lab",
                                                    "--seed", std::to_string(c.seed), "--quiet"}));
  sim.steps.push_back(c.step("simulate paper-lab, single readings",
                             {"simulate", "--scenario", "paper-lab", "--out", w + "/paper-lab-single", "--seed",
                              std::to_string(c.seed + 1), "--dwell-readings", "1", "--duration", "470", "--quiet"}));
  jobs.push_back(std::move(sim));
  std::vector<std::string> fits;
  for (const char* m : kMethods) {
    ExperimentJob fit{fmt::format("calibrate {}", m), {"paper-lab simulation"}, {}, {}};
    const std::string cal = fmt::format("{}/cal-{}.json", w, m);
    fit.steps.push_back(c.step(fmt::format("calibrate {}", m),
                               {"calibrate", "--pairs", w + "/paper-lab/pairs.csv", "--sensor", "stylus", "--method", m,
                                "--out", cal, "--em-device", "sim:paper-lab"}));
    fit.steps.push_back(
        c.step(fmt::format("evaluate {} held-out", m),
               {"evaluate", "--calibration", cal, "--pairs", w + "/paper-lab/pairs.csv", "--sensor", "plate.s1",
                "--sensor", "plate.s2", "--out", fmt::format("{}/eval-{}-held_out.json", w, m)}));
    fit.steps.push_back(c.step(fmt::format("evaluate {} on-grid", m),
                               {"evaluate", "--calibration", cal, "--pairs", w + "/paper-lab-single/pairs.csv",
                                "--sensor", "stylus", "--out", fmt::format("{}/eval-{}-on_grid.json", w, m)}));
    fits.push_back(fit.name);
    jobs.push_back(std::move(fit));
  }
  if (table1) {
    jobs.push_back(ExperimentJob{"table1", fits, {}, [c] {
                                   auto best = finish_table1(c);
                                   if (!best) return Result<void>(std::unexpected(best.error()));
                                   return finish_field(c, *best);
                                 }});
  }
  if (table3) jobs.push_back(ExperimentJob{"table3", fits, {}, [c] { return finish_table3(c); }});
}

}  // namespace hybridtrack::app
