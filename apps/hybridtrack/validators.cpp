#include <string>

#include <fmt/core.h>

#include "commands.hpp"
#include "hybridtrack/io/csv_table.hpp"

namespace hybridtrack::app {
namespace {

CLI::Validator number_check(bool allow_zero) {
  return CLI::Validator(
      [allow_zero](std::string& text) -> std::string {
        const std::optional<double> v = io::parse_number(text);
        if (!v) return fmt::format("'{}' is not a finite number", text);
        if (*v < 0.0 || (!allow_zero && *v == 0.0)) {
          return fmt::format("{} must be {}", text, allow_zero ? ">= 0" : "> 0");
        }
        return {};
      },
      allow_zero ? "NUMBER >= 0" : "NUMBER > 0");
}

}  // namespace

CLI::Validator positive_number() { return number_check(false); }
CLI::Validator non_negative_number() { return number_check(true); }

}  // namespace hybridtrack::app
