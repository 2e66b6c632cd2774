#include "hybridtrack/experiments/world_guarantee.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>
#include <utility>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::experiments {
namespace {

using Json = nlohmann::ordered_json;

constexpr char kFormat[] = "hybridtrack-guarantee-worlds";
constexpr int kFormatVersion = 1;

/// A whole decimal number, nothing else.
std::optional<std::uint64_t> parse_seed(std::string_view text) {
  std::uint64_t v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return v;
}

std::string ranges_text() {
  return fmt::format("train {}-{}, test {}-{}", sim::kTrainWorldFirst, sim::kTrainWorldLast, sim::kTestWorldFirst,
                     sim::kTestWorldLast);
}

/// The larger of two numbers, NaN counting as absent.
double max_present(double a, double b) {
  if (std::isnan(a)) return b;
  if (std::isnan(b)) return a;
  return std::max(a, b);
}

// ---- running ----

/// One world: its scene, its calibration (whose warning goes to `warning`), its run.
Result<WorldEntry> run_world(std::uint64_t world, const WorldsOptions& o, std::string& warning) {
  const auto start = std::chrono::steady_clock::now();
  const std::string name = fmt::format("world:{}", world);
  const std::optional<sim::WorldSplit> split = sim::world_split(world);
  if (!split) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: seed {} is outside the world ranges ({})", name, world, ranges_text()));
  }
  auto scene = sim::load_scenario(name);
  if (!scene) return std::unexpected(scene.error().with_context(name));
  auto calibration = o.calibrate(*scene, name);
  if (!calibration) {  // as `run` refuses to start without one: entered, not run
    WorldEntry e;
    e.world = world;
    e.split = *split;
    e.noise_seed = world_noise_seed(world);
    e.refused = calibration.error().message;
    e.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return e;
  }
  warning = calibration->warning;
  GuaranteeOptions g;
  g.seeds = {world_noise_seed(world)};
  g.modes = o.settings.modes;
  g.duration_s = o.settings.duration_s;
  g.claim_mm = o.settings.claim_mm;
  g.bound_margin_mm = o.settings.bound_margin_mm;
  g.max_violations = o.settings.max_violations;
  auto report = run_guarantee(*scene, calibration->calibration, g);
  if (!report) return std::unexpected(report.error().with_context(name));
  WorldEntry e;
  e.world = world;
  e.split = *split;
  e.noise_seed = g.seeds.front();
  e.duration_s = report->duration_s;
  e.calibration = std::move(calibration->origin);
  e.modes = std::move(report->modes);
  e.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return e;
}

// ---- JSON writing ----

Json number_or_null(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}

Json pose_figures_json(const PoseFigures& f) {
  Json j;
  j["served"] = f.served;
  j["ok"] = f.ok;
  j["ok_share"] = number_or_null(f.ok_share);
  j["ok_error_mean_mm"] = number_or_null(f.ok_error_mean_mm);
  j["ok_error_p95_mm"] = number_or_null(f.ok_error_p95_mm);
  j["ok_error_p99_mm"] = number_or_null(f.ok_error_p99_mm);
  j["ok_error_max_mm"] = number_or_null(f.ok_error_max_mm);
  j["ok_above_2mm"] = f.ok_above_claim;
  j["ok_above_bound"] = f.ok_above_bound;
  j["ok_bound_mean_mm"] = number_or_null(f.ok_bound_mean_mm);
  j["ok_excess_max_mm"] = number_or_null(f.ok_excess_max_mm);
  return j;
}

Json violation_json(const Violation& v) {
  Json j;
  j["mode"] = fusion::to_string(v.mode);
  j["seed"] = v.seed;
  j["tool"] = v.tool;
  j["t_s"] = v.t_s;
  j["error_mm"] = number_or_null(v.error_mm);
  j["bound_mm"] = number_or_null(v.bound_mm);
  j["age_s"] = number_or_null(v.age_s);
  j["source"] = hybridtrack::to_string(v.source);
  j["flags"] = v.flags;
  j["beyond_claim"] = v.beyond_claim;
  j["beyond_bound"] = v.beyond_bound;
  j["reason"] = v.reason;
  return j;
}

constexpr std::size_t kStatuses = 7;  ///< TrackingStatus values (Invalid .. Uncertain)

Json mode_figures_json(const ModeFigures& m) {
  Json j = pose_figures_json(m.all);
  j["visible"] = pose_figures_json(m.visible);
  j["occluded"] = pose_figures_json(m.occluded);
  Json tools = Json::object();
  for (const ToolFigures& t : m.tools) {
    Json tj = pose_figures_json(t.all);
    tj["visible"] = pose_figures_json(t.visible);
    tj["occluded"] = pose_figures_json(t.occluded);
    tools[t.name] = std::move(tj);
  }
  j["tools"] = std::move(tools);
  Json sources = Json::object();
  for (std::size_t s = 0; s < m.by_source.size(); ++s) {
    sources[std::string(hybridtrack::to_string(static_cast<Source>(s)))] = m.by_source[s];
  }
  j["by_source"] = std::move(sources);
  Json statuses = Json::object();
  for (std::size_t s = 0; s < kStatuses; ++s) {
    statuses[std::string(hybridtrack::to_string(static_cast<TrackingStatus>(s)))] = m.by_status[s];
  }
  j["by_status"] = std::move(statuses);
  j["registration_drift_poses"] = m.registration_drift;
  j["samples"] = m.samples;
  j["cost_per_sample_ns"] = number_or_null(m.cost_per_sample_ns);
  j["latency_p50_us"] = number_or_null(m.latency_p50_us);
  j["latency_p99_us"] = number_or_null(m.latency_p99_us);
  j["latency_max_us"] = number_or_null(m.latency_max_us);
  j["violation_count"] = m.violation_count;
  Json list = Json::array();
  for (const Violation& v : m.violations) list.push_back(violation_json(v));
  j["violations"] = std::move(list);
  return j;
}

