#include "hybridtrack/simdevices/scenario_calibration.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/field/calibration_file.hpp"
#include "hybridtrack/sim/scenarios.hpp"
#include "hybridtrack/sim/world.hpp"

namespace hybridtrack::simdevices {
namespace {

/// or-case sweeps the stylus free-hand from 2 s to 62 s: 20 s give about 480 slow-motion
/// pairs, enough for a usable poly fit, in well under a second of simulation.
constexpr double kShortRunS = 20.0;

/// A scratch folder under the system temp dir, removed at the end of each test.
class ScenarioCalibrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::random_device rd;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() /
           fmt::format("hybridtrack-scenario-calibration-{}-{:08x}{:08x}", info->name(), rd(), rd());
    std::filesystem::create_directories(dir_);
    auto scene = sim::load_scenario("or-case");
    ASSERT_TRUE(scene) << scene.error().message;
    scene_ = std::move(*scene);
    scene_text_ = std::string(sim::builtin_scenario_text("or-case"));
    ASSERT_FALSE(scene_text_.empty());
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }

  /// Options of a kShortRunS run into dir_/<run>.
  [[nodiscard]] ScenarioCalibrationOptions options(const std::string& run, const std::string& method = "poly") const {
    ScenarioCalibrationOptions o;
    o.calibrate.method = method;
    o.calibrate_until_s = kShortRunS;
    o.run_dir = dir_ / run;
    return o;
  }

  std::filesystem::path dir_;
  sim::Scene scene_;
  std::string scene_text_;
};

TEST_F(ScenarioCalibrationTest, FitsAUsableCalibrationCloseToTheTrueRegistration) {
  const ScenarioCalibrationOptions o = options("run");
  auto result = calibrate_scenario(scene_, o);
  ASSERT_TRUE(result) << result.error().message;
  const field::Calibration& cal = result->calibration;
  EXPECT_TRUE(cal.fit.usable());
  ASSERT_NE(cal.model, nullptr);
  EXPECT_EQ(cal.method(), "poly");
  EXPECT_EQ(cal.em_device, "sim:or-case");
  EXPECT_EQ(cal.optical_device, "sim:or-case");
  EXPECT_EQ(result->calibrated_until_s, kShortRunS);
  // The steel instrument is brought in before 200 s; nothing changes during the sweep.
  EXPECT_GT(result->first_change_s, kShortRunS);
  EXPECT_LE(result->first_change_s, 200.0);
  // The session's own pairs, made from the devices' samples (or-case has no dwells: slow
  // free-hand motion), and the devices' figures measured on the same run.
  EXPECT_EQ(result->pairs_file, (o.run_dir / "session-pairs.csv").string());
  ASSERT_TRUE(cal.em_figures && cal.optical_figures);
  EXPECT_TRUE(cal.em_figures->em_jitter.measured);
  EXPECT_TRUE(cal.em_figures->latency_s.measured);
  EXPECT_NEAR(cal.em_figures->latency_s.value, scene_.em.latency_s, 0.003) << "refined by the registration";
  EXPECT_FALSE(cal.optical_figures->latency_s.measured) << "the optical latency is the stated one";
  EXPECT_TRUE(cal.bound_coverage.measured);
  EXPECT_GE(cal.bound_coverage.extra_mm, 0.0);
  EXPECT_EQ(cal.source, result->pairs_file);
  EXPECT_FALSE(result->from_cache);
  EXPECT_TRUE(std::filesystem::exists(o.run_dir / "em.csv"));

  auto world = sim::SimulatedWorld::create(scene_);
  ASSERT_TRUE(world) << world.error().message;
  const Pose T_opt_em_true = world->T_opt_em(0.0);
  ASSERT_TRUE(cal.T_opt_em.matrix().allFinite());
  // The registration is fitted to distorted EM readings (the field model takes up the rest):
  // about 2.3 mm and 0.5 deg off the truth with seed 1.
  EXPECT_LT(translation_distance_mm(cal.T_opt_em, T_opt_em_true), 3.0);
  EXPECT_LT(rotation_distance_rad(cal.T_opt_em, T_opt_em_true), 1.0 * std::numbers::pi / 180.0);
}

