#include "hybridtrack/field/model_json.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/grid_lut.hpp"
#include "hybridtrack/field/polynomial_model.hpp"
#include "hybridtrack/field/rbf_model.hpp"
#include "synthetic_fields.hpp"

namespace hybridtrack::field {
namespace {

using testing::exp_so3;

using nlohmann::json;
using ::testing::HasSubstr;
using ModelPtr = std::shared_ptr<const FieldModel>;

/// A rotation-vector field of a few degrees (EM frame, rad).
Eigen::Vector3d rotation_field(const Eigen::Vector3d& p) {
  const double k = 2.0 * M_PI / 600.0;
  return 0.06 * Eigen::Vector3d(std::sin(k * p.x()) + 0.4, std::cos(k * p.y()) * std::sin(k * p.z()),
                                std::sin(k * (p.x() - p.y())));
}

/// Adds orientations to `s`: q_reference = exp(rotation_field(p)) * q_measured, q_measured random.
void add_orientations(std::mt19937_64& rng, FieldSamples& s) {
  std::uniform_real_distribution<double> angle(-2.0, 2.0);
  for (const Eigen::Vector3d& p : s.p_measured_em) {
    const Eigen::Quaterniond q_meas = exp_so3(Eigen::Vector3d(angle(rng), angle(rng), angle(rng)));
    s.q_measured_em.push_back(q_meas);
    s.q_reference_em.push_back(exp_so3(rotation_field(p)) * q_meas);
  }
}

/// Samples on a 5 x 5 x 5 grid, 50 mm apart, placed within +-1.5 mm of the nodes, with the dipole field.
FieldSamples grid_samples(std::mt19937_64& rng, bool with_orientation) {
  std::uniform_real_distribution<double> jitter(-1.5, 1.5);
  FieldSamples s;
  for (int k = 0; k < 5; ++k) {
    for (int j = 0; j < 5; ++j) {
      for (int i = 0; i < 5; ++i) {
        const Eigen::Vector3d p = Eigen::Vector3d(-100.0, -100.0, -250.0) + 50.0 * Eigen::Vector3d(i, j, k) +
                                  Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
        s.p_measured_em.push_back(p);
        s.p_reference_em.push_back(p + testing::dipole_field(p));
      }
    }
  }
  if (with_orientation) add_orientations(rng, s);
  return s;
}

FieldSamples scattered_samples(std::mt19937_64& rng, std::size_t n, bool with_orientation) {
  FieldSamples s = testing::make_samples(rng, n, testing::dipole_field, 0.2);
  if (with_orientation) add_orientations(rng, s);
  return s;
}

enum class Kind { Nearest, Trilinear, PolyFixedDegree, PolyCvDegree, Rbf };

std::string kind_name(Kind kind) {
  switch (kind) {
    case Kind::Nearest: return "nearest";
    case Kind::Trilinear: return "trilinear";
    case Kind::PolyFixedDegree: return "poly-fixed-degree";
    case Kind::PolyCvDegree: return "poly-cv-degree";
    case Kind::Rbf: return "rbf";
  }
  return "?";
}

/// A freshly fitted model of `kind`.
ModelPtr fit_model(Kind kind, bool with_orientation, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  switch (kind) {
    case Kind::Nearest:
    case Kind::Trilinear: {
      auto lut = fit_grid_lut(grid_samples(rng, with_orientation));
      if (!lut) {
        ADD_FAILURE() << lut.error().message;
        return nullptr;
      }
      if (kind == Kind::Nearest) return std::make_shared<NearestNodeModel>(lut->nearest());
      return std::make_shared<TrilinearModel>(lut->trilinear());
    }
    case Kind::PolyFixedDegree:
    case Kind::PolyCvDegree: {
      PolynomialOptions options;
      options.degree = kind == Kind::PolyFixedDegree ? 4 : -1;
      options.max_degree = 5;
      auto poly = PolynomialModel::fit(scattered_samples(rng, 400, with_orientation), options);
      if (!poly) {
        ADD_FAILURE() << poly.error().message;
        return nullptr;
      }
      return ModelPtr(std::move(*poly));
    }
    case Kind::Rbf: {
      auto rbf = RbfModel::fit(scattered_samples(rng, 150, with_orientation));
      if (!rbf) {
        ADD_FAILURE() << rbf.error().message;
        return nullptr;
      }
      return ModelPtr(std::move(*rbf));
    }
  }
  return nullptr;
}

/// Stores `model`, serialises it to text, parses the text and rebuilds the model.
Result<ModelPtr> through_text(const FieldModel& model) {
  auto j = model_to_json(model);
  if (!j) return std::unexpected(j.error());
  const json parsed = json::parse(j->dump());
  return model_from_json(parsed);
}

/// Random points in the volume grown by half its extent on every side: inside and outside.
std::vector<Eigen::Vector3d> probe_points(const Volume& v, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5, 1.5);
  std::vector<Eigen::Vector3d> out;
  const Eigen::Vector3d extent = v.max_mm - v.min_mm;
  for (std::size_t m = 0; m < n; ++m) {
    out.push_back(v.min_mm + extent.cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng))));
  }
  return out;
}

