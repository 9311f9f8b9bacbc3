// femrad — memory hints for the engine's large arrays (private header).
#pragma once

#include <cstddef>
#include <vector>

namespace femrad::detail {

// Asks the kernel to back [data, data + bytes) with transparent huge pages where it
// can (Linux madvise(MADV_HUGEPAGE); a no-op elsewhere or for small ranges). A mesh of
// 10⁶ cubic elements touches ~300 MB of fresh memory, and with 4 KiB pages the page
// faults alone cost more than the meshing (measured: 1.7 s vs 0.18 s per 10⁶ elements
// on the 2-core build machine). Call it after reserve() and before the first write.
void advise_huge_pages(const void* data, std::size_t bytes);

template <typename T>
void reserve_large(std::vector<T>& v, std::size_t n) {
    v.reserve(n);
    advise_huge_pages(v.data(), v.capacity() * sizeof(T));
}

}  // namespace femrad::detail
