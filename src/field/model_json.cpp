#include "hybridtrack/field/model_json.hpp"

#include <fmt/format.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "hybridtrack/field/grid_lut.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/field/rbf_model.hpp"
#include "json_fields.hpp"

namespace hybridtrack::field {

using nlohmann::json;
namespace jf = json_fields;

namespace {

json vec3_list(std::span<const Eigen::Vector3d> v) {
  json out = json::array();
  for (const Eigen::Vector3d& p : v) out.push_back(jf::vec3_json(p));
  return out;
}

json matrix34(const Eigen::Matrix<double, 3, 4>& m) {
  return jf::rows_of(Eigen::Matrix<double, 3, Eigen::Dynamic>(m));
}

json grid_to_json(const GridLut& lut) {
  const GridCounts& n = lut.counts();
  return json{{"origin_mm", jf::vec3_json(lut.origin_em_mm())},
              {"spacing_mm", lut.spacing_mm()},
              {"counts", json::array({n[0], n[1], n[2]})},
              {"filled_nodes", lut.filled_node_count()},
              {"p_mag_mm", vec3_list(lut.p_mag_em_mm())},
              {"delta_mm", vec3_list(lut.delta_em_mm())},
              {"rotation_correction_rad", vec3_list(lut.rotation_correction_em_rad())}};
}

Result<GridLut> grid_from_json(const json& j, const std::string& path) {
  const std::string where = jf::join(path, "grid");
  auto grid = jf::member(j, "grid", path);
  if (!grid) return std::unexpected(grid.error());
  const json& g = **grid;
  auto origin = jf::vec3_at(g, "origin_mm", where);
  if (!origin) return std::unexpected(origin.error());
  auto spacing = jf::number_at(g, "spacing_mm", where);
  if (!spacing) return std::unexpected(spacing.error());
  auto counts_json = jf::member(g, "counts", where);
  if (!counts_json) return std::unexpected(counts_json.error());
  const json& c = **counts_json;
  if (!c.is_array() || c.size() != 3 || !c[0].is_number_unsigned() || !c[1].is_number_unsigned() ||
      !c[2].is_number_unsigned()) {
    return fail(ErrorCode::Parse, fmt::format("{}.counts: expected 3 node counts (integers >= 0)", where));
  }
  const GridCounts counts{c[0].get<std::size_t>(), c[1].get<std::size_t>(), c[2].get<std::size_t>()};
  constexpr std::size_t kMaxNodes = 1'000'000;  // far beyond any real table; caps the allocation
  if (counts[0] > kMaxNodes || counts[1] > kMaxNodes || counts[2] > kMaxNodes ||
      counts[0] * counts[1] * counts[2] > kMaxNodes) {
    return fail(ErrorCode::Parse, fmt::format("{}.counts: {} x {} x {} nodes is more than {}", where, counts[0],
                                              counts[1], counts[2], kMaxNodes));
  }
  const std::size_t n = counts[0] * counts[1] * counts[2];
  auto filled = jf::count_at(g, "filled_nodes", where);
  if (!filled) return std::unexpected(filled.error());
  auto p_mag = jf::vec3_list_at(g, "p_mag_mm", where, n);
  if (!p_mag) return std::unexpected(p_mag.error());
  auto delta = jf::vec3_list_at(g, "delta_mm", where, n);
  if (!delta) return std::unexpected(delta.error());
  auto rotation = jf::vec3_list_at(g, "rotation_correction_rad", where);
  if (!rotation) return std::unexpected(rotation.error());
  auto lut = GridLut::from_nodes(*origin, *spacing, counts, std::move(*p_mag), std::move(*delta),
                                 std::move(*rotation), *filled);
  if (!lut) return fail(lut.error().code, fmt::format("{}: {}", where, lut.error().message));
  return lut;
}

}  // namespace

json volume_to_json(const Volume& volume) {
  json j{{"min_mm", jf::vec3_json(volume.min_mm)}, {"max_mm", jf::vec3_json(volume.max_mm)}};
  if (volume.supported.empty()) {
    j["support"] = nullptr;
  } else {
    std::string mask(volume.supported.size(), '0');
    for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = volume.supported[i] != 0 ? '1' : '0';
    j["support"] = json{{"cell_mm", volume.cell_mm},
                        {"cells", json::array({volume.cells[0], volume.cells[1], volume.cells[2]})},
                        {"supported", std::move(mask)}};
  }
  return j;
}

Result<Volume> volume_from_json(const json& j, std::string_view path) {
  Volume v;
  auto lo = jf::vec3_at(j, "min_mm", path);
  if (!lo) return std::unexpected(lo.error());
  auto hi = jf::vec3_at(j, "max_mm", path);
  if (!hi) return std::unexpected(hi.error());
  if (!(lo->array() <= hi->array()).all()) {
    return fail(ErrorCode::Parse, fmt::format("{}: min_mm [{}, {}, {}] exceeds max_mm [{}, {}, {}] on some axis", path,
                                              lo->x(), lo->y(), lo->z(), hi->x(), hi->y(), hi->z()));
  }
  v.min_mm = *lo;
  v.max_mm = *hi;
  auto support = jf::member(j, "support", path);
  if (!support) return std::unexpected(support.error());
  if ((*support)->is_null()) return v;
  const std::string where = jf::join(path, "support");
  auto cell = jf::number_at(**support, "cell_mm", where);
  if (!cell) return std::unexpected(cell.error());
  if (!(*cell > 0.0)) return fail(ErrorCode::Parse, fmt::format("{}.cell_mm: {} is not > 0", where, *cell));
  auto cells = jf::member(**support, "cells", where);
  if (!cells) return std::unexpected(cells.error());
  const json& c = **cells;
  if (!c.is_array() || c.size() != 3 || !c[0].is_number_unsigned() || !c[1].is_number_unsigned() ||
      !c[2].is_number_unsigned()) {
    return fail(ErrorCode::Parse, fmt::format("{}.cells: expected 3 cell counts (integers >= 1)", where));
  }
  const std::array<std::size_t, 3> n{c[0].get<std::size_t>(), c[1].get<std::size_t>(), c[2].get<std::size_t>()};
  for (int a = 0; a < 3; ++a) {
    const std::size_t want =
        static_cast<std::size_t>(std::floor((v.max_mm(a) - v.min_mm(a)) / *cell)) + 1;
    if (n[static_cast<std::size_t>(a)] != want) {
      return fail(ErrorCode::Parse, fmt::format("{}.cells: {} cells along axis {} do not cover the box at {} mm "
                                                "(need {})",
                                                where, n[static_cast<std::size_t>(a)], a, *cell, want));
    }
  }
  auto mask = jf::string_at(**support, "supported", where);
  if (!mask) return std::unexpected(mask.error());
  if (mask->size() != n[0] * n[1] * n[2]) {
    return fail(ErrorCode::Parse, fmt::format("{}.supported: {} characters for {} x {} x {} cells", where, mask->size(),
                                              n[0], n[1], n[2]));
  }
  v.cell_mm = *cell;
  v.cells = n;
  v.supported.resize(mask->size());
  for (std::size_t i = 0; i < mask->size(); ++i) {
    const char ch = (*mask)[i];
    if (ch != '0' && ch != '1') {
      return fail(ErrorCode::Parse, fmt::format("{}.supported[{}]: '{}' is not 0 or 1", where, i, ch));
    }
    v.supported[i] = ch == '1' ? 1 : 0;
  }
  return v;
}

Result<json> model_to_json(const FieldModel& model) {
  json j{{"method", std::string(model.method())},
         {"corrects_orientation", model.corrects_orientation()},
         {"volume", volume_to_json(model.volume())}};
  if (const auto* m = dynamic_cast<const NearestNodeModel*>(&model)) {
    j["grid"] = grid_to_json(m->lut());
  } else if (const auto* t = dynamic_cast<const TrilinearModel*>(&model)) {
    j["grid"] = grid_to_json(t->lut());
  } else if (const auto* p = dynamic_cast<const PolynomialModel*>(&model)) {
    j["basis"] = "tensor Chebyshev T_a(x) T_b(y) T_c(z), a + b + c <= degree, on the volume mapped to [-1, 1]^3";
    j["degree"] = p->degree();
    j["lambda"] = p->lambda();
    j["position_coefficients_mm"] = jf::rows_of(p->position_coefficients());
    j["rotation_coefficients_rad"] =
        p->corrects_orientation() ? jf::rows_of(p->rotation_coefficients()) : json::array({json::array(), json::array(), json::array()});
  } else if (const auto* r = dynamic_cast<const RbfModel*>(&model)) {
    j["kernel"] = "r^3 + linear";
    j["smoothing"] = r->smoothing();
    j["samples_given"] = r->samples_given();
    j["centres_normalised"] = jf::rows_of(r->centres_normalised());
    j["position_weights_mm"] = jf::rows_of(r->position_weights());
    j["position_tail_mm"] = matrix34(r->position_tail());
    j["rotation_weights_rad"] = r->corrects_orientation() ? jf::rows_of(r->rotation_weights())
                                                          : json::array({json::array(), json::array(), json::array()});
    j["rotation_tail_rad"] = matrix34(r->rotation_tail());
  } else {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("a field model of method '{}' cannot be stored", model.method()));
  }
  return j;
}