Json split_totals_json(const SplitTotals& s) {
  Json j;
  j["served"] = s.served;
  j["ok"] = s.ok;
  j["ok_share"] = number_or_null(s.ok_share);
  j["ok_above_2mm"] = s.ok_above_claim;
  j["ok_above_bound"] = s.ok_above_bound;
  j["worst_world_above_bound_share"] = number_or_null(s.worst_world_above_bound_share);
  j["worst_world"] = s.worst_world;
  j["worlds_above_bound_limit"] = s.worlds_above_bound_limit;
  j["excess_max_mm"] = number_or_null(s.excess_max_mm);
  j["error_max_mm"] = number_or_null(s.error_max_mm);
  return j;
}

Json scope_totals_json(const ScopeTotals& s) {
  Json j;
  j["all"] = split_totals_json(s.all);
  j["visible"] = split_totals_json(s.visible);
  j["occluded"] = split_totals_json(s.occluded);
  return j;
}

// ---- JSON reading ----

/// A reading failure; caught at the top of `parse_worlds_report_json`.
struct ReadFailure {
  std::string message;
};

/// Reads members of one object, naming their path in failures.
class Members {
 public:
  Members(const Json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) throw ReadFailure{fmt::format("'{}' is not an object", path_)};
  }
  [[nodiscard]] const Json& at(const char* key) const {
    const auto it = j_.find(key);
    if (it == j_.end()) throw ReadFailure{fmt::format("no '{}'", path(key))};
    return *it;
  }
  [[nodiscard]] Members object(const char* key) const { return Members(at(key), path(key)); }
  [[nodiscard]] bool has(const char* key) const { return j_.contains(key); }
  [[nodiscard]] std::string path(std::string_view key) const {
    return path_.empty() ? std::string(key) : fmt::format("{}.{}", path_, key);
  }
  /// A number; null reads as NaN (how NaN and infinities were written).
  [[nodiscard]] double number(const char* key) const {
    const Json& v = at(key);
    if (v.is_null()) return kNaN;
    if (!v.is_number()) throw ReadFailure{fmt::format("'{}' is not a number: {}", path(key), v.dump())};
    return v.get<double>();
  }
  [[nodiscard]] std::uint64_t count(const char* key) const {
    const Json& v = at(key);
    if (!v.is_number_unsigned()) {
      throw ReadFailure{fmt::format("'{}' is not a whole number >= 0: {}", path(key), v.dump())};
    }
    return v.get<std::uint64_t>();
  }
  [[nodiscard]] std::string text(const char* key) const {
    const Json& v = at(key);
    if (!v.is_string()) throw ReadFailure{fmt::format("'{}' is not a string: {}", path(key), v.dump())};
    return v.get<std::string>();
  }
  [[nodiscard]] bool flag(const char* key) const {
    const Json& v = at(key);
    if (!v.is_boolean()) throw ReadFailure{fmt::format("'{}' is not true or false: {}", path(key), v.dump())};
    return v.get<bool>();
  }
  [[nodiscard]] const Json& json() const { return j_; }

 private:
  const Json& j_;
  std::string path_;
};

fusion::FusionMode read_mode(const std::string& text, const std::string& path) {
  auto mode = fusion::parse_fusion_mode(text);
  if (!mode) throw ReadFailure{fmt::format("'{}': {}", path, mode.error().message)};
  return *mode;
}

Source read_source(const std::string& text, const std::string& path) {
  for (std::size_t s = 0; s < 4; ++s) {
    if (hybridtrack::to_string(static_cast<Source>(s)) == text) return static_cast<Source>(s);
  }
  throw ReadFailure{fmt::format("'{}': unknown source '{}' (none, optical, em, fused)", path, text)};
}

PoseFigures read_pose_figures(const Members& m) {
  PoseFigures f;
  f.served = m.count("served");
  f.ok = m.count("ok");
  f.ok_share = m.number("ok_share");
  f.ok_error_mean_mm = m.number("ok_error_mean_mm");
  f.ok_error_p95_mm = m.number("ok_error_p95_mm");
  f.ok_error_p99_mm = m.number("ok_error_p99_mm");
  f.ok_error_max_mm = m.number("ok_error_max_mm");
  f.ok_above_claim = m.count("ok_above_2mm");
  f.ok_above_bound = m.count("ok_above_bound");
  f.ok_bound_mean_mm = m.number("ok_bound_mean_mm");
  f.ok_excess_max_mm = m.number("ok_excess_max_mm");
  return f;
}

