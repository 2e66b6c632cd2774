#include "hybridtrack/experiments/detection_experiment.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <memory>
#include <optional>
#include <variant>

#include "hybridtrack/detection/combined_detector.hpp"
#include "hybridtrack/detection/pair_distance_detector.hpp"
#include "hybridtrack/detection/shape_detector.hpp"
#include "hybridtrack/field/em_corrector.hpp"
#include "hybridtrack/fusion/em_input.hpp"
#include "hybridtrack/sim/em_solver.hpp"
#include "hybridtrack/simdevices/environment_change.hpp"
#include "hybridtrack/simdevices/sim_session.hpp"

namespace hybridtrack::experiments {
namespace {

constexpr std::size_t kPair = 0, kShape = 1, kCrossCheck = 2, kQuality = 3, kTemporal = 4;

/// Distance from `p` to a rod's axis segment or a sphere's surface (mm, >= 0).
double distance_to(const sim::InducedRod& rod, const Eigen::Vector3d& p) {
  const double half = 0.5 * rod.length_mm;
  const double s = std::clamp(rod.axis.dot(p - rod.center_mm), -half, half);
  return (p - (rod.center_mm + s * rod.axis)).norm();
}
double distance_to(const sim::InducedSphere& sphere, const Eigen::Vector3d& p) {
  return std::max(0.0, (p - sphere.center_mm).norm() - sphere.radius_mm);
}

float to_float(double v) {
  return static_cast<float>(v);
}

DetectorOutcome outcome_of(const detection::Decision& d) {
  DetectorOutcome o;
  o.evaluated = d.evaluated;
  o.fired = d.distorted;
  o.statistic = to_float(d.statistic);
  o.threshold = to_float(d.threshold);
  if (d.evaluated && d.threshold > 0.0) o.score = to_float(d.statistic / d.threshold);
  return o;
}

/// The optical poses of one tool, one per optical frame (Ok or not).
struct OpticalTrack {
  std::vector<double> t_s;  ///< device time per frame
  std::vector<char> ok;     ///< frame status Ok
  std::vector<Pose> T_opt_tool;
};

/// The detectors of one body, with the handles the record needs.
struct BodyRun {
  std::unique_ptr<detection::CombinedDetector> combined;
  std::array<std::size_t, kDetectorCount> slot{};  ///< index in `combined` per kind (valid where active)
  const detection::ShapeDetector* shape = nullptr;
  std::unique_ptr<detection::PairDistanceDetector> paper;
  std::vector<detection::SensorReading> readings;  ///< scratch, one per body sensor
  // The causal optical cross-check: the newest optical frame and the readings at its time.
  std::vector<detection::SensorReading> previous;    ///< the readings of the cycle before
  double previous_t_s = -std::numeric_limits<double>::infinity();
  std::size_t next_frame = 0;                        ///< the first optical frame not yet taken
  std::optional<Pose> T_opt_at_frame;                ///< the newest frame's pose, when Ok and bracketed
  double frame_t_s = std::numeric_limits<double>::quiet_NaN();
  std::vector<detection::SensorReading> at_frame;    ///< the readings interpolated to frame_t_s
};

Result<void> check_options(const DetectionExperimentOptions& o) {
  for (const std::string& name : o.detectors) {
    if (detector_index(name) == kDetectorCount) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("unknown detector '{}' (known: pair-distance, shape, optical-cross-check, "
                              "device-quality, temporal)",
                              name));
    }
  }
  if (!(o.fixed_threshold_mm >= 0.0) || !std::isfinite(o.fixed_threshold_mm)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("fixed threshold {} mm is not finite and >= 0", o.fixed_threshold_mm));
  }
  if (!(o.false_alarm_rate > 0.0 && o.false_alarm_rate < 1.0)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("false-alarm rate {} is not in (0, 1)", o.false_alarm_rate));
  }
  if (!(o.optical_sigma_mm > 0.0) || !std::isfinite(o.optical_sigma_mm)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("optical sigma {} mm is not finite and > 0", o.optical_sigma_mm));
  }
  if (!(o.calibration_residual_mm >= 0.0) || !std::isfinite(o.calibration_residual_mm)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("calibration residual {} mm is not finite and >= 0", o.calibration_residual_mm));
  }
  if (!(o.cross_check_smoothing > 0.0 && o.cross_check_smoothing <= 1.0)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("cross-check smoothing {} is not in (0, 1]", o.cross_check_smoothing));
  }
  if (!(o.paper_threshold_mm > 0.0) || !std::isfinite(o.paper_threshold_mm)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("paper threshold {} mm is not finite and > 0", o.paper_threshold_mm));
  }
  if (!(o.max_optical_gap_periods >= 1.0) || !std::isfinite(o.max_optical_gap_periods)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("max optical gap {} periods is not finite and >= 1", o.max_optical_gap_periods));
  }
  if (std::isnan(o.quality_threshold) == false && !std::isfinite(o.quality_threshold)) {
    return fail(ErrorCode::InvalidArgument, fmt::format("quality threshold {} is not finite", o.quality_threshold));
  }
  if (!std::isfinite(o.t_from_s) || std::isnan(o.t_to_s) || !(o.t_to_s > o.t_from_s)) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("time range [{}, {}) s is empty or not finite", o.t_from_s, o.t_to_s));
  }
  return validate(o.noise);
}

}  // namespace

