#pragma once
/// A complete EM-to-optical calibration: the registration of the EM frame into the optical
/// frame (paper eq. 1), the sensor-to-marker offsets (paper 2.2), the static field model
/// (paper eqs. 2-3) and the reports that say how good each part is. Stored by
/// `write_calibration_file`, applied by `EmCorrector`.

#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/cross_validation.hpp"
#include "hybridtrack/field/field_model.hpp"
#include "hybridtrack/field/local_error_map.hpp"

namespace hybridtrack::field {

/// What happens to a reading outside the calibrated volume. Either way its status is
/// `OutOfVolume`: it is never extrapolated and never reported as corrected.
enum class OutOfVolumePolicy {
  PassUncorrected,  ///< registered into the optical frame (eq. 1) but not corrected
  Drop,             ///< no position at all
};

/// "pass" or "drop".
[[nodiscard]] std::string_view to_string(OutOfVolumePolicy policy);
/// Parses "pass" or "drop"; the error names the text.
[[nodiscard]] Result<OutOfVolumePolicy> parse_out_of_volume_policy(std::string_view text);

/// How the EM-to-optical registration T_opt_em was found and how well it fits.
struct RegistrationSummary {
  std::string method = "svd";           ///< "svd" (paper eq. 1), "svd-robust" or "hand-eye"
  std::size_t pairs = 0;                ///< pairs given
  std::vector<std::size_t> rejected;    ///< pairs left out as outliers (row order of the input)
  double fre_rms_mm = std::numeric_limits<double>::quiet_NaN();  ///< RMS residual of the kept pairs (mm)
  double fre_max_mm = std::numeric_limits<double>::quiet_NaN();  ///< largest residual of the kept pairs (mm)
};

/// The pose of one EM sensor in the frame of the optical marker it is fixed to.
struct SensorOffset {
  std::string sensor;                  ///< sensor name as in the pairs files ("stylus")
  Pose T_marker_sensor;                ///< sensor frame into the marker frame (mm)
  std::string method;                  ///< "design", "monte-carlo" (paper 2.2), "least-squares", "hand-eye"
  double residual_rms_mm = std::numeric_limits<double>::quiet_NaN();  ///< of that calibration (mm)
};

/// One figure of a device that a calibration measured, or the documented default it assumed
/// where the data could not give it.
struct DeviceFigure {
  double value = std::numeric_limits<double>::quiet_NaN();  ///< in the unit its name says
  double sd = std::numeric_limits<double>::quiet_NaN();     ///< its standard uncertainty, same unit; NaN: unknown
  bool measured = false;    ///< false: assumed (the run's start-up summary says so)
  std::size_t samples = 0;  ///< how many measurements it comes from
};

/// The EM tracker's per-axis jitter against range: sigma(r) = max(floor, sigma_ref (r / r_ref)^k)
/// (a DC dipole field falls as r^-3, so position noise grows about as r^4), fitted to the
/// still periods of a calibration recording; orientation likewise with its own exponent.
struct EmJitterLaw {
  double sigma_ref_mm = 0.5 / 1.7320508075688772;  ///< per-axis sigma at range_ref_mm (mm)
  double range_ref_mm = 305.0;                     ///< mm
  double exponent = 4.0;
  double floor_mm = 0.02;                          ///< quantisation floor (mm)
  double orientation_sigma_ref_deg = 0.1;          ///< per-axis orientation sigma at range_ref_mm (deg)
  double orientation_exponent = 3.0;
  bool measured = false;   ///< false: the documented defaults above (assumed)
  std::size_t dwells = 0;  ///< still periods the fit used
};

/// What a calibration knows about one of its devices.
struct DeviceFigures {
  /// The device kind the calibration was made with: "fob", "ndi" or "sim:<scenario>"; a run
  /// refuses a calibration made with another kind.
  std::string kind;
  std::string model;   ///< as the device reported it ("6DFOB", "Polaris Control Firmware"); empty: none
  std::string serial;  ///< as the device reported it; empty when its protocol gives none
  /// Host receive time minus measurement time (s). The EM latency is measured against the
  /// optical one by temporal calibration; the optical latency itself cannot be (assumed).
  DeviceFigure latency_s;
  /// Per-sample sd of the host receive time about the device's regular frame clock (s),
  /// from the intervals between its frames (`session::receive_jitter_s`).
  DeviceFigure receive_jitter_s;
  /// Per-axis position jitter of a still sensor or marker (mm); for EM at `em_jitter`'s range.
  DeviceFigure jitter_mm;
  EmJitterLaw em_jitter;  ///< EM only
};

/// What EM's bound missed in occlusions cut into the calibration's own run
/// (`session::measure_bound_coverage`): the EM poses of each gap that could have been `Ok`,
/// judged against the optical poses held back, under calibrations fitted to the other half
/// of the run.
struct BoundCoverage {
  bool measured = false;  ///< false: not measured, no allowance
  /// Added to EM's systematic bound (mm, >= 0): the `confidence` quantile of the excess of
  /// an error over its bound.
  double extra_mm = 0.0;
  double confidence = 0.999;  ///< the stated coverage of the bound with the allowance
  std::size_t gaps = 0;   ///< held-out gaps judged
  std::size_t poses = 0;  ///< EM poses in them that could have been Ok
  /// The share of those poses beyond their bound without the allowance.
  double share_beyond = 0.0;
};

/// Everything `hybridtrack calibrate` found, as stored in a calibration file.
struct Calibration {
  std::string em_device = "unknown";       ///< which EM tracker this is for ("sim:paper-lab", a serial number)
  std::string optical_device = "unknown";  ///< which optical tracker
  std::string created_utc;                 ///< ISO 8601, e.g. "2026-12-13T23:50:00Z"
  std::string source;                      ///< where the calibration data came from (file name)
  Pose T_opt_em;                           ///< EM frame into the optical frame (mm), paper eq. 1
  RegistrationSummary registration;
  std::vector<SensorOffset> sensor_offsets;
  std::shared_ptr<const FieldModel> model;  ///< null: registration only, readings are never corrected
  FitReport fit;                            ///< of the model; empty (method "") without a model
  /// The model's held-out error by place (`build_local_error_map` of the cross-validation);
  /// empty without a model and in files without one (then `fit.cv_p95_mm` stands everywhere).
  LocalErrorMap local_error;
  double volume_margin_mm = 0.0;            ///< a reading within this of volume() counts as inside (mm), >= 0
  OutOfVolumePolicy out_of_volume = OutOfVolumePolicy::PassUncorrected;
  /// The devices it was made with and what it measured about them; none in files of
  /// version 1 and in calibrations of simulated scenes made before version 2.
  std::optional<DeviceFigures> em_figures;
  std::optional<DeviceFigures> optical_figures;
  /// The tools (names) whose samples made it; empty: not recorded.
  std::vector<std::string> tools;
  BoundCoverage bound_coverage;  ///< not measured in files without it

  /// "nearest", "trilinear", "poly", "rbf", or "none" without a model.
  [[nodiscard]] std::string_view method() const { return model ? model->method() : std::string_view("none"); }
};

}  // namespace hybridtrack::field