void expect_bitwise_equal(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const std::string& what) {
  EXPECT_EQ(a.x(), b.x()) << what;
  EXPECT_EQ(a.y(), b.y()) << what;
  EXPECT_EQ(a.z(), b.z()) << what;
}

// --- round trips --------------------------------------------------------------------------

struct RoundTripCase {
  Kind kind;
  bool with_orientation;
};

class ModelJsonRoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(ModelJsonRoundTrip, RebuiltModelEvaluatesBitForBitLikeTheFittedOne) {
  const RoundTripCase c = GetParam();
  const ModelPtr fitted = fit_model(c.kind, c.with_orientation, 7000 + static_cast<std::uint64_t>(c.kind));
  ASSERT_NE(fitted, nullptr);
  ASSERT_EQ(fitted->corrects_orientation(), c.with_orientation);
  auto rebuilt = through_text(*fitted);
  ASSERT_TRUE(rebuilt) << rebuilt.error().message;
  const FieldModel& r = **rebuilt;
  EXPECT_EQ(r.method(), fitted->method());
  EXPECT_EQ(r.corrects_orientation(), fitted->corrects_orientation());
  EXPECT_EQ(r.volume().min_mm, fitted->volume().min_mm);
  EXPECT_EQ(r.volume().max_mm, fitted->volume().max_mm);
  EXPECT_EQ(r.volume().cell_mm, fitted->volume().cell_mm);  // the support mask, if any, too
  EXPECT_EQ(r.volume().cells, fitted->volume().cells);
  EXPECT_EQ(r.volume().supported, fitted->volume().supported);
  std::size_t inside = 0;
  std::size_t outside = 0;
  for (const Eigen::Vector3d& p : probe_points(fitted->volume(), 200, 17)) {
    (fitted->volume().contains(p) ? inside : outside) += 1;
    expect_bitwise_equal(r.position_offset(p), fitted->position_offset(p), "position_offset");
    expect_bitwise_equal(r.rotation_correction(p), fitted->rotation_correction(p), "rotation_correction");
  }
  EXPECT_GT(inside, 5u);  // both kinds of point were probed
  EXPECT_GT(outside, 100u);
  if (c.with_orientation) {  // the rotation correction is not trivially zero on both sides
    EXPECT_GT(r.rotation_correction(0.5 * (r.volume().min_mm + r.volume().max_mm)).norm(), 1e-3);
  } else {
    EXPECT_EQ(r.rotation_correction(r.volume().min_mm), Eigen::Vector3d::Zero());
  }
}

