#pragma once
/// Strict reading of TOML documents (run configuration, tool files): typed values with their
/// domain, unknown keys refused, every error naming the source, the line and the key path.

#include <fmt/format.h>
#include <toml++/toml.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include <Eigen/Core>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/core/pose.hpp"
#include "hybridtrack/io/toml_text.hpp"

namespace hybridtrack::io::detail {

/// Thrown by `TomlReader` and caught by the reader's parse function: a problem with its full message.
struct TomlReadError {
  Error error;
};

/// Domain of a number.
enum class Domain { Any, Positive, NonNegative };

/// The checks the strict TOML readers share (run configuration, tool files): every failure
/// throws `TomlReadError` with "SOURCE: line N: key.path: what".
class TomlReader {
 public:
  explicit TomlReader(std::string source) : source_(std::move(source)) {}

 protected:
  // ---- errors --------------------------------------------------------------------------
  [[noreturn]] void fail_at(ErrorCode code, std::uint32_t line, std::string_view path, std::string_view what) const {
    std::string message = source_ + ": ";
    if (line > 0) message += fmt::format("line {}: ", line);
    if (!path.empty()) message += fmt::format("{}: ", path);
    message += what;
    throw TomlReadError{Error{code, std::move(message)}};
  }

  /// A value outside its domain: "path: must be <requirement>, got <value>".
  [[noreturn]] void fail_value(const toml::node& node, std::string_view path, std::string_view requirement) const {
    fail_at(ErrorCode::InvalidArgument, toml_line(node), path,
            fmt::format("must be {}, got {}", requirement, toml_value_text(node)));
  }

  /// A value of the wrong kind: "path: expected <what>, got <type> <value>".
  [[noreturn]] void fail_type(const toml::node& node, std::string_view path, std::string_view expected) const {
    fail_at(ErrorCode::Parse, toml_line(node), path, fmt::format("expected {}, got {}", expected, toml_describe(node)));
  }

  // ---- tables and keys -----------------------------------------------------------------
  /// The sub-table `key` of `table`, or nullopt when absent.
  std::optional<TomlTable> optional_table(const TomlTable& table, std::string_view key) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    const std::string path = key_path_child(table.path, key);
    const toml::table* sub = node->as_table();
    if (sub == nullptr) fail_type(*node, path, "a table");
    return TomlTable{sub, path, toml_line(*node)};
  }

  /// Fails on the first key of `table` not in `allowed`, naming it, its line and the allowed keys.
  void check_keys(const TomlTable& table, std::initializer_list<std::string_view> allowed) const {
    for (const auto& [key, value] : *table.table) {
      bool known = false;
      for (const std::string_view name : allowed) known = known || key.str() == name;
      if (known) continue;
      std::string list;
      for (const std::string_view name : allowed) list += (list.empty() ? "" : ", ") + std::string(name);
      std::uint32_t line = key.source().begin.line;
      if (line == 0) line = toml_line(value);
      fail_at(ErrorCode::Parse, line, key_path_child(table.path, key.str()),
              fmt::format("unknown key (allowed here: {})", list));
    }
  }

  static const toml::node* find(const TomlTable& table, std::string_view key) { return table.table->get(key); }

  // ---- scalars -------------------------------------------------------------------------
  double number(const toml::node& node, const std::string& path, Domain domain) const {
    double value = 0.0;
    if (const auto* i = node.as_integer()) {
      value = static_cast<double>(i->get());
    } else if (const auto* f = node.as_floating_point()) {
      value = f->get();
    } else {
      fail_type(node, path, "a number");
    }
    if (!std::isfinite(value)) fail_value(node, path, "a finite number");
    if (domain == Domain::Positive && !(value > 0.0)) fail_value(node, path, "> 0");
    if (domain == Domain::NonNegative && !(value >= 0.0)) fail_value(node, path, ">= 0");
    return value;
  }

