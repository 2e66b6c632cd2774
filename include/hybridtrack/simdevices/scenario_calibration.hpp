#pragma once
/// The start-up calibration of a simulated scenario, as `hybridtrack detect --scenario`,
/// `hybridtrack run` and `hybridtrack bench guarantee` do it: a calibration session on the
/// simulated devices. The scene is simulated from t = 0 over the calibration period it
/// states (`Scene::calibration_until_s`; a scene that states none: up to the first change
/// of its environment), and only what a host receives is used: the dwells the collector
/// finds (tools with 3 or more) or else slow free-hand motion paired on the measured
/// latencies (`session::freehand_pairs`), fitted robustly (`field::calibrate`: registration,
/// paper eq. 1, and a static field model, eqs. 2-3); the devices' figures
/// (`measure_sim_device_figures`, `refine_em_latency`) and the bound's coverage
/// (`session::measure_bound_coverage`) go into the calibration as a real session's would.
///
/// The cache keeps fitted calibrations by a hash of everything that determines them (the
/// scene's text and seed, the fit options, the run length), so a second start-up with the
/// same inputs reads the calibration instead of simulating and fitting it again.

#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibrate.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::simdevices {

/// A calibration run must be longer than this (s): shorter ones hold too few pairs.
inline constexpr double kMinCalibrationRunS = 1.0;

/// Version of the cache layout and of what a key covers; part of every key, so raising it
/// turns every older entry into a miss.
inline constexpr int kCalibrationCacheVersion = 11;  // 11: the local error map

/// Settings of `calibrate_scenario`.
struct ScenarioCalibrationOptions {
  /// The fit: method, cross-validation, volume margin, ...; robust by default, because a
  /// session calibrates with every tool it sees and a few bad dwells must not pull the fit.
  field::CalibrateOptions calibrate = [] {
    field::CalibrateOptions c;
    c.robust = true;
    return c;
  }();
  /// Length of the calibration run from t = 0 (s, finite, > kMinCalibrationRunS); unset: up
  /// to the environment's first change, at most the scene's duration.
  std::optional<double> calibrate_until_s;
  /// Folder the calibration run's files are written to (em.csv, pairs.csv, freehand.csv, ...;
  /// see `sim::write_simulation`); required, created when missing.
  std::filesystem::path run_dir;
};

/// A fitted start-up calibration and where it came from.
struct ScenarioCalibration {
  /// Usable (`field::CalibrationResult::usable`); em_device and optical_device are
  /// "sim:<scene name>", source is `pairs_file`, created_utc is left empty.
  field::Calibration calibration;
  double calibrated_until_s = 0.0;  ///< end of the calibration run (s from the scene's start)
  /// When the environment first changes (s); +inf when it never does.
  double first_change_s = std::numeric_limits<double>::infinity();
  /// The run's pairs file the fit used (run_dir/pairs.csv or run_dir/freehand.csv). From the
  /// cache it names the run the entry was fitted to, which may no longer exist.
  std::string pairs_file;
  /// How the device figures (calibration.em_figures, optical_figures) and the pairs were
  /// found, one line each.
  std::vector<std::string> device_notes;
  bool from_cache = false;  ///< read from the cache: nothing was simulated or fitted
  /// `cached_calibrate_scenario` only: why a fresh calibration could not be stored in the
  /// cache (the calibration itself is fine); empty when stored or read from the cache.
  std::string cache_error;
};

/// Simulates `scene` with its own seed from t = 0 to the calibration run's end (see
/// `ScenarioCalibrationOptions::calibrate_until_s`) into options.run_dir and fits a
/// calibration to the session's pairs (`field::calibrate`). Fails, naming the
/// scenario, with InvalidArgument on an empty run_dir, a calibrate_until_s that is not
/// finite, or a run of kMinCalibrationRunS or less ("a calibration run of 0.50 s is too
/// short ..."); with the simulator's error (a scene that cannot be simulated, a file that
/// cannot be written); NotFound when the run has no pairs; the fit's error; and Degenerate
/// with `field::CalibrationResult::degeneracy()` when the fit is not usable.
[[nodiscard]] Result<ScenarioCalibration> calibrate_scenario(const sim::Scene& scene,
                                                             const ScenarioCalibrationOptions& options);

/// The cache key of a start-up calibration: the FNV-1a 64-bit hash, as 16 lower-case hex
/// digits, of kCalibrationCacheVersion, the program version, `scene_text`, scene.seed, every
/// field of options.calibrate and options.calibrate_until_s (run_dir is not part of it).
[[nodiscard]] std::string calibration_cache_key(const sim::Scene& scene, std::string_view scene_text,
                                                const ScenarioCalibrationOptions& options);

/// `calibrate_scenario` through a cache in `cache_dir`: the entry cache_dir/<key>/ (key:
/// `calibration_cache_key`) holds calibration.json (`field::write_calibration_file`) and
/// scenario-calibration.json (calibrated_until_s, first_change_s, pairs_file, key). On a hit
/// the calibration is read with its checksum checked and returned with from_cache set,
/// without simulating; an entry that cannot be read or does not match (corrupt, truncated,
/// another key or device) is a miss and is overwritten. `scene_text` is the scene's TOML
/// text: `sim::builtin_scenario_text(name)` for a built-in scenario, the file's content for
/// a scene file. Fails as `calibrate_scenario`, or with InvalidArgument on an empty
/// cache_dir; a fresh calibration that cannot be stored is returned with cache_error set.
/// Writes nothing to stdout or stderr.
[[nodiscard]] Result<ScenarioCalibration> cached_calibrate_scenario(const sim::Scene& scene,
                                                                    std::string_view scene_text,
                                                                    const ScenarioCalibrationOptions& options,
                                                                    const std::filesystem::path& cache_dir);

/// The default cache folder: $XDG_CACHE_HOME/hybridtrack when XDG_CACHE_HOME is an absolute
/// path, else $HOME/.cache/hybridtrack when HOME is set, else <system temp dir>/hybridtrack-cache.
[[nodiscard]] std::filesystem::path default_calibration_cache_dir();

}  // namespace hybridtrack::simdevices
