#include "hybridtrack/field/calibration_file.hpp"

#include <zlib.h>

#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>

#include "hybridtrack/field/model_json.hpp"
#include "hybridtrack/io/text_file.hpp"
#include "json_fields.hpp"

namespace hybridtrack::field {

using nlohmann::json;
namespace jf = json_fields;

std::string_view to_string(OutOfVolumePolicy policy) {
  return policy == OutOfVolumePolicy::Drop ? "drop" : "pass";
}

Result<OutOfVolumePolicy> parse_out_of_volume_policy(std::string_view text) {
  if (text == "pass") return OutOfVolumePolicy::PassUncorrected;
  if (text == "drop") return OutOfVolumePolicy::Drop;
  return fail(ErrorCode::InvalidArgument, fmt::format("out-of-volume policy '{}' is not 'pass' or 'drop'", text));
}

namespace {

/// A figure that may be "not computed": NaN is stored as null.
json figure(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

Result<double> figure_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = jf::member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  if ((*m)->is_null()) return std::numeric_limits<double>::quiet_NaN();
  return jf::number(**m, jf::join(path, key));
}

json fit_to_json(const FitReport& f) {
  return json{{"method", f.method},
              {"samples", f.samples},
              {"residual_rms_mm", figure(f.residual_rms_mm)},
              {"residual_max_mm", figure(f.residual_max_mm)},
              {"cv_rms_mm", figure(f.cv_rms_mm)},
              {"cv_max_mm", figure(f.cv_max_mm)},
              {"cv_p95_mm", figure(f.cv_p95_mm)},
              {"folds", f.folds},
              {"cv_block_mm", f.cv_block_mm},
              {"rotation_residual_rms_deg", figure(f.rotation_residual_rms_deg)},
              {"rotation_cv_rms_deg", figure(f.rotation_cv_rms_deg)},
              {"coverage", figure(f.coverage)},
              {"parameters", f.parameters}};
}

Result<FitReport> fit_from_json(const json& j, std::string_view path) {
  FitReport f;
  auto method = jf::string_at(j, "method", path);
  if (!method) return std::unexpected(method.error());
  f.method = *method;
  auto samples = jf::count_at(j, "samples", path);
  if (!samples) return std::unexpected(samples.error());
  f.samples = *samples;
  auto folds = jf::count_at(j, "folds", path);
  if (!folds) return std::unexpected(folds.error());
  f.folds = static_cast<int>(*folds);
  auto parameters = jf::string_at(j, "parameters", path);
  if (!parameters) return std::unexpected(parameters.error());
  f.parameters = *parameters;
  auto block = jf::number_at(j, "cv_block_mm", path);
  if (!block) return std::unexpected(block.error());
  f.cv_block_mm = *block;
  const std::pair<const char*, double*> figures[] = {
      {"residual_rms_mm", &f.residual_rms_mm},
      {"residual_max_mm", &f.residual_max_mm},
      {"cv_rms_mm", &f.cv_rms_mm},
      {"cv_max_mm", &f.cv_max_mm},
      {"cv_p95_mm", &f.cv_p95_mm},
      {"rotation_residual_rms_deg", &f.rotation_residual_rms_deg},
      {"rotation_cv_rms_deg", &f.rotation_cv_rms_deg},
      {"coverage", &f.coverage}};
  for (const auto& [key, out] : figures) {
    auto v = figure_at(j, key, path);
    if (!v) return std::unexpected(v.error());
    *out = *v;
  }
  return f;
}

json device_figure_json(const DeviceFigure& f) {
  return json{{"value", figure(f.value)}, {"sd", figure(f.sd)}, {"measured", f.measured}, {"samples", f.samples}};
}

Result<DeviceFigure> device_figure_from_json(const json& obj, std::string_view key, std::string_view path) {
  auto m = jf::member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  const std::string here = jf::join(path, key);
  DeviceFigure f;
  auto value = figure_at(**m, "value", here);
  if (!value) return std::unexpected(value.error());
  f.value = *value;
  auto sd = figure_at(**m, "sd", here);
  if (!sd) return std::unexpected(sd.error());
  f.sd = *sd;
  auto measured = jf::bool_at(**m, "measured", here);
  if (!measured) return std::unexpected(measured.error());
  f.measured = *measured;
  auto samples = jf::count_at(**m, "samples", here);
  if (!samples) return std::unexpected(samples.error());
  f.samples = *samples;
  return f;
}

json device_figures_json(const std::optional<DeviceFigures>& d) {
  if (!d) return nullptr;
  const EmJitterLaw& e = d->em_jitter;
  return json{{"kind", d->kind},
              {"model", d->model},
              {"serial", d->serial},
              {"latency_s", device_figure_json(d->latency_s)},
              {"jitter_mm", device_figure_json(d->jitter_mm)},
              {"receive_jitter_s", device_figure_json(d->receive_jitter_s)},
              {"em_jitter", json{{"sigma_ref_mm", e.sigma_ref_mm},
                                 {"range_ref_mm", e.range_ref_mm},
                                 {"exponent", e.exponent},
                                 {"floor_mm", e.floor_mm},
                                 {"orientation_sigma_ref_deg", e.orientation_sigma_ref_deg},
                                 {"orientation_exponent", e.orientation_exponent},
                                 {"measured", e.measured},
                                 {"dwells", e.dwells}}}};
}

Result<std::optional<DeviceFigures>> device_figures_from_json(const json& devices, std::string_view key) {
  auto m = jf::member(devices, key, "devices");
  if (!m) return std::unexpected(m.error());
  if ((*m)->is_null()) return std::optional<DeviceFigures>{};
  const std::string path = jf::join("devices", key);
  const json& d = **m;
  DeviceFigures out;
  auto kind = jf::string_at(d, "kind", path);
  if (!kind) return std::unexpected(kind.error());
  out.kind = *kind;
  auto serial = jf::string_at(d, "serial", path);
  if (!serial) return std::unexpected(serial.error());
  out.serial = *serial;
  if (d.contains("model")) {  // written since version 2 files name the model
    auto model = jf::string_at(d, "model", path);
    if (!model) return std::unexpected(model.error());
    out.model = *model;
  }
  auto latency = device_figure_from_json(d, "latency_s", path);
  if (!latency) return std::unexpected(latency.error());
  out.latency_s = *latency;
  auto jitter = device_figure_from_json(d, "jitter_mm", path);
  if (!jitter) return std::unexpected(jitter.error());
  out.jitter_mm = *jitter;
  if (d.contains("receive_jitter_s")) {  // files written before it have none: not measured
    auto receive = device_figure_from_json(d, "receive_jitter_s", path);
    if (!receive) return std::unexpected(receive.error());
    out.receive_jitter_s = *receive;
  }
  auto law = jf::member(d, "em_jitter", path);
  if (!law) return std::unexpected(law.error());
  const std::string law_path = jf::join(path, "em_jitter");
  EmJitterLaw& e = out.em_jitter;
  for (const auto& [name, field] : {std::pair{"sigma_ref_mm", &e.sigma_ref_mm}, std::pair{"range_ref_mm", &e.range_ref_mm},
                                    std::pair{"exponent", &e.exponent}, std::pair{"floor_mm", &e.floor_mm},
                                    std::pair{"orientation_sigma_ref_deg", &e.orientation_sigma_ref_deg},
                                    std::pair{"orientation_exponent", &e.orientation_exponent}}) {
    auto v = jf::number_at(**law, name, law_path);
    if (!v) return std::unexpected(v.error());
    *field = *v;
  }
  if (!(e.sigma_ref_mm > 0.0 && e.range_ref_mm > 0.0 && e.floor_mm > 0.0 && e.orientation_sigma_ref_deg > 0.0 &&
        e.exponent >= 0.0 && e.orientation_exponent >= 0.0)) {
    return fail(ErrorCode::Parse, fmt::format("{}: the jitter law needs sigma_ref_mm, range_ref_mm, floor_mm and "
                                              "orientation_sigma_ref_deg > 0 and exponents >= 0",
                                              law_path));
  }
  auto measured = jf::bool_at(**law, "measured", law_path);
  if (!measured) return std::unexpected(measured.error());
  e.measured = *measured;
  auto dwells = jf::count_at(**law, "dwells", law_path);
  if (!dwells) return std::unexpected(dwells.error());
  e.dwells = *dwells;
  return std::optional<DeviceFigures>{std::move(out)};
}

json local_error_to_json(const LocalErrorMap& m) {
  return json{{"origin_em_mm", jf::vec3_json(m.origin_em_mm)},
              {"cell_mm", m.cell_mm},
              {"cells", json::array({m.cells[0], m.cells[1], m.cells[2]})},
              {"quantile", m.quantile},
              {"global_mm", m.global_mm},
              {"error_mm", m.error_mm}};
}

Result<LocalErrorMap> local_error_from_json(const json& j, std::string_view path) {
  if (!j.is_object()) return fail(ErrorCode::Parse, fmt::format("{}: expected an object", path));
  LocalErrorMap m;
  auto origin = jf::vec3_at(j, "origin_em_mm", path);
  if (!origin) return std::unexpected(origin.error());
  m.origin_em_mm = *origin;
  auto cell = jf::number_at(j, "cell_mm", path);
  if (!cell) return std::unexpected(cell.error());
  m.cell_mm = *cell;
  auto cells = jf::member(j, "cells", path);
  if (!cells) return std::unexpected(cells.error());
  auto n = jf::numbers(**cells, 3, jf::join(path, "cells"));
  if (!n) return std::unexpected(n.error());
  for (std::size_t k = 0; k < 3; ++k) {
    if ((*n)[k] != std::floor((*n)[k]) || (*n)[k] < 1.0 || (*n)[k] > 1000.0) {
      return fail(ErrorCode::Parse, fmt::format("{}.cells[{}]: {} is not a count of cells", path, k, (*n)[k]));
    }
    m.cells[k] = static_cast<int>((*n)[k]);
  }
  auto quantile = jf::number_at(j, "quantile", path);
  if (!quantile) return std::unexpected(quantile.error());
  m.quantile = *quantile;
  auto global = jf::number_at(j, "global_mm", path);
  if (!global) return std::unexpected(global.error());
  m.global_mm = *global;
  auto values = jf::member(j, "error_mm", path);
  if (!values) return std::unexpected(values.error());
  const std::size_t count = static_cast<std::size_t>(m.cells[0]) * m.cells[1] * m.cells[2];
  auto errors = jf::numbers(**values, count, jf::join(path, "error_mm"));
  if (!errors) return std::unexpected(errors.error());
  m.error_mm = std::move(*errors);
  if (Result<void> ok = validate(m); !ok) {
    return fail(ErrorCode::Parse, fmt::format("{}: {}", path, ok.error().message));
  }
  return m;
}

}  // namespace

std::string calibration_checksum(const json& j) {
  json content = j;
  content.erase("checksum");
  const std::string text = content.dump();
  const uLong crc = crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(text.data()),
                          static_cast<uInt>(text.size()));
  return fmt::format("crc32:{:08x}", static_cast<unsigned long>(crc));
}

