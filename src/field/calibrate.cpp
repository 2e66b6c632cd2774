#include "hybridtrack/field/calibrate.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string_view>
#include <utility>
#include <vector>

#include "hybridtrack/field/grid_lut.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/field/rbf_model.hpp"
#include "hybridtrack/registration/point_registration.hpp"
#include "hybridtrack/registration/robust_registration.hpp"

namespace hybridtrack::field {
namespace {

constexpr std::array<std::string_view, 4> kMethods = {"nearest", "trilinear", "poly", "rbf"};

bool known_method(std::string_view method) {
  return std::find(kMethods.begin(), kMethods.end(), method) != kMethods.end();
}

Error unknown_method(std::string_view method) {
  return Error{ErrorCode::InvalidArgument,
               fmt::format("unknown field-model method '{}' (nearest, trilinear, poly or rbf)", method)};
}

}  // namespace

bool CalibrationResult::usable() const {
  return registration_usable && calibration.model != nullptr && calibration.fit.usable();
}

std::string CalibrationResult::degeneracy() const {
  if (!registration_usable) {
    if (calibration.registration.method == "svd-robust") {
      return fmt::format("the robust registration is not usable ({} of {} pairs rejected)",
                         calibration.registration.rejected.size(), calibration.registration.pairs);
    }
    return "the registration is not usable (degenerate point layout)";
  }
  if (calibration.model == nullptr) return "no field model was fitted";
  if (!calibration.fit.usable()) return "the fit report is not usable (non-finite figures)";
  return {};
}

FieldFitter make_field_fitter(const CalibrateOptions& options, bool for_cv) {
  if (options.method == "nearest" || options.method == "trilinear") {
    const bool nearest = options.method == "nearest";
    GridLutOptions o;
    o.spacing_mm = options.grid_spacing_mm;
    o.fill_missing_nodes = for_cv;
    return [o, nearest](const FieldSamples& s) -> Result<std::unique_ptr<FieldModel>> {
      auto lut = fit_grid_lut(s, o);
      if (!lut) return std::unexpected(lut.error());
      if (nearest) return std::make_unique<NearestNodeModel>(*lut);
      return std::make_unique<TrilinearModel>(*lut);
    };
  }
  if (options.method == "poly") {
    PolynomialOptions o;
    o.degree = options.degree;
    o.max_degree = options.max_degree;
    o.lambda = options.lambda;
    o.folds = options.folds;
    o.cv_block_mm = options.cv_block_mm;
    o.seed = options.seed;
    o.support_cell_mm = options.support_cell_mm;
    return [o](const FieldSamples& s) { return fit_polynomial(s, o); };
  }
  if (options.method == "rbf") {
    RbfOptions o;
    o.smoothing = options.smoothing;
    o.max_centres = options.max_centres;
    o.support_cell_mm = options.support_cell_mm;
    return [o](const FieldSamples& s) { return fit_rbf(s, o); };
  }
  return [error = unknown_method(options.method)](const FieldSamples&) -> Result<std::unique_ptr<FieldModel>> {
    return std::unexpected(error);
  };
}

Result<CalibrationResult> calibrate(const io::CalibrationPairs& pairs, const CalibrateOptions& options) {
  if (!known_method(options.method)) return std::unexpected(unknown_method(options.method));
  if (!std::isfinite(options.volume_margin_mm) || options.volume_margin_mm < 0.0) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("volume margin {} mm is not a finite number >= 0", options.volume_margin_mm));
  }
  const std::size_t n = pairs.size();
  if (pairs.q_em.size() != pairs.q_opt.size() || (!pairs.q_em.empty() && pairs.q_em.size() != n)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("{} pairs with {} EM and {} optical orientations (need none or one each per pair)", n,
                            pairs.q_em.size(), pairs.q_opt.size()));
  }

  // Registration of the EM frame into the optical frame (eq. 1): p_opt = R p_em + T.
  CalibrationResult out;
  Calibration& cal = out.calibration;
  cal.registration.pairs = n;
  std::vector<bool> keep(n, true);
  if (options.robust) {
    auto reg = registration::register_points_robust(pairs.p_em, pairs.p_opt);
    if (!reg) return std::unexpected(reg.error().with_context("registration"));
    cal.T_opt_em = reg->fit.T_fixed_moving;
    cal.registration.method = "svd-robust";
    cal.registration.rejected = reg->rejected;
    cal.registration.fre_rms_mm = reg->fit.fre_rms_mm;
    for (const std::size_t i : reg->rejected) keep[i] = false;
    double max_residual = 0.0;
    for (std::size_t i = 0; i < n; ++i)
      if (keep[i]) max_residual = std::max(max_residual, reg->residuals_mm[i]);
    cal.registration.fre_max_mm = max_residual;
    out.registration_usable = reg->usable();
  } else {
    auto reg = registration::register_points(pairs.p_em, pairs.p_opt);
    if (!reg) return std::unexpected(reg.error().with_context("registration"));
    cal.T_opt_em = reg->T_fixed_moving;
    cal.registration.method = "svd";
    cal.registration.fre_rms_mm = reg->fre_rms_mm;
    cal.registration.fre_max_mm = *std::max_element(reg->residuals_mm.begin(), reg->residuals_mm.end());
    out.registration_usable = reg->usable();
  }
  cal.volume_margin_mm = options.volume_margin_mm;
  cal.out_of_volume = options.out_of_volume;
  if (!out.registration_usable) return out;

  // Training samples in the EM frame: p_ref = R^T (P_opt - T) (eq. 2).
  const bool orientation = pairs.has_orientation() && options.orientation;
  const Pose T_em_opt = cal.T_opt_em.inverse();
  FieldSamples samples;
  for (std::size_t i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    samples.p_measured_em.push_back(pairs.p_em[i]);
    samples.p_reference_em.push_back(T_em_opt * pairs.p_opt[i]);
    if (orientation) {
      samples.q_measured_em.push_back(pairs.q_em[i]);
      samples.q_reference_em.push_back(T_em_opt.rotation() * pairs.q_opt[i]);
    }
  }

  auto model = make_field_fitter(options, false)(samples);
  if (!model) return std::unexpected(model.error().with_context(fmt::format("{} fit", options.method)));
  cal.model = std::shared_ptr<const FieldModel>(std::move(*model));
  std::vector<double> held_out_mm;
  auto report = cross_validate(samples, options.folds, options.seed, make_field_fitter(options, true),
                               options.cv_block_mm, cal.model.get(), &held_out_mm);
  if (!report) return std::unexpected(report.error().with_context("cross-validation"));
  cal.fit = std::move(*report);
  auto local = build_local_error_map(samples.p_measured_em, held_out_mm, options.local_error);
  if (!local) return std::unexpected(local.error().with_context("local error map"));
  cal.local_error = std::move(*local);
  return out;
}

}  // namespace hybridtrack::field
