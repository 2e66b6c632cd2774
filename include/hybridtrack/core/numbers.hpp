#pragma once
/// The two special values of double the code names: NaN for "not measured" and infinity for
/// "no bound".

#include <limits>

namespace hybridtrack {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();  ///< not measured
inline constexpr double kInf = std::numeric_limits<double>::infinity();   ///< no bound

}  // namespace hybridtrack