Result<json> calibration_to_json(const Calibration& c) {
  json j;
  j["format"] = std::string(kCalibrationFormat);
  j["version"] = kCalibrationFileVersion;
  j["units"] = json{{"length", "mm"}, {"rotation", "rad unless the key says deg"}};
  j["frames"] = json{{"T_opt_em", "maps EM-frame points into the optical-tracker frame: p_opt = T_opt_em p_em"},
                     {"model", "EM frame: Delta(p_em) is added to a measured EM position before T_opt_em (eq. 3)"},
                     {"T_marker_sensor", "maps sensor-frame points into the optical marker's frame"}};
  j["em_device"] = c.em_device;
  j["optical_device"] = c.optical_device;
  j["created_utc"] = c.created_utc;
  j["source"] = c.source;
  j["method"] = std::string(c.method());
  j["T_opt_em"] = jf::pose_json(c.T_opt_em);
  j["registration"] = json{{"method", c.registration.method},
                           {"pairs", c.registration.pairs},
                           {"rejected", c.registration.rejected},
                           {"fre_rms_mm", figure(c.registration.fre_rms_mm)},
                           {"fre_max_mm", figure(c.registration.fre_max_mm)}};
  json offsets = json::array();
  for (const SensorOffset& o : c.sensor_offsets) {
    offsets.push_back(json{{"sensor", o.sensor},
                           {"T_marker_sensor", jf::pose_json(o.T_marker_sensor)},
                           {"method", o.method},
                           {"residual_rms_mm", figure(o.residual_rms_mm)}});
  }
  j["sensor_offsets"] = std::move(offsets);
  j["devices"] = json{{"em", device_figures_json(c.em_figures)}, {"optical", device_figures_json(c.optical_figures)}};
  j["tools"] = c.tools;
  if (c.bound_coverage.measured) {
    j["bound_coverage"] = json{{"extra_mm", c.bound_coverage.extra_mm},
                               {"confidence", c.bound_coverage.confidence},
                               {"gaps", c.bound_coverage.gaps},
                               {"poses", c.bound_coverage.poses},
                               {"share_beyond", c.bound_coverage.share_beyond}};
  }
  j["volume_margin_mm"] = c.volume_margin_mm;
  j["out_of_volume"] = std::string(to_string(c.out_of_volume));
  if (c.model) {
    auto model = model_to_json(*c.model);
    if (!model) return std::unexpected(model.error());
    j["volume"] = volume_to_json(c.model->volume());
    j["fit"] = fit_to_json(c.fit);
    if (!c.local_error.empty()) j["local_error"] = local_error_to_json(c.local_error);
    j["model"] = std::move(*model);
  } else {
    j["volume"] = nullptr;
    j["fit"] = nullptr;
    j["model"] = nullptr;
  }
  j["checksum"] = calibration_checksum(j);
  return j;
}