Result<std::shared_ptr<const FieldModel>> model_from_json(const json& j, std::string_view path_view) {
  const std::string path(path_view);
  auto method = jf::string_at(j, "method", path);
  if (!method) return std::unexpected(method.error());
  auto orientation = jf::bool_at(j, "corrects_orientation", path);
  if (!orientation) return std::unexpected(orientation.error());
  auto volume_json = jf::member(j, "volume", path);
  if (!volume_json) return std::unexpected(volume_json.error());
  auto volume = volume_from_json(**volume_json, jf::join(path, "volume"));
  if (!volume) return std::unexpected(volume.error());

  std::shared_ptr<const FieldModel> model;
  if (*method == "nearest" || *method == "trilinear") {
    auto lut = grid_from_json(j, path);
    if (!lut) return std::unexpected(lut.error());
    if (*method == "nearest") {
      model = std::make_shared<NearestNodeModel>(*lut);
    } else {
      model = std::make_shared<TrilinearModel>(*lut);
    }
  } else if (*method == "poly") {
    auto degree = jf::count_at(j, "degree", path);
    if (!degree) return std::unexpected(degree.error());
    if (*degree > static_cast<std::size_t>(kMaxPolynomialDegree)) {
      return fail(ErrorCode::Parse, fmt::format("{}.degree: {} exceeds {}", path, *degree, kMaxPolynomialDegree));
    }
    auto lambda = jf::number_at(j, "lambda", path);
    if (!lambda) return std::unexpected(lambda.error());
    auto position = jf::rows_at(j, "position_coefficients_mm", path);
    if (!position) return std::unexpected(position.error());
    auto rotation = jf::rows_at(j, "rotation_coefficients_rad", path);
    if (!rotation) return std::unexpected(rotation.error());
    auto p = PolynomialModel::from_parameters(static_cast<int>(*degree), *lambda, *volume, std::move(*position),
                                              std::move(*rotation));
    if (!p) return fail(ErrorCode::Parse, fmt::format("{}: {}", path, p.error().message));
    model = std::move(*p);
  } else if (*method == "rbf") {
    auto kernel = jf::string_at(j, "kernel", path);
    if (!kernel) return std::unexpected(kernel.error());
    if (*kernel != "r^3 + linear") {
      return fail(ErrorCode::Parse, fmt::format("{}.kernel: '{}' is not supported (only 'r^3 + linear')", path, *kernel));
    }
    auto smoothing = jf::number_at(j, "smoothing", path);
    if (!smoothing) return std::unexpected(smoothing.error());
    auto given = jf::count_at(j, "samples_given", path);
    if (!given) return std::unexpected(given.error());
    auto centres = jf::rows_at(j, "centres_normalised", path);
    if (!centres) return std::unexpected(centres.error());
    auto pw = jf::rows_at(j, "position_weights_mm", path);
    if (!pw) return std::unexpected(pw.error());
    auto pt = jf::rows_at(j, "position_tail_mm", path);
    if (!pt) return std::unexpected(pt.error());
    auto rw = jf::rows_at(j, "rotation_weights_rad", path);
    if (!rw) return std::unexpected(rw.error());
    auto rt = jf::rows_at(j, "rotation_tail_rad", path);
    if (!rt) return std::unexpected(rt.error());
    if (pt->cols() != 4 || rt->cols() != 4) {
      return fail(ErrorCode::Parse, fmt::format("{}.{}: expected 3 x 4, got 3 x {}", path,
                                                pt->cols() != 4 ? "position_tail_mm" : "rotation_tail_rad",
                                                pt->cols() != 4 ? pt->cols() : rt->cols()));
    }
    auto r = RbfModel::from_parameters(*smoothing, *given, *volume, std::move(*centres), std::move(*pw),
                                       Eigen::Matrix<double, 3, 4>(*pt), std::move(*rw),
                                       Eigen::Matrix<double, 3, 4>(*rt));
    if (!r) return fail(ErrorCode::Parse, fmt::format("{}: {}", path, r.error().message));
    model = std::move(*r);
  } else {
    return fail(ErrorCode::Parse,
                fmt::format("{}.method: '{}' is not one of nearest, trilinear, poly, rbf", path, *method));
  }
  if (model->corrects_orientation() != *orientation) {
    return fail(ErrorCode::Parse, fmt::format("{}.corrects_orientation says {} but the stored parameters say {}",
                                              path, *orientation, model->corrects_orientation()));
  }
  if ((model->volume().min_mm - volume->min_mm).norm() > 1e-9 || (model->volume().max_mm - volume->max_mm).norm() > 1e-9 ||
      model->volume().supported != volume->supported) {
    return fail(ErrorCode::Parse, fmt::format("{}.volume does not match the volume of the stored {} model", path, *method));
  }
  return model;
}

}  // namespace hybridtrack::field
