#pragma once
/// Whole Flock of Birds data records out of a byte stream that arrives in arbitrary chunks
/// (../shared/PROTOCOLS.md section 1): a record starts at a byte with the phasing bit
/// (bit 7) and no later byte of it has that bit.
///
///  - Re-synchronisation: bytes are discarded (and counted) until one has bit 7 set.
///  - A byte with bit 7 inside a record means bytes were lost: the partial record is
///    rejected (counted, with the reason) and the byte starts the next record.
///  - Group mode: the last byte is the bird's FBB address; a record whose address is 0 or
///    above the highest address is rejected.
///
/// All birds are assumed to send the same layout (one format, one button mode). Group mode
/// with different formats per bird is not supported: the record length would depend on the
/// address, which comes last. No heap allocation at all: the record buffer is inline.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "hybridtrack/core/error.hpp"
#include "hybridtrack/devices/protocol/fob_protocol.hpp"

namespace hybridtrack::devices {

/// Why the framer dropped a record.
enum class FobRejectReason : std::uint8_t {
  PhasingBitInRecord,  ///< a byte after the first had bit 7 set (bytes were lost)
  BadGroupAddress,     ///< the group-mode address byte was 0 or above the highest address
};

/// One rejected record: the reason, the offending byte and its offset in the record
/// (counting from 0, the phasing byte).
struct FobRejection {
  FobRejectReason reason = FobRejectReason::PhasingBitInRecord;
  std::size_t byte_index = 0;
  std::uint8_t byte = 0;
};

/// The rejection as an error (`Parse`), e.g. "FOB record byte 5 has the phasing bit set
/// (0x96): record rejected" or "FOB record byte 14 is FBB address 0, outside 1..14: record
/// rejected".
[[nodiscard]] Error to_error(const FobRejection& rejection, unsigned max_address = 14);

/// What a framer has seen so far.
struct FobFramerCounts {
  std::size_t records = 0;                     ///< whole records handed out
  std::size_t discarded_bytes = 0;             ///< bytes skipped while looking for a phasing bit
  std::size_t rejected_phasing = 0;            ///< records dropped for `PhasingBitInRecord`
  std::size_t rejected_address = 0;            ///< records dropped for `BadGroupAddress`
  std::optional<FobRejection> last_rejection;  ///< the latest rejection, if any
  /// All rejected records.
  [[nodiscard]] std::size_t rejected() const noexcept { return rejected_phasing + rejected_address; }
};

/// Cuts a byte stream into records of one layout.
class FobFramer {
 public:
  /// A framer for records of `layout`; in group mode addresses 1..`max_address` are valid
  /// (14 in normal addressing).
  explicit FobFramer(FobRecordLayout layout = {}, unsigned max_address = 14);

  /// Switches to another layout (after a format, button or group mode command); a partial
  /// record is dropped without being counted as rejected. Counts are kept.
  void set_layout(FobRecordLayout layout);
  /// The layout in force.
  [[nodiscard]] const FobRecordLayout& layout() const noexcept { return layout_; }

  /// Drops a partial record (e.g. when the host sends a command); counts are kept.
  void clear_partial() noexcept { fill_ = 0; }
  /// Bytes of the record being collected.
  [[nodiscard]] std::size_t partial_bytes() const noexcept { return fill_; }

  /// Feeds `chunk`; calls `on_record(std::span<const std::uint8_t>)` once for every whole
  /// record it completes, in order. The span is valid only during the call.
  template <class OnRecord>
  void feed(std::span<const std::uint8_t> chunk, OnRecord&& on_record) {
    for (const std::uint8_t byte : chunk) {
      if (push(byte)) on_record(std::span<const std::uint8_t>(buffer_.data(), layout_.bytes()));
    }
  }

  /// Feeds one byte; true when it completes a record, which `record()` then shows until the
  /// next call.
  [[nodiscard]] bool push(std::uint8_t byte) noexcept;
  /// The record completed by the last `push` that returned true.
  [[nodiscard]] std::span<const std::uint8_t> record() const noexcept { return {buffer_.data(), layout_.bytes()}; }

  /// What the framer has seen since construction.
  [[nodiscard]] const FobFramerCounts& counts() const noexcept { return counts_; }

 private:
  void reject(FobRejectReason reason, std::size_t index, std::uint8_t byte) noexcept;

  FobRecordLayout layout_;
  unsigned max_address_ = 14;
  std::array<std::uint8_t, kFobMaxRecordBytes> buffer_{};
  std::size_t fill_ = 0;
  FobFramerCounts counts_;
};

}  // namespace hybridtrack::devices