Result<std::vector<ExperimentBody>> plan_bodies(const sim::SimulatedWorld& world, const DetectionExperimentOptions& o) {
  if (auto v = check_options(o); !v) return std::unexpected(v.error());
  std::uint32_t wanted = 0;
  for (const std::string& name : o.detectors) wanted |= 1u << detector_index(name);
  if (o.detectors.empty()) wanted = (1u << kDetectorCount) - 1u;
  if (std::isnan(o.quality_threshold)) wanted &= ~(1u << kQuality);

  // The engine's tools of the world (one ToolDefinition each), so that the detectors check
  // the layout the engine uses.
  auto session = simdevices::make_sim_session(world);
  if (!session) return std::unexpected(session.error());
  std::vector<ExperimentBody> bodies;
  for (std::size_t t = 0; t < session->tools.size(); ++t) {
    ToolDefinition& tool = session->tools[t];
    if (!tool.has_em()) continue;
    ExperimentBody b;
    b.tool_index = session->scene_tool[t];
    b.body = detection::rigid_body_of(tool);
    for (const std::uint32_t channel : em_channels(tool)) b.sensor_index.push_back(channel);
    b.tool = std::move(tool);
    const std::size_t n = b.tool.sensors.size();
    std::uint32_t applies = (1u << kTemporal) | (1u << kQuality);
    if (n >= 2) applies |= 1u << kPair;
    if (n >= 3) applies |= 1u << kShape;
    if (b.tool.has_optical()) applies |= 1u << kCrossCheck;
    b.active = wanted & applies;
    const int count = std::popcount(b.active);
    for (std::size_t k = 0; k < kDetectorCount; ++k) {
      if (b.active & (1u << k)) b.false_alarm_share[k] = o.false_alarm_rate / count;
    }
    bodies.push_back(std::move(b));
  }
  if (bodies.empty()) return fail(ErrorCode::InvalidArgument, "no tool of the scene carries an EM sensor");
  return bodies;
}

