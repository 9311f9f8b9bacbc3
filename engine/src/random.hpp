// femrad — the engine's one random generator (private header).
#pragma once

#include <cstdint>

namespace femrad::detail {

// SplitMix64 [Steele, Lea & Flood 2014]: a small, fast, well-mixed generator whose
// output depends only on the seed, on every platform and thread count. Used where a
// result must be reproducible from a seed: the hemicube's rotations (hemicube.cpp) and
// the EQ 10 and EQ 4 sample points (metrics.cpp).
class SplitMix64 {
  public:
    explicit SplitMix64(std::uint64_t seed) : m_state(seed) {}
    std::uint64_t next() {
        std::uint64_t z = (m_state += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        return z ^ (z >> 31);
    }
    // Uniform in [0, 1): the top 53 bits.
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

    // The first output of a generator seeded with x: a stateless hash of x.
    static std::uint64_t hash(std::uint64_t x) { return SplitMix64(x).next(); }

  private:
    std::uint64_t m_state;
};

}  // namespace femrad::detail
