#pragma once
/// \file crc32c.hpp
/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78, initial value and final xor 0xFFFFFFFF:
/// the checksum of iSCSI, ext4 and .kspec records). Uses the SSE4.2 crc32 instruction when the
/// CPU has it, a slice-by-8 table otherwise; both give the same value.

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace kinespec::stream {

/// Continues a CRC-32C over `data`: crc32c(b, crc32c(a)) == crc32c(a + b). Start with 0.
[[nodiscard]] std::uint32_t crc32c(std::string_view data, std::uint32_t crc = 0) noexcept;

/// The table version alone (for tests that compare the two paths).
[[nodiscard]] std::uint32_t crc32c_portable(std::string_view data, std::uint32_t crc = 0) noexcept;

}  // namespace kinespec::stream
