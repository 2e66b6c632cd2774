#include "hybridtrack/simdevices/scenario_calibration.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <system_error>
#include <utility>

#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "hybridtrack/sim/simulation_files.hpp"
#include "hybridtrack/sim/world.hpp"
#include "hybridtrack/session/bound_coverage.hpp"
#include "hybridtrack/session/calibration_steps.hpp"
#include "hybridtrack/session/collector.hpp"
#include "hybridtrack/session/freehand_pairs.hpp"
#include "hybridtrack/simdevices/device_figures.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"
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

/// The calibration session's pairs file in the run folder.
constexpr const char* kSessionPairsFileName = "session-pairs.csv";

/// The dwells alone make the calibration with this many records in this many cubes of
/// kDwellCubeMm (the cross-validation's folds need cubes).
constexpr std::size_t kMinDwellPairs = 12;
constexpr std::size_t kMinDwellCubes = 8;
constexpr double kDwellCubeMm = 50.0;

struct SessionPairs {
  io::CalibrationPairs pairs;
  std::vector<double> t_s;  ///< per pair: its host time (s)
  std::string how;  ///< one line: dwells or free-hand, how many
};

/// The pairs a calibration session makes of the samples: the dwells the collector finds
/// (calibrate-session's protocol) when there are enough of them, else slow free-hand motion
/// with the latencies the figures measured.
Result<SessionPairs> session_pairs(const SimDeviceSamples& samples, const SimDeviceFigures& figures) {
  SessionPairs out;
  auto collector = session::Collector::create(samples.tools);
  if (!collector) return std::unexpected(collector.error());
  std::size_t e = 0;
  for (const Sample& o : samples.optical) {
    // Both devices in host receive order, as a collection sees them.
    while (e < samples.em.size() && samples.em[e].time.host_s <= o.time.host_s) collector->push(samples.em[e++]);
    collector->push(o);
  }
  while (e < samples.em.size()) collector->push(samples.em[e++]);
  collector->finish();
  session::ToolSensorCalibration calibrated;
  calibrated.tools = samples.tools;
  for (const ToolDefinition& t : samples.tools) {
    if (!t.has_optical() || !t.has_em()) continue;
    calibrated.calibrated_tools.push_back(t.name);
    for (const ToolSensor& s : t.sensors) calibrated.T_tool_sensor[t.name + "/" + s.name] = s.T_tool_sensor;
  }
  // A tool counts with 3 dwells or more (as hand-eye calibration needs): one parked once
  // (paper-lab's plate, its sensors on steel) is no calibration of the room.
  std::map<std::string, std::size_t> dwells_of;
  for (const session::DwellRecord& r : collector->records()) ++dwells_of[r.tool + "/" + r.sensor];
  for (const auto& [sensor, n] : dwells_of) {
    if (n < 3) calibrated.T_tool_sensor.erase(sensor);
  }
  std::vector<std::size_t> record;
  out.pairs = session::dwell_calibration_pairs(collector->records(), calibrated, &record);
  // Dwells make the calibration when there are enough and they spread over the room (a
  // breathing reference comes to rest again and again at one spot).
  std::set<std::tuple<int, int, int>> cubes;
  for (const Eigen::Vector3d& p : out.pairs.p_opt) {
    cubes.insert({static_cast<int>(std::floor(p.x() / kDwellCubeMm)), static_cast<int>(std::floor(p.y() / kDwellCubeMm)),
                  static_cast<int>(std::floor(p.z() / kDwellCubeMm))});
  }
  if (out.pairs.size() >= kMinDwellPairs && cubes.size() >= kMinDwellCubes) {
    for (const std::size_t r : record) out.t_s.push_back(collector->records()[r].t_end_s);
    out.how = fmt::format("calibration pairs: {} dwells found in the devices' samples", out.pairs.size());
    return out;
  }
  session::FreehandPairOptions freehand;
  freehand.optical_latency_s = figures.optical.latency_s.value;
  freehand.em_latency_s = figures.em.latency_s.value;
  out.pairs = session::freehand_pairs(samples.optical, samples.em, samples.tools, freehand);
  for (const std::size_t i : out.pairs.line) out.t_s.push_back(samples.em[i].time.host_s);
  if (out.pairs.size() < 3) {
    return fail(ErrorCode::NotFound,
                fmt::format("the calibration run has no pairs to fit: {} of slow free-hand motion of a tool with a "
                            "marker and EM sensors and too few dwells (3 pairs needed)",
                            out.pairs.size()));
  }
  std::map<std::string, std::size_t> per_sensor;
  for (const std::string& n : out.pairs.sensor) ++per_sensor[n];
  std::string counts;
  for (const auto& [n, k] : per_sensor) counts += fmt::format("{}{} {}", counts.empty() ? "" : ", ", n, k);
  out.how = fmt::format("calibration pairs ({}): {} of slow free-hand motion (below {:.0f} mm/s, {:.0f} mm apart; {} dwells "
                        "were too few or too close together)",
                        counts, out.pairs.size(), freehand.max_speed_mm_s, freehand.min_spacing_mm,
                        collector->records().size());
  return out;
}

