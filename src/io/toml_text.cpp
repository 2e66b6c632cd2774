#include "hybridtrack/io/toml_text.hpp"

#include <fmt/format.h>

#include <sstream>

namespace hybridtrack::io {

std::string key_path_child(std::string_view path, std::string_view key) {
  return path.empty() ? std::string(key) : fmt::format("{}.{}", path, key);
}

std::string key_path_element(std::string_view path, std::size_t index) {
  return fmt::format("{}[{}]", path, index);
}

std::string_view toml_type_name(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table:
      return "table";
    case toml::node_type::array:
      return "array";
    case toml::node_type::string:
      return "string";
    case toml::node_type::integer:
      return "integer";
    case toml::node_type::floating_point:
      return "floating-point number";
    case toml::node_type::boolean:
      return "boolean";
    case toml::node_type::date:
      return "date";
    case toml::node_type::time:
      return "time";
    case toml::node_type::date_time:
      return "date-time";
    case toml::node_type::none:
      break;
  }
  return "nothing";
}

std::string toml_value_text(const toml::node& node) {
  if (const auto* s = node.as_string()) return fmt::format("\"{}\"", s->get());
  if (const auto* i = node.as_integer()) return fmt::format("{}", i->get());
  if (const auto* f = node.as_floating_point()) {
    std::string text = fmt::format("{}", f->get());
    // Keep a float recognisable as one ("5.0", not "5"), as it was written.
    if (text.find_first_of(".eEni") == std::string::npos) text += ".0";
    return text;
  }
  if (const auto* b = node.as_boolean()) return b->get() ? "true" : "false";
  if (const auto* a = node.as_array()) {
    std::string out = "[";
    for (std::size_t i = 0; i < a->size(); ++i) {
      if (i > 0) out += ", ";
      if (i == 8) {
        out += "...";
        break;
      }
      out += toml_value_text((*a)[i]);
    }
    return out + "]";
  }
  if (node.is_table()) return "{...}";
  std::ostringstream os;
  if (const auto* d = node.as_date()) os << d->get();
  if (const auto* t = node.as_time()) os << t->get();
  if (const auto* dt = node.as_date_time()) os << dt->get();
  return os.str();
}

std::string toml_describe(const toml::node& node) {
  if (node.is_table()) return "a table";
  return fmt::format("{} {}", toml_type_name(node), toml_value_text(node));
}

std::uint32_t toml_line(const toml::node& node) {
  return node.source().begin.line;
}

}  // namespace hybridtrack::io
