#pragma once
/// The guarantee benchmark over many generated rooms (`hybridtrack bench guarantee --worlds
/// A-B`): each world `world:N` (sim/world_family.hpp) is loaded, calibrated as `run` would
/// calibrate it, and run through `run_guarantee` with one noise seed, N + 1, in both fusion
/// modes; worlds run side by side on worker threads, each with its own scene, devices and
/// engines. A run can be one shard of the range (Slurm job arrays); shard reports merge into
/// the report of a single run over the same worlds, and the totals are always recomputed
/// from the per-world figures, so a merge prints exactly what one run would.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/experiments/guarantee.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/sim/scene.hpp"
#include "hybridtrack/sim/world_family.hpp"

namespace hybridtrack::experiments {

/// World seeds `first`..`last`, both included.
struct WorldRange {
  std::uint64_t first = 0;
  std::uint64_t last = 0;
};

/// Shard `index` of `count` (1-based): the worlds whose position in the range (from 0) is
/// congruent to index - 1 modulo count.
struct Shard {
  std::uint64_t index = 1;
  std::uint64_t count = 1;
};

/// Parses "A-B" or "A" (one world). Fails naming the text on bad syntax, A > B, or a seed
/// outside the train (1-999) and test (1000-1999) ranges.
[[nodiscard]] Result<WorldRange> parse_world_range(std::string_view text);

/// Parses "i/N". Fails naming the text on bad syntax, N < 1, i < 1 or i > N.
[[nodiscard]] Result<Shard> parse_shard(std::string_view text);

/// The worlds of `range` in `shard`, ascending. The shards 1..N of a range partition it.
[[nodiscard]] std::vector<std::uint64_t> shard_worlds(const WorldRange& range, const Shard& shard);

/// The splits the worlds belong to, train before test, each once (seeds outside both are
/// skipped).
[[nodiscard]] std::vector<sim::WorldSplit> world_splits(std::span<const std::uint64_t> worlds);

/// "train", "test" or "train+test" (empty for no split).
[[nodiscard]] std::string splits_label(std::span<const sim::WorldSplit> splits);

/// The noise seed a world is run with: world + 1 (as issue 21's first measurement ran them).
[[nodiscard]] constexpr std::uint64_t world_noise_seed(std::uint64_t world) {
  return world + 1;
}

/// A world's calibration and a line saying where it came from.
struct WorldCalibration {
  field::Calibration calibration;
  std::string origin;   ///< e.g. "cached in DIR"
  std::string warning;  ///< non-empty: worth telling (the cache could not be written)
};

/// Calibrates the scene of `scenario` ("world:N"). Called from several threads at once, each
/// with its own world: it must be safe so.
using WorldCalibrator = std::function<Result<WorldCalibration>(const sim::Scene& scene, const std::string& scenario)>;

/// Settings of a multi-world run; a merge refuses shards whose settings differ (except
/// `program_version`, which it warns about, `shard` and `jobs`).
struct WorldsSettings {
  std::string range;                ///< "A-B" as asked (a merge of different ranges: min-max)
  std::string shard;                ///< "i/N", empty for the whole range, "merged" after a merge
  double duration_s = 0.0;          ///< run length per world (s); 0 asks for the whole world
  double claim_mm = 2.0;            ///< the paper's claim (mm)
  double bound_margin_mm = 0.0;     ///< an Ok pose breaks its bound above bound + this (mm)
  std::size_t max_violations = 50;  ///< violations listed per world and mode
  int generator_version = sim::kWorldGeneratorVersion;
  std::string program_version;  ///< the program that ran it
  std::string calibration;      ///< how worlds were calibrated, e.g. "start-up (poly)"
  std::vector<fusion::FusionMode> modes{fusion::FusionMode::Arbitration, fusion::FusionMode::Fused};
};

/// One world's figures.
struct WorldEntry {
  std::uint64_t world = 0;
  sim::WorldSplit split = sim::WorldSplit::Test;
  std::uint64_t noise_seed = 0;
  double duration_s = 0.0;         ///< what was run (s)
  std::string calibration;         ///< where its calibration came from
  double wall_s = 0.0;             ///< calibration and run (s, wall)
  std::vector<ModeFigures> modes;  ///< in `WorldsSettings::modes` order; empty when refused
  /// Non-empty: the world's calibration could not be made (why), so it was not run, as a
  /// real run refuses to start without one. Counted apart, never in the figures.
  std::string refused;
};

/// What a multi-world run (or a merge of shards) measured, worlds ascending.
struct WorldsReport {
  WorldsSettings settings;
  std::vector<WorldEntry> worlds;
  double wall_s = 0.0;  ///< the run's wall time (s; a merge: the sum of its parts')
};

/// Settings of `run_worlds`.
struct WorldsOptions {
  std::vector<std::uint64_t> worlds;  ///< seeds to run, each a train or test seed
  WorldsSettings settings;            ///< copied into the report; duration, claim, margin, modes used
  std::size_t jobs = 0;               ///< worker threads; 0: std::thread::hardware_concurrency()
  WorldCalibrator calibrate;          ///< required
  /// Called after each world with (worlds done, worlds); serialised by the runner. May be empty.
  std::function<void(std::size_t, std::size_t)> progress;
  /// Called after each world with its calibration's warning, when it has one; serialised. May be empty.
  std::function<void(std::uint64_t world, const std::string&)> warn;
};

/// Runs every world (see the file comment). A world whose calibration fails is entered as
/// refused (`WorldEntry::refused`) and the run goes on. Fails naming the world whose scene or
/// run failed (the other workers stop taking worlds), or on an empty list or calibrator.
[[nodiscard]] Result<WorldsReport> run_worlds(const WorldsOptions& options);

/// The share of Ok poses above their bound that counts a world against the bound target.
inline constexpr double kBoundShareLimit = 0.001;
/// The tool and Ok share of the visible-time target.
inline constexpr std::string_view kTargetTool = "Stylus";
inline constexpr double kTargetVisibleOkShare = 0.90;

/// Totals of one set of poses (all, visible or occluded) over the worlds.
struct SplitTotals {
  std::uint64_t served = 0;
  std::uint64_t ok = 0;
  double ok_share = std::numeric_limits<double>::quiet_NaN();  ///< ok / served (NaN with none served)
  std::uint64_t ok_above_claim = 0;
  std::uint64_t ok_above_bound = 0;
  double worst_world_above_bound_share =
      std::numeric_limits<double>::quiet_NaN();  ///< max over worlds of ok_above_bound / ok (NaN: no Ok)
  std::uint64_t worst_world = 0;                 ///< that world's seed
  std::size_t worlds_above_bound_limit = 0;      ///< worlds whose share > kBoundShareLimit
  double excess_max_mm =
      std::numeric_limits<double>::quiet_NaN();  ///< max of true error - bound over the Ok poses (mm; NaN: no Ok)
  double error_max_mm = std::numeric_limits<double>::quiet_NaN();  ///< max true error of an Ok pose (mm; NaN: no Ok)
};

/// One tool's totals (or all tools').
struct ScopeTotals {
  std::string name;  ///< tool name; "all tools" for every tool
  SplitTotals all, visible, occluded;
};

/// One mode's totals and how many worlds meet each target.
struct ModeTotals {
  fusion::FusionMode mode = fusion::FusionMode::Fused;
  ScopeTotals tools_together;                   ///< every tool
  std::vector<ScopeTotals> tools;               ///< by tool, in the first world's order
  std::uint64_t violation_count = 0;            ///< exact
  std::size_t worlds_without_claim_breaks = 0;  ///< worlds with 0 Ok poses > claim
  std::size_t worlds_within_bound_limit = 0;    ///< worlds with share above bound <= kBoundShareLimit
  /// Worlds whose kTargetTool visible Ok share >= kTargetVisibleOkShare (none without the tool).
  std::size_t worlds_target_tool_visible = 0;
};

/// Totals over the worlds of a report.
struct WorldsTotals {
  std::size_t worlds = 0;   ///< worlds run (the refused ones not counted)
  std::vector<std::uint64_t> refused;  ///< worlds whose calibration was refused
  std::vector<ModeTotals> modes;  ///< in `WorldsSettings::modes` order
};

/// Sums the per-world figures of `report` (nothing else: a merge and a single run agree).
[[nodiscard]] WorldsTotals compute_totals(const WorldsReport& report);

/// Merges shard reports (`names` label them in messages; same length as `reports`). Fails
/// naming both files on a world in two of them, or on settings that differ (duration, claim,
/// margin, generator version, calibration, modes). Different program versions are warned
/// about in `warnings` (may be null).
[[nodiscard]] Result<WorldsReport> merge_worlds_reports(std::span<const WorldsReport> reports,
                                                        std::span<const std::string> names,
                                                        std::vector<std::string>* warnings = nullptr);

/// The report as JSON text: "format", "version", "settings", "worlds" (each with its figures
/// per mode and its violations), "totals" and "wall_s" (docs/file-formats.md).
[[nodiscard]] std::string worlds_report_json(const WorldsReport& report);

/// Reads what `worlds_report_json` wrote; `name` (a file name) starts every message, which
/// names the key that is missing or of the wrong type.
[[nodiscard]] Result<WorldsReport> parse_worlds_report_json(std::string_view text, std::string_view name);

/// The printed report: per-world table, totals with both modes side by side, the worst
/// `listed` violations of each mode by true error and the worlds meeting each target (no
/// wall time: the caller adds it).
[[nodiscard]] std::string format_worlds_report(const WorldsReport& report, std::size_t listed = 10);

}  // namespace hybridtrack::experiments
