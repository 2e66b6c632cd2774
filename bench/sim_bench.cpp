// Cost of the simulated devices: one EM cycle (all sensors of or-case), one optical frame,
// and the EM device's pose solve alone.
#include <vector>

#include <benchmark/benchmark.h>

#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"

namespace {

using namespace hybridtrack;

sim::SimulatedWorld or_case() { return *sim::SimulatedWorld::create(*sim::load_scenario("or-case")); }

void BM_EmCycleOrCase(benchmark::State& state) {
  sim::SimulatedWorld world = or_case();
  std::vector<sim::EmReading> out;
  double t = 100.0;
  for (auto _ : state) {
    world.em_cycle(t, out);
    t += world.em_period_s();
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(world.em_sensors().size()));
  state.SetLabel("items = sensor readings");
}
BENCHMARK(BM_EmCycleOrCase);

void BM_OpticalFrameOrCase(benchmark::State& state) {
  sim::SimulatedWorld world = or_case();
  std::vector<sim::OpticalReading> out;
  double t = 100.0;
  for (auto _ : state) {
    world.optical_frame(t, out);
    t += world.optical_period_s();
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<long>(world.optical_tools().size()));
  state.SetLabel("items = tool measurements");
}
BENCHMARK(BM_OpticalFrameOrCase);

void BM_EmSolvePose(benchmark::State& state) {
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -0.2, 0.5), Eigen::Vector3d(250, 80, -120));
  const Eigen::Matrix3d S = sim::ideal_coupling(T, sim::kDefaultCoilMoment);
  sim::EmSolverOptions options;
  for (auto _ : state) {
    auto r = sim::solve_pose(S, options);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_EmSolvePose);

}  // namespace