Result<Calibration> parse_calibration(std::string_view text, std::string_view source_name,
                                      const CalibrationExpectation& expect) {
  const auto error = [&](ErrorCode code, const std::string& what) {
    return fail(code, fmt::format("calibration file {}: {}", source_name, what));
  };
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    return error(ErrorCode::Parse, "is not valid JSON (truncated or damaged?)");
  }
  if (!j.is_object()) return error(ErrorCode::Parse, "is not a JSON object");
  const auto format = j.find("format");
  if (format == j.end() || !format->is_string() || format->get<std::string>() != kCalibrationFormat) {
    return error(ErrorCode::Parse, fmt::format("format is {}, expected \"{}\"",
                                               format == j.end() ? "missing" : format->dump(), kCalibrationFormat));
  }
  const auto version = j.find("version");
  if (version == j.end() || !version->is_number_integer() ||
      (version->get<int>() != 1 && version->get<int>() != kCalibrationFileVersion)) {
    return error(ErrorCode::Parse, fmt::format("version {} is not supported (this build reads versions 1 and {})",
                                               version == j.end() ? "missing" : version->dump(),
                                               kCalibrationFileVersion));
  }
  const int file_version = version->get<int>();
  const auto checksum = j.find("checksum");
  if (checksum == j.end() || !checksum->is_string()) return error(ErrorCode::Parse, "has no checksum");
  const std::string expected = calibration_checksum(j);
  if (checksum->get<std::string>() != expected) {
    return error(ErrorCode::Parse, fmt::format("checksum {} does not match the content ({}): the file was damaged "
                                               "or edited",
                                               checksum->get<std::string>(), expected));
  }
  const auto wrap = [&](const Error& e) { return error(e.code, e.message); };

  Calibration c;
  for (const auto& [key, out] : {std::pair{"em_device", &c.em_device}, std::pair{"optical_device", &c.optical_device},
                                 std::pair{"created_utc", &c.created_utc}, std::pair{"source", &c.source}}) {
    auto s = jf::string_at(j, key, "");
    if (!s) return wrap(s.error());
    *out = *s;
  }
  if (!expect.em_device.empty() && expect.em_device != c.em_device) {
    return error(ErrorCode::InvalidArgument, fmt::format("is for EM device '{}', not '{}'", c.em_device,
                                                         expect.em_device));
  }
  if (!expect.optical_device.empty() && expect.optical_device != c.optical_device) {
    return error(ErrorCode::InvalidArgument, fmt::format("is for optical device '{}', not '{}'", c.optical_device,
                                                         expect.optical_device));
  }
  auto T = jf::pose_at(j, "T_opt_em", "");
  if (!T) return wrap(T.error());
  c.T_opt_em = *T;

  auto reg = jf::member(j, "registration", "");
  if (!reg) return wrap(reg.error());
  auto reg_method = jf::string_at(**reg, "method", "registration");
  if (!reg_method) return wrap(reg_method.error());
  c.registration.method = *reg_method;
  auto reg_pairs = jf::count_at(**reg, "pairs", "registration");
  if (!reg_pairs) return wrap(reg_pairs.error());
  c.registration.pairs = *reg_pairs;
  auto rejected = jf::member(**reg, "rejected", "registration");
  if (!rejected) return wrap(rejected.error());
  if (!(*rejected)->is_array()) return error(ErrorCode::Parse, "registration.rejected: expected an array");
  for (const json& r : **rejected) {
    if (!r.is_number_unsigned()) return error(ErrorCode::Parse, "registration.rejected: expected row numbers");
    c.registration.rejected.push_back(r.get<std::size_t>());
  }
  auto fre = figure_at(**reg, "fre_rms_mm", "registration");
  if (!fre) return wrap(fre.error());
  c.registration.fre_rms_mm = *fre;
  auto fre_max = figure_at(**reg, "fre_max_mm", "registration");
  if (!fre_max) return wrap(fre_max.error());
  c.registration.fre_max_mm = *fre_max;

  auto offsets = jf::member(j, "sensor_offsets", "");
  if (!offsets) return wrap(offsets.error());
  if (!(*offsets)->is_array()) return error(ErrorCode::Parse, "sensor_offsets: expected an array");
  for (std::size_t i = 0; i < (*offsets)->size(); ++i) {
    const json& o = (**offsets)[i];
    const std::string path = fmt::format("sensor_offsets[{}]", i);
    SensorOffset so;
    auto name = jf::string_at(o, "sensor", path);
    if (!name) return wrap(name.error());
    so.sensor = *name;
    auto pose = jf::pose_at(o, "T_marker_sensor", path);
    if (!pose) return wrap(pose.error());
    so.T_marker_sensor = *pose;
    auto method = jf::string_at(o, "method", path);
    if (!method) return wrap(method.error());
    so.method = *method;
    auto rms = figure_at(o, "residual_rms_mm", path);
    if (!rms) return wrap(rms.error());
    so.residual_rms_mm = *rms;
    c.sensor_offsets.push_back(std::move(so));
  }

  if (file_version >= 2) {
    auto devices = jf::member(j, "devices", "");
    if (!devices) return wrap(devices.error());
    if (!(*devices)->is_object()) return error(ErrorCode::Parse, "devices: expected an object");
    auto em = device_figures_from_json(**devices, "em");
    if (!em) return wrap(em.error());
    c.em_figures = std::move(*em);
    auto optical = device_figures_from_json(**devices, "optical");
    if (!optical) return wrap(optical.error());
    c.optical_figures = std::move(*optical);
    auto tools = jf::member(j, "tools", "");
    if (!tools) return wrap(tools.error());
    if (!(*tools)->is_array()) return error(ErrorCode::Parse, "tools: expected an array of tool names");
    for (const json& t : **tools) {
      if (!t.is_string()) return error(ErrorCode::Parse, "tools: expected an array of tool names");
      c.tools.push_back(t.get<std::string>());
    }
  }

  if (const auto coverage = j.find("bound_coverage"); coverage != j.end()) {
    if (!coverage->is_object()) return error(ErrorCode::Parse, "bound_coverage: expected an object");
    auto factor = jf::number_at(*coverage, "extra_mm", "bound_coverage");
    if (!factor) return wrap(factor.error());
    auto gaps = jf::number_at(*coverage, "gaps", "bound_coverage");
    if (!gaps) return wrap(gaps.error());
    auto poses = jf::number_at(*coverage, "poses", "bound_coverage");
    if (!poses) return wrap(poses.error());
    auto share = jf::number_at(*coverage, "share_beyond", "bound_coverage");
    if (!share) return wrap(share.error());
    auto confidence = jf::number_at(*coverage, "confidence", "bound_coverage");
    if (!confidence) return wrap(confidence.error());
    if (!(*confidence > 0.0 && *confidence < 1.0)) {
      return error(ErrorCode::Parse, fmt::format("bound_coverage: confidence {} must be in (0, 1)", *confidence));
    }
    if (!(*factor >= 0.0) || *gaps < 0.0 || *poses < 0.0 || !(*share >= 0.0 && *share <= 1.0)) {
      return error(ErrorCode::Parse, fmt::format("bound_coverage: extra_mm {} must be >= 0, gaps {} and poses {} >= 0, "
                                                 "share_beyond {} in [0, 1]",
                                                 *factor, *gaps, *poses, *share));
    }
    c.bound_coverage = BoundCoverage{true, *factor, *confidence, static_cast<std::size_t>(*gaps),
                                     static_cast<std::size_t>(*poses), *share};
  }

  auto margin = jf::number_at(j, "volume_margin_mm", "");
  if (!margin) return wrap(margin.error());
  if (*margin < 0.0) return error(ErrorCode::Parse, fmt::format("volume_margin_mm {} is negative", *margin));
  c.volume_margin_mm = *margin;
  auto policy_text = jf::string_at(j, "out_of_volume", "");
  if (!policy_text) return wrap(policy_text.error());
  auto policy = parse_out_of_volume_policy(*policy_text);
  if (!policy) return error(ErrorCode::Parse, fmt::format("out_of_volume: {}", policy.error().message));
  c.out_of_volume = *policy;

  auto method = jf::string_at(j, "method", "");
  if (!method) return wrap(method.error());
  auto model_json = jf::member(j, "model", "");
  if (!model_json) return wrap(model_json.error());
  auto volume_json = jf::member(j, "volume", "");
  if (!volume_json) return wrap(volume_json.error());
  if ((*model_json)->is_null()) {
    if (*method != "none") {
      return error(ErrorCode::Parse, fmt::format("method is '{}' but the file holds no model", *method));
    }
    if (!(*volume_json)->is_null()) return error(ErrorCode::Parse, "volume is given but the file holds no model");
    return c;
  }
  if ((*volume_json)->is_null()) return error(ErrorCode::Parse, "volume is null but the file holds a model");
  auto volume = volume_from_json(**volume_json, "volume");
  if (!volume) return wrap(volume.error());
  auto model = model_from_json(**model_json, "model");
  if (!model) return wrap(model.error());
  if ((*model)->method() != *method) {
    return error(ErrorCode::Parse,
                 fmt::format("method is '{}' but the model is '{}'", *method, (*model)->method()));
  }
  const Volume& v = (*model)->volume();
  if (v.min_mm != volume->min_mm || v.max_mm != volume->max_mm || v.supported != volume->supported) {
    return error(ErrorCode::Parse, "volume does not match the model's volume");
  }
  c.model = std::move(*model);
  auto fit_json = jf::member(j, "fit", "");
  if (!fit_json) return wrap(fit_json.error());
  auto fit = fit_from_json(**fit_json, "fit");
  if (!fit) return wrap(fit.error());
  c.fit = std::move(*fit);
  if (const auto local = j.find("local_error"); local != j.end()) {
    auto map = local_error_from_json(*local, "local_error");
    if (!map) return wrap(map.error());
    c.local_error = std::move(*map);
  }
  return c;
}

Result<void> write_calibration_file(const std::filesystem::path& path, const Calibration& calibration) {
  auto j = calibration_to_json(calibration);
  if (!j) return std::unexpected(j.error());
  return io::write_text_file_atomic(path, j->dump(2) + "\n");
}

Result<Calibration> read_calibration_file(const std::filesystem::path& path, const CalibrationExpectation& expect) {
  auto text = io::read_text_file(path);
  if (!text) return std::unexpected(text.error());
  return parse_calibration(*text, path.string(), expect);
}

}  // namespace hybridtrack::field
