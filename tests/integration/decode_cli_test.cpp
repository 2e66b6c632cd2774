// End-to-end tests of `hybridtrack decode fob|ndi FILE`.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstddef>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "integration/cli_runner.hpp"
#include "support/golden_frames.hpp"

namespace hybridtrack::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

using hybridtrack::testing::kIgstkCaptures;
const std::string kHeader = "t,line,sensor,status,x,y,z,qw,qx,qy,qz,quality,note";

class DecodeCli : public Cli {
 protected:
  void write_bytes(const std::string& name, const std::vector<unsigned char>& bytes) const {
    std::ofstream out(dir_ / name, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  }
  /// Rows of a CSV (header excluded) whose status column is `status`.
  static std::size_t rows_with(const std::string& csv, const std::string& status) {
    std::size_t n = 0;
    std::size_t at = 0;
    const std::string needle = "," + status + ",";
    while ((at = csv.find(needle, at)) != std::string::npos) {
      ++n;
      at += needle.size();
    }
    return n;
  }
};

TEST_F(DecodeCli, RealFobLog) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const CliResult r = run("decode fob " + (kIgstkCaptures / "flockofbirds_stream_03_21_2006.txt").string() + " --out " +
                          path("fob.csv"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string csv = read("fob.csv");
  EXPECT_EQ(csv.substr(0, kHeader.size()), kHeader);
  EXPECT_EQ(rows_with(csv, "OK"), 10u);
  EXPECT_THAT(csv, HasSubstr(",POSITION/QUATERNION\n"));
  EXPECT_THAT(r.output, HasSubstr("10 records (OK 10), 0 problems"));
}

TEST_F(DecodeCli, RealFobLogWithARefusedMatrix) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const CliResult r = run("decode fob " + (kIgstkCaptures / "flockofbirds_stream_06_06_2006.txt").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("22 records (INVALID 1, OK 21), 1 problems"));
  EXPECT_THAT(r.output, HasSubstr("problem: line 54:"));
}

TEST_F(DecodeCli, RealNdiLog) {
  if (!std::filesystem::is_directory(kIgstkCaptures)) GTEST_SKIP() << "no real captures at " << kIgstkCaptures;
  const CliResult r =
      run("decode ndi " + (kIgstkCaptures / "polaris_stream_03_31_2005_1.txt").string() + " --out " + path("ndi.csv"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string csv = read("ndi.csv");
  EXPECT_EQ(rows_with(csv, "OUT_OF_VOLUME"), 762u);
  EXPECT_EQ(rows_with(csv, "MISSING"), 238u);
  EXPECT_THAT(r.output, HasSubstr("1000 records (MISSING 238, OUT_OF_VOLUME 762), 0 problems"));
}

TEST_F(DecodeCli, RawFobGoldenVectorInGroupMode) {
  write_bytes("fob.bin", {0xe3, 0x11, 0x0e, 0x77, 0x00, 0x00, 0x7f, 0x3f, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x02});
  const CliResult r = run("decode fob " + path("fob.bin") + " --raw --format position-quaternion --scale 36 --group");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr(kHeader));
  // Position (9.9976, -5.0010, 0) in, q = (0.99988, 0, 0, 0) normalised.
  EXPECT_THAT(r.output,
              HasSubstr(",0,2,OK,253.9380,-127.0248,0.0000,1.000000,0.000000,0.000000,0.000000,,POSITION/QUATERNION"));
  EXPECT_THAT(r.output, HasSubstr("1 records (OK 1), 0 problems"));
}

TEST_F(DecodeCli, RawNdiGoldenBxFrame) {
  write_bytes("bx.bin", {0xc4, 0xa5, 0x37, 0x00, 0x3b, 0x23, 0x02, 0x01, 0x01, 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00,
                         0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x28, 0x41, 0x00, 0x00, 0xa2,
                         0xc1, 0x00, 0x00, 0x96, 0x43, 0x00, 0x00, 0x00, 0x3e, 0x31, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00,
                         0x00, 0x02, 0x02, 0x31, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x14, 0x90});
  const CliResult r = run("decode ndi " + path("bx.bin") + " --raw");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr(",0,1,OK,10.5000,-20.2500,300.0000,1.000000,0.000000,0.000000,0.000000,0.125,BX"));
  EXPECT_THAT(r.output, HasSubstr(",0,2,MISSING,,,,,,,,,BX"));
  EXPECT_THAT(r.output, HasSubstr("2 records (MISSING 1, OK 1), 0 problems"));
}

TEST_F(DecodeCli, RawGarbageIsReported) {
  std::vector<unsigned char> garbage;
  for (int i = 0; i < 20; ++i) {
    for (const char c : std::string("garbage\r")) garbage.push_back(static_cast<unsigned char>(c));
    garbage.push_back(0xFF);
    garbage.push_back(0xC4);
    garbage.push_back(0xA5);
  }
  write_bytes("garbage.bin", garbage);
  for (const std::string protocol : {"fob", "ndi"}) {
    const CliResult r = run("decode " + protocol + " " + path("garbage.bin") + " --raw --out " + path("g.csv"));
    EXPECT_EQ(r.exit_code, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("problem: byte"));
    EXPECT_THAT(r.output, Not(HasSubstr(", 0 problems")));
    EXPECT_EQ(rows_with(read("g.csv"), "OK"), 0u) << protocol;
  }
}

TEST_F(DecodeCli, UnreadableOrUnknownFileIsAnInputError) {
  const CliResult missing = run("decode ndi " + path("nope.txt"));
  EXPECT_EQ(missing.exit_code, 1) << missing.output;
  EXPECT_THAT(missing.output, HasSubstr(path("nope.txt")));
  const CliResult missing_raw = run("decode fob " + path("nope.bin") + " --raw");
  EXPECT_EQ(missing_raw.exit_code, 1) << missing_raw.output;
  EXPECT_THAT(missing_raw.output, HasSubstr(path("nope.bin")));
  write("text.txt", "just some text\nin no capture format\n");
  const CliResult unknown = run("decode fob " + path("text.txt"));
  EXPECT_EQ(unknown.exit_code, 1) << unknown.output;
  EXPECT_THAT(unknown.output, HasSubstr(path("text.txt")));
}

TEST_F(DecodeCli, BadArgumentsAreUsageErrors) {
  write("x.bin", "x");
  EXPECT_EQ(run("decode").exit_code, 2);
  EXPECT_EQ(run("decode aurora " + path("x.bin")).exit_code, 2);
  EXPECT_EQ(run("decode fob").exit_code, 2);
  EXPECT_EQ(run("decode fob " + path("x.bin") + " --raw --scale 48").exit_code, 2);
  EXPECT_EQ(run("decode fob " + path("x.bin") + " --raw --format euler").exit_code, 2);
}

}  // namespace
}  // namespace hybridtrack::testing