Violation read_violation(const Members& m) {
  Violation v;
  v.mode = read_mode(m.text("mode"), m.path("mode"));
  v.seed = m.count("seed");
  v.tool = m.text("tool");
  v.t_s = m.number("t_s");
  v.error_mm = m.number("error_mm");
  v.bound_mm = m.number("bound_mm");
  v.age_s = m.number("age_s");
  v.source = read_source(m.text("source"), m.path("source"));
  v.flags = static_cast<std::uint32_t>(m.count("flags"));
  v.beyond_claim = m.flag("beyond_claim");
  v.beyond_bound = m.flag("beyond_bound");
  v.reason = m.text("reason");
  return v;
}

ModeFigures read_mode_figures(const Members& m, fusion::FusionMode mode) {
  ModeFigures f;
  f.mode = mode;
  f.all = read_pose_figures(m);
  f.visible = read_pose_figures(m.object("visible"));
  f.occluded = read_pose_figures(m.object("occluded"));
  const Members tools = m.object("tools");
  for (const auto& [name, value] : tools.json().items()) {
    const Members t(value, tools.path(name));
    f.tools.push_back(ToolFigures{name, read_pose_figures(t), read_pose_figures(t.object("occluded")),
                                  read_pose_figures(t.object("visible"))});
  }
  const Members sources = m.object("by_source");
  for (std::size_t s = 0; s < f.by_source.size(); ++s) {
    f.by_source[s] = sources.count(std::string(hybridtrack::to_string(static_cast<Source>(s))).c_str());
  }
  const Members statuses = m.object("by_status");
  for (std::size_t s = 0; s < kStatuses; ++s) {
    f.by_status[s] = statuses.count(std::string(hybridtrack::to_string(static_cast<TrackingStatus>(s))).c_str());
  }
  f.registration_drift = m.count("registration_drift_poses");
  f.samples = m.count("samples");
  f.cost_per_sample_ns = m.number("cost_per_sample_ns");
  f.latency_p50_us = m.number("latency_p50_us");
  f.latency_p99_us = m.number("latency_p99_us");
  f.latency_max_us = m.number("latency_max_us");
  f.violation_count = m.count("violation_count");
  const Json& list = m.at("violations");
  if (!list.is_array()) throw ReadFailure{fmt::format("'{}' is not an array", m.path("violations"))};
  for (std::size_t i = 0; i < list.size(); ++i) {
    f.violations.push_back(read_violation(Members(list[i], fmt::format("{}[{}]", m.path("violations"), i))));
  }
  return f;
}

// ---- printing ----

std::string pct(double share, int decimals = 2) {
  return std::isfinite(share) ? fmt::format("{:.{}f} %", 100.0 * share, decimals) : "-";
}
std::string mm(double v) {
  return std::isfinite(v) ? fmt::format("{:.3f}", v) : "-";
}

/// The figures of the target tool (or, without it, of the last tool).
const ToolFigures* target_tool(const ModeFigures& m) {
  for (const ToolFigures& t : m.tools) {
    if (t.name == kTargetTool) return &t;
  }
  return m.tools.empty() ? nullptr : &m.tools.back();
}

double share_above_bound(const PoseFigures& f) {
  return f.ok > 0 ? static_cast<double>(f.ok_above_bound) / static_cast<double>(f.ok) : kNaN;
}

/// The seeds of a report's worlds, in its order.
std::vector<std::uint64_t> world_seeds(const WorldsReport& report) {
  std::vector<std::uint64_t> seeds;
  seeds.reserve(report.worlds.size());
  for (const WorldEntry& w : report.worlds) seeds.push_back(w.world);
  return seeds;
}

/// "1000-1003" for consecutive seeds, else "1000, 1002, 1005" (shortened past a few).
std::string seeds_text(const std::vector<std::uint64_t>& seeds) {
  if (seeds.empty()) return "none";
  bool consecutive = true;
  for (std::size_t i = 1; i < seeds.size(); ++i) consecutive = consecutive && seeds[i] == seeds[i - 1] + 1;
  if (consecutive) {
    return seeds.size() == 1 ? fmt::format("{}", seeds[0]) : fmt::format("{}-{}", seeds.front(), seeds.back());
  }
  std::string out;
  for (std::size_t i = 0; i < seeds.size() && i < 6; ++i) out += fmt::format("{}{}", i > 0 ? ", " : "", seeds[i]);
  if (seeds.size() > 6) out += fmt::format(", ... {}", seeds.back());
  return out;
}

}  // namespace

// ---- ranges and shards ----

Result<WorldRange> parse_world_range(std::string_view text) {
  const std::size_t dash = text.find('-');
  const std::string_view a = text.substr(0, dash);
  const std::string_view b = dash == std::string_view::npos ? a : text.substr(dash + 1);
  const std::optional<std::uint64_t> first = parse_seed(a), last = parse_seed(b);
  if (!first || !last) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("'{}' is not a range of world seeds A-B (e.g. 1000-1003; {})", text, ranges_text()));
  }
  for (const std::uint64_t s : {*first, *last}) {
    if (!sim::world_split(s)) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("'{}': world seed {} is outside the world ranges ({})", text, s, ranges_text()));
    }
  }
  if (*first > *last) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("'{}': the first world {} is after the last {}", text, *first, *last));
  }
  return WorldRange{*first, *last};
}

