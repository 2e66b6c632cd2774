// Cost of the fusion module: one Kalman update of a tool's pose filter, one EM step of a
// tool's fused estimator (its EM measurement in, its pose out), and the whole engine on the
// simulated or-case, per device sample.
//
//   BM_PoseFilterUpdate      PoseFilter::update at 100 Hz on a smooth periodic trajectory
//                            (20-40 mm sinusoids, a slowly turning orientation) with 0.25 mm /
//                            3 mrad Gaussian noise; 4096 precomputed measurements, the
//                            trajectory's period, so the cycle is seamless. Items: updates.
//   BM_ToolEstimatorFusedEm  ToolEstimator (fused mode, default options) after 5 s of optics
//                            at 50 Hz and EM at 150 Hz (bias settled), then the optics blocked:
//                            on_em + serve per EM cycle, the occlusion-bridging path (bias
//                            applied, filter update, hand-over, bound). Items: EM cycles.
//                            Counter ok_share: share of Ok poses (small: over a long
//                            occlusion the held bias's bound grows past the 2 mm limit,
//                            which changes the status, not the work).
//   BM_EngineOrCase/<mode>   FusionEngine::push per sample of the or-case scenario as
//                            experiments::run_guarantee builds it (make_sim_session,
//                            default_engine_options for the mode), 60 s of device output
//                            recorded once before the timing (SimulatedStream). Calibration:
//                            the file named by HYBRIDTRACK_BENCH_CALIBRATION, else
//                            registration only with the true T_opt_em at t = 0 (no field
//                            model: readings registered, never corrected). At the end of the
//                            recording the engine is rebuilt outside the timing. Items:
//                            samples; counter poses = poses served per sample.
//
// Run: ./build/release/bench/fusion_bench
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/field/calibration.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/fusion/engine.hpp"
#include "hybridtrack/fusion/pose_filter.hpp"
#include "hybridtrack/fusion/tool_estimator.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"

