#pragma once
/// or-case's start-up calibration (its run up to the first change, 198 s), fitted once per
/// test program: the calibration the fusion tests over whole or-case runs correct with.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/simdevices/scenario_calibration.hpp"

namespace hybridtrack::testing {

/// The run's files go to a folder of this process (test programs run side by side under
/// CTest, and sanitizer builds beside release ones). A failed fit aborts the program: every
/// caller needs the calibration.
inline const field::Calibration& or_case_calibration() {
  static const field::Calibration calibration = [] {
    auto scene = sim::load_scenario("or-case");
    if (!scene) {
      ADD_FAILURE() << "or-case: " << scene.error().message;
      std::abort();
    }
    simdevices::ScenarioCalibrationOptions o;
    o.run_dir = std::filesystem::temp_directory_path() /
                ("hybridtrack-or-case-calibration-run-" + std::to_string(static_cast<long>(::getpid())));
    auto c = simdevices::calibrate_scenario(*scene, o);
    std::filesystem::remove_all(o.run_dir);
    if (!c) {
      ADD_FAILURE() << c.error().message;
      std::abort();
    }
    return c->calibration;
  }();
  return calibration;
}

}  // namespace hybridtrack::testing