Result<Shard> parse_shard(std::string_view text) {
  const std::size_t slash = text.find('/');
  const std::optional<std::uint64_t> index =
      slash == std::string_view::npos ? std::nullopt : parse_seed(text.substr(0, slash));
  const std::optional<std::uint64_t> count =
      slash == std::string_view::npos ? std::nullopt : parse_seed(text.substr(slash + 1));
  if (!index || !count) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("'{}' is not a shard i/N (1 <= i <= N, e.g. 2/8 or ${{SLURM_ARRAY_TASK_ID}}/8)", text));
  }
  if (*count < 1) return fail(ErrorCode::InvalidArgument, fmt::format("'{}': N = {} shards; at least 1", text, *count));
  if (*index < 1 || *index > *count) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("'{}': shard {} is not one of 1..{} (shards count from 1)", text, *index, *count));
  }
  return Shard{*index, *count};
}

std::vector<std::uint64_t> shard_worlds(const WorldRange& range, const Shard& shard) {
  std::vector<std::uint64_t> out;
  if (range.first > range.last || shard.count == 0 || shard.index == 0) return out;
  for (std::uint64_t k = shard.index - 1; k <= range.last - range.first; k += shard.count) {
    out.push_back(range.first + k);
  }
  return out;
}

std::vector<sim::WorldSplit> world_splits(std::span<const std::uint64_t> worlds) {
  bool train = false, test = false;
  for (const std::uint64_t w : worlds) {
    const std::optional<sim::WorldSplit> s = sim::world_split(w);
    train = train || s == sim::WorldSplit::Train;
    test = test || s == sim::WorldSplit::Test;
  }
  std::vector<sim::WorldSplit> out;
  if (train) out.push_back(sim::WorldSplit::Train);
  if (test) out.push_back(sim::WorldSplit::Test);
  return out;
}

std::string splits_label(std::span<const sim::WorldSplit> splits) {
  std::string out;
  for (const sim::WorldSplit s : splits) out += fmt::format("{}{}", out.empty() ? "" : "+", sim::to_string(s));
  return out;
}

// ---- running ----

