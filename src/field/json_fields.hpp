#pragma once
// Reading typed values out of parsed JSON with errors that name the field's path
// ("model.grid.delta_mm[17]: expected an array of 3 numbers"). Private to the field module.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"

namespace hybridtrack::field::json_fields {

using nlohmann::json;

inline std::string join(std::string_view path, std::string_view key) {
  return path.empty() ? std::string(key) : fmt::format("{}.{}", path, key);
}

/// The member `key` of the object `obj` (at `path`), or an error naming the missing field.
inline Result<const json*> member(const json& obj, std::string_view key, std::string_view path) {
  if (!obj.is_object()) return fail(ErrorCode::Parse, fmt::format("{}: expected an object", path));
  const auto it = obj.find(key);
  if (it == obj.end()) return fail(ErrorCode::Parse, fmt::format("{}: missing", join(path, key)));
  return &*it;
}

inline Result<double> number(const json& v, std::string_view path) {
  if (!v.is_number()) return fail(ErrorCode::Parse, fmt::format("{}: expected a number, got {}", path, v.dump()));
  const double d = v.get<double>();
  if (!std::isfinite(d)) return fail(ErrorCode::Parse, fmt::format("{}: {} is not finite", path, d));
  return d;
}

inline Result<double> number_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  return number(**m, join(path, key));
}

inline Result<std::size_t> count_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  if (!(*m)->is_number_integer() || (*m)->get<std::int64_t>() < 0) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected a count (integer >= 0), got {}", join(path, key),
                                              (*m)->dump()));
  }
  return (*m)->get<std::size_t>();
}

inline Result<std::string> string_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  if (!(*m)->is_string()) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected a string, got {}", join(path, key), (*m)->dump()));
  }
  return (*m)->get<std::string>();
}

inline Result<bool> bool_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  if (!(*m)->is_boolean()) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected true or false, got {}", join(path, key), (*m)->dump()));
  }
  return (*m)->get<bool>();
}

/// A fixed-length array of finite numbers.
inline Result<std::vector<double>> numbers(const json& v, std::size_t n, std::string_view path) {
  if (!v.is_array() || v.size() != n) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected an array of {} numbers", path, n));
  }
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    auto d = number(v[i], fmt::format("{}[{}]", path, i));
    if (!d) return std::unexpected(d.error());
    out[i] = *d;
  }
  return out;
}

inline Result<Eigen::Vector3d> vec3(const json& v, std::string_view path) {
  auto n = numbers(v, 3, path);
  if (!n) return std::unexpected(n.error());
  return Eigen::Vector3d((*n)[0], (*n)[1], (*n)[2]);
}

inline Result<Eigen::Vector3d> vec3_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  return vec3(**m, join(path, key));
}

/// An array of 3-vectors; `expected` (when not npos) is the required length.
inline Result<std::vector<Eigen::Vector3d>> vec3_list_at(const json& obj, std::string_view key, std::string_view path,
                                                         std::size_t expected = std::string::npos) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  const std::string where = join(path, key);
  if (!(*m)->is_array()) return fail(ErrorCode::Parse, fmt::format("{}: expected an array", where));
  if (expected != std::string::npos && (*m)->size() != expected) {
    return fail(ErrorCode::Parse, fmt::format("{}: has {} entries, expected {}", where, (*m)->size(), expected));
  }
  std::vector<Eigen::Vector3d> out;
  out.reserve((*m)->size());
  for (std::size_t i = 0; i < (*m)->size(); ++i) {
    auto v = vec3((**m)[i], fmt::format("{}[{}]", where, i));
    if (!v) return std::unexpected(v.error());
    out.push_back(*v);
  }
  return out;
}

/// A 3 x N matrix stored as three rows of N numbers.
inline json rows_of(const Eigen::Matrix<double, 3, Eigen::Dynamic>& m) {
  json out = json::array();
  for (Eigen::Index r = 0; r < 3; ++r) {
    json row = json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    out.push_back(std::move(row));
  }
  return out;
}

inline Result<Eigen::Matrix<double, 3, Eigen::Dynamic>> rows_at(const json& obj, std::string_view key,
                                                                std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  const std::string where = join(path, key);
  if (!(*m)->is_array() || (*m)->size() != 3 || !(**m)[0].is_array()) {
    return fail(ErrorCode::Parse, fmt::format("{}: expected 3 rows (arrays of numbers)", where));
  }
  const std::size_t cols = (**m)[0].size();
  Eigen::Matrix<double, 3, Eigen::Dynamic> out(3, static_cast<Eigen::Index>(cols));
  for (std::size_t r = 0; r < 3; ++r) {
    auto row = numbers((**m)[r], cols, fmt::format("{}[{}]", where, r));
    if (!row) return std::unexpected(row.error());
    for (std::size_t c = 0; c < cols; ++c) out(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = (*row)[c];
  }
  return out;
}

inline json vec3_json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

/// A rigid transform as 16 numbers, row-major (mm).
inline json pose_json(const Pose& T) {
  const Eigen::Matrix4d M = T.matrix();
  json out = json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out.push_back(M(r, c));
  return out;
}

inline Result<Pose> pose_at(const json& obj, std::string_view key, std::string_view path) {
  auto m = member(obj, key, path);
  if (!m) return std::unexpected(m.error());
  const std::string where = join(path, key);
  auto n = numbers(**m, 16, where);
  if (!n) return std::unexpected(n.error());
  // Row-major: the 16 numbers in their order.
  const Eigen::Matrix4d M = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(n->data());
  auto T = Pose::from_matrix(M);
  if (!T) return fail(ErrorCode::Parse, fmt::format("{}: {}", where, T.error().message));
  return *T;
}

}  // namespace hybridtrack::field::json_fields
