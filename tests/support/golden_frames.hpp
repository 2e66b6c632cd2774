#pragma once
/// Device bytes the protocol and capture tests share: the golden frames of PROTOCOLS.md and
/// the folder of IGSTK's real serial captures (under ../shared/realdata; tests skip without it).
#include <cstdint>
#include <filesystem>
#include <vector>

#include "support/hex_bytes.hpp"

namespace hybridtrack::testing {

/// IGSTK's recorded serial sessions of NDI and Ascension trackers.
inline const std::filesystem::path kIgstkCaptures = std::filesystem::path(HYBRIDTRACK_REALDATA_DIR) / "igstk" / "Input";

/// PROTOCOLS.md section 1: a Flock of Birds POSITION/QUATERNION record (36 in, group address 2).
inline const std::vector<std::uint8_t> kGoldenFob = from_hex("e3 11 0e 77 00 00 7f 3f 00 00 00 00 00 00 02");

/// PROTOCOLS.md section 2: a BX reply with one valid and one missing handle.
inline const std::vector<std::uint8_t> kGoldenBx = from_hex(
    "c4a5 3700 3b23 02 0101 0000803f 00000000 00000000 00000000 00002841 0000a2c1 00009643 "
    "0000003e 31000000 01000000 0202 31000000 01000000 0000 1490");

}  // namespace hybridtrack::testing
