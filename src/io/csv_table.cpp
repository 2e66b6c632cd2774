#include "hybridtrack/io/csv_table.hpp"

#include <charconv>
#include <cmath>

#include <fmt/format.h>
#include <fmt/ranges.h>

namespace hybridtrack::io {
namespace {

std::string_view trim_cell(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t\r");
  return s.substr(first, last - first + 1);
}

/// Splits one line into trimmed cells, honouring double-quoted cells.
Result<std::vector<std::string>> split_line(std::string_view line) {
  std::vector<std::string> cells;
  std::string cell;
  bool quoted = false;
  bool was_quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cell += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cell += c;
      }
    } else if (c == '"' && trim_cell(cell).empty()) {
      quoted = true;
      was_quoted = true;
      cell.clear();
    } else if (c == ',') {
      cells.emplace_back(was_quoted ? cell : std::string(trim_cell(cell)));
      cell.clear();
      was_quoted = false;
    } else {
      cell += c;
    }
  }
  if (quoted) return fail(ErrorCode::Parse, "unterminated quoted cell");
  cells.emplace_back(was_quoted ? cell : std::string(trim_cell(cell)));
  return cells;
}

}  // namespace

std::optional<double> parse_number(std::string_view text) {
  text = trim_cell(text);
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size() || !std::isfinite(value)) {
    return std::nullopt;
  }
  return value;
}

Result<CsvTable> CsvTable::parse(std::string_view text, std::string source_name) {
  CsvTable table;
  table.source_ = std::move(source_name);
  std::size_t line_no = 0;
  bool have_header = false;
  while (!text.empty()) {
    const auto nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    text = nl == std::string_view::npos ? std::string_view{} : text.substr(nl + 1);
    ++line_no;
    const std::string_view content = trim_cell(line);
    if (content.empty() || content.front() == '#') continue;
    auto cells = split_line(line);
    if (!cells) return std::unexpected(cells.error().with_context(fmt::format("{}: line {}", table.source_, line_no)));
    if (!have_header) {
      for (std::size_t i = 0; i < cells->size(); ++i) {
        if ((*cells)[i].empty()) {
          return fail(ErrorCode::Parse, fmt::format("{}: line {}: header cell {} is empty", table.source_, line_no, i + 1));
        }
      }
      table.columns_ = std::move(*cells);
      have_header = true;
      continue;
    }
    if (cells->size() != table.columns_.size()) {
      return fail(ErrorCode::Parse, fmt::format("{}: line {}: {} cells, but the header has {} columns", table.source_,
                                                line_no, cells->size(), table.columns_.size()));
    }
    table.rows_.push_back(std::move(*cells));
    table.lines_.push_back(line_no);
  }
  if (!have_header) return fail(ErrorCode::Parse, fmt::format("{}: no header row (the file is empty)", table.source_));
  return table;
}

Result<CsvTable> CsvTable::read(const std::filesystem::path& path) {
  auto text = read_text_file(path);
  if (!text) return std::unexpected(text.error());
  return parse(*text, path.string());
}

std::optional<std::size_t> CsvTable::column(std::string_view name) const {
  for (std::size_t i = 0; i < columns_.size(); ++i) {
    if (columns_[i] == name) return i;
  }
  return std::nullopt;
}

Result<std::size_t> CsvTable::require_column(std::string_view name) const {
  if (auto c = column(name)) return *c;
  return fail(ErrorCode::NotFound,
              fmt::format("{}: missing column '{}' (columns: {})", source_, name, fmt::join(columns_, ", ")));
}

Result<double> CsvTable::number(std::size_t row, std::size_t col) const {
  if (auto v = parse_number(rows_[row][col])) return *v;
  return fail(ErrorCode::Parse, fmt::format("{}: line {}, column '{}': '{}' is not a finite number", source_,
                                            lines_[row], columns_[col], rows_[row][col]));
}

}  // namespace hybridtrack::io
