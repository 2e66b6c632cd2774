#include "hybridtrack/core/sample.hpp"

namespace hybridtrack {

std::string_view to_string(Source source) noexcept {
  switch (source) {
    case Source::None: return "none";
    case Source::Optical: return "optical";
    case Source::Em: return "em";
    case Source::Fused: return "fused";
  }
  return "none";
}

}  // namespace hybridtrack