TEST_P(ModelJsonRoundTrip, StoredFormHasTheDocumentedMembers) {
  const RoundTripCase c = GetParam();
  const ModelPtr fitted = fit_model(c.kind, c.with_orientation, 7100 + static_cast<std::uint64_t>(c.kind));
  ASSERT_NE(fitted, nullptr);
  auto j = model_to_json(*fitted);
  ASSERT_TRUE(j) << j.error().message;
  EXPECT_EQ((*j)["method"], std::string(fitted->method()));
  EXPECT_EQ((*j)["corrects_orientation"], c.with_orientation);
  ASSERT_TRUE(j->contains("volume"));
  EXPECT_EQ((*j)["volume"], volume_to_json(fitted->volume()));
  std::vector<std::string> members;
  switch (c.kind) {
    case Kind::Nearest:
    case Kind::Trilinear:
      members = {"grid"};
      for (const char* g : {"origin_mm", "spacing_mm", "counts", "filled_nodes", "p_mag_mm", "delta_mm",
                            "rotation_correction_rad"}) {
        EXPECT_TRUE((*j)["grid"].contains(g)) << g;
      }
      EXPECT_EQ((*j)["grid"]["delta_mm"].size(), 125u);
      EXPECT_EQ((*j)["grid"]["rotation_correction_rad"].size(), c.with_orientation ? 125u : 0u);
      break;
    case Kind::PolyFixedDegree:
    case Kind::PolyCvDegree:
      members = {"degree", "lambda", "position_coefficients_mm", "rotation_coefficients_rad"};
      break;
    case Kind::Rbf:
      members = {"kernel",           "smoothing",           "samples_given",        "centres_normalised",
                 "position_weights_mm", "position_tail_mm", "rotation_weights_rad", "rotation_tail_rad"};
      break;
  }
  for (const std::string& m : members) EXPECT_TRUE(j->contains(m)) << m;
}

INSTANTIATE_TEST_SUITE_P(AllModels, ModelJsonRoundTrip,
                         ::testing::Values(RoundTripCase{Kind::Nearest, false}, RoundTripCase{Kind::Nearest, true},
                                           RoundTripCase{Kind::Trilinear, false},
                                           RoundTripCase{Kind::Trilinear, true},
                                           RoundTripCase{Kind::PolyFixedDegree, false},
                                           RoundTripCase{Kind::PolyFixedDegree, true},
                                           RoundTripCase{Kind::PolyCvDegree, false},
                                           RoundTripCase{Kind::PolyCvDegree, true}, RoundTripCase{Kind::Rbf, false},
                                           RoundTripCase{Kind::Rbf, true}),
                         [](const ::testing::TestParamInfo<RoundTripCase>& param_info) {
                           std::string name = kind_name(param_info.param.kind) + (param_info.param.with_orientation
                                                                                      ? "_with_orientation"
                                                                                      : "_positions_only");
                           for (char& ch : name) {
                             if (ch == '-') ch = '_';
                           }
                           return name;
                         });

TEST(ModelJson, PolynomialDegreeChosenByCrossValidationIsStoredAsChosen) {
  std::mt19937_64 rng(7201);
  PolynomialOptions options;
  options.degree = -1;
  options.max_degree = 5;
  auto poly = PolynomialModel::fit(scattered_samples(rng, 400, false), options);
  ASSERT_TRUE(poly) << poly.error().message;
  ASSERT_FALSE((*poly)->degree_cv_rms_mm().empty());  // the degree really was chosen
  auto j = model_to_json(**poly);
  ASSERT_TRUE(j) << j.error().message;
  EXPECT_EQ((*j)["degree"], (*poly)->degree());
  EXPECT_EQ((*j)["position_coefficients_mm"][0].size(), (*poly)->basis_size());
  auto rebuilt = through_text(**poly);
  ASSERT_TRUE(rebuilt) << rebuilt.error().message;
  const auto* p = dynamic_cast<const PolynomialModel*>(rebuilt->get());
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->degree(), (*poly)->degree());
  EXPECT_EQ(p->lambda(), (*poly)->lambda());
}

TEST(ModelJson, GridWithFilledNodesKeepsItsFilledCount) {
  std::mt19937_64 rng(7202);
  FieldSamples s = grid_samples(rng, true);
  for (auto* v : {&s.p_measured_em, &s.p_reference_em}) v->erase(v->begin() + 62);
  for (auto* v : {&s.q_measured_em, &s.q_reference_em}) v->erase(v->begin() + 62);
  auto lut = fit_grid_lut(s, GridLutOptions{.fill_missing_nodes = true});
  ASSERT_TRUE(lut) << lut.error().message;
  ASSERT_EQ(lut->filled_node_count(), 1u);
  auto rebuilt = through_text(TrilinearModel(lut->trilinear()));
  ASSERT_TRUE(rebuilt) << rebuilt.error().message;
  const auto* t = dynamic_cast<const TrilinearModel*>(rebuilt->get());
  ASSERT_NE(t, nullptr);
  EXPECT_EQ(t->lut().filled_node_count(), 1u);
  EXPECT_EQ(t->lut().counts(), lut->counts());
  EXPECT_EQ(t->lut().spacing_mm(), lut->spacing_mm());
  EXPECT_EQ(t->lut().origin_em_mm(), lut->origin_em_mm());
}