Result<WorldsReport> run_worlds(const WorldsOptions& options) {
  if (options.worlds.empty()) return fail(ErrorCode::InvalidArgument, "no worlds to run");
  if (!options.calibrate) return fail(ErrorCode::InvalidArgument, "no calibrator for the worlds");
  const auto start = std::chrono::steady_clock::now();
  const std::size_t n = options.worlds.size();
  std::size_t jobs = options.jobs > 0 ? options.jobs : std::max(1u, std::thread::hardware_concurrency());
  jobs = std::min(jobs, n);

  // Each worker takes the next world and writes only its own slot; the lock guards the
  // callbacks, the count of worlds done and the failures.
  std::vector<std::optional<WorldEntry>> entries(n);
  std::vector<std::optional<Error>> failures(n);
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex lock;
  std::size_t done = 0;
  const auto work = [&] {
    while (!stop.load()) {
      const std::size_t i = next.fetch_add(1);
      if (i >= n) return;
      const std::uint64_t world = options.worlds[i];
      std::string warning;
      Result<WorldEntry> entry = run_world(world, options, warning);
      const std::scoped_lock guard(lock);
      if (entry) {
        entries[i] = std::move(*entry);
        if (!warning.empty() && options.warn) options.warn(world, warning);
      } else {
        failures[i] = std::move(entry.error());
        stop.store(true);
      }
      ++done;
      if (options.progress) options.progress(done, n);
    }
  };
  {
    std::vector<std::jthread> workers;
    workers.reserve(jobs);
    for (std::size_t j = 0; j < jobs; ++j) workers.emplace_back(work);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (failures[i]) return std::unexpected(*failures[i]);
  }
  WorldsReport report;
  report.settings = options.settings;
  for (std::size_t i = 0; i < n; ++i) {
    if (!entries[i]) continue;  // not reached: every world ran or one failed
    report.worlds.push_back(std::move(*entries[i]));
  }
  std::sort(report.worlds.begin(), report.worlds.end(),
            [](const WorldEntry& a, const WorldEntry& b) { return a.world < b.world; });
  if (!report.worlds.empty()) report.settings.duration_s = report.worlds.front().duration_s;
  report.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

// ---- totals ----

WorldsTotals compute_totals(const WorldsReport& report) {
  WorldsTotals totals;
  for (const WorldEntry& w : report.worlds) {
    if (w.refused.empty()) {
      ++totals.worlds;
    } else {
      totals.refused.push_back(w.world);
    }
  }
  const auto add = [](SplitTotals& s, const PoseFigures& f, std::uint64_t world) {
    s.served += f.served;
    s.ok += f.ok;
    s.ok_above_claim += f.ok_above_claim;
    s.ok_above_bound += f.ok_above_bound;
    const double share = share_above_bound(f);
    if (!std::isnan(share) &&
        (std::isnan(s.worst_world_above_bound_share) || share > s.worst_world_above_bound_share)) {
      s.worst_world_above_bound_share = share;
      s.worst_world = world;
    }
    if (static_cast<double>(f.ok_above_bound) > kBoundShareLimit * static_cast<double>(f.ok)) {
      ++s.worlds_above_bound_limit;
    }
    s.excess_max_mm = max_present(s.excess_max_mm, f.ok_excess_max_mm);
    s.error_max_mm = max_present(s.error_max_mm, f.ok_error_max_mm);
  };
  const auto fresh = [](std::string name) {
    ScopeTotals s;
    s.name = std::move(name);
    return s;
  };
  const auto add_scope = [&](ScopeTotals& s, const PoseFigures& all, const PoseFigures& visible,
                             const PoseFigures& occluded, std::uint64_t world) {
    add(s.all, all, world);
    add(s.visible, visible, world);
    add(s.occluded, occluded, world);
  };
  for (std::size_t m = 0; m < report.settings.modes.size(); ++m) {
    ModeTotals t;
    t.mode = report.settings.modes[m];
    t.tools_together = fresh("all tools");
    for (const WorldEntry& w : report.worlds) {
      if (m >= w.modes.size()) continue;
      const ModeFigures& f = w.modes[m];
      add_scope(t.tools_together, f.all, f.visible, f.occluded, w.world);
      for (const ToolFigures& tool : f.tools) {
        auto it =
            std::find_if(t.tools.begin(), t.tools.end(), [&](const ScopeTotals& s) { return s.name == tool.name; });
        if (it == t.tools.end()) it = t.tools.insert(t.tools.end(), fresh(tool.name));
        add_scope(*it, tool.all, tool.visible, tool.occluded, w.world);
      }
      t.violation_count += f.violation_count;
      if (f.all.ok_above_claim == 0) ++t.worlds_without_claim_breaks;
      if (!(static_cast<double>(f.all.ok_above_bound) > kBoundShareLimit * static_cast<double>(f.all.ok))) {
        ++t.worlds_within_bound_limit;
      }
      for (const ToolFigures& tool : f.tools) {
        if (tool.name == kTargetTool && tool.visible.ok_share >= kTargetVisibleOkShare) ++t.worlds_target_tool_visible;
      }
    }
    const auto shares = [](ScopeTotals& s) {
      for (SplitTotals* x : {&s.all, &s.visible, &s.occluded}) {
        x->ok_share = x->served > 0 ? static_cast<double>(x->ok) / static_cast<double>(x->served) : kNaN;
      }
    };
    shares(t.tools_together);
    for (ScopeTotals& s : t.tools) shares(s);
    totals.modes.push_back(std::move(t));
  }
  return totals;
}

// ---- merging ----

Result<WorldsReport> merge_worlds_reports(std::span<const WorldsReport> reports, std::span<const std::string> names,
                                          std::vector<std::string>* warnings) {
  if (reports.empty()) return fail(ErrorCode::InvalidArgument, "no shard reports to merge");
  if (names.size() != reports.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} shard reports but {} names for them", reports.size(), names.size()));
  }
  const WorldsSettings& s0 = reports[0].settings;
  const auto modes_text = [](const std::vector<fusion::FusionMode>& modes) {
    std::string out;
    for (const fusion::FusionMode m : modes) out += fmt::format("{}{}", out.empty() ? "" : ",", fusion::to_string(m));
    return out;
  };
  WorldsReport merged;
  merged.settings = s0;
  merged.settings.shard.clear();
  std::map<std::uint64_t, std::size_t> owner;
  for (std::size_t r = 0; r < reports.size(); ++r) {
    const WorldsSettings& s = reports[r].settings;
    const auto differ = [&](const char* what, const std::string& mine, const std::string& first) -> Result<void> {
      if (mine == first) return {};
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("{}: {} {} differs from {}'s {}; shards of one run share their settings", names[r], what,
                              mine, names[0], first));
    };
    for (const Result<void>& check :
         {differ("duration_s", fmt::format("{}", s.duration_s), fmt::format("{}", s0.duration_s)),
          differ("claim_mm", fmt::format("{}", s.claim_mm), fmt::format("{}", s0.claim_mm)),
          differ("bound_margin_mm", fmt::format("{}", s.bound_margin_mm), fmt::format("{}", s0.bound_margin_mm)),
          differ("generator_version", fmt::format("{}", s.generator_version), fmt::format("{}", s0.generator_version)),
          differ("calibration", fmt::format("'{}'", s.calibration), fmt::format("'{}'", s0.calibration)),
          differ("modes", modes_text(s.modes), modes_text(s0.modes))}) {
      if (!check) return std::unexpected(check.error());
    }
    if (s.program_version != s0.program_version && warnings != nullptr) {
      warnings->push_back(fmt::format("{} was written by version {}, {} by {}", names[r], s.program_version, names[0],
                                      s0.program_version));
    }
    merged.settings.max_violations = std::max(merged.settings.max_violations, s.max_violations);
    if (s.range != s0.range) merged.settings.range.clear();
    merged.wall_s += reports[r].wall_s;
    for (const WorldEntry& w : reports[r].worlds) {
      const auto [it, inserted] = owner.emplace(w.world, r);
      if (!inserted) {
        return fail(ErrorCode::InvalidArgument, fmt::format("world {} is in both {} and {}: shards must not overlap",
                                                            w.world, names[it->second], names[r]));
      }
      merged.worlds.push_back(w);
    }
  }
  std::sort(merged.worlds.begin(), merged.worlds.end(),
            [](const WorldEntry& a, const WorldEntry& b) { return a.world < b.world; });
  if (merged.settings.range.empty() && !merged.worlds.empty()) {
    merged.settings.range = fmt::format("{}-{}", merged.worlds.front().world, merged.worlds.back().world);
  }
  // Say so when the shards do not cover their range.
  if (auto range = parse_world_range(merged.settings.range); range && warnings != nullptr) {
    std::vector<std::uint64_t> missing;
    for (std::uint64_t w = range->first; w <= range->last; ++w) {
      if (!owner.contains(w)) missing.push_back(w);
    }
    if (!missing.empty()) {
      warnings->push_back(fmt::format("the shards hold {} of the {} worlds of {}: missing {}", owner.size(),
                                      range->last - range->first + 1, merged.settings.range, seeds_text(missing)));
    }
  }
  return merged;
}

