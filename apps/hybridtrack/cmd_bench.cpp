// `hybridtrack bench guarantee`: the measured guarantee of the hybrid tracker. The scenario
// (default or-case) is calibrated as `run` does it, then run for several noise seeds through
// the fusion engine in both modes (the paper's arbitration and the fused filter), and every
// served pose is compared with the simulator's truth (experiments/guarantee.hpp). With
// `--worlds A-B` it runs generated rooms instead (bench_worlds.cpp), and `guarantee-merge`
// joins the reports of shards of such a run.
#include <fmt/core.h>

#include <array>
#include <cstdio>
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "bench_worlds.hpp"
#include "commands.hpp"
#include "hybridtrack/experiments/guarantee.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "json_output.hpp"
#include "startup_calibration.hpp"

namespace hybridtrack::app {
namespace {

struct GuaranteeArgs {
  std::string scenario = "or-case";
  std::vector<std::uint64_t> seeds{2, 3, 4};
  double duration_s = 0.0;
  double bound_margin_mm = 0.0;
  std::size_t max_violations = 50;
  StartupCalibrationRequest calibration;
  std::string out;
  std::string poses_csv;
  bool quiet = false;
  // --worlds mode
  std::string worlds;
  std::string shard;
  std::size_t jobs = 0;
};

nlohmann::json figures_json(const experiments::PoseFigures& f) {
  return {{"served", f.served},
          {"ok", f.ok},
          {"ok_share", finite_or_null(f.ok_share)},
          {"ok_error_mean_mm", finite_or_null(f.ok_error_mean_mm)},
          {"ok_error_p95_mm", finite_or_null(f.ok_error_p95_mm)},
          {"ok_error_p99_mm", finite_or_null(f.ok_error_p99_mm)},
          {"ok_error_max_mm", finite_or_null(f.ok_error_max_mm)},
          {"ok_above_2mm", f.ok_above_claim},
          {"ok_above_bound", f.ok_above_bound},
          {"ok_bound_mean_mm", finite_or_null(f.ok_bound_mean_mm)},
          {"ok_excess_max_mm", finite_or_null(f.ok_excess_max_mm)}};
}

nlohmann::json violation_json(const experiments::Violation& v) {
  return {{"mode", fusion::to_string(v.mode)},
          {"seed", v.seed},
          {"tool", v.tool},
          {"t_s", v.t_s},
          {"error_mm", finite_or_null(v.error_mm)},
          {"bound_mm", finite_or_null(v.bound_mm)},
          {"age_s", finite_or_null(v.age_s)},
          {"source", hybridtrack::to_string(v.source)},
          {"flags", v.flags},
          {"beyond_claim", v.beyond_claim},
          {"beyond_bound", v.beyond_bound},
          {"reason", v.reason}};
}

nlohmann::json figures_json(const experiments::ModeFigures& m) {
  nlohmann::json j = figures_json(m.all);
  j["occluded"] = figures_json(m.occluded);
  j["visible"] = figures_json(m.visible);
  nlohmann::json tools = nlohmann::json::object();
  for (const experiments::ToolFigures& t : m.tools) {
    nlohmann::json tj = figures_json(t.all);
    tj["occluded"] = figures_json(t.occluded);
    tj["visible"] = figures_json(t.visible);
    tools[t.name] = tj;
  }
  j["tools"] = tools;
  nlohmann::json sources = nlohmann::json::object();
  for (std::size_t s = 0; s < m.by_source.size(); ++s) {
    sources[std::string(hybridtrack::to_string(static_cast<Source>(s)))] = m.by_source[s];
  }
  j["by_source"] = sources;
  nlohmann::json statuses = nlohmann::json::object();
  for (std::size_t s = 0; s < m.by_status.size(); ++s) {
    if (m.by_status[s] > 0) statuses[std::string(hybridtrack::to_string(static_cast<TrackingStatus>(s)))] = m.by_status[s];
  }
  j["by_status"] = statuses;
  j["registration_drift_poses"] = m.registration_drift;
  j["samples"] = m.samples;
  j["cost_per_sample_ns"] = finite_or_null(m.cost_per_sample_ns);
  j["latency_p50_us"] = finite_or_null(m.latency_p50_us);
  j["latency_p99_us"] = finite_or_null(m.latency_p99_us);
  j["latency_max_us"] = finite_or_null(m.latency_max_us);
  j["violation_count"] = m.violation_count;
  nlohmann::json list = nlohmann::json::array();
  for (const experiments::Violation& v : m.violations) list.push_back(violation_json(v));
  j["violations"] = list;
  return j;
}

std::string pct(double share) {
  return std::isfinite(share) ? fmt::format("{:.2f} %", 100.0 * share) : "-";
}
std::string mm(double v) {
  return std::isfinite(v) ? fmt::format("{:.3f}", v) : "-";
}

void print_report(const experiments::GuaranteeReport& r) {
  fmt::print("guarantee: {} x {} seeds of {:.0f} s; claim {:.1f} mm\n", r.scenario, r.seeds.size(), r.duration_s,
             r.claim_mm);
  const auto row = [](const std::string& label, const std::string& a, const std::string& b) {
    fmt::print("  {:<34} {:>14} {:>14}\n", label, a, b);
  };
  std::vector<const experiments::ModeFigures*> m;
  m.reserve(r.modes.size());
  for (const auto& f : r.modes) m.push_back(&f);
  const auto col = [&](auto get) {
    std::array<std::string, 2> out{"", ""};
    for (std::size_t i = 0; i < m.size() && i < 2; ++i) out[i] = get(*m[i]);
    return out;
  };
  const auto line = [&](const std::string& label, auto get) {
    const auto v = col(get);
    row(label, v[0], v[1]);
  };
  line("", [](const experiments::ModeFigures& f) { return std::string(fusion::to_string(f.mode)); });
  line("served poses", [](const auto& f) { return fmt::format("{}", f.all.served); });
  line("Ok share", [](const auto& f) { return pct(f.all.ok_share); });
  line("Ok error mean / mm", [](const auto& f) { return mm(f.all.ok_error_mean_mm); });
  line("Ok error p95 / mm", [](const auto& f) { return mm(f.all.ok_error_p95_mm); });
  line("Ok error p99 / mm", [](const auto& f) { return mm(f.all.ok_error_p99_mm); });
  line("Ok error max / mm", [](const auto& f) { return mm(f.all.ok_error_max_mm); });
  line("Ok poses > 2 mm", [](const auto& f) { return fmt::format("{}", f.all.ok_above_claim); });
  line("Ok poses above their bound", [](const auto& f) { return fmt::format("{}", f.all.ok_above_bound); });
  line("Ok bound mean / mm", [](const auto& f) { return mm(f.all.ok_bound_mean_mm); });
  line("occluded: served", [](const auto& f) { return fmt::format("{}", f.occluded.served); });
  line("occluded: Ok share", [](const auto& f) { return pct(f.occluded.ok_share); });
  line("occluded: Ok error mean / mm", [](const auto& f) { return mm(f.occluded.ok_error_mean_mm); });
  line("occluded: Ok error max / mm", [](const auto& f) { return mm(f.occluded.ok_error_max_mm); });
  line("occluded: Ok poses > 2 mm", [](const auto& f) { return fmt::format("{}", f.occluded.ok_above_claim); });
  line("visible: Ok share", [](const auto& f) { return pct(f.visible.ok_share); });
  line("visible: Ok poses > 2 mm", [](const auto& f) { return fmt::format("{}", f.visible.ok_above_claim); });
  line("visible: Ok poses above their bound", [](const auto& f) { return fmt::format("{}", f.visible.ok_above_bound); });
  if (!m.empty()) {
    for (std::size_t t = 0; t < m[0]->tools.size(); ++t) {
      line(fmt::format("{}: Ok share", m[0]->tools[t].name), [t](const auto& f) { return pct(f.tools[t].all.ok_share); });
      line(fmt::format("{}: visible Ok share", m[0]->tools[t].name),
           [t](const auto& f) { return pct(f.tools[t].visible.ok_share); });
      line(fmt::format("{}: occluded Ok share", m[0]->tools[t].name),
           [t](const auto& f) { return pct(f.tools[t].occluded.ok_share); });
    }
  }
  line("cost per sample / ns", [](const auto& f) { return fmt::format("{:.0f}", f.cost_per_sample_ns); });
  line("latency p50 / us", [](const auto& f) { return fmt::format("{:.2f}", f.latency_p50_us); });
  line("latency p99 / us", [](const auto& f) { return fmt::format("{:.2f}", f.latency_p99_us); });
  // The worst violations of each mode (the JSON has up to --max-violations).
  constexpr std::size_t kListed = 10;
  for (const experiments::ModeFigures& f : r.modes) {
    if (f.violations.empty()) continue;
    fmt::print("  {}: {} Ok poses beyond {:g} mm or their bound; the worst {}:\n", fusion::to_string(f.mode),
               f.violation_count, r.claim_mm, std::min(kListed, f.violations.size()));
    for (std::size_t i = 0; i < f.violations.size() && i < kListed; ++i) {
      const experiments::Violation& v = f.violations[i];
      fmt::print("    seed {} {:<10} t {:9.3f} s  error {:7.3f} mm  bound {} mm  {:<8} {}\n", v.seed, v.tool, v.t_s,
                 v.error_mm, mm(v.bound_mm), hybridtrack::to_string(v.source), v.reason);
    }
  }
}

int run_guarantee(const GuaranteeArgs& a) {
  auto scene = sim::load_scenario(a.scenario);
  if (!scene) {
    fmt::print(stderr, "error: {}\n", scene.error().message);
    return kExitInputError;
  }
  StartupCalibrationRequest request = a.calibration;
  request.scenario = a.scenario;
  if (!a.quiet) fmt::print(stderr, "guarantee: calibrating {} ...\n", scene->name);
  auto calibration = startup_calibration(*scene, request);
  if (!calibration) {
    fmt::print(stderr, "error: {}\n", calibration.error().message);
    return kExitInputError;
  }
  if (!calibration->warning.empty()) fmt::print(stderr, "warning: {}\n", calibration->warning);
  if (!a.quiet) {
    fmt::print(stderr, "guarantee: calibration {}\n", calibration->origin);
    for (const std::string& note : calibration->notes) fmt::print(stderr, "guarantee: {}\n", note);
  }

  experiments::GuaranteeOptions options;
  options.seeds = a.seeds;
  options.duration_s = a.duration_s;
  options.bound_margin_mm = a.bound_margin_mm;
  options.max_violations = a.max_violations;
  std::FILE* poses = nullptr;
  if (!a.poses_csv.empty()) {
    poses = std::fopen(a.poses_csv.c_str(), "w");
    if (poses == nullptr) {
      fmt::print(stderr, "error: --poses-csv {}: cannot open for writing\n", a.poses_csv);
      return kExitInputError;
    }
    fmt::print(poses, "mode,seed,t,tool,source,status,x,y,z,error_bound_mm,age_s,flags,true_error_mm\n");
    options.on_pose = [poses](fusion::FusionMode mode, std::uint64_t seed, const fusion::ToolPose& p, double error) {
      const Eigen::Vector3d& x = p.T_ref_tool.translation();
      fmt::print(poses, "{},{},{:.6f},{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{},{:.4f}\n", fusion::to_string(mode),
                 seed, p.t_s, p.tool, hybridtrack::to_string(p.source), hybridtrack::to_string(p.status), x.x(),
                 x.y(), x.z(), p.error_bound_mm, p.age_s, p.flags, error);
    };
  }
  const auto start = std::chrono::steady_clock::now();
  if (!a.quiet) {
    options.progress = [](std::size_t run, std::size_t runs, double done) {
      fmt::print(stderr, "\rguarantee: run {} of {} [{:<30}]", run + 1, runs,
                 std::string(static_cast<std::size_t>(done * 30.0), '#'));
    };
  }
  auto report = experiments::run_guarantee(*scene, calibration->calibration, options);
  if (poses != nullptr && std::fclose(poses) != 0) {
    fmt::print(stderr, "error: --poses-csv {}: write failed\n", a.poses_csv);
    return kExitInputError;
  }
  if (!a.quiet) fmt::print(stderr, "\n");
  if (!report) {
    fmt::print(stderr, "error: {}\n", report.error().message);
    return kExitInputError;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  print_report(*report);
  fmt::print("  ({:.1f} s wall)\n", wall);
  if (!a.out.empty()) {
    nlohmann::json j;
    j["scenario"] = report->scenario;
    j["seeds"] = report->seeds;
    j["duration_s"] = report->duration_s;
    j["claim_mm"] = report->claim_mm;
    j["bound_margin_mm"] = report->bound_margin_mm;
    j["calibration"] = calibration->origin;
    j["wall_s"] = wall;
    for (const experiments::ModeFigures& m : report->modes) j[std::string(fusion::to_string(m.mode))] = figures_json(m);
    if (auto w = write_json_file(a.out, j); !w) {
      fmt::print(stderr, "error: {}\n", w.error().message);
      return kExitInputError;
    }
  }
  return kExitOk;
}

}  // namespace

void add_bench_command(CLI::App& app, int& exit_code) {
  CLI::App* bench = app.add_subcommand("bench", "Measure the hybrid tracker (accuracy guarantee, cost)");
  bench->require_subcommand(1);
  auto args = std::make_shared<GuaranteeArgs>();
  CLI::App* g = bench->add_subcommand(
      "guarantee", "Run a scenario for several seeds in both fusion modes and measure the served poses against the truth");
  g->add_option("--scenario", args->scenario, "Built-in scenario name or scene file")->capture_default_str();
  g->add_option("--seeds", args->seeds, "Noise seeds of the runs")->delimiter(',')->capture_default_str();
  g->add_option("--duration", args->duration_s, "Run only the first S seconds of each seed (0: all)")
      ->check(non_negative_number());
  g->add_option("--bound-margin", args->bound_margin_mm,
                "An Ok pose breaks its bound when its true error exceeds bound + this (mm; default 0)")
      ->check(non_negative_number());
  g->add_option("--calibration", args->calibration.file, "Calibration file (default: the start-up calibration)")
      ->check(CLI::ExistingFile);
  g->add_option("--method", args->calibration.method, "Field model of the start-up calibration")
      ->check(CLI::IsMember({"nearest", "trilinear", "poly", "rbf"}))
      ->capture_default_str();
  g->add_option("--cache-dir", args->calibration.cache_dir, "Calibration cache folder ('none': no cache)");
  g->add_option("--out", args->out, "Write the figures as JSON (one object per mode)");
  g->add_option("--poses-csv", args->poses_csv,
                "Write every served pose with its true error as CSV (large: about 100 bytes per pose)");
  g->add_flag("--quiet", args->quiet, "No progress on stderr");
  g->add_option("--max-violations", args->max_violations,
                "Violations (Ok poses beyond 2 mm or their bound) listed per mode, the worst first; counts stay exact")
      ->capture_default_str();
  CLI::Option* worlds =
      g->add_option("--worlds", args->worlds,
                    "Run the generated worlds A-B (seeds: train 1-999, test 1000-1999), each calibrated at start-up "
                    "and run once with noise seed world + 1");
  worlds->excludes(g->get_option("--scenario"))->excludes(g->get_option("--seeds"))->excludes(
      g->get_option("--poses-csv"));
  g->add_option("--shard", args->shard, "With --worlds: run only shard i of N (1-based; for job arrays)")
      ->needs(worlds);
  g->add_option("--jobs", args->jobs, "With --worlds: worlds run at once (default: one per core)")->needs(worlds);
  g->callback([args, &exit_code] {
    if (args->worlds.empty()) {
      exit_code = run_guarantee(*args);
      return;
    }
    WorldsArgs w;
    w.worlds = args->worlds;
    w.shard = args->shard;
    w.duration_s = args->duration_s;
    w.bound_margin_mm = args->bound_margin_mm;
    w.max_violations = args->max_violations;
    w.jobs = args->jobs;
    w.calibration = args->calibration;
    w.out = args->out;
    w.quiet = args->quiet;
    exit_code = run_worlds_guarantee(w);
  });

  auto merge = std::make_shared<MergeArgs>();
  CLI::App* m = bench->add_subcommand(
      "guarantee-merge", "Merge the --out reports of shards of a `guarantee --worlds` run and print the whole run's table");
  m->add_option("reports", merge->files, "Shard reports (JSON written by bench guarantee --worlds --out)")
      ->required()
      ->check(CLI::ExistingFile);
  m->add_option("--out", merge->out, "Write the merged report as JSON");
  m->callback([merge, &exit_code] { exit_code = run_guarantee_merge(*merge); });
}

}  // namespace hybridtrack::app
