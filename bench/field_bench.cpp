// Cost of the static EM distortion models of the `field` module (paper 2.4): evaluating a
// fitted model (one correction) and fitting it.
//
// Synthetic data, all in the EM frame, positions in mm:
//   - volume: the 200 x 200 x 200 mm box [-100, 100] x [-100, 100] x [-250, -50];
//   - position distortion Delta(p): a smooth sinusoid of about 5 mm amplitude, 500 mm wavelength;
//   - orientation distortion r(p): a smooth rotation-vector field of up to about 5 degrees, so
//     every model also fits and evaluates the rotation path;
//   - samples: p_reference = p_measured + Delta(p_measured) + N(0, 0.2 mm) per axis,
//     q_reference = exp(r(p_measured) + N(0, 0.05 deg) per axis) * q_measured, with q_measured a
//     random orientation; scattered samples are uniform in the volume, grid samples sit on
//     the 5 x 5 x 5 lattice of 50 mm pitch with +-1.5 mm placement jitter.
//   All randomness comes from seeded std::mt19937_64, so every run sees the same data.
//
// What is measured:
//   BM_PositionOffset/<model>, BM_RotationCorrection/<model>
//     One call of FieldModel::position_offset(p) or rotation_correction(p) (through the
//     FieldModel interface, as callers use it), at 4096 precomputed random query points in
//     the volume, cycled. Time column: ns per call; items_per_second: calls per second.
//     Models: nearest and trilinear (5 x 5 x 5 grid, 50 mm), poly4 and poly6 (fixed total
//     degree, fitted on 2,000 samples), rbf500 and rbf2000 (500 and 2,000 centres). The
//     models are fitted once, outside the timing. Counter err_rms_mm: RMS over the query
//     points of |Delta_model(p) - Delta_true(p)| (mm), a sanity check of the fitted model.
//   BM_FitGridLut/125                fit_grid_lut on the 125 grid samples (time per fit).
//   BM_FitPolynomial/<n>/<degree>    PolynomialModel::fit on n samples at a fixed degree;
//                                    ms per fit.
//   BM_FitPolynomialCv/10000         PolynomialModel::fit with the degree chosen by 5-fold CV
//                                    among 1..6 (degree = -1, max_degree = 6); ms per fit;
//                                    counter degree: the degree chosen.
//   BM_FitRbf/<n>                    RbfModel::fit on n samples (n centres); ms per fit.
//   BM_CrossValidatePoly4/2000       cross_validate of fit_polynomial (degree 4) with 5 folds
//                                    on 2,000 samples (5 fold fits + the final fit); ms per
//                                    call; counter cv_rms_mm: its held-out RMS error (mm).
//   Fit benchmarks report items_per_second = samples processed per second.
//
// Run: ./build/release/bench/field_bench (the whole suite takes well under two minutes).
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <benchmark/benchmark.h>

#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/field/field_model.hpp"
#include "hybridtrack/field/grid_lut.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/field/rbf_model.hpp"

namespace {

namespace field = hybridtrack::field;

// --- synthetic data ------------------------------------------------------------------------

const Eigen::Vector3d kLow(-100.0, -100.0, -250.0);  // volume corner (EM frame, mm)
const Eigen::Vector3d kHigh(100.0, 100.0, -50.0);    // opposite corner (EM frame, mm)
constexpr double kPositionNoiseMm = 0.2;             // sigma per axis
constexpr double kRotationNoiseRad = 0.05 * std::numbers::pi / 180.0;  // sigma per axis
constexpr std::size_t kQueries = 4096;               // power of two: cycled by masking

/// The position distortion Delta(p) (EM frame, mm): ~5 mm, 500 mm wavelength.
Eigen::Vector3d true_offset(const Eigen::Vector3d& p) {
  const double k = 2.0 * std::numbers::pi / 500.0;
  return 5.0 * Eigen::Vector3d(std::sin(k * p.x() + 0.3) * std::cos(k * p.y()),
                               std::sin(k * p.y()) * std::cos(k * p.z() + 1.0),
                               std::cos(k * p.x()) * std::sin(k * p.z()));
}

/// The orientation distortion r(p) (rotation vector, EM frame, rad): up to ~5 degrees.
Eigen::Vector3d true_rotation(const Eigen::Vector3d& p) {
  const double k = 2.0 * std::numbers::pi / 600.0;
  return 0.05 * Eigen::Vector3d(std::sin(k * p.x()) + 0.5, std::cos(k * p.y()) * std::sin(k * p.z()),
                                std::sin(k * (p.x() + p.y())));
}

/// exp of a rotation vector (rad) as a unit quaternion.
Eigen::Quaterniond exp_so3(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, r / angle));
}

Eigen::Vector3d random_point(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return kLow + (kHigh - kLow).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
}