namespace {

using namespace hybridtrack;

constexpr std::size_t kTableSize = 4096;

Pose make_pose(const Eigen::Quaterniond& q, const Eigen::Vector3d& p) {
  return *Pose::from_quaternion(q.normalized(), p);
}

Eigen::Vector3d gaussian3(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> n(0.0, sigma);
  return {n(rng), n(rng), n(rng)};
}

/// A smooth trajectory with period kTableSize samples at `rate_hz` (phase u in [0, 1)).
Pose periodic_truth(double u) {
  const double a = 2.0 * std::numbers::pi * u;
  return make_pose(quaternion_exp(Eigen::Vector3d(0.3 * std::sin(a), 0.2 * std::cos(2.0 * a), 0.5 + 0.1 * std::sin(3.0 * a))),
                   Eigen::Vector3d(40.0 * std::sin(a), 25.0 * std::sin(2.0 * a + 0.5), -280.0 + 20.0 * std::cos(a)));
}

void BM_PoseFilterUpdate(benchmark::State& state) {
  constexpr double kRate = 100.0, kSigmaMm = 0.25, kSigmaRad = 0.003;
  std::mt19937_64 rng(1);
  std::vector<Pose> table;
  table.reserve(kTableSize);
  for (std::size_t k = 0; k < kTableSize; ++k) {
    const Pose T = periodic_truth(static_cast<double>(k) / kTableSize);
    table.push_back(
        make_pose(quaternion_exp(gaussian3(rng, kSigmaRad)) * T.rotation(), T.translation() + gaussian3(rng, kSigmaMm)));
  }
  fusion::PoseFilter filter;
  std::uint64_t k = 0;
  for (auto _ : state) {
    const fusion::FilterUpdate u =
        filter.update(static_cast<double>(k) / kRate, table[k % kTableSize], kSigmaMm, kSigmaRad);
    benchmark::DoNotOptimize(u);
    ++k;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_PoseFilterUpdate);

void BM_ToolEstimatorFusedEm(benchmark::State& state) {
  constexpr std::uint64_t kEmHz = 150;
  constexpr double kEmSigma = 0.3, kOpticalSigma = 0.1, kSigmaRad = 0.003;
  const Eigen::Vector3d bias(1.5, -1.0, 0.5);
  std::mt19937_64 rng(2);
  const auto em_at = [&](std::uint64_t i) {
    const Pose T = periodic_truth(static_cast<double>(i % kTableSize) / kTableSize);
    fusion::EmToolMeasurement m;
    m.t_s = static_cast<double>(i) / kEmHz;
    m.status = TrackingStatus::Ok;
    m.T_ref_tool =
        make_pose(quaternion_exp(gaussian3(rng, kSigmaRad)) * T.rotation(), T.translation() + bias + gaussian3(rng, kEmSigma));
    m.sigma_mm = kEmSigma;
    m.sigma_rad = kSigmaRad;
    m.sensors = 3;
    return m;
  };
  fusion::ToolEstimator estimator(0, fusion::FusionOptions{});
  // 5 s with the optics (the bias settles), then they are blocked for good.
  std::uint64_t i = 0;
  for (; i < 5 * kEmHz; ++i) {
    const fusion::EmToolMeasurement m = em_at(i);
    estimator.on_em(m);
    (void)estimator.serve(m.t_s);
    if (i % 3 == 0) {
      const Pose T = periodic_truth(static_cast<double>(i % kTableSize) / kTableSize);
      estimator.on_optical(m.t_s, make_pose(T.rotation(), T.translation() + gaussian3(rng, kOpticalSigma)),
                           TrackingStatus::Ok, kOpticalSigma);
      (void)estimator.serve(m.t_s);
    }
  }
  // The EM measurements of the occlusion, precomputed (times keep increasing across cycles).
  std::vector<fusion::EmToolMeasurement> table;
  table.reserve(kTableSize);
  for (std::size_t k = 0; k < kTableSize; ++k) table.push_back(em_at(i + k));
  const double t0 = table.front().t_s;
  const double period_s = static_cast<double>(kTableSize) / kEmHz;
  std::uint64_t k = 0, ok = 0;
  for (auto _ : state) {
    fusion::EmToolMeasurement m = table[k % kTableSize];
    const std::uint64_t pass = k / kTableSize;  // whole periods of the table played so far
    m.t_s = t0 + static_cast<double>(pass) * period_s + (m.t_s - t0);
    estimator.on_em(m);
    const fusion::ToolPose p = estimator.serve(m.t_s);
    benchmark::DoNotOptimize(p);
    if (p.status == TrackingStatus::Ok) ++ok;
    ++k;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["ok_share"] = k > 0 ? static_cast<double>(ok) / static_cast<double>(k) : 0.0;
}
BENCHMARK(BM_ToolEstimatorFusedEm);

/// The or-case world, its engine tools and calibration, and 60 s of its samples (once).
struct OrCase {
  std::optional<sim::SimulatedWorld> world;
  simdevices::SimSession session;
  field::Calibration calibration;
  std::vector<Sample> samples;
  std::string error;
};

const OrCase& or_case() {
  static const OrCase data = [] {
    OrCase c;
    auto scene = sim::load_scenario("or-case");
    if (!scene) {
      c.error = scene.error().message;
      return c;
    }
    auto world = sim::SimulatedWorld::create(std::move(*scene));
    if (!world) {
      c.error = world.error().message;
      return c;
    }
    c.world.emplace(std::move(*world));
    auto session = simdevices::make_sim_session(*c.world);
    if (!session) {
      c.error = session.error().message;
      return c;
    }
    c.session = std::move(*session);
    if (const char* path = std::getenv("HYBRIDTRACK_BENCH_CALIBRATION"); path != nullptr && *path != '\0') {
      auto read = field::read_calibration_file(path);
      if (!read) {
        c.error = read.error().message;
        return c;
      }
      c.calibration = std::move(*read);
    } else {
      c.calibration.T_opt_em = c.world->T_opt_em(0.0);  // registration only
    }
    simdevices::SimulatedStream stream(*c.world, 60.0);
    Sample s;
    while (stream.next(s)) c.samples.push_back(s);
    return c;
  }();
  return data;
}

void BM_EngineOrCase(benchmark::State& state, fusion::FusionMode mode) {
  const OrCase& c = or_case();
  if (!c.error.empty() || c.samples.empty()) {
    state.SkipWithError(c.error.empty() ? "no samples" : c.error.c_str());
    return;
  }
  const fusion::EngineOptions options = simdevices::default_engine_options(*c.world, c.calibration, mode);
  const auto build = [&]() -> std::optional<fusion::FusionEngine> {
    auto engine = fusion::FusionEngine::create(c.session.tools, c.calibration, options);
    if (!engine) return std::nullopt;
    return std::move(*engine);
  };
  std::optional<fusion::FusionEngine> engine = build();
  if (!engine) {
    state.SkipWithError("the engine cannot be built");
    return;
  }
  std::size_t i = 0;
  std::uint64_t poses = 0;
  for (auto _ : state) {
    const std::span<const fusion::ToolPose> out = engine->push(c.samples[i]);
    benchmark::DoNotOptimize(out.data());
    poses += out.size();
    if (++i == c.samples.size()) {
      state.PauseTiming();
      engine = build();
      i = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["poses"] = static_cast<double>(poses) / static_cast<double>(state.iterations());
  state.counters["samples_60s"] = static_cast<double>(c.samples.size());
  state.SetLabel(std::getenv("HYBRIDTRACK_BENCH_CALIBRATION") != nullptr ? "calibration file" : "registration only");
}
BENCHMARK_CAPTURE(BM_EngineOrCase, fused, fusion::FusionMode::Fused);
BENCHMARK_CAPTURE(BM_EngineOrCase, arbitration, fusion::FusionMode::Arbitration);

}  // namespace
