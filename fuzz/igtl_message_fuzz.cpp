// Fuzz target: an OpenIGTLink message from a client: the 58-byte header, then the body
// decoders the server and the tests use for the type the header names.
#include <cstddef>
#include <cstdint>
#include <span>

#include "hybridtrack/igtl/wire.hpp"

using namespace hybridtrack::igtl;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < kHeaderBytes) return 0;
  const auto header = decode_header(std::span<const std::uint8_t, kHeaderBytes>(data, kHeaderBytes));
  if (!header) return 0;
  const std::span<const std::uint8_t> body(data + kHeaderBytes, size - kHeaderBytes);
  (void)body_crc(body);
  const std::string& type = header->type;
  if (type == "STT_TDATA" || type == "STT_QTDATA") (void)decode_start_streaming(body);
  if (type == "TRANSFORM") (void)decode_transform(body);
  if (type == "TDATA") (void)decode_tdata(body);
  if (type == "QTDATA") (void)decode_qtdata(body);
  if (type == "STATUS") (void)decode_status(body);
  return 0;
}
