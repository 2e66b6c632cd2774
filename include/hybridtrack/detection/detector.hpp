#pragma once
/// The interface every distortion detector implements (paper 2.5 and beyond): one
/// statistic, one threshold and one decision per snapshot. Detectors are small classes;
/// a `CombinedDetector` runs several and says which fired.

#include <limits>
#include <string_view>

#include "hybridtrack/detection/body_snapshot.hpp"

namespace hybridtrack::detection {

/// The outcome of one detector on one snapshot.
struct Decision {
  /// False when the snapshot lacks what the detector needs (fewer than two valid sensors,
  /// no optical pose, no device quality, no history); then `distorted` is false and the
  /// detector says nothing either way.
  bool evaluated = false;
  double statistic = std::numeric_limits<double>::quiet_NaN();  ///< in the detector's unit
  double threshold = std::numeric_limits<double>::quiet_NaN();  ///< same unit
  bool distorted = false;                                       ///< evaluated and statistic > threshold
  /// The detector's estimate of the current EM position error (mm) when it measures one
  /// (the optical cross-check does), NaN otherwise.
  double error_estimate_mm = std::numeric_limits<double>::quiet_NaN();
};

/// A distortion detector for one rigid body. `evaluate` is called once per snapshot in time
/// order; it must not allocate. Not thread-safe (a detector may keep history).
class Detector {
 public:
  virtual ~Detector() = default;
  /// "pair-distance", "shape", "optical-cross-check", "device-quality", "temporal".
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// The unit of `statistic` and `threshold`: "mm", "deg" or "" (dimensionless).
  [[nodiscard]] virtual std::string_view unit() const = 0;
  /// Judges one snapshot.
  [[nodiscard]] virtual Decision evaluate(const BodySnapshot& snapshot) = 0;
  /// Forgets any history (after a gap in the data).
  virtual void reset() {}
};

}  // namespace hybridtrack::detection
