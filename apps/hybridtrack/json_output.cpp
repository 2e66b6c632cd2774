#include "json_output.hpp"

#include <cmath>

#include <fmt/core.h>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {

nlohmann::json to_json_row_major(const Pose& T) {
  const Eigen::Matrix4d M = T.matrix();
  nlohmann::json out = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out.push_back(M(r, c));
  return out;
}

nlohmann::json finite_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json to_json(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }

void print_matrix(const Pose& T) {
  const Eigen::Matrix4d M = T.matrix();
  for (int r = 0; r < 4; ++r) fmt::print("  {:12.6f} {:12.6f} {:12.6f} {:12.4f}\n", M(r, 0), M(r, 1), M(r, 2), M(r, 3));
}

Result<void> write_json_file(const std::filesystem::path& path, const nlohmann::json& j) {
  return io::write_text_file_atomic(path, j.dump(2) + "\n");
}

}  // namespace hybridtrack::app