TEST(ModelJson, VolumeRoundTripsAndRefusesMinAboveMax) {
  Volume v;
  v.min_mm = Eigen::Vector3d(-100.25, -3.0, -250.0);
  v.max_mm = Eigen::Vector3d(100.0, 1.0 / 3.0, -250.0);  // a flat axis is allowed: min <= max
  auto back = volume_from_json(json::parse(volume_to_json(v).dump()), "vol");
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_EQ(back->min_mm, v.min_mm);
  EXPECT_EQ(back->max_mm, v.max_mm);
  json bad = volume_to_json(v);
  bad["min_mm"][1] = 2.0;
  auto refused = volume_from_json(bad, "vol");
  ASSERT_FALSE(refused);
  EXPECT_THAT(refused.error().message, HasSubstr("vol: min_mm"));
  EXPECT_THAT(refused.error().message, HasSubstr("exceeds max_mm"));
}

/// A model type model_json does not know.
class UnknownModel final : public FieldModel {
 public:
  [[nodiscard]] std::string_view method() const override { return "mystery"; }
  [[nodiscard]] Eigen::Vector3d position_offset(const Eigen::Vector3d&) const override {
    return Eigen::Vector3d::Zero();
  }
  [[nodiscard]] bool corrects_orientation() const override { return false; }
  [[nodiscard]] Eigen::Vector3d rotation_correction(const Eigen::Vector3d&) const override {
    return Eigen::Vector3d::Zero();
  }
  [[nodiscard]] const Volume& volume() const override { return volume_; }

 private:
  Volume volume_;
};

TEST(ModelJson, UnknownModelTypeCannotBeStored) {
  auto j = model_to_json(UnknownModel());
  ASSERT_FALSE(j);
  EXPECT_EQ(j.error().code, ErrorCode::InvalidArgument);
  EXPECT_THAT(j.error().message, HasSubstr("'mystery'"));
}

// --- damaged stored forms -----------------------------------------------------------------

class ModelJsonDamaged : public ::testing::Test {
 protected:
  static json stored(Kind kind, bool with_orientation) {
    const ModelPtr m = fit_model(kind, with_orientation, 7300 + static_cast<std::uint64_t>(kind));
    if (m == nullptr) return json();
    auto j = model_to_json(*m);
    if (!j) {
      ADD_FAILURE() << j.error().message;
      return json();
    }
    return json::parse(j->dump());
  }
  /// The error of rebuilding `j` after a trip through text (as from a file: whole numbers >= 0
  /// parse as unsigned); a failure when it rebuilds.
  static std::string error_of(const json& j, std::string_view path = "model") {
    auto m = model_from_json(json::parse(j.dump()), path);
    if (m) {
      ADD_FAILURE() << "the damaged form was accepted";
      return {};
    }
    return m.error().message;
  }
  static json drop_last_column(const json& rows) {
    json out = rows;
    for (json& row : out) row.erase(row.size() - 1);
    return out;
  }
};

TEST_F(ModelJsonDamaged, UntouchedFormsRebuild) {
  for (const Kind kind : {Kind::Trilinear, Kind::PolyFixedDegree, Kind::Rbf}) {
    EXPECT_TRUE(model_from_json(stored(kind, true))) << kind_name(kind);
  }
}

TEST_F(ModelJsonDamaged, MissingMethodIsNamed) {
  json j = stored(Kind::Trilinear, true);
  j.erase("method");
  EXPECT_THAT(error_of(j), HasSubstr("model.method: missing"));
}

TEST_F(ModelJsonDamaged, PathArgumentPrefixesTheField) {
  json j = stored(Kind::Trilinear, true);
  j.erase("method");
  EXPECT_THAT(error_of(j, "calibration.model"), HasSubstr("calibration.model.method: missing"));
}

