#include "startup_calibration.hpp"

#include <fmt/format.h>

#include <unistd.h>

#include <atomic>

#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"

namespace hybridtrack::app {

Result<StartupCalibration> startup_calibration(const sim::Scene& scene, const StartupCalibrationRequest& request) {
  StartupCalibration out;
  if (!request.file.empty()) {
    auto cal = field::read_calibration_file(request.file);
    if (!cal) return std::unexpected(cal.error().with_context("calibration"));
    out.calibration = std::move(*cal);
    out.origin = fmt::format("file {}", request.file);
    return out;
  }
  simdevices::ScenarioCalibrationOptions options;
  options.calibrate.method = request.method;
  auto identity = sim::scenario_identity(request.scenario);
  if (!identity) return std::unexpected(identity.error());
  const std::string scene_text = std::move(*identity);
  // The calibration run's files are only needed for the fit. One folder per call: worlds
  // are calibrated on several threads at once (`bench guarantee --worlds`).
  static std::atomic<unsigned> calls{0};
  options.run_dir = std::filesystem::temp_directory_path() /
                    fmt::format("hybridtrack-calibration-run-{}-{}", static_cast<long>(::getpid()), calls.fetch_add(1));
  if (request.cache_dir == "none") {
    auto fitted = simdevices::calibrate_scenario(scene, options);
    std::error_code ec;
    std::filesystem::remove_all(options.run_dir, ec);
    if (!fitted) return std::unexpected(fitted.error());
    out.calibration = std::move(fitted->calibration);
    out.notes = std::move(fitted->device_notes);
    out.origin = fmt::format("fitted to a {:.1f} s calibration run (not cached)", fitted->calibrated_until_s);
    return out;
  }
  const std::filesystem::path cache_dir =
      request.cache_dir.empty() ? simdevices::default_calibration_cache_dir() : std::filesystem::path(request.cache_dir);
  auto cached = simdevices::cached_calibrate_scenario(scene, scene_text, options, cache_dir);
  std::error_code ec;
  std::filesystem::remove_all(options.run_dir, ec);
  if (!cached) return std::unexpected(cached.error());
  out.calibration = std::move(cached->calibration);
  out.notes = std::move(cached->device_notes);
  out.origin = cached->from_cache ? fmt::format("cached in {}", cache_dir.string())
                                  : fmt::format("fitted to a {:.1f} s calibration run (cached in {})",
                                                cached->calibrated_until_s, cache_dir.string());
  if (!cached->cache_error.empty()) out.warning = fmt::format("calibration cache: {}", cached->cache_error);
  return out;
}

}  // namespace hybridtrack::app
