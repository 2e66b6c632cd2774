#include "hybridtrack/io/pose_series.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "hybridtrack/core/tracking_status.hpp"
#include "hybridtrack/io/plus_sequence.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {
namespace {

bool has_mha_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".mha" || ext == ".mhd";
}

/// Column indices of one of the two CSV layouts, or an error naming what is missing.
Result<std::vector<std::size_t>> layout_columns(const CsvTable& table, bool& is_matrix) {
  static constexpr std::array<const char*, 7> kQuat{"tx", "ty", "tz", "qw", "qx", "qy", "qz"};
  std::vector<std::size_t> cols;
  if (table.column("m00")) {
    is_matrix = true;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) {
        auto col = table.require_column(fmt::format("m{}{}", r, c));
        if (!col) return std::unexpected(col.error());
        cols.push_back(*col);
      }
    }
    return cols;
  }
  is_matrix = false;
  for (const char* name : kQuat) {
    auto col = table.require_column(name);
    if (!col) {
      return std::unexpected(col.error().with_context("pose CSV needs tx,ty,tz,qw,qx,qy,qz or m00..m33"));
    }
    cols.push_back(*col);
  }
  return cols;
}

Result<PoseSeries> read_matrix_folder(const std::filesystem::path& dir) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() && entry.path().filename().string().front() != '.') files.push_back(entry.path());
  }
  if (ec) return fail(ErrorCode::Io, fmt::format("{}: cannot list folder: {}", dir.string(), ec.message()));
  if (files.empty()) return fail(ErrorCode::NotFound, fmt::format("{}: folder holds no matrix files", dir.string()));
  std::sort(files.begin(), files.end());
  PoseSeries series;
  series.poses.reserve(files.size());
  for (std::size_t i = 0; i < files.size(); ++i) {
    auto text = read_text_file(files[i]);
    if (!text) return std::unexpected(text.error());
    auto pose = parse_matrix_text(*text, files[i].string());
    if (!pose) return std::unexpected(pose.error());
    series.poses.push_back(TimedPose{*pose, std::numeric_limits<double>::quiet_NaN(), i});
  }
  return series;
}

Result<PoseSeries> read_sequence_poses(const std::filesystem::path& path, const PoseSeriesOptions& options) {
  auto file = read_sequence_file(path);
  if (!file) return std::unexpected(file.error());
  std::string name = options.transform_name;
  if (name.empty()) {
    const std::vector<std::string> names = file->transform_names();
    if (names.size() != 1) {
      return fail(ErrorCode::InvalidArgument,
                  fmt::format("{}: holds {} transforms ({}); choose one with --transform", path.string(), names.size(),
                              fmt::join(names, ", ")));
    }
    name = names.front();
  }
  auto frames = extract_transform(*file, name);
  if (!frames) return std::unexpected(frames.error());
  PoseSeries series;
  series.transform_name = name;
  for (const SequenceTransform& f : *frames) {
    if (f.status != TrackingStatus::Ok || !f.T_to_from) {
      ++series.skipped;
      continue;
    }
    series.poses.push_back(TimedPose{*f.T_to_from, f.timestamp_s, f.frame_index});
  }
  return series;
}

}  // namespace

Result<Pose> parse_matrix_text(std::string_view text, const std::string& source_name) {
  std::array<double, 16> v{};
  std::size_t count = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const auto start = text.find_first_not_of(" \t\r\n,", pos);
    if (start == std::string_view::npos) break;
    const auto end = std::min(text.find_first_of(" \t\r\n,", start), text.size());
    const std::string_view token = text.substr(start, end - start);
    if (count == 16) {
      return fail(ErrorCode::Parse, fmt::format("{}: more than 16 numbers in a 4x4 matrix file", source_name));
    }
    auto x = parse_number(token);
    if (!x) {
      return fail(ErrorCode::Parse, fmt::format("{}: matrix entry {} is '{}', not a finite number", source_name,
                                                count + 1, token));
    }
    v[count++] = *x;
    pos = end;
  }
  if (count != 16) {
    return fail(ErrorCode::Parse, fmt::format("{}: {} numbers, a 4x4 matrix needs 16", source_name, count));
  }
  const Eigen::Matrix4d T = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(v.data());
  auto pose = Pose::from_matrix(T, kTextRotationTolerance);
  if (!pose) return std::unexpected(pose.error().with_context(source_name));
  return pose;
}