TEST_F(ScenarioCalibrationTest, DefaultRunEndsAtTheFirstChangeCappedAtTheSceneDuration) {
  // A scene that states no calibration period, cut before anything changes: the run is the
  // whole (shortened) scene.
  scene_.duration_s = 15.0;
  scene_.calibration_until_s.reset();
  ScenarioCalibrationOptions o = options("run");
  o.calibrate_until_s.reset();
  auto result = calibrate_scenario(scene_, o);
  ASSERT_TRUE(result) << result.error().message;
  EXPECT_EQ(result->calibrated_until_s, 15.0);
  EXPECT_TRUE(std::isinf(result->first_change_s)) << result->first_change_s;
}

TEST_F(ScenarioCalibrationTest, AStatedCalibrationPeriodIsTheRun) {
  // or-case states its calibration period (the sweep and the navigation before the
  // instrument comes); the run ends there, not where the simulator sees the room change.
  ASSERT_TRUE(scene_.calibration_until_s.has_value());
  EXPECT_EQ(*scene_.calibration_until_s, 198.0);
  scene_.calibration_until_s = 20.0;
  ScenarioCalibrationOptions o = options("run");
  o.calibrate_until_s.reset();
  auto result = calibrate_scenario(scene_, o);
  ASSERT_TRUE(result) << result.error().message;
  EXPECT_EQ(result->calibrated_until_s, 20.0);
}

