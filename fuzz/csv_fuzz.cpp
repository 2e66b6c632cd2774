// Fuzz target: CSV inputs: the table parser and every reader of a table (calibration pairs, EM
// readings, hand-eye pairs, point pairs, pose series, sensor recordings), and 4x4 matrix files.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "hybridtrack/io/calibration_csv.hpp"
#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/point_pairs_csv.hpp"
#include "hybridtrack/io/pose_series.hpp"
#include "hybridtrack/io/sensor_recording_csv.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)io::parse_matrix_text(text, "fuzz.txt");
  auto table = io::CsvTable::parse(text, "fuzz.csv");
  if (!table) return 0;
  (void)io::calibration_pairs_from_table(*table);
  (void)io::em_readings_from_table(*table);
  (void)io::hand_eye_pairs_from_table(*table);
  (void)io::point_pairs_from_table(*table);
  (void)io::pose_series_from_table(*table);
  (void)io::sensor_recording_from_table(*table);
  return 0;
}
