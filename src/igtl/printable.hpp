#pragma once
/// The character check of OpenIGTLink's name fields (private to the igtl module).

#include <algorithm>
#include <string_view>

namespace hybridtrack::igtl::detail {

/// True when every byte of `text` is printable ASCII (0x20..0x7E): device names and type
/// names on the wire, and the names the server is configured with.
[[nodiscard]] inline bool printable(std::string_view text) {
  return std::all_of(text.begin(), text.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u <= 0x7E;
  });
}

}  // namespace hybridtrack::igtl::detail
