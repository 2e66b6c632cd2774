#include "hybridtrack/io/csv_table.hpp"

#include <gtest/gtest.h>

namespace hybridtrack::io {
namespace {

TEST(CsvTable, ParsesHeaderRowsCommentsAndCrlf) {
  auto t = CsvTable::parse("# a comment\r\nx, y ,name\r\n1,2.5,\"a, b\"\r\n\r\n-3e2, +4 ,\"say \"\"hi\"\"\"\n", "mem.csv");
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_EQ(t->columns(), (std::vector<std::string>{"x", "y", "name"}));
  ASSERT_EQ(t->row_count(), 2u);
  EXPECT_EQ(t->line_of(0), 3u);
  EXPECT_EQ(t->line_of(1), 5u);
  EXPECT_EQ(*t->number(1, 0), -300.0);
  EXPECT_EQ(*t->number(1, 1), 4.0);
  EXPECT_EQ(t->cell(0, 2), "a, b");
  EXPECT_EQ(t->cell(1, 2), "say \"hi\"");
}

TEST(CsvTable, BadNumberNamesLineColumnAndText) {
  auto t = CsvTable::parse("a,b\n1,2\n3,abc\n", "pairs.csv");
  ASSERT_TRUE(t);
  auto v = t->number(1, 1);
  ASSERT_FALSE(v);
  EXPECT_EQ(v.error().code, ErrorCode::Parse);
  EXPECT_EQ(v.error().message, "pairs.csv: line 3, column 'b': 'abc' is not a finite number");
  EXPECT_EQ(*t->number(0, 0), 1.0);
}

TEST(CsvTable, RejectsNonFiniteAndPartialNumbers) {
  auto t = CsvTable::parse("a,b,c,d\nnan,inf,1.5x,\n", "f.csv");
  ASSERT_TRUE(t);
  for (std::size_t c = 0; c < 4; ++c) EXPECT_FALSE(t->number(0, c)) << c;
}

TEST(CsvTable, WrongCellCountNamesTheLine) {
  auto t = CsvTable::parse("a,b,c\n1,2,3\n4,5\n", "f.csv");
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().message, "f.csv: line 3: 2 cells, but the header has 3 columns");
}

TEST(CsvTable, EmptyFileAndEmptyHeaderCell) {
  auto empty = CsvTable::parse("# only a comment\n\n", "e.csv");
  ASSERT_FALSE(empty);
  EXPECT_NE(empty.error().message.find("no header"), std::string::npos);
  auto blank = CsvTable::parse("a,,c\n", "h.csv");
  ASSERT_FALSE(blank);
  EXPECT_NE(blank.error().message.find("header cell 2 is empty"), std::string::npos);
  auto quote = CsvTable::parse("a\n\"open\n", "q.csv");
  ASSERT_FALSE(quote);
  EXPECT_NE(quote.error().message.find("line 2: unterminated"), std::string::npos);
}

TEST(CsvTable, RequireColumnListsWhatIsThere) {
  auto t = CsvTable::parse("x,y\n", "c.csv");
  ASSERT_TRUE(t);
  EXPECT_EQ(*t->require_column("y"), 1u);
  auto z = t->require_column("z");
  ASSERT_FALSE(z);
  EXPECT_EQ(z.error().code, ErrorCode::NotFound);
  EXPECT_EQ(z.error().message, "c.csv: missing column 'z' (columns: x, y)");
}

TEST(CsvTable, MissingFileIsAnIoError) {
  auto t = CsvTable::read("/nonexistent/dir/file.csv");
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, ErrorCode::Io);
  EXPECT_NE(t.error().message.find("/nonexistent/dir/file.csv"), std::string::npos);
}

TEST(ParseNumber, KnownAnswers) {
  EXPECT_EQ(parse_number(" 12.5 "), 12.5);
  EXPECT_EQ(parse_number("-1e-3"), -1e-3);
  EXPECT_EQ(parse_number("+7"), 7.0);
  EXPECT_FALSE(parse_number(""));
  EXPECT_FALSE(parse_number("1 2"));
  EXPECT_FALSE(parse_number("0x10"));
  EXPECT_FALSE(parse_number("1e999"));
}

}  // namespace
}  // namespace hybridtrack::io
