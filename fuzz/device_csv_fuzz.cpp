// Fuzz target: device CSV (one device's samples: `collect`'s optical.csv / em.csv, decode output).
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "hybridtrack/io/csv_table.hpp"
#include "hybridtrack/io/device_csv.hpp"

using namespace hybridtrack;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto table = io::CsvTable::parse(text, "fuzz.csv");
  if (!table) return 0;
  auto samples = io::device_csv_samples(*table, {1, Source::Em});
  if (samples) (void)io::format_device_csv(*samples);
  return 0;
}
