#include "hybridtrack/io/plus_device.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

namespace hybridtrack::io {

Result<std::vector<std::string>> plus_device_transforms(const SequenceFile& file,
                                                        const PlusDeviceSelection& selection) {
  const std::string_view src = file.source_name.empty() ? std::string_view("sequence") : file.source_name;
  const std::vector<std::string> names = file.transform_names();
  if (selection.frame.empty()) return fail(ErrorCode::InvalidArgument, fmt::format("{}: no frame given", src));
  if (!selection.transforms.empty()) {
    for (const std::string& t : selection.transforms) {
      if (std::find(names.begin(), names.end(), t) == names.end()) {
        return fail(ErrorCode::NotFound, fmt::format("{}: no transform '{}' (the file has: {})", src, t,
                                                     fmt::join(names, ", ")));
      }
    }
    return selection.transforms;
  }
  const std::string suffix = "To" + selection.frame;
  std::vector<std::string> chosen;
  for (const std::string& name : names) {  // sorted already
    if (name.size() > suffix.size() && name.ends_with(suffix)) chosen.push_back(name);
  }
  if (chosen.empty()) {
    return fail(ErrorCode::NotFound, fmt::format("{}: no transform '<Tool>{}' for frame '{}' (the file has: {})", src,
                                                 suffix, selection.frame, fmt::join(names, ", ")));
  }
  return chosen;
}

Result<std::vector<Sample>> plus_device_samples(const SequenceFile& file, const PlusDeviceSelection& selection,
                                                std::uint32_t device_id, Source source) {
  auto transforms = plus_device_transforms(file, selection);
  if (!transforms) return std::unexpected(transforms.error());
  std::vector<std::vector<SequenceTransform>> series;
  for (const std::string& name : *transforms) {
    auto s = extract_transform(file, name);
    if (!s) return std::unexpected(s.error());
    series.push_back(std::move(*s));
  }
  // Every series is in frame order: walk them side by side.
  std::vector<Sample> samples;
  std::vector<std::size_t> next(series.size(), 0);
  for (const SequenceFrame& frame : file.frames) {
    for (std::size_t k = 0; k < series.size(); ++k) {
      if (next[k] >= series[k].size() || series[k][next[k]].frame_index != frame.index) continue;
      const SequenceTransform& t = series[k][next[k]++];
      if (std::isnan(t.timestamp_s)) continue;
      Sample s;
      s.device_id = device_id;
      s.sensor_id = static_cast<std::uint32_t>(k + 1);
      s.source = source;
      s.status = t.status;
      s.pose = t.T_to_from.value_or(Pose::identity());
      s.time = {t.timestamp_s, t.timestamp_s};
      samples.push_back(s);
    }
  }
  return samples;
}

}  // namespace hybridtrack::io