/// Writes pairs as a pairs file (`io::read_calibration_pairs` reads it back).
Result<void> write_pairs(const std::string& path, const io::CalibrationPairs& pairs) {
  std::string text = "sensor,em_x,em_y,em_z,em_qw,em_qx,em_qy,em_qz,opt_x,opt_y,opt_z,opt_qw,opt_qx,opt_qy,opt_qz\n";
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const auto& pe = pairs.p_em[i];
    const auto& qe = pairs.q_em[i];
    const auto& po = pairs.p_opt[i];
    const auto& qo = pairs.q_opt[i];
    text += fmt::format("{},{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f},{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f}\n",
                        pairs.sensor[i], pe.x(), pe.y(), pe.z(), qe.w(), qe.x(), qe.y(), qe.z(), po.x(), po.y(),
                        po.z(), qo.w(), qo.x(), qo.y(), qo.z());
  }
  return io::write_text_file_atomic(path, text);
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
  if (const nlohmann::json* notes = member("device_notes"); notes != nullptr && notes->is_array()) {
    for (const nlohmann::json& n : *notes) {
      if (n.is_string()) out.device_notes.push_back(n.get<std::string>());
    }
  }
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
  j["device_notes"] = result.device_notes;
  return io::write_text_file_atomic(entry / kSidecarFileName, j.dump(2) + "\n");
}

}  // namespace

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
  out.calibrated_until_s = options.calibrate_until_s     ? *options.calibrate_until_s
                           : scene.calibration_until_s ? *scene.calibration_until_s
                                                       : std::min(out.first_change_s, world->scene().duration_s);
  if (!(out.calibrated_until_s > kMinCalibrationRunS)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{}: a calibration run of {:.2f} s is too short (the environment first changes at "
                            "{:.2f} s); give a calibration, or calibrate for longer than {:g} s",
                            name, out.calibrated_until_s, out.first_change_s, kMinCalibrationRunS));
  }

  // The run's files, for inspection (they hold the truth beside the devices' output).
  sim::SimulationFileOptions sim_options;
  sim_options.out_dir = options.run_dir;
  sim_options.duration_s = out.calibrated_until_s;
  auto summary = sim::write_simulation(*world, sim_options);
  if (!summary) return std::unexpected(summary.error().with_context(fmt::format("{}: calibration run", name)));

  // A calibration session on the simulated devices: only what the host receives.
  auto samples = sim_device_samples(scene, out.calibrated_until_s);
  if (!samples) return std::unexpected(samples.error().with_context(fmt::format("{}: calibration run", name)));
  SimDeviceFigures figures = measure_sim_device_figures(scene, *samples);
  auto pairs = session_pairs(*samples, figures);
  if (!pairs) return std::unexpected(pairs.error().with_context(name));
  out.pairs_file = (options.run_dir / kSessionPairsFileName).string();
  if (auto w = write_pairs(out.pairs_file, pairs->pairs); !w) return std::unexpected(w.error());
  figures.notes.push_back(pairs->how);

  auto fitted = field::calibrate(pairs->pairs, options.calibrate);
  if (!fitted) {
    return std::unexpected(fitted.error().with_context(fmt::format("{}: calibration ({})", name, pairs->how)));
  }
  if (!fitted->usable()) {
    return fail(ErrorCode::Degenerate, fmt::format("{}: calibration: {}", name, fitted->degeneracy()));
  }
  out.calibration = std::move(fitted->calibration);
  refine_em_latency(*samples, out.calibration, figures);
  // How far EM's bound must stretch to cover occlusions of this run.
  const auto engine_for = [&](const field::Calibration& half) {
    field::Calibration c = half;
    c.em_figures = figures.em;
    c.optical_figures = figures.optical;
    return default_engine_options(scene, c, fusion::FusionMode::Fused);
  };
  const session::BoundCoverageReport coverage = session::measure_bound_coverage(
      samples->optical, samples->em, samples->tools, pairs->pairs, pairs->t_s, options.calibrate, engine_for);
  if (coverage.usable()) {
    out.calibration.bound_coverage = coverage.coverage;
    figures.notes.push_back(fmt::format("EM bound coverage: +{:.2f} mm brings {:.1f} % of the EM poses that could be Ok "
                                        "within their bound in {} held-out occlusions of the run ({} poses, {:.2f} % "
                                        "beyond without it, worst {:.2f} mm beyond)",
                                        coverage.coverage.extra_mm, 100.0 * coverage.coverage.confidence,
                                        coverage.coverage.gaps, coverage.coverage.poses,
                                        100.0 * coverage.coverage.share_beyond, coverage.worst_excess_mm));
  } else {
    figures.notes.push_back(fmt::format("EM bound coverage: not measured ({})", coverage.why_not));
  }
  out.calibration.em_figures = std::move(figures.em);
  out.calibration.optical_figures = std::move(figures.optical);
  out.device_notes = std::move(figures.notes);
  out.calibration.em_device = sim_device(scene);
  out.calibration.optical_device = sim_device(scene);
  out.calibration.source = out.pairs_file;
  for (const ToolDefinition& t : samples->tools) {
    if (t.has_optical() && t.has_em()) out.calibration.tools.push_back(t.name);
  }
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
