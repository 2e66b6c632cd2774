#include "bench_worlds.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "commands.hpp"
#include "hybridtrack/experiments/world_guarantee.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {
namespace {

/// "1:05" or "1:02:05".
std::string clock_text(double s) {
  const long total = std::lround(s);
  const long h = total / 3600, m = (total / 60) % 60, sec = total % 60;
  return h > 0 ? fmt::format("{}:{:02}:{:02}", h, m, sec) : fmt::format("{}:{:02}", m, sec);
}

/// Worlds done of all, elapsed and remaining time, on one line of stderr.
class ProgressBar {
 public:
  void show(std::size_t done, std::size_t total) const {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const std::size_t width = 30;
    const std::size_t filled = total > 0 ? done * width / total : width;
    const std::string eta = done > 0
                                ? clock_text(elapsed / static_cast<double>(done) * static_cast<double>(total - done))
                                : std::string("-");
    fmt::print(stderr, "\rguarantee: {}/{} worlds [{:<{}}] {} elapsed, ETA {}  ", done, total, std::string(filled, '#'),
               width, clock_text(elapsed), eta);
    std::fflush(stderr);
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

int write_report(const std::string& out, const experiments::WorldsReport& report) {
  if (out.empty()) return kExitOk;
  if (auto w = io::write_text_file_atomic(out, experiments::worlds_report_json(report)); !w) {
    fmt::print(stderr, "error: --out: {}\n", w.error().message);
    return kExitInputError;
  }
  return kExitOk;
}

}  // namespace

int run_worlds_guarantee(const WorldsArgs& a) {
  auto range = experiments::parse_world_range(a.worlds);
  if (!range) {
    fmt::print(stderr, "error: --worlds {}\n", range.error().message);
    return kExitInputError;
  }
  const std::vector<std::uint64_t> whole = experiments::shard_worlds(*range, experiments::Shard{});
  if (experiments::world_splits(whole).size() > 1) {
    fmt::print(stderr,
               "warning: --worlds {} mixes the train ({}-{}) and test ({}-{}) seeds: figures over both say "
               "nothing clean about rooms nothing was tuned on; reports are labelled with their splits\n",
               a.worlds, sim::kTrainWorldFirst, sim::kTrainWorldLast, sim::kTestWorldFirst, sim::kTestWorldLast);
  }
  experiments::Shard shard;
  if (!a.shard.empty()) {
    auto parsed = experiments::parse_shard(a.shard);
    if (!parsed) {
      fmt::print(stderr, "error: --shard {}\n", parsed.error().message);
      return kExitInputError;
    }
    shard = *parsed;
  }
  const std::vector<std::uint64_t> worlds = experiments::shard_worlds(*range, shard);
  if (worlds.empty()) {
    fmt::print(stderr, "error: --shard {}: no world of {} ({} worlds) falls in it\n", a.shard, a.worlds,
               range->last - range->first + 1);
    return kExitInputError;
  }
  const std::vector<sim::WorldSplit> splits = experiments::world_splits(worlds);

  experiments::WorldsOptions options;
  options.worlds = worlds;
  options.jobs = a.jobs;
  options.settings.range = fmt::format("{}-{}", range->first, range->last);
  options.settings.shard = a.shard.empty() ? "" : fmt::format("{}/{}", shard.index, shard.count);
  options.settings.duration_s = a.duration_s;
  options.settings.bound_margin_mm = a.bound_margin_mm;
  options.settings.max_violations = a.max_violations;
  options.settings.program_version = HYBRIDTRACK_VERSION;
  options.settings.calibration = a.calibration.file.empty() ? fmt::format("start-up ({})", a.calibration.method)
                                                            : fmt::format("file {}", a.calibration.file);
  const StartupCalibrationRequest request = a.calibration;
  options.calibrate = [request](const sim::Scene& scene,
                                const std::string& scenario) -> Result<experiments::WorldCalibration> {
    StartupCalibrationRequest r = request;
    r.scenario = scenario;
    auto c = startup_calibration(scene, r);
    if (!c) return std::unexpected(c.error());
    return experiments::WorldCalibration{std::move(c->calibration), std::move(c->origin), std::move(c->warning)};
  };
  options.warn = [quiet = a.quiet](std::uint64_t world, const std::string& warning) {
    fmt::print(stderr, "{}warning: world:{}: {}\n", quiet ? "" : "\n", world, warning);
  };
  const std::size_t jobs = a.jobs > 0 ? a.jobs : std::max(1u, std::thread::hardware_concurrency());
  const ProgressBar bar;
  if (!a.quiet) {
    fmt::print(stderr, "guarantee: {} worlds ({}) on {} threads\n", worlds.size(), experiments::splits_label(splits),
               std::min(jobs, worlds.size()));
    bar.show(0, worlds.size());
    options.progress = [&bar](std::size_t done, std::size_t total) { bar.show(done, total); };
  }
  auto report = experiments::run_worlds(options);
  if (!a.quiet) fmt::print(stderr, "\n");
  if (!report) {
    fmt::print(stderr, "error: {}\n", report.error().message);
    return kExitInputError;
  }
  fmt::print("{}", experiments::format_worlds_report(*report));
  fmt::print("  ({:.1f} s wall, {} threads)\n", report->wall_s, std::min(jobs, worlds.size()));
  return write_report(a.out, *report);
}

int run_guarantee_merge(const MergeArgs& a) {
  std::vector<experiments::WorldsReport> parts;
  for (const std::string& file : a.files) {
    auto text = io::read_text_file(file);
    if (!text) {
      fmt::print(stderr, "error: {}\n", text.error().message);
      return kExitInputError;
    }
    auto report = experiments::parse_worlds_report_json(*text, file);
    if (!report) {
      fmt::print(stderr, "error: {}\n", report.error().message);
      return kExitInputError;
    }
    parts.push_back(std::move(*report));
  }
  std::vector<std::string> warnings;
  auto merged = experiments::merge_worlds_reports(parts, a.files, &warnings);
  if (!merged) {
    fmt::print(stderr, "error: {}\n", merged.error().message);
    return kExitInputError;
  }
  for (const std::string& w : warnings) fmt::print(stderr, "warning: {}\n", w);
  fmt::print("{}", experiments::format_worlds_report(*merged));
  fmt::print("  (merged {} files; {:.1f} s wall summed over them)\n", a.files.size(), merged->wall_s);
  return write_report(a.out, *merged);
}

}  // namespace hybridtrack::app