// ---- JSON ----

std::string worlds_report_json(const WorldsReport& report) {
  const WorldsSettings& s = report.settings;
  Json j;
  j["format"] = kFormat;
  j["version"] = kFormatVersion;
  const std::vector<std::uint64_t> seeds = world_seeds(report);
  Json settings;
  settings["range"] = s.range;
  settings["shard"] = s.shard;
  settings["duration_s"] = s.duration_s;
  settings["claim_mm"] = s.claim_mm;
  settings["bound_margin_mm"] = s.bound_margin_mm;
  settings["max_violations"] = s.max_violations;
  settings["generator_version"] = s.generator_version;
  settings["program_version"] = s.program_version;
  settings["calibration"] = s.calibration;
  settings["noise_seed"] = "world + 1";
  Json modes = Json::array();
  for (const fusion::FusionMode m : s.modes) modes.push_back(fusion::to_string(m));
  settings["modes"] = std::move(modes);
  Json splits = Json::array();
  for (const sim::WorldSplit split : world_splits(seeds)) splits.push_back(sim::to_string(split));
  settings["splits"] = std::move(splits);
  j["settings"] = std::move(settings);

  Json worlds = Json::array();
  for (const WorldEntry& w : report.worlds) {
    Json e;
    e["world"] = w.world;
    e["split"] = sim::to_string(w.split);
    e["noise_seed"] = w.noise_seed;
    e["duration_s"] = w.duration_s;
    e["calibration"] = w.calibration;
    e["wall_s"] = w.wall_s;
    if (!w.refused.empty()) e["refused"] = w.refused;
    for (const ModeFigures& m : w.modes) e[std::string(fusion::to_string(m.mode))] = mode_figures_json(m);
    worlds.push_back(std::move(e));
  }
  j["worlds"] = std::move(worlds);

  const WorldsTotals totals = compute_totals(report);
  Json t;
  t["worlds"] = totals.worlds;
  t["refused"] = totals.refused;
  for (const ModeTotals& m : totals.modes) {
    Json mj;
    mj["all_tools"] = scope_totals_json(m.tools_together);
    Json tools = Json::object();
    for (const ScopeTotals& tool : m.tools) tools[tool.name] = scope_totals_json(tool);
    mj["tools"] = std::move(tools);
    mj["violation_count"] = m.violation_count;
    Json targets;
    targets["no_ok_above_2mm"] = m.worlds_without_claim_breaks;
    targets["ok_above_bound_at_most_0.1pct"] = m.worlds_within_bound_limit;
    targets["stylus_visible_ok_share_at_least_90pct"] = m.worlds_target_tool_visible;
    mj["worlds_meeting"] = std::move(targets);
    t[std::string(fusion::to_string(m.mode))] = std::move(mj);
  }
  j["totals"] = std::move(t);
  j["wall_s"] = report.wall_s;
  return j.dump(2) + "\n";
}

Result<WorldsReport> parse_worlds_report_json(std::string_view text, std::string_view name) {
  const Json j = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return fail(ErrorCode::Parse, fmt::format("{}: not JSON", name));
  try {
    const Members top(j, "");
    if (!j.contains("format") || j["format"] != kFormat) {
      return fail(ErrorCode::Parse,
                  fmt::format("{}: not a multi-world guarantee report (its 'format' is not \"{}\")", name, kFormat));
    }
    if (top.count("version") != static_cast<std::uint64_t>(kFormatVersion)) {
      return fail(ErrorCode::Parse, fmt::format("{}: version {} of the report; this program reads version {}", name,
                                                top.count("version"), kFormatVersion));
    }
    WorldsReport r;
    const Members s = top.object("settings");
    r.settings.range = s.text("range");
    r.settings.shard = s.text("shard");
    r.settings.duration_s = s.number("duration_s");
    r.settings.claim_mm = s.number("claim_mm");
    r.settings.bound_margin_mm = s.number("bound_margin_mm");
    r.settings.max_violations = static_cast<std::size_t>(s.count("max_violations"));
    r.settings.generator_version = static_cast<int>(s.count("generator_version"));
    r.settings.program_version = s.text("program_version");
    r.settings.calibration = s.text("calibration");
    const Json& modes = s.at("modes");
    if (!modes.is_array()) throw ReadFailure{"'settings.modes' is not an array"};
    r.settings.modes.clear();
    for (const Json& m : modes) {
      if (!m.is_string()) throw ReadFailure{fmt::format("'settings.modes' holds {}", m.dump())};
      r.settings.modes.push_back(read_mode(m.get<std::string>(), "settings.modes"));
    }
    const Json& worlds = top.at("worlds");
    if (!worlds.is_array()) throw ReadFailure{"'worlds' is not an array"};
    for (std::size_t i = 0; i < worlds.size(); ++i) {
      const Members w(worlds[i], fmt::format("worlds[{}]", i));
      WorldEntry e;
      e.world = w.count("world");
      const std::optional<sim::WorldSplit> split = sim::world_split(e.world);
      if (!split)
        throw ReadFailure{fmt::format("'{}': world seed {} is outside the world ranges ({})", w.path("world"), e.world,
                                      ranges_text())};
      e.split = *split;
      if (w.text("split") != sim::to_string(e.split)) {
        throw ReadFailure{fmt::format("'{}': world {} is in the {} range, not '{}'", w.path("split"), e.world,
                                      sim::to_string(e.split), w.text("split"))};
      }
      e.noise_seed = w.count("noise_seed");
      e.duration_s = w.number("duration_s");
      e.calibration = w.text("calibration");
      e.wall_s = w.number("wall_s");
      if (w.has("refused")) {
        e.refused = w.text("refused");
        r.worlds.push_back(std::move(e));
        continue;
      }
      for (const fusion::FusionMode m : r.settings.modes) {
        const std::string key(fusion::to_string(m));
        e.modes.push_back(read_mode_figures(w.object(key.c_str()), m));
      }
      r.worlds.push_back(std::move(e));
    }
    r.wall_s = top.number("wall_s");
    return r;
  } catch (const ReadFailure& f) {
    return fail(ErrorCode::Parse, fmt::format("{}: {}", name, f.message));
  }
}

