#pragma once
// The calibration `run` and `bench guarantee` start with: a calibration file, or the
// scenario's start-up calibration (fitted to a calibration run, or read from the cache).

#include <filesystem>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/sim/scene.hpp"

namespace hybridtrack::app {

/// Where to get the calibration from.
struct StartupCalibrationRequest {
  std::string scenario;  ///< name or path, as given (for the scene text of the cache key)
  std::string file;      ///< a calibration file; empty: the start-up calibration
  std::string method = "poly";
  /// Cache folder; empty: the default (`simdevices::default_calibration_cache_dir`);
  /// "none": no cache (the calibration run goes to a temporary folder).
  std::string cache_dir;
};

/// The calibration and a line saying where it came from.
struct StartupCalibration {
  field::Calibration calibration;
  std::string origin;  ///< "file X", "cache X", "fitted to a 200.0 s calibration run (cached in X)"
  std::string warning;  ///< non-empty: say it (the cache could not be written)
  /// A start-up calibration's account of its device figures and pairs, one line each.
  std::vector<std::string> notes;
};

/// Loads or fits the calibration for `scene` (its own seed). The message names what failed.
/// Safe to call from several threads at once for different scenes: each call runs its
/// calibration in a folder of its own, and cache entries are written atomically.
[[nodiscard]] Result<StartupCalibration> startup_calibration(const sim::Scene& scene,
                                                             const StartupCalibrationRequest& request);

}  // namespace hybridtrack::app
