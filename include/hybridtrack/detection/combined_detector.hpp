#pragma once
/// Several detectors on one body at once (the paper's pair-distance test of eq. 4 and the
/// others): the body is distorted when any of them fires, and the result says which did.

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/detection/body_snapshot.hpp"
#include "hybridtrack/detection/detector.hpp"

namespace hybridtrack::detection {

/// Most detectors a `CombinedDetector` holds (one bit each in a 32-bit mask, room to spare).
inline constexpr std::size_t kMaxCombinedDetectors = 8;

/// The outcome of every detector of a `CombinedDetector` on one snapshot. Fixed size.
struct CombinedDecision {
  bool distorted = false;                                   ///< some detector fired (`reasons != 0`)
  std::uint32_t reasons = 0;                                ///< bit k: detector k fired
  std::uint32_t evaluated = 0;                              ///< bit k: detector k was evaluated
  std::array<Decision, kMaxCombinedDetectors> decisions{};  ///< [k]: detector k's decision, k < count
  std::size_t count = 0;                                    ///< number of detectors
};

/// Runs up to `kMaxCombinedDetectors` detectors, in the order given, on each snapshot.
/// By the union bound, its false-alarm rate on distortion-free data is at most the sum of
/// its detectors' rates (and at least the largest of them). Not thread-safe (the detectors
/// may keep history).
class CombinedDetector final {
 public:
  /// Takes ownership of the detectors. Fails on none, more than `kMaxCombinedDetectors`,
  /// or a null pointer (naming its index).
  [[nodiscard]] static Result<CombinedDetector> create(std::vector<std::unique_ptr<Detector>> detectors);

  /// Runs every detector on the snapshot; allocation-free when they are.
  [[nodiscard]] CombinedDecision evaluate(const BodySnapshot& snapshot);
  /// Resets every detector's history.
  void reset();

  /// Number of detectors.
  [[nodiscard]] std::size_t size() const { return detectors_.size(); }
  /// Detector k (k < size()).
  [[nodiscard]] const Detector& detector(std::size_t k) const { return *detectors_[k]; }

  /// The names of the detectors that fired, in order, joined by '+' ("pair-distance+shape");
  /// "" when none fired. Allocates: for logs and displays, not the real-time path.
  [[nodiscard]] std::string reasons_text(const CombinedDecision& decision) const;

 private:
  explicit CombinedDetector(std::vector<std::unique_ptr<Detector>> detectors) : detectors_(std::move(detectors)) {}
  std::vector<std::unique_ptr<Detector>> detectors_;
};

/// The status of a pose after detection: `Distorted` when the combination fired (whatever
/// `input` was: `Distorted` is never usable, so this never makes a pose usable), `input`
/// otherwise.
[[nodiscard]] TrackingStatus status(const CombinedDecision& decision, TrackingStatus input) noexcept;

}  // namespace hybridtrack::detection