TEST_F(ModelJsonDamaged, UnknownMethodIsNamed) {
  json j = stored(Kind::Trilinear, true);
  j["method"] = "spline";
  const std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("model.method"));
  EXPECT_THAT(e, HasSubstr("'spline'"));
}

TEST_F(ModelJsonDamaged, MissingGridFieldIsNamed) {
  for (const char* field : {"origin_mm", "spacing_mm", "counts", "filled_nodes", "p_mag_mm", "delta_mm",
                            "rotation_correction_rad"}) {
    json j = stored(Kind::Nearest, true);
    j["grid"].erase(field);
    EXPECT_THAT(error_of(j), HasSubstr(std::string("model.grid.") + field + ": missing"));
  }
  json no_grid = stored(Kind::Nearest, false);
  no_grid.erase("grid");
  EXPECT_THAT(error_of(no_grid), HasSubstr("model.grid: missing"));
}

TEST_F(ModelJsonDamaged, DeltaWithOneEntryFewerThanTheNodesIsNamed) {
  json j = stored(Kind::Trilinear, false);
  j["grid"]["delta_mm"].erase(124);
  const std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("model.grid.delta_mm"));
  EXPECT_THAT(e, HasSubstr("124"));
  EXPECT_THAT(e, HasSubstr("125"));
}

TEST_F(ModelJsonDamaged, RotationCorrectionsOfTheWrongCountAreRefused) {
  json j = stored(Kind::Trilinear, true);
  j["grid"]["rotation_correction_rad"].erase(0);
  const std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("model.grid"));
  EXPECT_THAT(e, HasSubstr("124 rotation corrections"));
}

TEST_F(ModelJsonDamaged, StringWhereANumberIsExpectedIsNamed) {
  json j = stored(Kind::Trilinear, true);
  j["grid"]["delta_mm"][17][1] = "1.5";
  EXPECT_THAT(error_of(j), HasSubstr("model.grid.delta_mm[17][1]: expected a number"));

  json s = stored(Kind::Nearest, false);
  s["grid"]["spacing_mm"] = "50";
  EXPECT_THAT(error_of(s), HasSubstr("model.grid.spacing_mm: expected a number"));

  json p = stored(Kind::PolyFixedDegree, false);
  p["lambda"] = "1e-6";
  EXPECT_THAT(error_of(p), HasSubstr("model.lambda: expected a number"));

  json r = stored(Kind::Rbf, false);
  r["position_weights_mm"][2][5] = "0.1";
  EXPECT_THAT(error_of(r), HasSubstr("model.position_weights_mm[2][5]: expected a number"));

  json v = stored(Kind::Rbf, false);
  v["volume"]["max_mm"][0] = "100";
  EXPECT_THAT(error_of(v), HasSubstr("model.volume.max_mm[0]: expected a number"));
}

TEST_F(ModelJsonDamaged, AbsurdNodeCountsFailWithoutAllocating) {
  // Were the node arrays sized from these counts, the allocation (up to 10^18 nodes) would
  // throw; the counts must be refused first.
  for (const json& counts : {json::array({1000000, 1000000, 1000000}), json::array({1ULL << 40, 2, 2}),
                             json::array({18446744073709551615ULL, 18446744073709551615ULL, 2}),
                             json::array({2000, 2000, 2000})}) {
    json j = stored(Kind::Trilinear, false);
    j["grid"]["counts"] = counts;
    std::string e;
    EXPECT_NO_THROW(e = error_of(j)) << counts.dump();
    EXPECT_THAT(e, HasSubstr("model.grid.counts")) << counts.dump();
    EXPECT_THAT(e, HasSubstr("is more than")) << counts.dump();
  }
  for (const json& counts : {json::array({-5, 5, 5}), json::array({5, 5}), json::array({5.5, 5, 5})}) {
    json j = stored(Kind::Trilinear, false);
    j["grid"]["counts"] = counts;
    EXPECT_THAT(error_of(j), HasSubstr("model.grid.counts")) << counts.dump();
  }
}