// ---- printing ----

std::string format_worlds_report(const WorldsReport& report, std::size_t listed) {
  const WorldsSettings& s = report.settings;
  const WorldsTotals totals = compute_totals(report);
  const std::vector<std::uint64_t> seeds = world_seeds(report);
  const std::string splits = splits_label(world_splits(seeds));
  std::string out;
  out += fmt::format(
      "guarantee over {} world{} ({}: {}{}), {:.0f} s each, noise seed world + 1; claim {:g} mm, bound "
      "margin {:g} mm\n",
      report.worlds.size(), report.worlds.size() == 1 ? "" : "s", splits.empty() ? "none" : splits, seeds_text(seeds),
      s.shard.empty() ? "" : fmt::format("; shard {}", s.shard), s.duration_s, s.claim_mm, s.bound_margin_mm);
  out += fmt::format("calibration: {}\n\n", s.calibration);

  // Per world, the modes side by side.
  const std::size_t nm = s.modes.size();
  const std::string tool_label = fmt::format("{} vis/occ Ok", kTargetTool);
  std::string head1 = fmt::format("  {:<6} {:<5}", "", ""), head2 = fmt::format("  {:<6} {:<5}", "world", "split");
  for (std::size_t m = 0; m < nm; ++m) {
    head1 += fmt::format(" | {:<67}", fusion::to_string(s.modes[m]));
    head2 += fmt::format(" | {:>8} {:>7} {:>7} {:>9} {:>8} {:>23}", "Ok", "> 2 mm", "> bound", "> bd/Ok", "max mm",
                         tool_label);
  }
  out += head1 + "\n" + head2 + "\n";
  for (const WorldEntry& w : report.worlds) {
    std::string row = fmt::format("  {:<6} {:<5}", w.world, sim::to_string(w.split));
    if (!w.refused.empty()) {
      out += row + " | refused: " + w.refused + "\n";
      continue;
    }
    for (std::size_t m = 0; m < nm; ++m) {
      if (m >= w.modes.size()) continue;
      const ModeFigures& f = w.modes[m];
      const ToolFigures* t = target_tool(f);
      const std::string tool =
          t == nullptr ? "-" : fmt::format("{} / {}", pct(t->visible.ok_share, 1), pct(t->occluded.ok_share, 1));
      row += fmt::format(" | {:>8} {:>7} {:>7} {:>9} {:>8} {:>23}", pct(f.all.ok_share, 1), f.all.ok_above_claim,
                         f.all.ok_above_bound, pct(share_above_bound(f.all), 3), mm(f.all.ok_error_max_mm), tool);
    }
    out += row + "\n";
  }

  // Totals: per scope, per figure, the modes side by side, each all / visible / occluded.
  out += fmt::format("\ntotals over {} world{}", totals.worlds, totals.worlds == 1 ? "" : "s");
  out += "\n" + fmt::format("  {:<36}", "");
  for (std::size_t m = 0; m < nm; ++m) out += fmt::format(" | {:<29}", fusion::to_string(s.modes[m]));
  out += "\n" + fmt::format("  {:<36}", "");
  for (std::size_t m = 0; m < nm; ++m) out += fmt::format(" | {:>9} {:>9} {:>9}", "all", "visible", "occluded");
  out += "\n";
  const auto scope_rows = [&](std::size_t scope) {
    // scope 0: every tool; k + 1: tool k of the first mode's list.
    const auto get = [&](const ModeTotals& t) -> const ScopeTotals* {
      if (scope == 0) return &t.tools_together;
      const std::string& name = totals.modes[0].tools[scope - 1].name;
      for (const ScopeTotals& x : t.tools) {
        if (x.name == name) return &x;
      }
      return nullptr;
    };
    out += fmt::format("  {}\n", get(totals.modes[0])->name);
    const auto line = [&](const std::string& label, auto cell) {
      std::string row = fmt::format("    {:<34}", label);
      for (const ModeTotals& t : totals.modes) {
        const ScopeTotals* x = get(t);
        if (x == nullptr) {
          row += fmt::format(" | {:>9} {:>9} {:>9}", "-", "-", "-");
          continue;
        }
        row += fmt::format(" | {:>9} {:>9} {:>9}", cell(x->all), cell(x->visible), cell(x->occluded));
      }
      out += row + "\n";
    };
    line("Ok share", [](const SplitTotals& x) { return pct(x.ok_share); });
    line(fmt::format("Ok poses > {:g} mm", s.claim_mm),
         [](const SplitTotals& x) { return fmt::format("{}", x.ok_above_claim); });
    line("Ok poses > bound", [](const SplitTotals& x) { return fmt::format("{}", x.ok_above_bound); });
    line("worst world's share > bound", [](const SplitTotals& x) { return pct(x.worst_world_above_bound_share, 3); });
    line("  (that world)", [](const SplitTotals& x) {
      return std::isnan(x.worst_world_above_bound_share) ? std::string("-") : fmt::format("{}", x.worst_world);
    });
    line(fmt::format("worlds > {:g} % Ok beyond bound", 100.0 * kBoundShareLimit),
         [](const SplitTotals& x) { return fmt::format("{}", x.worlds_above_bound_limit); });
    line("worst excess (error - bound) / mm", [](const SplitTotals& x) { return mm(x.excess_max_mm); });
    line("max Ok error / mm", [](const SplitTotals& x) { return mm(x.error_max_mm); });
  };
  if (!totals.modes.empty()) {
    scope_rows(0);
    for (std::size_t k = 0; k < totals.modes[0].tools.size(); ++k) scope_rows(k + 1);
  }

  // The worst violations of each mode.
  std::string counts;
  for (const ModeTotals& t : totals.modes) {
    counts += fmt::format("{}{} {}", counts.empty() ? "" : ", ", fusion::to_string(t.mode), t.violation_count);
  }
  out += fmt::format(
      "\nviolations (Ok poses beyond {:g} mm or their bound): {}; the JSON lists the worst {} per world "
      "and mode\n",
      s.claim_mm, counts, s.max_violations);
  for (std::size_t m = 0; m < nm; ++m) {
    std::vector<std::pair<std::uint64_t, const Violation*>> all;
    for (const WorldEntry& w : report.worlds) {
      if (m >= w.modes.size()) continue;
      for (const Violation& v : w.modes[m].violations) all.emplace_back(w.world, &v);
    }
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
      if (a.second->error_mm != b.second->error_mm) return a.second->error_mm > b.second->error_mm;
      return a.first < b.first;
    });
    if (all.empty()) continue;
    out += fmt::format("  {}: the worst {} of {}\n", fusion::to_string(s.modes[m]), std::min(listed, all.size()),
                       totals.modes[m].violation_count);
    out += fmt::format("    {:<6} {:<10} {:>9} {:>10} {:>10} {:<8} {}\n", "world", "tool", "t / s", "error / mm",
                       "bound / mm", "source", "reason");
    for (std::size_t i = 0; i < all.size() && i < listed; ++i) {
      const Violation& v = *all[i].second;
      out += fmt::format("    {:<6} {:<10} {:>9.3f} {:>10.3f} {:>10} {:<8} {}\n", all[i].first, v.tool, v.t_s,
                         v.error_mm, mm(v.bound_mm), hybridtrack::to_string(v.source), v.reason);
    }
  }

  // Worlds meeting each target.
  if (!totals.refused.empty()) {
    out += fmt::format("\nrefused (no calibration could be made, not run): {} world{}:",
                       totals.refused.size(), totals.refused.size() == 1 ? "" : "s");
    for (const std::uint64_t w : totals.refused) out += fmt::format(" {}", w);
    out += "\n";
  }
  out += fmt::format("\nworlds meeting each target (of {})", totals.worlds);
  out += fmt::format("\n  {:<44}", "");
  for (const ModeTotals& t : totals.modes) out += fmt::format(" {:>12}", fusion::to_string(t.mode));
  out += "\n";
  const auto target = [&](const std::string& label, auto get) {
    std::string row = fmt::format("  {:<44}", label);
    for (const ModeTotals& t : totals.modes) row += fmt::format(" {:>12}", get(t));
    out += row + "\n";
  };
  target(fmt::format("0 Ok > {:g} mm", s.claim_mm), [](const ModeTotals& t) { return t.worlds_without_claim_breaks; });
  target(fmt::format("<= {:g} % of Ok poses beyond their bound", 100.0 * kBoundShareLimit),
         [](const ModeTotals& t) { return t.worlds_within_bound_limit; });
  target(fmt::format("{} visible Ok share >= {:g} %", kTargetTool, 100.0 * kTargetVisibleOkShare),
         [](const ModeTotals& t) { return t.worlds_target_tool_visible; });
  // No padding at the ends of lines.
  std::string trimmed;
  trimmed.reserve(out.size());
  for (const char c : out) {
    if (c == '\n') {
      while (!trimmed.empty() && trimmed.back() == ' ') trimmed.pop_back();
    }
    trimmed.push_back(c);
  }
  return trimmed;
}

}  // namespace hybridtrack::experiments
