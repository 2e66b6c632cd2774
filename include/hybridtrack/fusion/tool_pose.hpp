#pragma once
/// `ToolPose` and its flags, under the fusion namespace where they are made (the type
/// itself is in core: `hybridtrack/core/tool_pose.hpp`).
#include "hybridtrack/core/tool_pose.hpp"

namespace hybridtrack::fusion {
using hybridtrack::kFlagEmDistorted;
using hybridtrack::kFlagEmOutOfVolume;
using hybridtrack::kFlagCalibrationError;
using hybridtrack::kFlagFieldChanged;
using hybridtrack::kFlagHandOver;
using hybridtrack::kFlagOccluded;
using hybridtrack::kFlagRegistrationDrift;
using hybridtrack::ToolPose;
using hybridtrack::ToolPoseFlag;
}  // namespace hybridtrack::fusion
