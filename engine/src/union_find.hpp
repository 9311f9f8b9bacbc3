// femrad — a union–find over the integers 0..n−1 (path halving), for the meshers'
// grouping of element corners into shared nodes.
#pragma once

#include "memory.hpp"

#include <cstddef>
#include <numeric>
#include <vector>

namespace femrad::detail {

struct UnionFind {
    std::vector<int> parent;
    explicit UnionFind(std::size_t n) {
        reserve_large(parent, n);  // huge pages for the millions of a refined mesh
        parent.resize(n);
        std::iota(parent.begin(), parent.end(), 0);
    }
    int find(int x) {
        while (parent[static_cast<std::size_t>(x)] != x)
            x = parent[static_cast<std::size_t>(x)] =
                parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
        return x;
    }
    void unite(int a, int b) { parent[static_cast<std::size_t>(find(a))] = find(b); }
};

}  // namespace femrad::detail