namespace {

Result<BodyRun> make_run(const ExperimentBody& b, const DetectionExperimentOptions& o) {
  BodyRun run;
  detection::DetectorSetOptions set;
  set.detectors = b.active;
  set.fixed_threshold_mm = o.fixed_threshold_mm;
  set.false_alarm_rate = b.false_alarm_share;
  set.noise = o.noise;
  set.optical_sigma_mm = o.optical_sigma_mm;
  set.calibration_residual_mm = o.calibration_residual_mm;
  set.cross_check_smoothing = o.cross_check_smoothing;
  set.quality_threshold = o.quality_threshold;
  auto combined = detection::make_detector_set(b.body, set);
  if (!combined) return std::unexpected(combined.error());
  run.combined = std::make_unique<detection::CombinedDetector>(std::move(*combined));
  for (std::size_t i = 0; i < run.combined->size(); ++i) {
    const detection::Detector& d = run.combined->detector(i);
    run.slot[detector_index(d.name())] = i;
    if (const auto* shape = dynamic_cast<const detection::ShapeDetector*>(&d)) run.shape = shape;
  }
  if (b.body.sensors.size() >= 2) {
    detection::PairDistanceOptions po;
    po.threshold.fixed = o.paper_threshold_mm;
    po.noise = o.noise;
    auto paper = detection::PairDistanceDetector::create(b.body, po);
    if (!paper) return std::unexpected(paper.error().with_context(fmt::format("paper check on {}", b.body.name)));
    run.paper = std::move(*paper);
  }
  run.readings.resize(b.body.sensors.size());
  run.at_frame.resize(b.body.sensors.size());
  return run;
}

/// Every optical frame of the run, per optical tool (the optical device's noise stream is
/// its own, so generating the frames first leaves the EM readings as they would be).
std::vector<OpticalTrack> record_optical(sim::SimulatedWorld& world, double t_end_s) {
  std::vector<OpticalTrack> tracks(world.scene().tools.size());
  if (world.optical_tools().empty()) return tracks;
  const double dt = world.optical_period_s();
  std::vector<sim::OpticalReading> frame;
  for (std::size_t j = 0;; ++j) {
    const double t = static_cast<double>(j) * dt;
    if (t >= t_end_s + 2.0 * dt) break;
    world.optical_frame(t, frame);
    for (const sim::OpticalReading& r : frame) {
      OpticalTrack& track = tracks[r.tool_index];
      track.t_s.push_back(r.measurement.sample.time.device_s);
      track.ok.push_back(r.measurement.sample.status == TrackingStatus::Ok);
      track.T_opt_tool.push_back(r.measurement.sample.pose);
    }
  }
  return tracks;
}

/// One reading at a time between two cycles': `u` of the way from `a` to `b`; where only one
/// of them has a position, that one (less than a cycle off the time); else invalid.
detection::SensorReading reading_between(const detection::SensorReading& a, const detection::SensorReading& b,
                                         double u) {
  if (!a.has_position()) return b.has_position() ? b : detection::SensorReading{};
  if (!b.has_position()) return a;
  detection::SensorReading r = b;
  r.p_mm = a.p_mm + u * (b.p_mm - a.p_mm);
  r.range_mm = a.range_mm + u * (b.range_mm - a.range_mm);
  r.has_orientation = a.has_orientation && b.has_orientation;
  if (r.has_orientation) r.q = a.q.slerp(u, b.q);
  return r;
}

/// Takes the optical frames measured up to `t_s` (the cycle's time) into `run`: the newest
/// one, when Ok and after the cycle before, with the body's readings interpolated to its
/// time between that cycle's and this one's (causal: nothing after `t_s` is used). Then
/// puts the newest frame into `snapshot` while it is at most `max_age_s` old.
void take_optical(const OpticalTrack& track, double t_s, double max_age_s, BodyRun& run,
                  detection::BodySnapshot& snapshot) {
  while (run.next_frame < track.t_s.size() && track.t_s[run.next_frame] <= t_s) {
    const std::size_t j = run.next_frame++;
    const double t_frame = track.t_s[j];
    run.T_opt_at_frame.reset();
    if (!track.ok[j] || !(t_frame > run.previous_t_s)) continue;
    const bool first = run.previous.size() != run.readings.size();  // no cycle before: this one's
    const double span = t_s - run.previous_t_s;
    const double u = !first && span > 0.0 ? (t_frame - run.previous_t_s) / span : 1.0;
    for (std::size_t i = 0; i < run.readings.size(); ++i) {
      run.at_frame[i] = first ? run.readings[i] : reading_between(run.previous[i], run.readings[i], u);
    }
    run.T_opt_at_frame = track.T_opt_tool[j];
    run.frame_t_s = t_frame;
  }
  if (!run.T_opt_at_frame || t_s - run.frame_t_s > max_age_s) return;
  snapshot.T_frame_body_optical = run.T_opt_at_frame;
  snapshot.t_optical_s = run.frame_t_s;
  snapshot.sensors_at_optical = run.at_frame;
}

}  // namespace

