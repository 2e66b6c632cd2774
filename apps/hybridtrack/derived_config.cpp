#include "derived_config.hpp"

#include <fmt/format.h>

#include <sstream>

#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::app {

Result<void> write_derived_config(const std::string& source, const std::filesystem::path& out,
                                  const std::string& header, const std::function<void(toml::table&)>& edit) {
  auto text = io::read_text_file(source);
  if (!text) return std::unexpected(text.error());
  toml::table root;
  try {
    root = toml::parse(*text, source);
  } catch (const toml::parse_error& e) {
    return fail(ErrorCode::Parse, fmt::format("{}: {}", source, e.description()));
  }
  const std::filesystem::path base = std::filesystem::path(source).parent_path();
  const auto absolute = [&base](toml::node* node) {
    if (node == nullptr) return;
    if (auto* s = node->as_string(); s != nullptr && std::filesystem::path(s->get()).is_relative()) {
      *s = (base / s->get()).lexically_normal().string();
    }
  };
  const auto absolute_all = [&absolute](toml::array* paths) {
    if (paths == nullptr) return;
    for (toml::node& p : *paths) absolute(&p);
  };
  if (toml::table* calibration = root["calibration"].as_table()) absolute(calibration->get("file"));
  if (toml::table* tools = root["tools"].as_table()) absolute_all(tools->get_as<toml::array>("files"));
  for (const char* role : {"optical", "em"}) {
    if (toml::table* device = root["devices"][role].as_table()) {
      absolute(device->get("file"));
      absolute_all(device->get_as<toml::array>("tool_files"));
    }
  }
  edit(root);
  std::ostringstream os;
  os << "# " << header << "\n" << toml::toml_formatter(root) << "\n";
  return io::write_text_file_atomic(out, os.str());
}

}  // namespace hybridtrack::app
