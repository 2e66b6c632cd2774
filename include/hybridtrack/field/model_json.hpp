#pragma once
/// The stored form of a fitted static-distortion model: a JSON object with the method and
/// every fitted parameter, enough to rebuild a model that evaluates bit for bit like the
/// one that was fitted. It is the "model" object of a calibration file (docs/file-formats.md):
///   nearest, trilinear: {"method", "grid": {origin_mm, spacing_mm, counts, filled_nodes,
///                        p_mag_mm, delta_mm, rotation_correction_rad}}, node arrays i-fastest
///   poly:               {"method", "degree", "lambda", "volume", "position_coefficients_mm",
///                        "rotation_coefficients_rad"}  (3 rows each; [] rows when not fitted)
///   rbf:                {"method", "kernel": "r^3 + linear", "smoothing", "samples_given",
///                        "volume", "centres_normalised", "position_weights_mm",
///                        "position_tail_mm", "rotation_weights_rad", "rotation_tail_rad"}
/// Every model also has "corrects_orientation" and "volume" {min_mm, max_mm} (EM frame).

#include <memory>
#include <string_view>

#include <nlohmann/json.hpp>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/field/field_model.hpp"

namespace hybridtrack::field {

/// The stored form of `model`. Fails (InvalidArgument) for a model type this module does not
/// know how to store.
[[nodiscard]] Result<nlohmann::json> model_to_json(const FieldModel& model);

/// Rebuilds a model from its stored form. Errors name the field ("model.grid.delta_mm[17]:
/// expected an array of 3 numbers"); `path` prefixes them.
[[nodiscard]] Result<std::shared_ptr<const FieldModel>> model_from_json(const nlohmann::json& j,
                                                                        std::string_view path = "model");

/// The stored form of a volume: {"min_mm": [x, y, z], "max_mm": [x, y, z]} (EM frame).
[[nodiscard]] nlohmann::json volume_to_json(const Volume& volume);
/// Reads a stored volume; fails unless min <= max on every axis and all are finite.
[[nodiscard]] Result<Volume> volume_from_json(const nlohmann::json& j, std::string_view path);

}  // namespace hybridtrack::field
