#pragma once
/// Quantiles of the distributions detection thresholds come from (Boost.Math).

#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/normal.hpp>

namespace hybridtrack::detection {

/// z with P(|N(0,1)| > z) = alpha, for alpha in (0, 1): 1.96 for 0.05, 2.576 for 0.01.
[[nodiscard]] inline double two_sided_normal_quantile(double alpha) {
  return boost::math::quantile(boost::math::complement(boost::math::normal_distribution<double>(), alpha / 2.0));
}

/// q with P(chi^2_dof > q) = alpha, for alpha in (0, 1) and dof > 0: 11.34 for dof 3, alpha 0.01.
[[nodiscard]] inline double chi_square_upper_quantile(double dof, double alpha) {
  return boost::math::quantile(boost::math::complement(boost::math::chi_squared_distribution<double>(dof), alpha));
}

}  // namespace hybridtrack::detection
