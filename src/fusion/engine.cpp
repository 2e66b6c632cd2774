#include "hybridtrack/fusion/engine.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <set>

namespace hybridtrack::fusion {
namespace {

constexpr std::size_t kNone = static_cast<std::size_t>(-1);
/// Sensor ids are small indices; larger ones are refused at set-up (tables are indexed by id).
constexpr std::uint32_t kMaxSensorId = 4096;

void put(std::vector<std::size_t>& table, std::uint32_t id, std::size_t slot) {
  if (table.size() <= id) table.resize(id + 1, kNone);
  table[id] = slot;
}

std::size_t slot_of(const std::vector<std::size_t>& table, std::uint32_t id) {
  return id < table.size() ? table[id] : kNone;
}

/// The sample's measurement time on the common clock.
double measurement_time(const Sample& s, double latency_s) {
  return std::isfinite(s.time.host_s) ? s.time.host_s - latency_s : s.time.device_s;
}

}  // namespace

Result<FusionEngine> FusionEngine::create(std::vector<ToolDefinition> tools, const field::Calibration& calibration,
                                          const EngineOptions& options) {
  if (auto v = validate(options.fusion); !v) return std::unexpected(v.error().with_context("fusion"));
  for (const auto& [v, name] : {std::pair{options.optical_latency_s, "optical latency_s"},
                                std::pair{options.em_latency_s, "em latency_s"}}) {
    if (!(std::isfinite(v) && v >= 0.0)) {
      return fail(ErrorCode::InvalidArgument, fmt::format("{} {} is not finite and >= 0", name, v));
    }
  }
  if (options.optical_device == options.em_device) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("optical and EM device ids are both {}", options.optical_device));
  }
  if (tools.empty()) return fail(ErrorCode::InvalidArgument, "no tools to track");
  if (options.reference_tool && *options.reference_tool >= tools.size()) {
    return fail(ErrorCode::InvalidArgument,
                fmt::format("reference tool index {} is not one of the {} tools", *options.reference_tool, tools.size()));
  }

  FusionEngine e;
  e.options_ = options;
  std::set<std::string> names;
  for (std::size_t t = 0; t < tools.size(); ++t) {
    const ToolDefinition& tool = tools[t];
    if (tool.name.empty() || !names.insert(tool.name).second) {
      return fail(ErrorCode::InvalidArgument, fmt::format("tool {}: name '{}' is empty or not unique", t, tool.name));
    }
    if (tool.optical) {
      const std::uint32_t id = tool.optical->channel;
      if (id >= kMaxSensorId || slot_of(e.optical_slot_of_id_, id) != kNone) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("tool '{}': optical id {} is used twice or >= {}", tool.name, id, kMaxSensorId));
      }
      put(e.optical_slot_of_id_, id, e.optical_tool_of_slot_.size());
      e.optical_tool_of_slot_.push_back(t);
    }
    e.em_first_slot_.push_back(e.inputs_.size());
    for (const ToolSensor& sensor : tool.sensors) {
      const std::uint32_t id = sensor.channel;
      if (id >= kMaxSensorId || slot_of(e.em_slot_of_id_, id) != kNone) {
        return fail(ErrorCode::InvalidArgument,
                    fmt::format("tool '{}': EM id {} is used twice or >= {}", tool.name, id, kMaxSensorId));
      }
      put(e.em_slot_of_id_, id, e.inputs_.size());
      e.inputs_.emplace_back();
    }
    if (tool.sensors.empty()) {
      e.measurers_.emplace_back(std::nullopt);
    } else {
      auto m = EmToolMeasurer::create(detection::rigid_body_of(tool), options.detectors);
      if (!m) return std::unexpected(m.error().with_context(fmt::format("tool '{}'", tool.name)));
      e.measurers_.emplace_back(std::move(*m));
    }
    if (!tool.optical && tool.sensors.empty()) {
      return fail(ErrorCode::InvalidArgument, fmt::format("tool '{}' has neither LEDs nor EM sensors", tool.name));
    }
    e.estimators_.emplace_back(static_cast<std::uint32_t>(t), options.fusion);
  }
  e.tools_ = std::move(tools);
  e.corrector_ = std::make_unique<field::EmCorrector>(calibration);
  e.optical_.samples.resize(e.optical_tool_of_slot_.size());
  e.optical_.present.resize(e.optical_tool_of_slot_.size());
  e.em_.samples.resize(e.inputs_.size());
  e.em_.present.resize(e.inputs_.size());
  e.out_.resize(e.tools_.size());
  return e;
}

std::span<const ToolPose> FusionEngine::push(const Sample& s) {
  ++stats_.samples;
  const bool optical = s.device_id == options_.optical_device;
  if (!optical && s.device_id != options_.em_device) {
    ++stats_.unknown;
    return {};
  }
  const std::size_t slot = slot_of(optical ? optical_slot_of_id_ : em_slot_of_id_, s.sensor_id);
  if (slot == kNone) {
    ++stats_.unknown;
    return {};
  }
  const double t = measurement_time(s, optical ? options_.optical_latency_s : options_.em_latency_s);
  if (!std::isfinite(t) || !std::isfinite(s.time.device_s)) {
    ++stats_.bad_time;
    return {};
  }
  double& newest = optical ? newest_optical_s_ : newest_em_s_;
  if (t < newest - kTimeBackwardsToleranceS) {
    ++stats_.time_backwards;
    return {};
  }
  newest = std::max(newest, t);
  Frame& frame = optical ? optical_ : em_;
  std::span<const ToolPose> served;
  if (frame.open && (s.time.device_s != frame.device_s || frame.present[slot])) served = complete(frame, optical);
  if (!frame.open) {
    frame.open = true;
    frame.device_s = s.time.device_s;
    frame.t_s = t;
    frame.received = 0;
    std::fill(frame.present.begin(), frame.present.end(), char{0});
  }
  frame.samples[slot] = s;
  frame.present[slot] = 1;
  ++frame.received;
  if (frame.received == frame.samples.size()) served = complete(frame, optical);
  return served;
}

