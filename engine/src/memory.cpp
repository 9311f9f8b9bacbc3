// femrad — memory hints.
#include "memory.hpp"

#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace femrad::detail {

void advise_huge_pages(const void* data, std::size_t bytes) {
#if defined(MADV_HUGEPAGE)
    constexpr std::size_t kHugePage = std::size_t{2} << 20;  // x86-64 THP size
    if (data == nullptr || bytes < 2 * kHugePage)
        return;
    const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
    const auto begin = reinterpret_cast<std::uintptr_t>(data);
    const std::uintptr_t aligned = (begin + page - 1) / page * page;
    const std::uintptr_t end = begin + bytes;
    if (end <= aligned)
        return;
    // Advisory only: failure (THP disabled, not mmap'd memory) changes nothing.
    madvise(reinterpret_cast<void*>(aligned), end - aligned, MADV_HUGEPAGE);
#else
    (void)data;
    (void)bytes;
#endif
}

}  // namespace femrad::detail
