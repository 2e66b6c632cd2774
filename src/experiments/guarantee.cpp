#include "hybridtrack/experiments/guarantee.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "hybridtrack/core/numbers.hpp"
#include "hybridtrack/core/statistics.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/sim/world.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"

namespace hybridtrack::experiments {
namespace {

/// Served poses of one kind, as they come.
struct Accumulator {
  std::uint64_t served = 0, ok = 0, above_claim = 0, above_bound = 0;
  double bound_sum = 0.0;
  double excess_max = -std::numeric_limits<double>::infinity();
  std::vector<double> errors;  ///< of the Ok poses (mm)

  void add(const fusion::ToolPose& p, double error_mm, double claim_mm, double margin_mm) {
    ++served;
    if (p.status != TrackingStatus::Ok) return;
    ++ok;
    errors.push_back(error_mm);
    bound_sum += p.error_bound_mm;
    excess_max = std::max(excess_max, error_mm - p.error_bound_mm);
    if (error_mm > claim_mm) ++above_claim;
    if (error_mm > p.error_bound_mm + margin_mm) ++above_bound;
  }

  [[nodiscard]] PoseFigures figures() const {
    PoseFigures f;
    f.served = served;
    f.ok = ok;
    f.ok_share = served > 0 ? static_cast<double>(ok) / static_cast<double>(served) : kNaN;
    f.ok_above_claim = above_claim;
    f.ok_above_bound = above_bound;
    if (errors.empty()) {
      f.ok_error_mean_mm = f.ok_error_p95_mm = f.ok_error_p99_mm = f.ok_error_max_mm = f.ok_bound_mean_mm = kNaN;
      f.ok_excess_max_mm = kNaN;
      return f;
    }
    const Summary s = summarize(errors);
    f.ok_error_mean_mm = s.mean;
    f.ok_error_max_mm = s.max;
    f.ok_error_p95_mm = percentile(errors, 95.0);
    f.ok_error_p99_mm = percentile(errors, 99.0);
    f.ok_bound_mean_mm = bound_sum / static_cast<double>(ok);
    f.ok_excess_max_mm = excess_max;
    return f;
  }
};

/// A violation as the per-sample loop records it: its tool by index, no name and no reason
/// (those are added once, at the end), so recording one allocates nothing.
struct Candidate {
  Violation v;
  std::size_t tool = 0;
};

/// Worse first: larger error, then earlier seed, time, tool.
bool worse(const Candidate& a, const Candidate& b) {
  if (a.v.error_mm != b.v.error_mm) return a.v.error_mm > b.v.error_mm;
  if (a.v.seed != b.v.seed) return a.v.seed < b.v.seed;
  if (a.v.t_s != b.v.t_s) return a.v.t_s < b.v.t_s;
  return a.tool < b.tool;
}

/// The worst `capacity` violations of a mode, as a heap whose front is the least bad kept.
/// Storage is reserved once; a kept entry is overwritten in place.
class ViolationList {
 public:
  explicit ViolationList(std::size_t capacity) : capacity_(capacity) { kept_.reserve(capacity); }

  /// Whether a violation of this error (mm) would be kept (cheap; call before filling one in).
  [[nodiscard]] bool wants(double error_mm) const {
    return kept_.size() < capacity_ || (capacity_ > 0 && error_mm > kept_.front().v.error_mm);
  }
  /// The slot to fill in for a violation `wants` accepted; then call `commit`.
  Candidate& slot() {
    if (kept_.size() < capacity_) return kept_.emplace_back();
    std::pop_heap(kept_.begin(), kept_.end(), worse);
    return kept_.back();
  }
  void commit() { std::push_heap(kept_.begin(), kept_.end(), worse); }

  /// The kept violations, worst first, with their tool names and reasons.
  [[nodiscard]] std::vector<Violation> finish(const std::vector<std::string>& tool_names, double claim_mm) && {
    std::sort(kept_.begin(), kept_.end(), worse);
    std::vector<Violation> out;
    out.reserve(kept_.size());
    for (Candidate& c : kept_) {
      Violation& v = out.emplace_back(std::move(c.v));
      v.tool = tool_names[c.tool];
      v.reason =
          violation_reason(v.beyond_claim, v.beyond_bound, claim_mm, (v.flags & fusion::kFlagOccluded) != 0, v.age_s);
    }
    return out;
  }