std::span<const ToolPose> FusionEngine::flush() {
  std::span<const ToolPose> served;
  // Oldest first, so the newest frame's poses are the ones returned.
  Frame* first = &optical_;
  Frame* second = &em_;
  if (em_.open && optical_.open && em_.t_s < optical_.t_s) std::swap(first, second);
  if (first->open) served = complete(*first, first == &optical_);
  if (second->open) served = complete(*second, second == &optical_);
  return served;
}

std::span<const ToolPose> FusionEngine::complete(Frame& frame, bool optical) {
  frame.open = false;
  now_s_ = std::max(now_s_, frame.t_s);
  if (optical) {
    ++stats_.optical_frames;
    process_optical();
  } else {
    ++stats_.em_frames;
    process_em();
  }
  if (options_.fusion.mode == FusionMode::Fused) spread_field_change();
  return serve();
}

void FusionEngine::spread_field_change() {
  // The EM field is one: where one tool sees it change (a steel instrument brought in, the
  // emitter moved with the table), a bias another tool holds from before may be wrong too,
  // and a single-sensor tool cannot see that itself.
  double newest = field_change_spread_s_;
  for (const ToolEstimator& e : estimators_) newest = std::max(newest, e.field_changed_s());
  if (!(newest > field_change_spread_s_)) return;
  // A detector keeps reporting a change while it lasts; a report after a quiet spell of a
  // bias's settling time is a new change.
  const bool new_change = !(newest - field_change_spread_s_ <= options_.fusion.bias.settle_s);
  field_change_spread_s_ = newest;
  for (ToolEstimator& e : estimators_) e.distrust_bias(newest, new_change);
}

void FusionEngine::process_optical() {
  for (std::size_t slot = 0; slot < optical_.samples.size(); ++slot) {
    if (!optical_.present[slot]) continue;
    const Sample& s = optical_.samples[slot];
    const double sigma = std::isfinite(s.error_mm) && s.error_mm > 0.0 ? s.error_mm / std::sqrt(3.0) : 0.0;
    const TrackingStatus status = sigma > 0.0 ? s.status : TrackingStatus::Invalid;
    estimators_[optical_tool_of_slot_[slot]].on_optical(optical_.t_s, s.pose, status, sigma);
  }
}

void FusionEngine::process_em() {
  for (std::size_t slot = 0; slot < em_.samples.size(); ++slot) {
    inputs_[slot] = em_.present[slot] ? corrected_em_input(*corrector_, em_.samples[slot]) : EmSensorInput{};
  }
  for (std::size_t t = 0; t < tools_.size(); ++t) {
    if (!measurers_[t]) continue;
    const std::span<const EmSensorInput> sensors(inputs_.data() + em_first_slot_[t], tools_[t].sensors.size());
    estimators_[t].on_em(measurers_[t]->measure(em_.t_s, sensors));
  }
}

std::span<const ToolPose> FusionEngine::serve() {
  for (std::size_t t = 0; t < tools_.size(); ++t) out_[t] = estimators_[t].serve(now_s_);
  if (options_.reference_tool) {
    // T_ref_tool = T_opt_ref^-1 T_opt_tool: the reference's error adds, its rotation error
    // times the distance too; a tool is only as trustworthy as the reference.
    const std::size_t r = *options_.reference_tool;
    const ToolPose ref = out_[r];
    const PoseFilter& ref_filter = estimators_[r].filter();
    const double rot_sigma =
        ref_filter.initialised() ? ref_filter.rotation_sigma_rad(now_s_) : options_.fusion.optical_sigma_rad;
    // The reference's rotation error per mm of lever: its sigma's share and, in fused mode,
    // how far it turns within the clock's uncertainty.
    const double rot_bound_rad =
        options_.fusion.bound_sigmas * rot_sigma +
        (options_.fusion.mode == FusionMode::Fused && ref_filter.initialised()
             ? options_.fusion.time_bound_s * ref_filter.state().w_rad_s.norm()
             : 0.0);
    const Pose T_ref_opt = ref.T_ref_tool.inverse();
    for (std::size_t t = 0; t < tools_.size(); ++t) {
      if (t == r) continue;
      ToolPose& p = out_[t];
      const double lever = (p.T_ref_tool.translation() - ref.T_ref_tool.translation()).norm();
      p.T_ref_tool = T_ref_opt * p.T_ref_tool;
      p.error_bound_mm += ref.error_bound_mm + rot_bound_rad * lever;
      p.age_s = std::max(p.age_s, ref.age_s);
      p.flags |= ref.flags & kFlagRegistrationDrift;
      if (ref.status != TrackingStatus::Ok && p.status == TrackingStatus::Ok) p.status = ref.status;
      if (p.status == TrackingStatus::Ok && p.error_bound_mm > options_.fusion.limits.error_limit_mm) {
        p.status = TrackingStatus::Uncertain;
      }
    }
  }
  stats_.served += out_.size();
  return out_;
}

}  // namespace hybridtrack::fusion
