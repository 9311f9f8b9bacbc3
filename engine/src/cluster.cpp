// femrad — what a group of processes shares in one solve (cluster.hpp).
#include "femrad/cluster.hpp"

#include "femrad/error.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace femrad {

double agree(const Cluster& cluster, double value) {
    std::array<double, 1> v{cluster.rank() == 0 ? value : 0.0};
    cluster.sum(v);
    return v[0];
}

std::vector<int> partition_rows(std::span<const double> cost, int parts,
                                int blocks_per_part) {
    FEMRAD_CHECK_GE(parts, 1);
    FEMRAD_CHECK_GE(blocks_per_part, 1);
    const std::size_t n = cost.size();
    double total = 0.0;
    for (double c : cost) {
        FEMRAD_CHECK(c >= 0.0 && std::isfinite(c));
        total += c;
    }
    // Blocks of nearly equal cost: block k ends at the first row whose prefix sum
    // reaches (k + 1)/blocks of the total (a row that crosses a share goes to the side
    // it overshoots less), each dealt to the least loaded process.
    const int blocks = parts * blocks_per_part;
    std::vector<int> owner(n, 0);
    std::vector<double> load(static_cast<std::size_t>(parts), 0.0);
    std::size_t i = 0;
    double prefix = 0.0;
    for (int k = 0; k < blocks; ++k) {
        const std::size_t first = i;
        if (k + 1 == blocks) {
            i = n;
        } else {
            const double share = total * (k + 1) / blocks;
            while (i < n && prefix + cost[i] <= share)
                prefix += cost[i++];
            if (i < n && share - prefix > prefix + cost[i] - share)
                prefix += cost[i++];
        }
        const int q =
            static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
        for (std::size_t j = first; j < i; ++j) {
            owner[j] = q;
            load[static_cast<std::size_t>(q)] += cost[j];
        }
    }
    return owner;
}

std::vector<std::vector<int>> rows_of_each(std::span<const int> owner, int parts) {
    std::vector<std::vector<int>> rows(static_cast<std::size_t>(parts));
    for (std::size_t i = 0; i < owner.size(); ++i) {
        FEMRAD_CHECK(owner[i] >= 0 && owner[i] < parts);
        rows[static_cast<std::size_t>(owner[i])].push_back(static_cast<int>(i));
    }
    return rows;
}

}  // namespace femrad
