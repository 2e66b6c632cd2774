// guarantee: the fusion issue's benchmark (`bench guarantee`: served poses, Ok share, errors,
// Ok poses above 2 mm) for the paper's arbitration and our fused tracking, and an
// error-over-time strip of one or-case run showing source switches and occlusions.
#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "experiment.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_output.hpp"

namespace hybridtrack::app {
namespace {

Result<void> finish_guarantee(const ExperimentContext& c, double strip_s) {
  const auto path = c.work_dir / "guarantee.json";
  auto read = read_json_file(path);
  if (!read) return std::unexpected(read.error());
  const nlohmann::json g = std::move(*read);
  if (!g.contains("fused") || !g.contains("arbitration")) {
    return fail(ErrorCode::Parse, fmt::format("{}: not a bench guarantee report", path.string()));
  }
  if (auto w = write_json_file(c.out_dir / "guarantee.json", g); !w) return w;
  const auto v = [&](const char* mode, const char* key, const char* sub = nullptr) -> nlohmann::json {
    static const nlohmann::json none = nlohmann::json::object();
    const nlohmann::json& m = sub == nullptr ? g[mode] : g[mode].contains(sub) ? g[mode][sub] : none;
    return m.contains(key) ? m[key] : nlohmann::json(nullptr);
  };
  const auto fmt_mm = [](const nlohmann::json& x) {
    return x.is_number() ? fmt::format("{:.3f}", x.get<double>()) : "-";
  };
  const auto fmt_pct = [](const nlohmann::json& x) {
    return x.is_number() ? fmt::format("{:.1f} %", 100.0 * x.get<double>()) : "-";
  };
  const auto fmt_n = [](const nlohmann::json& x) {
    return x.is_number() ? fmt::format("{}", x.get<std::uint64_t>()) : "-";
  };
  std::string md = "## guarantee: what the served poses are worth (or-case)\n\n";
  md += fmt::format(
      "`bench guarantee`: or-case, seeds {}, {:.0f} s each; every served pose judged against the "
      "simulator's truth. The paper claims a guaranteed accuracy below {:.0f} mm.\n\n",
      g["seeds"].dump(), g["duration_s"].get<double>(), g["claim_mm"].get<double>());
  md += "| | the paper's arbitration (Fig. 1) | fused (ours) |\n|---|---|---|\n";
  const auto row = [&](const std::string& label, auto f, const char* key, const char* sub = nullptr) {
    md += fmt::format("| {} | {} | {} |\n", label, f(v("arbitration", key, sub)), f(v("fused", key, sub)));
  };
  row("served poses", fmt_n, "served");
  row("Ok share", fmt_pct, "ok_share");
  row("Ok error mean (mm)", fmt_mm, "ok_error_mean_mm");
  row("Ok error p99 (mm)", fmt_mm, "ok_error_p99_mm");
  row("Ok error max (mm)", fmt_mm, "ok_error_max_mm");
  row("Ok poses above 2 mm", fmt_n, "ok_above_2mm");
  row("Ok poses above their bound", fmt_n, "ok_above_bound");
  row("occluded: Ok share", fmt_pct, "ok_share", "occluded");
  row("occluded: Ok error mean (mm)", fmt_mm, "ok_error_mean_mm", "occluded");
  row("engine cost per sample (ns)", fmt_mm, "cost_per_sample_ns");
  md += fmt::format(
      "\nData: [guarantee.json](guarantee.json). One fused run of {:.0f} s, the stylus' true error "
      "over time by source (occlusions are where the EM tracker carries it): ![strip](strip.png)\n",
      strip_s);
  c.add_section("guarantee", md);

  const auto csv = (c.work_dir / "strip.csv").string();
  const std::string sel = "strcol(2) eq 'Stylus'";
  const std::string script = fmt::format(
      "set datafile separator ','\n"
      "set title 'or-case, fused: the Stylus pose served, true error over time'\n"
      "set xlabel 'time (s)'\nset ylabel 'true error (mm)'\nset yrange [0:3]\nset grid\nset key top left\n"
      "plot '{0}' skip 1 using 1:({1} && strcol(3) eq 'optical' && strcol(4) eq 'OK' ? $15 : NaN) with points pt 7 ps "
      "0.3 "
      "lc rgb '#1f77b4' title 'Ok, optical', "
      "'' skip 1 using 1:({1} && strcol(3) eq 'fused' && strcol(4) eq 'OK' ? $15 : NaN) with points pt 7 ps 0.3 "
      "lc rgb '#2ca02c' title 'Ok, fused', "
      "'' skip 1 using 1:({1} && strcol(3) eq 'em' && strcol(4) eq 'OK' ? $15 : NaN) with points pt 7 ps 0.3 "
      "lc rgb '#ff7f0e' title 'Ok, EM (camera occluded)', "
      "'' skip 1 using 1:({1} && strcol(4) ne 'OK' ? ($15 < 3 ? $15 : 2.95) : NaN) with points pt 2 ps 0.5 "
      "lc rgb '#d62728' title 'not Ok (any source; clipped at 3 mm)'\n",
      csv, sel);
  return gnuplot(c.out_dir, "strip", script, 1200, 480);
}

}  // namespace

void add_guarantee_jobs(const ExperimentContext& c, std::vector<ExperimentJob>& jobs) {
  const std::string w = c.work_dir.string();
  std::vector<std::string> bench{"bench", "guarantee", "--quiet", "--out", w + "/guarantee.json"};
  if (c.quick) bench.insert(bench.end(), {"--seeds", "2", "--duration", "120"});
  const double strip_s = c.quick ? 90.0 : 240.0;
  jobs.push_back(ExperimentJob{"guarantee", {}, {c.step("bench guarantee", bench)}, {}});
  jobs.push_back(
      ExperimentJob{"guarantee strip",
                    {"guarantee"},
                    {c.step("run or-case", {"run", "--speed", "0", "--duration", fmt::format("{:.0f}", strip_s),
                                            "--no-server", "--view", "none", "--poses-csv", w + "/strip.csv"})},
                    [c, strip_s] { return finish_guarantee(c, strip_s); }});
}

}  // namespace hybridtrack::app