TEST_F(ScenarioCalibrationTest, BadRunsAreRefusedNamingTheScenario) {
  ScenarioCalibrationOptions o = options("run");
  o.calibrate_until_s = 0.5;
  auto r = calibrate_scenario(scene_, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("or-case"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("calibration run of 0.50 s is too short"), std::string::npos) << r.error().message;
  EXPECT_FALSE(std::filesystem::exists(o.run_dir)) << "nothing is simulated";

  o.calibrate_until_s = std::numeric_limits<double>::infinity();
  r = calibrate_scenario(scene_, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("or-case"), std::string::npos) << r.error().message;

  o = options("");
  o.run_dir.clear();
  r = calibrate_scenario(scene_, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_NE(r.error().message.find("or-case"), std::string::npos) << r.error().message;
}

TEST_F(ScenarioCalibrationTest, FitErrorNamesTheScenario) {
  // The free-hand sweep is too sparse for a 50 mm lattice: trilinear refuses it.
  auto r = calibrate_scenario(scene_, options("run", "trilinear"));
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("or-case: calibration ("), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("): trilinear fit"), std::string::npos) << r.error().message;
}

TEST_F(ScenarioCalibrationTest, RunWithoutPairsIsNotFound) {
  // Before the sweep starts at 2 s no tool moves slowly past the emitter: no pairs.
  ScenarioCalibrationOptions o = options("run");
  o.calibrate_until_s = 1.5;
  auto r = calibrate_scenario(scene_, o);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::NotFound) << r.error().message;
  EXPECT_NE(r.error().message.find("or-case"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("has no pairs"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("slow free-hand motion"), std::string::npos) << r.error().message;
}

TEST_F(ScenarioCalibrationTest, CacheKeyCoversEveryInput) {
  const ScenarioCalibrationOptions base = options("run");
  const std::string key = calibration_cache_key(scene_, scene_text_, base);
  ASSERT_EQ(key.size(), 16u);
  EXPECT_EQ(key.find_first_not_of("0123456789abcdef"), std::string::npos) << key;
  EXPECT_EQ(calibration_cache_key(scene_, scene_text_, base), key) << "deterministic";
  ScenarioCalibrationOptions other_dir = base;
  other_dir.run_dir = dir_ / "elsewhere";
  EXPECT_EQ(calibration_cache_key(scene_, scene_text_, other_dir), key) << "run_dir is not part of the key";

  std::set<std::string> keys{key};
  const auto differs = [&](const std::string& what, const sim::Scene& scene, std::string_view text,
                           const ScenarioCalibrationOptions& o) {
    const std::string k = calibration_cache_key(scene, text, o);
    EXPECT_TRUE(keys.insert(k).second) << what << " does not change the key " << k;
  };
  sim::Scene reseeded = scene_;
  reseeded.seed += 1;
  differs("the seed", reseeded, scene_text_, base);
  differs("the scene text", scene_, scene_text_ + "\n# edited\n", base);
  const std::vector<std::pair<std::string, std::function<void(ScenarioCalibrationOptions&)>>> edits = {
      {"method", [](auto& o) { o.calibrate.method = "rbf"; }},
      {"grid_spacing_mm", [](auto& o) { o.calibrate.grid_spacing_mm = 40.0; }},
      {"degree", [](auto& o) { o.calibrate.degree = 3; }},
      {"max_degree", [](auto& o) { o.calibrate.max_degree = 5; }},
      {"lambda", [](auto& o) { o.calibrate.lambda = 1e-5; }},
      {"smoothing", [](auto& o) { o.calibrate.smoothing = 1e-2; }},
      {"max_centres", [](auto& o) { o.calibrate.max_centres = 2000; }},
      {"folds", [](auto& o) { o.calibrate.folds = 4; }},
      {"cv_block_mm", [](auto& o) { o.calibrate.cv_block_mm = 0.0; }},
      {"seed", [](auto& o) { o.calibrate.seed = 2; }},
      {"support_cell_mm", [](auto& o) { o.calibrate.support_cell_mm = 20.0; }},
      {"volume_margin_mm", [](auto& o) { o.calibrate.volume_margin_mm = 5.0000001; }},
      {"out_of_volume", [](auto& o) { o.calibrate.out_of_volume = field::OutOfVolumePolicy::Drop; }},
      {"robust", [](auto& o) { o.calibrate.robust = false; }},
      {"orientation", [](auto& o) { o.calibrate.orientation = false; }},
      {"calibrate_until_s", [](auto& o) { o.calibrate_until_s = 20.5; }},
      {"calibrate_until_s unset", [](auto& o) { o.calibrate_until_s.reset(); }},
  };
  for (const auto& [what, edit] : edits) {
    ScenarioCalibrationOptions o = base;
    edit(o);
    differs(what, scene_, scene_text_, o);
  }
}

TEST_F(ScenarioCalibrationTest, CacheMissesThenHitsWithTheSameCalibration) {
  const std::filesystem::path cache = dir_ / "cache";
  auto first = cached_calibrate_scenario(scene_, scene_text_, options("run1"), cache);
  ASSERT_TRUE(first) << first.error().message;
  EXPECT_FALSE(first->from_cache);
  EXPECT_TRUE(first->cache_error.empty()) << first->cache_error;
  const std::string key = calibration_cache_key(scene_, scene_text_, options("run1"));
  EXPECT_TRUE(std::filesystem::exists(cache / key / "calibration.json"));
  EXPECT_TRUE(std::filesystem::exists(cache / key / "scenario-calibration.json"));

  // A hit simulates nothing: its run folder is never created.
  auto second = cached_calibrate_scenario(scene_, scene_text_, options("run2"), cache);
  ASSERT_TRUE(second) << second.error().message;
  EXPECT_TRUE(second->from_cache);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "run2"));
  // The file stores T_opt_em as a 4x4 matrix, the pose holds a quaternion: equal to rounding.
  EXPECT_LT((second->calibration.T_opt_em.matrix() - first->calibration.T_opt_em.matrix()).cwiseAbs().maxCoeff(),
            1e-12);
  const field::FitReport& a = first->calibration.fit;
  const field::FitReport& b = second->calibration.fit;
  EXPECT_EQ(b.method, a.method);
  EXPECT_EQ(b.samples, a.samples);
  EXPECT_EQ(b.residual_rms_mm, a.residual_rms_mm);
  EXPECT_EQ(b.residual_max_mm, a.residual_max_mm);
  EXPECT_EQ(b.cv_rms_mm, a.cv_rms_mm);
  EXPECT_EQ(b.cv_max_mm, a.cv_max_mm);
  EXPECT_EQ(b.cv_p95_mm, a.cv_p95_mm);
  EXPECT_EQ(b.folds, a.folds);
  EXPECT_EQ(b.coverage, a.coverage);
  EXPECT_EQ(b.parameters, a.parameters);
  EXPECT_EQ(second->calibrated_until_s, first->calibrated_until_s);
  EXPECT_EQ(second->first_change_s, first->first_change_s);
  EXPECT_EQ(second->pairs_file, first->pairs_file);
  EXPECT_EQ(second->calibration.em_device, "sim:or-case");
  ASSERT_NE(second->calibration.model, nullptr);
  const Eigen::Vector3d p(-50.0, 0.0, -330.0);  // inside the swept volume (EM frame, mm)
  EXPECT_EQ(second->calibration.model->position_offset(p), first->calibration.model->position_offset(p));

  // Another method is another key: a miss.
  auto rbf = cached_calibrate_scenario(scene_, scene_text_, options("run3", "rbf"), cache);
  ASSERT_TRUE(rbf) << rbf.error().message;
  EXPECT_FALSE(rbf->from_cache);
  EXPECT_EQ(rbf->calibration.method(), "rbf");
  EXPECT_NE(calibration_cache_key(scene_, scene_text_, options("run3", "rbf")), key);
}

