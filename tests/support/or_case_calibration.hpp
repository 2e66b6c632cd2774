#pragma once
/// or-case's start-up calibration (its run up to the first change, 198 s), fitted once per
/// test program: the calibration the fusion tests over whole or-case runs correct with.
#include <gtest/gtest.h>

#include <filesystem>

#include "hybridtrack/experiments/scenario_calibration.hpp"
#include "hybridtrack/sim/scenarios.hpp"

namespace hybridtrack::testing {

inline const field::Calibration& or_case_calibration() {
  static const field::Calibration calibration = [] {
    auto scene = sim::load_scenario("or-case");
    EXPECT_TRUE(scene.has_value());
    experiments::ScenarioCalibrationOptions o;
    o.run_dir = std::filesystem::temp_directory_path() / "hybridtrack-or-case-calibration-run";
    auto c = experiments::calibrate_scenario(*scene, o);
    std::filesystem::remove_all(o.run_dir);
    EXPECT_TRUE(c.has_value()) << c.error().message;
    return c->calibration;
  }();
  return calibration;
}

}  // namespace hybridtrack::testing