TEST_F(ModelJsonDamaged, PolynomialCoefficientsWithTheWrongColumnCountAreRefused) {
  json j = stored(Kind::PolyFixedDegree, true);  // degree 4: 35 basis functions
  j["position_coefficients_mm"] = drop_last_column(j["position_coefficients_mm"]);
  std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("position coefficients"));
  EXPECT_THAT(e, HasSubstr("35"));
  EXPECT_THAT(e, HasSubstr("34"));

  json r = stored(Kind::PolyFixedDegree, true);
  r["rotation_coefficients_rad"] = drop_last_column(r["rotation_coefficients_rad"]);
  e = error_of(r);
  EXPECT_THAT(e, HasSubstr("rotation coefficients"));
  EXPECT_THAT(e, HasSubstr("34"));

  json ragged = stored(Kind::PolyFixedDegree, false);
  ragged["position_coefficients_mm"][1].erase(0);
  EXPECT_THAT(error_of(ragged), HasSubstr("model.position_coefficients_mm[1]: expected an array of 35 numbers"));
}

TEST_F(ModelJsonDamaged, PolynomialDegreeElevenIsRefused) {
  json j = stored(Kind::PolyFixedDegree, false);
  j["degree"] = 11;
  const std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("model.degree: 11 exceeds 10"));
  json negative = stored(Kind::PolyFixedDegree, false);
  negative["degree"] = -1;
  EXPECT_THAT(error_of(negative), HasSubstr("model.degree"));
}

TEST_F(ModelJsonDamaged, RbfTailOfThreeByThreeIsNamed) {
  json j = stored(Kind::Rbf, true);
  j["position_tail_mm"] = drop_last_column(j["position_tail_mm"]);
  const std::string e = error_of(j);
  EXPECT_THAT(e, HasSubstr("model.position_tail_mm"));
  EXPECT_THAT(e, HasSubstr("3 x 3"));

  json r = stored(Kind::Rbf, true);
  r["rotation_tail_rad"] = drop_last_column(r["rotation_tail_rad"]);
  EXPECT_THAT(error_of(r), HasSubstr("model.rotation_tail_rad"));
}

TEST_F(ModelJsonDamaged, RbfWeightsOfTheWrongCountAreRefused) {
  json j = stored(Kind::Rbf, true);
  j["position_weights_mm"] = drop_last_column(j["position_weights_mm"]);
  EXPECT_THAT(error_of(j), HasSubstr("149 position"));
  json k = stored(Kind::Rbf, false);
  k["kernel"] = "gaussian";
  EXPECT_THAT(error_of(k), HasSubstr("model.kernel"));
}

TEST_F(ModelJsonDamaged, CorrectsOrientationDisagreeingWithTheStoredRotationPartIsRefused) {
  for (const Kind kind : {Kind::Nearest, Kind::PolyFixedDegree, Kind::Rbf}) {
    json with = stored(kind, true);
    with["corrects_orientation"] = false;
    EXPECT_THAT(error_of(with), HasSubstr("model.corrects_orientation")) << kind_name(kind);
    json without = stored(kind, false);
    without["corrects_orientation"] = true;
    EXPECT_THAT(error_of(without), HasSubstr("model.corrects_orientation")) << kind_name(kind);
  }
  json missing = stored(Kind::Rbf, false);
  missing.erase("corrects_orientation");
  EXPECT_THAT(error_of(missing), HasSubstr("model.corrects_orientation: missing"));
}

TEST_F(ModelJsonDamaged, VolumeWithMinAboveMaxIsRefused) {
  for (const Kind kind : {Kind::Trilinear, Kind::PolyFixedDegree, Kind::Rbf}) {
    json j = stored(kind, false);
    const json lo = j["volume"]["min_mm"];
    j["volume"]["min_mm"] = j["volume"]["max_mm"];
    j["volume"]["max_mm"] = lo;
    const std::string e = error_of(j);
    EXPECT_THAT(e, HasSubstr("model.volume")) << kind_name(kind);
    EXPECT_THAT(e, HasSubstr("exceeds max_mm")) << kind_name(kind);
  }
}

TEST_F(ModelJsonDamaged, VolumeDisagreeingWithTheGridIsRefused) {
  json j = stored(Kind::Trilinear, false);
  j["volume"]["max_mm"][2] = j["volume"]["max_mm"][2].get<double>() + 1.0;
  EXPECT_THAT(error_of(j), HasSubstr("model.volume"));
}

}  // namespace
}  // namespace hybridtrack::field
