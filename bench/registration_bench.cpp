// Cost of paired-point registration and pivot calibration against the input size.
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "hybridtrack/registration/pivot_calibration.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "hybridtrack/registration/robust_registration.hpp"

namespace {

using hybridtrack::Pose;

struct PairSet {
  std::vector<Eigen::Vector3d> moving, fixed;
};

PairSet make_pairs(std::size_t n, double outlier_share = 0.0) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-100.0, 100.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  std::bernoulli_distribution outlier(outlier_share);
  const Pose T = *Pose::from_rotation_vector(Eigen::Vector3d(0.3, -0.2, 0.9), Eigen::Vector3d(10, 20, 30));
  PairSet s;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    s.moving.push_back(p);
    Eigen::Vector3d q = T * p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (outlier(rng)) q += Eigen::Vector3d(u(rng), u(rng), u(rng));
    s.fixed.push_back(q);
  }
  return s;
}

void BM_RegisterPoints(benchmark::State& state) {
  const PairSet s = make_pairs(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    auto r = hybridtrack::registration::register_points(s.moving, s.fixed);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_RegisterPoints)->Arg(10)->Arg(100)->Arg(10000);

void BM_RegisterPointsRobust(benchmark::State& state) {
  const PairSet s = make_pairs(static_cast<std::size_t>(state.range(0)), 0.2);
  for (auto _ : state) {
    auto r = hybridtrack::registration::register_points_robust(s.moving, s.fixed);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_RegisterPointsRobust)->Arg(10)->Arg(100)->Arg(10000)->Unit(benchmark::kMillisecond);

void BM_PivotCalibration(benchmark::State& state) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> a(-0.6, 0.6);
  std::vector<Pose> poses;
  for (int i = 0; i < state.range(0); ++i) {
    const Pose R = *Pose::from_rotation_vector(Eigen::Vector3d(a(rng), a(rng), a(rng)), Eigen::Vector3d::Zero());
    poses.push_back(*Pose::from_quaternion(R.rotation(),
                                           Eigen::Vector3d(0, 0, -1000) - R.rotation() * Eigen::Vector3d(0, 0, 150)));
  }
  hybridtrack::registration::PivotOptions options;
  options.robust = state.range(1) != 0;
  for (auto _ : state) {
    auto r = hybridtrack::registration::calibrate_pivot(poses, options);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_PivotCalibration)->Args({1000, 0})->Args({1000, 1})->Unit(benchmark::kMillisecond);

}  // namespace