TEST_F(ScenarioCalibrationTest, CorruptCacheEntryIsAMissAndIsRewritten) {
  const std::filesystem::path cache = dir_ / "cache";
  auto first = cached_calibrate_scenario(scene_, scene_text_, options("run1"), cache);
  ASSERT_TRUE(first) << first.error().message;
  const std::filesystem::path file =
      cache / calibration_cache_key(scene_, scene_text_, options("run1")) / "calibration.json";
  ASSERT_TRUE(field::read_calibration_file(file));

  // Change one value: the checksum no longer matches.
  std::string text;
  {
    std::ifstream in(file);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::size_t at = text.find("\"source\"");
  ASSERT_NE(at, std::string::npos);
  text.insert(text.find('"', text.find(':', at)) + 1, "x");
  {
    std::ofstream out(file, std::ios::trunc);
    out << text;
  }
  ASSERT_FALSE(field::read_calibration_file(file));

  auto second = cached_calibrate_scenario(scene_, scene_text_, options("run2"), cache);
  ASSERT_TRUE(second) << second.error().message;
  EXPECT_FALSE(second->from_cache);
  EXPECT_TRUE(std::filesystem::exists(dir_ / "run2")) << "simulated again";
  EXPECT_TRUE(field::read_calibration_file(file)) << "rewritten";

  auto third = cached_calibrate_scenario(scene_, scene_text_, options("run3"), cache);
  ASSERT_TRUE(third) << third.error().message;
  EXPECT_TRUE(third->from_cache);
  EXPECT_LT((third->calibration.T_opt_em.matrix() - second->calibration.T_opt_em.matrix()).cwiseAbs().maxCoeff(),
            1e-12);
}

TEST_F(ScenarioCalibrationTest, EmptyCacheFolderIsRefused) {
  auto r = cached_calibrate_scenario(scene_, scene_text_, options("run"), {});
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, ErrorCode::InvalidArgument);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "run"));
}

/// Sets (or with nullopt unsets) an environment variable for its lifetime.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::optional<std::string>& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value) {
      ::setenv(name, value->c_str(), 1);
    } else {
      ::unsetenv(name);
    }
  }
  ~ScopedEnv() {
    if (old_) {
      ::setenv(name_, old_->c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
  std::optional<std::string> old_;
};

TEST(DefaultCalibrationCacheDir, FollowsXdgThenHomeThenTemp) {
  {
    const ScopedEnv xdg("XDG_CACHE_HOME", "/var/cache/me");
    const ScopedEnv home("HOME", "/home/me");
    EXPECT_EQ(default_calibration_cache_dir(), std::filesystem::path("/var/cache/me/hybridtrack"));
  }
  {
    const ScopedEnv xdg("XDG_CACHE_HOME", "relative/cache");  // not absolute: ignored (XDG spec)
    const ScopedEnv home("HOME", "/home/me");
    EXPECT_EQ(default_calibration_cache_dir(), std::filesystem::path("/home/me/.cache/hybridtrack"));
  }
  {
    const ScopedEnv xdg("XDG_CACHE_HOME", std::nullopt);
    const ScopedEnv home("HOME", std::nullopt);
    EXPECT_EQ(default_calibration_cache_dir(), std::filesystem::temp_directory_path() / "hybridtrack-cache");
  }
}

}  // namespace
}  // namespace hybridtrack::simdevices