Result<DetectionExperiment> run_detection_experiment(sim::SimulatedWorld& world, const field::Calibration& calibration,
                                                     const DetectionExperimentOptions& options) {
  if (auto v = check_options(options); !v) return std::unexpected(v.error());
  auto bodies = plan_bodies(world, options);
  if (!bodies) return std::unexpected(bodies.error());
  std::vector<BodyRun> runs;
  for (const ExperimentBody& b : *bodies) {
    auto run = make_run(b, options);
    if (!run) return std::unexpected(run.error());
    runs.push_back(std::move(*run));
  }

  const sim::Scene& scene = world.scene();
  const double t_end = std::min(options.t_to_s, scene.duration_s);
  DetectionExperiment out;
  out.bodies = std::move(*bodies);
  out.em_period_s = world.em_period_s();
  out.optical_period_s = world.optical_tools().empty() ? 0.0 : world.optical_period_s();
  const std::vector<OpticalTrack> optical = record_optical(world, t_end);
  const double max_gap_s = options.max_optical_gap_periods * out.optical_period_s;

  // The reference environment and, per distorter, its slot in the EM environment (spheres
  // and rods are numbered apart).
  const simdevices::CalibratedEnvironment reference(world, options.reference_time_s);
  std::vector<std::size_t> env_slot(scene.distorters.size());
  {
    std::size_t spheres = 0, rods = 0;
    for (std::size_t d = 0; d < scene.distorters.size(); ++d) {
      env_slot[d] = std::holds_alternative<sim::InducedSphere>(scene.distorters[d].shape) ? spheres++ : rods++;
    }
  }
  // The EM cycle nearest the middle of each dwell of a distorter that leaves its reference
  // placement (the paper's measurements, one per rod position).
  std::vector<std::pair<std::size_t, std::int32_t>> dwell_cycles;  // (cycle, dwell number)
  {
    std::int32_t number = 0;
    for (std::size_t d = 0; d < scene.distorters.size(); ++d) {
      for (const sim::Dwell& dw : scene.distorters[d].T_world_distorter.dwells()) {
        const double mid = 0.5 * (dw.t_begin_s + dw.t_end_s);
        if (!reference.distorter_moved(d, mid)) continue;
        dwell_cycles.emplace_back(static_cast<std::size_t>(std::llround(mid / out.em_period_s)), number++);
      }
    }
    std::sort(dwell_cycles.begin(), dwell_cycles.end());
  }

  const field::EmCorrector corrector(calibration);
  std::vector<sim::EmReading> em;
  std::vector<char> moved(scene.distorters.size());
  std::size_t next_dwell = 0;
  double next_progress = 0.0;
  for (std::size_t k = 0;; ++k) {
    const double t = static_cast<double>(k) * out.em_period_s;
    if (t >= t_end) break;
    if (options.progress && t >= next_progress) {
      options.progress(t, t_end);
      next_progress = t + t_end / 100.0;
    }
    world.em_cycle(t, em);  // every cycle from 0, so the noise stream and histories are the device's
    if (t < options.t_from_s) continue;

    const bool emitter_moved = reference.emitter_moved(t);
    bool as_calibrated = !emitter_moved;
    for (std::size_t d = 0; d < moved.size(); ++d) {
      moved[d] = reference.distorter_moved(d, t);
      if (moved[d]) as_calibrated = false;
    }
    std::int32_t dwell = -1;
    while (next_dwell < dwell_cycles.size() && dwell_cycles[next_dwell].first < k) ++next_dwell;
    if (next_dwell < dwell_cycles.size() && dwell_cycles[next_dwell].first == k)
      dwell = dwell_cycles[next_dwell].second;
    const Pose T_opt_em_true = world.T_opt_em(t);

    for (std::size_t bi = 0; bi < out.bodies.size(); ++bi) {
      const ExperimentBody& b = out.bodies[bi];
      BodyRun& run = runs[bi];
      DetectionRecord rec;
      rec.body = static_cast<std::uint32_t>(bi);
      rec.as_calibrated = as_calibrated;
      rec.emitter_moved = emitter_moved;
      rec.distorter_dwell = dwell;
      double error = -1.0, total = -1.0;
      for (std::size_t s = 0; s < b.sensor_index.size(); ++s) {
        const sim::EmReading& r = em[b.sensor_index[s]];
        rec.t_s = r.sample.time.device_s;
        detection::SensorReading& reading = run.readings[s];
        reading = detection::SensorReading{};
        // The engine's conversion and its rule for readings outside the volume (em_input.hpp).
        const fusion::EmSensorInput in = fusion::corrected_em_input(corrector, r.sample);
        if (!judged_by_detectors(in)) continue;
        reading = in.reading;
        ++rec.valid_sensors;

        const Eigen::Vector3d p_true_opt = T_opt_em_true * r.T_em_sensor_true.translation();
        total = std::max(total, (reading.p_mm - p_true_opt).norm());
        const std::optional<Pose> noise_free = world.noise_free_reading(r.T_em_sensor_true);
        double e = std::numeric_limits<double>::infinity();  // the device could not even form a pose
        if (noise_free) {
          const field::CorrectedReading cn = corrector.correct(noise_free->translation());
          if (cn.has_position) e = (cn.p_opt_mm - p_true_opt).norm();
        }
        error = std::max(error, e);
        if (s == 0) rec.first_error_mm = to_float(e);
      }
      if (error >= 0.0) rec.error_mm = to_float(error);
      if (total >= 0.0) rec.total_error_mm = to_float(total);

      // Nearest moved distorter, from the first sensor's true position and from the emitter.
      const Eigen::Vector3d p_first = em[b.sensor_index[0]].T_em_sensor_true.translation();
      for (std::size_t d = 0; d < moved.size(); ++d) {
        if (!moved[d]) continue;
        const auto& shape = scene.distorters[d].shape;
        double to_sensor = 0.0, to_emitter = 0.0;
        if (std::holds_alternative<sim::InducedSphere>(shape)) {
          const sim::InducedSphere& sphere = world.environment().spheres[env_slot[d]];
          to_sensor = distance_to(sphere, p_first);
          to_emitter = distance_to(sphere, Eigen::Vector3d::Zero());
        } else {
          const sim::InducedRod& rod = world.environment().rods[env_slot[d]];
          to_sensor = distance_to(rod, p_first);
          to_emitter = distance_to(rod, Eigen::Vector3d::Zero());
        }
        rec.distorter_to_sensor_mm = std::min(rec.distorter_to_sensor_mm, to_float(to_sensor));
        rec.distorter_to_emitter_mm = std::min(rec.distorter_to_emitter_mm, to_float(to_emitter));
      }

      detection::BodySnapshot snapshot;
      snapshot.t_s = rec.t_s;
      snapshot.sensors = run.readings;
      if (b.tool.has_optical()) take_optical(optical[b.tool_index], rec.t_s, max_gap_s, run, snapshot);
      rec.optical = snapshot.T_frame_body_optical.has_value();

      const detection::CombinedDecision decision = run.combined->evaluate(snapshot);
      rec.distorted = decision.distorted;
      for (std::size_t kind = 0; kind < kDetectorCount; ++kind) {
        if (!(b.active & (1u << kind))) continue;
        const detection::Decision& d = decision.decisions[run.slot[kind]];
        rec.outcome[kind] = outcome_of(d);
        if (d.distorted) rec.reasons |= 1u << kind;
      }
      if (run.shape != nullptr && rec.outcome[kShape].evaluated) {
        // The orientation part fires on its own: its largest angle-to-threshold ratio counts too.
        const auto angles = run.shape->orientation_angles_deg();
        const auto limits = run.shape->orientation_thresholds_deg();
        float score = rec.outcome[kShape].score;
        for (std::size_t i = 0; i < angles.size(); ++i) {
          if (std::isfinite(angles[i]) && limits[i] > 0.0) score = std::max(score, to_float(angles[i] / limits[i]));
        }
        rec.outcome[kShape].score = score;
      }
      if (run.paper) rec.paper = outcome_of(run.paper->evaluate(snapshot));
      out.records.push_back(rec);
      run.previous = run.readings;  // same size: no allocation after the first cycle
      run.previous_t_s = rec.t_s;
    }
  }
  return out;
}

}  // namespace hybridtrack::experiments