  std::optional<double> optional_number(const TomlTable& table, std::string_view key, Domain domain) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    return number(*node, key_path_child(table.path, key), domain);
  }

  void read_number(const TomlTable& table, std::string_view key, Domain domain, double& out) const {
    if (std::optional<double> value = optional_number(table, key, domain)) out = *value;
  }

  std::optional<std::uint64_t> optional_seed(const TomlTable& table, std::string_view key) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    const std::string path = key_path_child(table.path, key);
    const auto* i = node->as_integer();
    if (i == nullptr) fail_type(*node, path, "an integer");
    if (i->get() < 0) fail_value(*node, path, ">= 0");
    return static_cast<std::uint64_t>(i->get());
  }

  std::string string(const toml::node& node, const std::string& path) const {
    const auto* s = node.as_string();
    if (s == nullptr) fail_type(node, path, "a string");
    return s->get();
  }

  std::string non_empty_string(const toml::node& node, const std::string& path) const {
    std::string value = string(node, path);
    if (value.empty()) fail_value(node, path, "a non-empty string");
    return value;
  }

  /// Sets `out` to the string `key` when present; `non_empty` rejects "".
  void read_string(const TomlTable& table, std::string_view key, bool non_empty, std::string& out) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return;
    const std::string path = key_path_child(table.path, key);
    out = non_empty ? non_empty_string(*node, path) : string(*node, path);
  }

  /// Sets `out` to the string `key` when present; it must be one of `choices`.
  void read_choice(const TomlTable& table, std::string_view key, std::initializer_list<std::string_view> choices,
                   std::string& out) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return;
    const std::string path = key_path_child(table.path, key);
    std::string value = string(*node, path);
    for (const std::string_view choice : choices) {
      if (value == choice) {
        out = std::move(value);
        return;
      }
    }
    std::string list;
    std::size_t index = 0;
    for (const std::string_view choice : choices) {
      if (index > 0) list += index + 1 == choices.size() ? (choices.size() == 2 ? " or " : ", or ") : ", ";
      list += fmt::format("\"{}\"", choice);
      ++index;
    }
    fail_value(*node, path, choices.size() == 2 ? list : fmt::format("one of {}", list));
  }

  /// The integer `key` when present; it must lie in [lo, hi].
  std::optional<std::int64_t> optional_integer(const TomlTable& table, std::string_view key, std::int64_t lo,
                                               std::int64_t hi) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return std::nullopt;
    const std::string path = key_path_child(table.path, key);
    const auto* i = node->as_integer();
    if (i == nullptr) fail_type(*node, path, "an integer");
    if (i->get() < lo || i->get() > hi) fail_value(*node, path, fmt::format("from {} to {}", lo, hi));
    return i->get();
  }

  // ---- tables, vectors and poses ------------------------------------------------------
  /// `node` as a table at `path`.
  TomlTable as_table(const toml::node& node, const std::string& path) const {
    const toml::table* t = node.as_table();
    if (t == nullptr) fail_type(node, path, "a table");
    return TomlTable{t, path, toml_line(node)};
  }

  /// The value `key` of `table`; fails naming the key when it is absent.
  const toml::node& need(const TomlTable& table, std::string_view key) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) fail_at(ErrorCode::Parse, table.line, table.path.empty() ? std::string(key) : table.path,
                                 fmt::format("missing key \"{}\"", key));
    return *node;
  }

  /// An array of exactly N finite numbers.
  template <std::size_t N>
  std::array<double, N> numbers(const toml::node& node, const std::string& path) const {
    const toml::array* a = node.as_array();
    if (a == nullptr || a->size() != N) fail_type(node, path, fmt::format("an array of {} numbers", N));
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i) out[i] = number((*a)[i], key_path_element(path, i), Domain::Any);
    return out;
  }

  Eigen::Vector3d vec3(const toml::node& node, const std::string& path) const {
    const std::array<double, 3> v = numbers<3>(node, path);
    return {v[0], v[1], v[2]};
  }

  /// A pose table { position_mm = [x, y, z], quaternion = [w, x, y, z] } or with
  /// rotation_deg = [rx, ry, rz] (a rotation vector in degrees) instead of the quaternion.
  Pose pose(const toml::node& node, const std::string& path) const {
    const TomlTable table = as_table(node, path);
    check_keys(table, {"position_mm", "rotation_deg", "quaternion"});
    const Eigen::Vector3d t = vec3(need(table, "position_mm"), key_path_child(path, "position_mm"));
    const toml::node* rotvec = find(table, "rotation_deg");
    const toml::node* quat = find(table, "quaternion");
    if (rotvec != nullptr && quat != nullptr) {
      fail_at(ErrorCode::Parse, toml_line(*quat), path, "give rotation_deg or quaternion, not both");
    }
    if (quat != nullptr) {
      const std::string qpath = key_path_child(path, "quaternion");
      const std::array<double, 4> q = numbers<4>(*quat, qpath);
      Result<Pose> p = Pose::from_quaternion(Eigen::Quaterniond(q[0], q[1], q[2], q[3]), t, kTextRotationTolerance);
      if (!p) fail_value(*quat, qpath, fmt::format("a unit quaternion [w, x, y, z] (norm 1 within {})", kTextRotationTolerance));
      return *p;
    }
    Eigen::Vector3d rotvec_deg = Eigen::Vector3d::Zero();
    if (rotvec != nullptr) rotvec_deg = vec3(*rotvec, key_path_child(path, "rotation_deg"));
    Result<Pose> p = Pose::from_rotation_vector(rotvec_deg * (3.14159265358979323846 / 180.0), t);
    if (!p) fail_at(ErrorCode::InvalidArgument, table.line, path, p.error().message);
    return *p;
  }

  void read_bool(const TomlTable& table, std::string_view key, bool& out) const {
    const toml::node* node = find(table, key);
    if (node == nullptr) return;
    const auto* b = node->as_boolean();
    if (b == nullptr) fail_type(*node, key_path_child(table.path, key), "a boolean (true or false)");
    out = b->get();
  }


  std::string source_;
};

/// "SOURCE: line N, column M: what" for a TOML syntax error.
inline Error toml_syntax_error(std::string_view source, const toml::parse_error& e) {
  return Error{ErrorCode::Parse, fmt::format("{}: line {}, column {}: {}", source, e.source().begin.line,
                                             e.source().begin.column, e.description())};
}

/// Parses `text` as TOML and hands the root table to `read` (which throws `TomlReadError`);
/// syntax errors, read errors and any other exception become the error.
template <typename T, typename Read>
Result<T> read_toml_document(std::string_view text, std::string_view source, Read&& read) {
  try {
#if TOML_EXCEPTIONS
    toml::table root;
    try {
      root = toml::parse(text, source);
    } catch (const toml::parse_error& e) {
      return std::unexpected(toml_syntax_error(source, e));
    }
#else
    toml::parse_result parsed = toml::parse(text, source);
    if (!parsed) return std::unexpected(toml_syntax_error(source, parsed.error()));
    const toml::table root = std::move(parsed).table();
#endif
    return read(root);
  } catch (const TomlReadError& e) {
    return std::unexpected(e.error);
  } catch (const std::exception& e) {
    return fail(ErrorCode::Parse, fmt::format("{}: {}", source, e.what()));
  } catch (...) {
    return fail(ErrorCode::Parse, fmt::format("{}: unexpected failure while reading the file", source));
  }
}

}  // namespace hybridtrack::io::detail
