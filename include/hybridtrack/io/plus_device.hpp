#pragma once
/// One tracking device's samples from a PLUS sequence file made by other software
/// (PlusServer, fCal, 3D Slicer's Sequences module), e.g. a Polaris and an Aurora recorded
/// together. PLUS names a device's transforms `<Tool>To<Frame>` after its
/// `ToolReferenceFrame`: a device is chosen by that frame ("Tracker" for the optical, say
/// "EMTracker" for the EM device). The samples share the file's one clock (`Timestamp`, s).
///
/// Channels: the k-th transform of the device (the given list's order, else the names in
/// sorted order) is channel k + 1, as the tool files' `channel` counts a device's tools.

#include <cstdint>
#include <string>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/sample.hpp"
#include "hybridtrack/io/plus_sequence.hpp"

namespace hybridtrack::io {

/// Which transforms of a sequence file belong to the device.
struct PlusDeviceSelection {
  std::string frame;                    ///< its ToolReferenceFrame ("Tracker"): transforms `<Tool>To<frame>`
  std::vector<std::string> transforms;  ///< in channel order ("StylusToTracker"); empty: every `*To<frame>`, sorted
};

/// The transforms a selection takes, in channel order. Fails (`NotFound`) naming the frame
/// or transform and listing `file.transform_names()` when the file has none of them.
[[nodiscard]] Result<std::vector<std::string>> plus_device_transforms(const SequenceFile& file,
                                                                      const PlusDeviceSelection& selection);

/// The device's samples in frame order (transforms in channel order within a frame): pose
/// T_frame_tool (mm), status as `extract_transform` reads it, host and device time the
/// frame's `Timestamp`, `error_mm` unknown (+Inf). Frames without a `Timestamp` are skipped.
[[nodiscard]] Result<std::vector<Sample>> plus_device_samples(const SequenceFile& file,
                                                              const PlusDeviceSelection& selection,
                                                              std::uint32_t device_id, Source source);

}  // namespace hybridtrack::io
