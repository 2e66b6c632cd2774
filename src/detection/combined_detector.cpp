#include "hybridtrack/detection/combined_detector.hpp"

#include <fmt/format.h>

#include <utility>

namespace hybridtrack::detection {

Result<CombinedDetector> CombinedDetector::create(std::vector<std::unique_ptr<Detector>> detectors) {
  if (detectors.empty()) return fail(ErrorCode::InvalidArgument, "no detectors given: need 1 to 8");
  if (detectors.size() > kMaxCombinedDetectors) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} detectors given: at most {}", detectors.size(), kMaxCombinedDetectors));
  }
  for (std::size_t k = 0; k < detectors.size(); ++k) {
    if (!detectors[k]) return fail(ErrorCode::InvalidArgument, fmt::format("detector {} is null", k));
  }
  return CombinedDetector(std::move(detectors));
}

CombinedDecision CombinedDetector::evaluate(const BodySnapshot& snapshot) {
  CombinedDecision out;
  out.count = detectors_.size();
  for (std::size_t k = 0; k < detectors_.size(); ++k) {
    const Decision d = detectors_[k]->evaluate(snapshot);
    out.decisions[k] = d;
    const std::uint32_t bit = std::uint32_t{1} << k;
    if (d.evaluated) out.evaluated |= bit;
    if (d.evaluated && d.distorted) out.reasons |= bit;  // a detector that was not evaluated never fires
  }
  out.distorted = out.reasons != 0;
  return out;
}

void CombinedDetector::reset() {
  for (const auto& d : detectors_) d->reset();
}

std::string CombinedDetector::reasons_text(const CombinedDecision& decision) const {
  std::string text;
  for (std::size_t k = 0; k < detectors_.size() && k < decision.count; ++k) {
    if ((decision.reasons & (std::uint32_t{1} << k)) == 0) continue;
    if (!text.empty()) text += '+';
    text += detectors_[k]->name();
  }
  return text;
}

TrackingStatus status(const CombinedDecision& decision, TrackingStatus input) noexcept {
  return decision.distorted ? TrackingStatus::Distorted : input;
}

}  // namespace hybridtrack::detection
