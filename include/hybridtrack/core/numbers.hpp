#pragma once
/// The two special values of double the code names: NaN for "not measured" and infinity for
/// "no bound", and the one rule that combines figures that may be NaN.

#include <limits>

namespace hybridtrack {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();  ///< not measured
inline constexpr double kInf = std::numeric_limits<double>::infinity();   ///< no bound

/// The larger of two figures, NaN ("not measured") when either is: a bound made of several
/// parts is not known when one of them is not.
[[nodiscard]] inline double max_or_nan(double a, double b) { return a != a || b != b ? kNaN : (a < b ? b : a); }

}  // namespace hybridtrack
