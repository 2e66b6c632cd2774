#pragma once
/// Multi-world guarantee reports made up for tests of totals, merging and the JSON format:
/// every figure is drawn from the world's seed, so two calls for one world agree.
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "hybridtrack/experiments/world_guarantee.hpp"

namespace hybridtrack::testing {

/// Figures of one set of poses: `ok` of `served` Ok, `above_bound` of them beyond their bound.
inline experiments::PoseFigures synthetic_figures(std::uint64_t served, std::uint64_t ok, std::uint64_t above_claim,
                                                  std::uint64_t above_bound, double max_mm) {
  experiments::PoseFigures f;
  f.served = served;
  f.ok = ok;
  f.ok_share =
      served > 0 ? static_cast<double>(ok) / static_cast<double>(served) : std::numeric_limits<double>::quiet_NaN();
  f.ok_error_mean_mm = max_mm / 7.0;
  f.ok_error_p95_mm = max_mm / 3.0;
  f.ok_error_p99_mm = max_mm / 2.0;
  f.ok_error_max_mm = ok > 0 ? max_mm : std::numeric_limits<double>::quiet_NaN();
  f.ok_above_claim = above_claim;
  f.ok_above_bound = above_bound;
  f.ok_bound_mean_mm = 1.25;
  f.ok_excess_max_mm = ok > 0 ? max_mm - 1.5 : std::numeric_limits<double>::quiet_NaN();
  return f;
}

/// World `world`: two tools (Reference, Stylus), both modes; the fused mode has `w % 3`
/// violations listed, the arbitration 2, with counts beyond them.
inline experiments::WorldEntry synthetic_world(std::uint64_t world) {
  experiments::WorldEntry e;
  e.world = world;
  e.split = *sim::world_split(world);
  e.noise_seed = experiments::world_noise_seed(world);
  e.duration_s = 130.0;
  e.calibration = "cached in /tmp/x";
  e.wall_s = 1.5;
  const std::uint64_t k = world % 17;
  for (const fusion::FusionMode mode : {fusion::FusionMode::Arbitration, fusion::FusionMode::Fused}) {
    const bool fused = mode == fusion::FusionMode::Fused;
    experiments::ModeFigures m;
    m.mode = mode;
    const std::uint64_t ok = fused ? 9000 + 10 * k : 8000 + 10 * k;
    const std::uint64_t above_bound = fused ? k % 3 : 40 + k;
    m.all = synthetic_figures(10000, ok, fused ? k % 2 : 30 + k, above_bound, 1.0 + 0.1 * static_cast<double>(k));
    m.visible = synthetic_figures(9000, fused ? ok - 500 : ok - 100, 0, fused ? 0 : 10, 0.8);
    m.occluded = synthetic_figures(1000, fused ? 500 : 100, fused ? k % 2 : 30 + k, fused ? k % 3 : 30 + k,
                                   1.0 + 0.1 * static_cast<double>(k));
    m.tools.push_back(experiments::ToolFigures{"Reference", synthetic_figures(5000, 4990, 0, 0, 0.5),
                                               synthetic_figures(0, 0, 0, 0, 0.0),
                                               synthetic_figures(5000, 4990, 0, 0, 0.5)});
    m.tools.push_back(experiments::ToolFigures{
        "Stylus", synthetic_figures(5000, ok - 4990, 0, above_bound, 1.0 + 0.1 * static_cast<double>(k)),
        synthetic_figures(1000, fused ? 500 : 100, 0, above_bound, 1.0),
        synthetic_figures(4000, fused ? 3900 - 20 * k : 3500, 0, 0, 0.9)});
    m.by_source = {1, 2, 3, fused ? 4u : 0u};
    m.by_status[1] = ok;
    m.by_status[2] = 10000 - ok;
    m.samples = 20000;
    m.cost_per_sample_ns = 900.0 + static_cast<double>(k);
    m.latency_p50_us = 1.0;
    m.latency_p99_us = 2.0;
    m.latency_max_us = std::numeric_limits<double>::quiet_NaN();
    m.registration_drift = k;
    const std::size_t listed = fused ? world % 3 : 2;
    m.violation_count = listed + (fused ? 0 : 50);
    for (std::size_t i = 0; i < listed; ++i) {
      experiments::Violation v;
      v.mode = mode;
      v.seed = e.noise_seed;
      v.tool = "Stylus";
      v.t_s = 62.0 + static_cast<double>(i) + 0.001 * static_cast<double>(k);
      v.error_mm = 3.0 - 0.25 * static_cast<double>(i) + 0.01 * static_cast<double>(k);
      v.bound_mm = 1.5;
      v.age_s = i % 2 == 0 ? 0.0 : std::numeric_limits<double>::infinity();
      v.source = i % 2 == 0 ? Source::Fused : Source::Em;
      v.flags = i % 2 == 0 ? 0u : 1u;
      v.beyond_claim = true;
      v.beyond_bound = true;
      v.reason = experiments::violation_reason(true, true, 2.0, i % 2 == 1, 0.5);
      m.violations.push_back(v);
    }
    e.modes.push_back(std::move(m));
  }
  return e;
}

/// A report of the given worlds (ascending), as a run of the range `range` would write.
inline experiments::WorldsReport synthetic_report(const std::vector<std::uint64_t>& worlds, const std::string& range,
                                                  const std::string& shard = "") {
  experiments::WorldsReport r;
  r.settings.range = range;
  r.settings.shard = shard;
  r.settings.duration_s = 130.0;
  r.settings.program_version = "0.1.0";
  r.settings.calibration = "start-up (poly)";
  for (const std::uint64_t w : worlds) r.worlds.push_back(synthetic_world(w));
  r.wall_s = 1.5 * static_cast<double>(worlds.size());
  return r;
}

}  // namespace hybridtrack::testing
