#include "hybridtrack/simdevices/scenario_calibration.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>
#include <utility>

#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/sim/simulation_files.hpp"
#include "hybridtrack/sim/world.hpp"
#include "hybridtrack/simdevices/environment_change.hpp"

#ifndef HYBRIDTRACK_VERSION
#define HYBRIDTRACK_VERSION "unknown"
#endif

namespace hybridtrack::simdevices {
namespace {

/// Names of the files of a cache entry.
constexpr char kCalibrationFileName[] = "calibration.json";
constexpr char kSidecarFileName[] = "scenario-calibration.json";
/// The value of the sidecar's "format".
constexpr char kSidecarFormat[] = "hybridtrack-scenario-calibration-cache";

/// FNV-1a, 64 bits (Fowler, Noll, Vo): offset basis 14695981039346656037, prime 1099511628211.
class Fnv1a64 {
 public:
  /// Adds `name`, the byte length of `value` and `value`, so no two field lists give the same bytes.
  void field(std::string_view name, std::string_view value) {
    bytes(name);
    bytes(fmt::format("[{}]=", value.size()));
    bytes(value);
    bytes("\n");
  }
  [[nodiscard]] std::uint64_t value() const { return hash_; }

 private:
  void bytes(std::string_view s) {
    for (const char c : s) {
      hash_ ^= static_cast<std::uint64_t>(static_cast<unsigned char>(c));
      hash_ *= 1099511628211ULL;
    }
  }
  std::uint64_t hash_ = 14695981039346656037ULL;
};

/// The sim:<name> device of a scene's calibration.
std::string sim_device(const sim::Scene& scene) {
  return fmt::format("sim:{}", scene.name);
}

/// A cache entry, or nullopt when it is missing, unreadable or not for `key`.
std::optional<ScenarioCalibration> read_cache_entry(const std::filesystem::path& entry, const std::string& key,
                                                    const sim::Scene& scene) {
  auto text = io::read_text_file(entry / kSidecarFileName);
  if (!text) return std::nullopt;
  const nlohmann::json j = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return std::nullopt;
  const auto member = [&j](const char* name) -> const nlohmann::json* {
    const auto it = j.find(name);
    return it == j.end() ? nullptr : &*it;
  };
  const nlohmann::json* format = member("format");
  const nlohmann::json* version = member("version");
  const nlohmann::json* stored_key = member("key");
  const nlohmann::json* until = member("calibrated_until_s");
  const nlohmann::json* change = member("first_change_s");
  const nlohmann::json* pairs = member("pairs_file");
  if (format == nullptr || *format != kSidecarFormat || version == nullptr || *version != kCalibrationCacheVersion ||
      stored_key == nullptr || *stored_key != key || until == nullptr || !until->is_number() || change == nullptr ||
      !(change->is_number() || change->is_null()) || pairs == nullptr || !pairs->is_string()) {
    return std::nullopt;
  }
  const std::string device = sim_device(scene);
  auto calibration = field::read_calibration_file(entry / kCalibrationFileName, {device, device});
  if (!calibration) return std::nullopt;
  ScenarioCalibration out;
  out.calibration = std::move(*calibration);
  out.calibrated_until_s = until->get<double>();
  out.first_change_s = change->is_null() ? std::numeric_limits<double>::infinity() : change->get<double>();
  out.pairs_file = pairs->get<std::string>();
  out.from_cache = true;
  return out;
}

/// Stores `result` as the entry `entry`: the calibration first, the sidecar last, so an
/// entry with a sidecar is complete. Both are written atomically.
Result<void> write_cache_entry(const std::filesystem::path& entry, const std::string& key,
                               const ScenarioCalibration& result) {
  std::error_code ec;
  std::filesystem::create_directories(entry, ec);
  if (ec)
    return fail(ErrorCode::Io, fmt::format("{}: cannot create the cache entry: {}", entry.string(), ec.message()));
  if (auto w = field::write_calibration_file(entry / kCalibrationFileName, result.calibration); !w) {
    return std::unexpected(w.error());
  }
  nlohmann::json j;
  j["format"] = kSidecarFormat;
  j["version"] = kCalibrationCacheVersion;
  j["key"] = key;
  j["calibrated_until_s"] = result.calibrated_until_s;
  j["first_change_s"] =
      std::isfinite(result.first_change_s) ? nlohmann::json(result.first_change_s) : nlohmann::json(nullptr);
  j["pairs_file"] = result.pairs_file;
  return io::write_text_file_atomic(entry / kSidecarFileName, j.dump(2) + "\n");
}

}  // namespace

Result<io::CalibrationPairs> read_run_pairs(const std::filesystem::path& run_dir, std::string& used) {
  for (const char* name : {"pairs.csv", "freehand.csv"}) {
    const std::filesystem::path path = run_dir / name;
    if (!std::filesystem::exists(path)) continue;
    auto table = io::CsvTable::read(path);
    if (!table) return std::unexpected(table.error());
    if (table->row_count() == 0) continue;
    used = path.string();
    return io::calibration_pairs_from_table(*table);
  }
  return fail(ErrorCode::NotFound, fmt::format("{}: the calibration run has no pairs (no dwells and no slow "
                                               "free-hand motion of a tool with LEDs and EM sensors)",
                                               run_dir.string()));
}

Result<ScenarioCalibration> calibrate_scenario(const sim::Scene& scene, const ScenarioCalibrationOptions& options) {
  const std::string& name = scene.name;
  if (options.run_dir.empty()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: no folder given for the calibration run", name));
  }
  if (options.calibrate_until_s && !std::isfinite(*options.calibrate_until_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: calibration run length {} s is not finite", name, *options.calibrate_until_s));
  }
  auto world = sim::SimulatedWorld::create(scene);
  if (!world) return std::unexpected(world.error().with_context(name));

  // The environment the calibration sees: everything before the first change.
  ScenarioCalibration out;
  out.first_change_s = first_environment_change_s(*world);
  out.calibrated_until_s =
      options.calibrate_until_s ? *options.calibrate_until_s : std::min(out.first_change_s, world->scene().duration_s);
  if (!(out.calibrated_until_s > kMinCalibrationRunS)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: a calibration run of {:.2f} s is too short (the environment first changes at "
                            "{:.2f} s); give a calibration, or calibrate for longer than {:g} s",
                            name, out.calibrated_until_s, out.first_change_s, kMinCalibrationRunS));
  }

  sim::SimulationFileOptions sim_options;
  sim_options.out_dir = options.run_dir;
  sim_options.duration_s = out.calibrated_until_s;
  auto summary = sim::write_simulation(*world, sim_options);
  if (!summary) return std::unexpected(summary.error().with_context(fmt::format("{}: calibration run", name)));

  auto pairs = read_run_pairs(options.run_dir, out.pairs_file);
  if (!pairs) return std::unexpected(pairs.error().with_context(name));
  auto fitted = field::calibrate(*pairs, options.calibrate);
  if (!fitted) return std::unexpected(fitted.error().with_context(fmt::format("{}: calibration", name)));
  if (!fitted->usable()) {
    return fail(ErrorCode::Degenerate, fmt::format("{}: calibration: {}", name, fitted->degeneracy()));
  }
  out.calibration = std::move(fitted->calibration);
  out.calibration.em_device = sim_device(scene);
  out.calibration.optical_device = sim_device(scene);
  out.calibration.source = out.pairs_file;
  return out;
}

std::string calibration_cache_key(const sim::Scene& scene, std::string_view scene_text,
                                  const ScenarioCalibrationOptions& options) {
  const field::CalibrateOptions& c = options.calibrate;
  Fnv1a64 h;
  h.field("cache_version", fmt::format("{}", kCalibrationCacheVersion));
  h.field("program_version", HYBRIDTRACK_VERSION);
  h.field("scene_text", scene_text);
  h.field("scene_seed", fmt::format("{}", scene.seed));
  h.field("method", c.method);
  h.field("grid_spacing_mm", fmt::format("{}", c.grid_spacing_mm));
  h.field("degree", fmt::format("{}", c.degree));
  h.field("max_degree", fmt::format("{}", c.max_degree));
  h.field("lambda", fmt::format("{}", c.lambda));
  h.field("smoothing", fmt::format("{}", c.smoothing));
  h.field("max_centres", fmt::format("{}", c.max_centres));
  h.field("folds", fmt::format("{}", c.folds));
  h.field("cv_block_mm", fmt::format("{}", c.cv_block_mm));
  h.field("seed", fmt::format("{}", c.seed));
  h.field("support_cell_mm", fmt::format("{}", c.support_cell_mm));
  h.field("volume_margin_mm", fmt::format("{}", c.volume_margin_mm));
  h.field("out_of_volume", field::to_string(c.out_of_volume));
  h.field("robust", c.robust ? "1" : "0");
  h.field("orientation", c.orientation ? "1" : "0");
  h.field("calibrate_until_s", options.calibrate_until_s ? fmt::format("{}", *options.calibrate_until_s) : "unset");
  return fmt::format("{:016x}", h.value());
}

Result<ScenarioCalibration> cached_calibrate_scenario(const sim::Scene& scene, std::string_view scene_text,
                                                      const ScenarioCalibrationOptions& options,
                                                      const std::filesystem::path& cache_dir) {
  if (cache_dir.empty()) {
    return fail(ErrorCode::InvalidArgument, fmt::format("{}: no calibration cache folder given", scene.name));
  }
  const std::string key = calibration_cache_key(scene, scene_text, options);
  const std::filesystem::path entry = cache_dir / key;
  if (auto hit = read_cache_entry(entry, key, scene)) return std::move(*hit);

  auto fresh = calibrate_scenario(scene, options);
  if (!fresh) return fresh;
  if (auto w = write_cache_entry(entry, key, *fresh); !w) fresh->cache_error = w.error().message;
  return fresh;
}

std::filesystem::path default_calibration_cache_dir() {
  // Read once at start-up by the callers; nothing here sets the environment.
  const char* xdg = std::getenv("XDG_CACHE_HOME");  // NOLINT(concurrency-mt-unsafe)
  if (xdg != nullptr && std::filesystem::path(xdg).is_absolute()) return std::filesystem::path(xdg) / "hybridtrack";
  const char* home = std::getenv("HOME");  // NOLINT(concurrency-mt-unsafe)
  if (home != nullptr && *home != '\0') return std::filesystem::path(home) / ".cache" / "hybridtrack";
  std::error_code ec;
  std::filesystem::path tmp = std::filesystem::temp_directory_path(ec);
  if (ec) tmp = "/tmp";
  return tmp / "hybridtrack-cache";
}

}  // namespace hybridtrack::simdevices