/// Appends one sample measured at `p_measured`, with noisy reference position and orientation.
void add_sample(std::mt19937_64& rng, field::FieldSamples& s, const Eigen::Vector3d& p_measured) {
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  const Eigen::Vector3d e_p(unit(rng), unit(rng), unit(rng));
  const Eigen::Vector3d e_r(unit(rng), unit(rng), unit(rng));
  const Eigen::Quaterniond q_measured = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
  s.p_measured_em.push_back(p_measured);
  s.p_reference_em.push_back(p_measured + true_offset(p_measured) + kPositionNoiseMm * e_p);
  s.q_measured_em.push_back(q_measured);
  s.q_reference_em.push_back((exp_so3(true_rotation(p_measured) + kRotationNoiseRad * e_r) * q_measured).normalized());
}

/// `n` samples uniform in the volume.
field::FieldSamples scattered_samples(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  field::FieldSamples s;
  for (std::size_t i = 0; i < n; ++i) add_sample(rng, s, random_point(rng));
  return s;
}

/// The 125 samples of the 5 x 5 x 5 lattice of 50 mm pitch spanning the volume, each placed
/// within +-1.5 mm of its node.
field::FieldSamples grid_samples(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-1.5, 1.5);
  field::FieldSamples s;
  for (int k = 0; k < 5; ++k) {
    for (int j = 0; j < 5; ++j) {
      for (int i = 0; i < 5; ++i) {
        const Eigen::Vector3d node = kLow + 50.0 * Eigen::Vector3d(i, j, k);
        add_sample(rng, s, node + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng)));
      }
    }
  }
  return s;
}

const std::vector<Eigen::Vector3d>& query_points() {
  static const std::vector<Eigen::Vector3d> points = [] {
    std::mt19937_64 rng(2024);
    std::vector<Eigen::Vector3d> out;
    out.reserve(kQueries);
    for (std::size_t i = 0; i < kQueries; ++i) out.push_back(random_point(rng));
    return out;
  }();
  return points;
}

// --- fitted models, built once per process, outside any timing -------------------------------

enum class Kind { kNearest, kTrilinear, kPoly4, kPoly6, kRbf500, kRbf2000 };

struct Fitted {
  std::unique_ptr<field::FieldModel> model;  // null when the fit failed
  std::string error;                         // the fit's message when it failed
  double err_rms_mm = 0.0;                   // RMS |Delta_model - Delta_true| over the query points
};

Fitted fit_model(Kind kind) {
  Fitted f;
  hybridtrack::Result<std::unique_ptr<field::FieldModel>> r = nullptr;
  switch (kind) {
    case Kind::kNearest:
    case Kind::kTrilinear: {
      auto lut = field::fit_grid_lut(grid_samples(11));
      if (!lut) {
        f.error = lut.error().message;
        return f;
      }
      if (kind == Kind::kNearest) {
        r = std::make_unique<field::NearestNodeModel>(lut->nearest());
      } else {
        r = std::make_unique<field::TrilinearModel>(lut->trilinear());
      }
      break;
    }
    case Kind::kPoly4:
    case Kind::kPoly6: {
      field::PolynomialOptions options;
      options.degree = kind == Kind::kPoly4 ? 4 : 6;
      r = field::fit_polynomial(scattered_samples(2000, 12), options);
      break;
    }
    case Kind::kRbf500:
    case Kind::kRbf2000:
      r = field::fit_rbf(scattered_samples(kind == Kind::kRbf500 ? 500 : 2000, 13));
      break;
  }
  if (!r) {
    f.error = r.error().message;
    return f;
  }
  f.model = std::move(*r);
  double sum = 0.0;
  for (const Eigen::Vector3d& p : query_points()) sum += (f.model->position_offset(p) - true_offset(p)).squaredNorm();
  f.err_rms_mm = std::sqrt(sum / static_cast<double>(kQueries));
  return f;
}

const Fitted& fitted(Kind kind) {
  static std::array<std::unique_ptr<Fitted>, 6> cache;
  auto& slot = cache[static_cast<std::size_t>(kind)];
  if (!slot) slot = std::make_unique<Fitted>(fit_model(kind));
  return *slot;
}

// --- one correction ------------------------------------------------------------------------

