#pragma once
/// A CSV table with a header row, read as text cells; numbers are converted on demand
/// with errors that name the source, the line and the column.
///
/// Format: comma-separated; the first non-comment line is the header; lines starting
/// with `#` and blank lines are skipped; cells are trimmed; a cell may be quoted with
/// double quotes ("" inside a quoted cell is one quote); CRLF line ends are accepted.
/// Every data row must have as many cells as the header.

#include <array>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/io/text_file.hpp"

namespace hybridtrack::io {

/// Parsed CSV text: column names and rows of cells, each row with its source line.
class CsvTable {
 public:
  /// Parses CSV text; `source_name` (e.g. the file name) prefixes every error message.
  [[nodiscard]] static Result<CsvTable> parse(std::string_view text, std::string source_name);
  /// Reads and parses a file.
  [[nodiscard]] static Result<CsvTable> read(const std::filesystem::path& path);

  [[nodiscard]] const std::vector<std::string>& columns() const { return columns_; }
  [[nodiscard]] const std::string& source_name() const { return source_; }
  [[nodiscard]] std::size_t row_count() const { return rows_.size(); }
  /// 1-based line number of a data row in the source.
  [[nodiscard]] std::size_t line_of(std::size_t row) const { return lines_[row]; }

  /// Index of a column by exact name, or `nullopt`.
  [[nodiscard]] std::optional<std::size_t> column(std::string_view name) const;
  /// Index of a column, or a `NotFound` error that lists the columns present.
  [[nodiscard]] Result<std::size_t> require_column(std::string_view name) const;

  /// The text of one cell.
  [[nodiscard]] const std::string& cell(std::size_t row, std::size_t col) const { return rows_[row][col]; }
  /// One cell as a finite number, or a `Parse` error naming the line, the column and
  /// the text ("pairs.csv: line 4, column 'fixed_x': 'abc' is not a number").
  [[nodiscard]] Result<double> number(std::size_t row, std::size_t col) const;

 private:
  std::string source_;
  std::vector<std::string> columns_;
  std::vector<std::vector<std::string>> rows_;
  std::vector<std::size_t> lines_;
};

/// The column indices of `names`, all required: the first missing one is the error
/// (`CsvTable::require_column`).
template <std::size_t N>
[[nodiscard]] Result<std::array<std::size_t, N>> require_columns(const CsvTable& table,
                                                                 const std::array<const char*, N>& names) {
  std::array<std::size_t, N> cols{};
  for (std::size_t k = 0; k < N; ++k) {
    auto c = table.require_column(names[k]);
    if (!c) return std::unexpected(c.error());
    cols[k] = *c;
  }
  return cols;
}

/// Parses a complete string as a finite number (leading/trailing blanks allowed).
[[nodiscard]] std::optional<double> parse_number(std::string_view text);

}  // namespace hybridtrack::io