Result<PoseSeries> pose_series_from_table(const CsvTable& table) {
  bool is_matrix = false;
  auto cols = layout_columns(table, is_matrix);
  if (!cols) return std::unexpected(cols.error());
  const std::optional<std::size_t> t_col = table.column("t");
  const std::optional<std::size_t> status_col = table.column("status");
  PoseSeries series;
  series.poses.reserve(table.row_count());
  std::vector<double> v(cols->size());
  for (std::size_t r = 0; r < table.row_count(); ++r) {
    if (status_col) {
      const std::optional<TrackingStatus> status = parse_tracking_status(table.cell(r, *status_col));
      if (!status) {
        return fail(ErrorCode::Parse, fmt::format("{}: line {}, column 'status': '{}' is not a tracking status",
                                                  table.source_name(), table.line_of(r), table.cell(r, *status_col)));
      }
      if (*status != TrackingStatus::Ok) {
        ++series.skipped;
        continue;
      }
    }
    for (std::size_t k = 0; k < cols->size(); ++k) {
      auto x = table.number(r, (*cols)[k]);
      if (!x) return std::unexpected(x.error());
      v[k] = *x;
    }
    Result<Pose> pose = is_matrix
        ? Pose::from_matrix(Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(v.data()),
                            kTextRotationTolerance)
        : Pose::from_quaternion(Eigen::Quaterniond(v[3], v[4], v[5], v[6]), Eigen::Vector3d(v[0], v[1], v[2]),
                                kTextRotationTolerance);
    if (!pose) {
      return std::unexpected(pose.error().with_context(fmt::format("{}: line {}", table.source_name(), table.line_of(r))));
    }
    double t = std::numeric_limits<double>::quiet_NaN();
    if (t_col) {
      auto tv = table.number(r, *t_col);
      if (!tv) return std::unexpected(tv.error());
      t = *tv;
    }
    series.poses.push_back(TimedPose{*pose, t, r});
  }
  return series;
}

Result<PoseSeries> read_pose_series(const std::filesystem::path& path, const PoseSeriesOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return fail(ErrorCode::NotFound, fmt::format("{}: no such file or folder", path.string()));
  }
  if (std::filesystem::is_directory(path, ec)) return read_matrix_folder(path);
  if (has_mha_extension(path)) return read_sequence_poses(path, options);
  auto table = CsvTable::read(path);
  if (!table) return std::unexpected(table.error());
  return pose_series_from_table(*table);
}

Result<void> write_pose_series_csv(const std::filesystem::path& path, const PoseSeries& series) {
  // The time column is written only when every pose has a time, so nothing is invented.
  const bool timed = std::all_of(series.poses.begin(), series.poses.end(),
                                 [](const TimedPose& p) { return std::isfinite(p.time_s); });
  std::string out = timed ? "t,tx,ty,tz,qw,qx,qy,qz\n" : "tx,ty,tz,qw,qx,qy,qz\n";
  for (const TimedPose& p : series.poses) {
    const Eigen::Vector3d& t = p.T_tracker_tool.translation();
    const Eigen::Quaterniond& q = p.T_tracker_tool.rotation();
    if (timed) out += fmt::format("{},", p.time_s);
    out += fmt::format("{},{},{},{},{},{},{}\n", t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z());
  }
  return write_text_file_atomic(path, out);
}

}  // namespace hybridtrack::io