void BM_PositionOffset(benchmark::State& state, Kind kind) {
  const Fitted& f = fitted(kind);
  if (!f.model) {
    state.SkipWithError(f.error.c_str());
    return;
  }
  const field::FieldModel& model = *f.model;
  const std::vector<Eigen::Vector3d>& points = query_points();
  std::size_t i = 0;
  for (auto _ : state) {
    Eigen::Vector3d d = model.position_offset(points[i]);
    benchmark::DoNotOptimize(d);
    i = (i + 1) & (kQueries - 1);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["err_rms_mm"] = f.err_rms_mm;
}

void BM_RotationCorrection(benchmark::State& state, Kind kind) {
  const Fitted& f = fitted(kind);
  if (!f.model) {
    state.SkipWithError(f.error.c_str());
    return;
  }
  if (!f.model->corrects_orientation()) {
    state.SkipWithError("model was fitted without orientations");
    return;
  }
  const field::FieldModel& model = *f.model;
  const std::vector<Eigen::Vector3d>& points = query_points();
  std::size_t i = 0;
  for (auto _ : state) {
    Eigen::Vector3d r = model.rotation_correction(points[i]);
    benchmark::DoNotOptimize(r);
    i = (i + 1) & (kQueries - 1);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}

BENCHMARK_CAPTURE(BM_PositionOffset, nearest, Kind::kNearest);
BENCHMARK_CAPTURE(BM_PositionOffset, trilinear, Kind::kTrilinear);
BENCHMARK_CAPTURE(BM_PositionOffset, poly4, Kind::kPoly4);
BENCHMARK_CAPTURE(BM_PositionOffset, poly6, Kind::kPoly6);
BENCHMARK_CAPTURE(BM_PositionOffset, rbf500, Kind::kRbf500);
BENCHMARK_CAPTURE(BM_PositionOffset, rbf2000, Kind::kRbf2000);
BENCHMARK_CAPTURE(BM_RotationCorrection, nearest, Kind::kNearest);
BENCHMARK_CAPTURE(BM_RotationCorrection, trilinear, Kind::kTrilinear);
BENCHMARK_CAPTURE(BM_RotationCorrection, poly4, Kind::kPoly4);
BENCHMARK_CAPTURE(BM_RotationCorrection, poly6, Kind::kPoly6);
BENCHMARK_CAPTURE(BM_RotationCorrection, rbf500, Kind::kRbf500);
BENCHMARK_CAPTURE(BM_RotationCorrection, rbf2000, Kind::kRbf2000);

// --- fitting -------------------------------------------------------------------------------

void BM_FitGridLut(benchmark::State& state) {
  const field::FieldSamples s = grid_samples(21);
  for (auto _ : state) {
    auto lut = field::fit_grid_lut(s);
    if (!lut) {
      state.SkipWithError(lut.error().message.c_str());
      break;
    }
    benchmark::DoNotOptimize(lut);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * s.size()));
}
BENCHMARK(BM_FitGridLut)->Arg(125)->Unit(benchmark::kMicrosecond);

// Args: {samples, degree}.
void BM_FitPolynomial(benchmark::State& state) {
  const field::FieldSamples s = scattered_samples(static_cast<std::size_t>(state.range(0)), 22);
  field::PolynomialOptions options;
  options.degree = static_cast<int>(state.range(1));
  for (auto _ : state) {
    auto model = field::PolynomialModel::fit(s, options);
    if (!model) {
      state.SkipWithError(model.error().message.c_str());
      break;
    }
    benchmark::DoNotOptimize(model);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * s.size()));
}
BENCHMARK(BM_FitPolynomial)->Args({100000, 4})->Args({100000, 6})->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_FitPolynomialCv(benchmark::State& state) {
  const field::FieldSamples s = scattered_samples(static_cast<std::size_t>(state.range(0)), 23);
  field::PolynomialOptions options;
  options.degree = -1;
  options.max_degree = 6;
  int degree = 0;
  for (auto _ : state) {
    auto model = field::PolynomialModel::fit(s, options);
    if (!model) {
      state.SkipWithError(model.error().message.c_str());
      break;
    }
    degree = (*model)->degree();
    benchmark::DoNotOptimize(model);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * s.size()));
  state.counters["degree"] = degree;
}
BENCHMARK(BM_FitPolynomialCv)->Arg(10000)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_FitRbf(benchmark::State& state) {
  const field::FieldSamples s = scattered_samples(static_cast<std::size_t>(state.range(0)), 24);
  for (auto _ : state) {
    auto model = field::RbfModel::fit(s);
    if (!model) {
      state.SkipWithError(model.error().message.c_str());
      break;
    }
    benchmark::DoNotOptimize(model);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * s.size()));
}
BENCHMARK(BM_FitRbf)->Arg(1000)->Arg(2000)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_CrossValidatePoly4(benchmark::State& state) {
  const field::FieldSamples s = scattered_samples(static_cast<std::size_t>(state.range(0)), 25);
  field::PolynomialOptions options;
  options.degree = 4;
  const field::FieldFitter fitter = [options](const field::FieldSamples& t) {
    return field::fit_polynomial(t, options);
  };
  double cv_rms_mm = 0.0;
  for (auto _ : state) {
    auto report = field::cross_validate(s, 5, 1, fitter);
    if (!report) {
      state.SkipWithError(report.error().message.c_str());
      break;
    }
    cv_rms_mm = report->cv_rms_mm;
    benchmark::DoNotOptimize(report);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * s.size()));
  state.counters["cv_rms_mm"] = cv_rms_mm;
}
BENCHMARK(BM_CrossValidatePoly4)->Arg(2000)->Unit(benchmark::kMillisecond);

}  // namespace