 private:
  std::size_t capacity_;
  std::vector<Candidate> kept_;
};

struct ModeRun {
  explicit ModeRun(std::size_t max_violations) : violations(max_violations) {}
  Accumulator all, occluded, visible;
  std::vector<Accumulator> tools, tools_occluded, tools_visible;
  std::uint64_t violation_count = 0;
  ViolationList violations;
  std::array<std::uint64_t, 4> by_source{};
  std::array<std::uint64_t, 8> by_status{};
  std::uint64_t samples = 0, drift = 0;
  double engine_ns = 0.0;
  std::vector<double> latency_us;
};

}  // namespace

std::string violation_reason(bool beyond_claim, bool beyond_bound, double claim_mm, bool occluded, double age_s) {
  std::string out = beyond_claim && beyond_bound ? fmt::format("beyond {:g} mm and its bound", claim_mm)
                    : beyond_claim               ? fmt::format("beyond {:g} mm", claim_mm)
                                                 : std::string("beyond its bound");
  if (occluded) out += fmt::format("; occluded, age {:.2f} s", age_s);
  return out;
}

Result<GuaranteeReport> run_guarantee(const sim::Scene& scene, const field::Calibration& calibration,
                                      const GuaranteeOptions& options) {
  if (options.seeds.empty()) return fail(ErrorCode::InvalidArgument, "no seeds to run");
  if (options.modes.empty()) return fail(ErrorCode::InvalidArgument, "no fusion modes to run");
  if (!(std::isfinite(options.duration_s) && options.duration_s >= 0.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("duration {} s is not finite and >= 0", options.duration_s));
  }
  GuaranteeReport report;
  report.scenario = scene.name;
  report.seeds = options.seeds;
  report.duration_s = options.duration_s > 0.0 ? std::min(options.duration_s, scene.duration_s) : scene.duration_s;
  report.claim_mm = options.claim_mm;
  report.bound_margin_mm = options.bound_margin_mm;

  std::vector<ModeRun> runs;
  runs.reserve(options.modes.size());
  for (std::size_t m = 0; m < options.modes.size(); ++m) runs.emplace_back(options.max_violations);
  std::vector<std::string> tool_names;
  const std::size_t total_runs = options.seeds.size() * options.modes.size();
  std::size_t run_number = 0;
  std::vector<Sample> samples;
  for (const std::uint64_t seed : options.seeds) {
    sim::Scene seeded = scene;
    seeded.seed = seed;
    auto world = sim::SimulatedWorld::create(std::move(seeded));
    if (!world) return std::unexpected(world.error().with_context(fmt::format("seed {}", seed)));
    auto session = simdevices::make_sim_session(*world);
    if (!session) return std::unexpected(session.error());
    if (tool_names.empty()) {
      for (const ToolDefinition& t : session->tools) tool_names.push_back(t.name);
      for (ModeRun& r : runs) {
        r.tools.resize(tool_names.size());
        r.tools_occluded.resize(tool_names.size());
        r.tools_visible.resize(tool_names.size());
      }
    }
    // The devices' output once; every mode sees the same samples.
    samples.clear();
    {
      simdevices::SimulatedStream stream(*world, report.duration_s);
      Sample s;
      while (stream.next(s)) samples.push_back(s);
    }
    const Pose T_opt_world = world->scene().T_world_opt.inverse();

    for (std::size_t m = 0; m < options.modes.size(); ++m) {
      const fusion::FusionMode mode = options.modes[m];
      fusion::EngineOptions engine_options = simdevices::default_engine_options(*world, calibration, mode);
      if (options.tweak) options.tweak(mode, engine_options);
      auto engine = fusion::FusionEngine::create(session->tools, calibration, engine_options);
      if (!engine) return std::unexpected(engine.error());
      ModeRun& run = runs[m];
      const std::optional<std::size_t> ref = engine_options.reference_tool;
      std::size_t next_progress = 0;
      for (std::size_t i = 0; i < samples.size(); ++i) {
        if (options.progress && i >= next_progress) {
          options.progress(run_number, total_runs, static_cast<double>(i) / static_cast<double>(samples.size()));
          next_progress = i + samples.size() / 50 + 1;
        }
        Sample sample = samples[i];
        if (options.mutate && !options.mutate(seed, sample)) continue;
        const auto t0 = std::chrono::steady_clock::now();
        const std::span<const fusion::ToolPose> poses = engine->push(sample);
        const auto t1 = std::chrono::steady_clock::now();
        const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count();
        run.engine_ns += ns;
        ++run.samples;
        if (poses.empty()) continue;
        run.latency_us.push_back(ns / 1000.0);
        // Truth at the poses' time.
        const double t = poses[0].t_s;
        Pose T_ref_opt_true;
        if (ref) T_ref_opt_true = (T_opt_world * world->T_world_tool(session->scene_tool[*ref], t)).inverse();
        for (std::size_t k = 0; k < poses.size(); ++k) {
          const fusion::ToolPose& p = poses[k];
          Pose T_true = T_opt_world * world->T_world_tool(session->scene_tool[k], t);
          if (ref && k != *ref) T_true = T_ref_opt_true * T_true;
          const double error = (p.T_ref_tool.translation() - T_true.translation()).norm();
          const bool occluded = (p.flags & fusion::kFlagOccluded) != 0;
          if (options.on_pose) options.on_pose(mode, seed, p, error);
          run.all.add(p, error, options.claim_mm, options.bound_margin_mm);
          run.tools[k].add(p, error, options.claim_mm, options.bound_margin_mm);
          if (occluded) {
            run.occluded.add(p, error, options.claim_mm, options.bound_margin_mm);
            run.tools_occluded[k].add(p, error, options.claim_mm, options.bound_margin_mm);
          } else {
            run.visible.add(p, error, options.claim_mm, options.bound_margin_mm);
            run.tools_visible[k].add(p, error, options.claim_mm, options.bound_margin_mm);
          }
          if (p.status == TrackingStatus::Ok) {
            const bool beyond_claim = error > options.claim_mm;
            const bool beyond_bound = error > p.error_bound_mm + options.bound_margin_mm;
            if (beyond_claim || beyond_bound) {
              ++run.violation_count;
              if (run.violations.wants(error)) {
                Candidate& c = run.violations.slot();
                c.tool = k;
                Violation& v = c.v;
                v.mode = mode;
                v.seed = seed;
                v.t_s = p.t_s;
                v.error_mm = error;
                v.bound_mm = p.error_bound_mm;
                v.age_s = p.age_s;
                v.source = p.source;
                v.flags = p.flags;
                v.beyond_claim = beyond_claim;
                v.beyond_bound = beyond_bound;
                run.violations.commit();
              }
            }
          }
          ++run.by_source[static_cast<std::size_t>(p.source)];
          ++run.by_status[std::min<std::size_t>(static_cast<std::size_t>(p.status), 7)];
          if (p.flags & fusion::kFlagRegistrationDrift) ++run.drift;
        }
      }
      ++run_number;
    }
  }

  for (std::size_t m = 0; m < options.modes.size(); ++m) {
    ModeRun& run = runs[m];
    ModeFigures f;
    f.mode = options.modes[m];
    f.all = run.all.figures();
    f.occluded = run.occluded.figures();
    f.visible = run.visible.figures();
    for (std::size_t k = 0; k < tool_names.size(); ++k) {
      f.tools.push_back(ToolFigures{tool_names[k], run.tools[k].figures(), run.tools_occluded[k].figures(),
                                    run.tools_visible[k].figures()});
    }
    f.violation_count = run.violation_count;
    f.violations = std::move(run.violations).finish(tool_names, options.claim_mm);
    f.by_source = run.by_source;
    f.by_status = run.by_status;
    f.samples = run.samples;
    f.cost_per_sample_ns = run.samples > 0 ? run.engine_ns / static_cast<double>(run.samples) : kNaN;
    if (!run.latency_us.empty()) {
      f.latency_p50_us = percentile(run.latency_us, 50.0);
      f.latency_p99_us = percentile(run.latency_us, 99.0);
      f.latency_max_us = *std::max_element(run.latency_us.begin(), run.latency_us.end());
    }
    f.registration_drift = run.drift;
    report.modes.push_back(std::move(f));
  }
  return report;
}

}  // namespace hybridtrack::experiments
