#pragma once
/// The time offset of two trackers' clocks refined once their frames are registered. With
/// both series of the same point in one frame, a clock error delta shows as a residual v
/// delta along the point's velocity v, so the offset is the minimiser of
///   f(delta) = sum_i |p_mov(t_i) - p_ref(t_i - delta)|^2        (mm^2, p_ref interpolated)
/// over the readings taken while the point moves fast (their residual is dominated by
/// v delta, not by the registration's and field model's error). The speed correlation
/// (`estimate_time_offset`, `align_clocks`) needs no registration and gives the start; this
/// is far more precise: at 100 mm/s a 1 ms error is 0.1 mm along the motion, seen in every
/// reading, where the speed correlation sees only the speed's changes. The largest residuals
/// (`trim_fraction`) are left out, so a few distorted readings do not pull it.

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <span>
#include <string>

#include "hybridtrack/core/error.hpp"

namespace hybridtrack::registration {

struct RegisteredOffsetOptions {
  double initial_offset_s = 0.0;  ///< the start (s): moving(t + offset) matches reference(t)
  double search_s = 0.03;         ///< searched over initial +- this (s), > 0
  double step_s = 0.0005;         ///< grid step of the search (s), > 0; refined by a parabola
  double min_speed_mm_s = 40.0;   ///< readings of a slower point are not used (mm/s)
  double max_gap_s = 0.1;         ///< the reference is not interpolated across a larger gap (s)
  double trim_fraction = 0.1;     ///< share of largest residuals left out, in [0, 0.5)
  std::size_t segments = 5;       ///< disjoint parts refined alone for the uncertainty, >= 3
};

struct RegisteredOffsetReport {
  double offset_s = 0.0;  ///< moving(t + offset_s) matches reference(t) (s)
  /// Standard error of offset_s (s): the sd of the parts' offsets over sqrt(parts); +inf when
  /// fewer than 3 parts gave one.
  double uncertainty_s = std::numeric_limits<double>::infinity();
  std::size_t readings = 0;        ///< fast readings used
  std::size_t segments_used = 0;
  double residual_rms_mm = 0.0;    ///< at the offset, of the kept readings
  bool at_search_edge = false;     ///< the minimum lies at the edge: the offset may be beyond
  std::size_t min_readings = 200;  ///< fewer fast readings: not usable

  [[nodiscard]] bool usable() const {
    return readings >= min_readings && !at_search_edge && std::isfinite(uncertainty_s);
  }
  [[nodiscard]] std::string degeneracy() const;
};

/// The refined offset of `moving` against `reference`: times (s, increasing) and positions
/// (mm) of the same point in the same frame. Fails (InvalidArgument) naming the option or
/// series on bad options, unequal lengths or times that do not increase.
[[nodiscard]] Result<RegisteredOffsetReport> registered_time_offset(std::span<const double> reference_t_s,
                                                                    std::span<const Eigen::Vector3d> reference_p_mm,
                                                                    std::span<const double> moving_t_s,
                                                                    std::span<const Eigen::Vector3d> moving_p_mm,
                                                                    const RegisteredOffsetOptions& options = {});

}  // namespace hybridtrack::registration
