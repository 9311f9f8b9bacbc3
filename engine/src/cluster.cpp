// femrad — what a group of processes shares in one solve (cluster.hpp).
#include "femrad/cluster.hpp"

#include "femrad/error.hpp"

#include <array>
#include <cmath>

namespace femrad {

double agree(const Cluster& cluster, double value) {
    std::array<double, 1> v{cluster.rank() == 0 ? value : 0.0};
    cluster.sum(v);
    return v[0];
}

std::vector<int> partition_rows(std::span<const double> cost, int parts) {
    FEMRAD_CHECK_GE(parts, 1);
    const int n = static_cast<int>(cost.size());
    double total = 0.0;
    for (double c : cost) {
        FEMRAD_CHECK(c >= 0.0 && std::isfinite(c));
        total += c;
    }
    std::vector<int> bounds(parts + 1, n);
    bounds[0] = 0;
    double prefix = 0.0;
    int i = 0;
    for (int r = 1; r < parts; ++r) {
        // Range r − 1 ends at the first row whose prefix reaches r/parts of the total.
        const double share = total * r / parts;
        while (i < n && prefix + cost[i] <= share) {
            prefix += cost[i];
            ++i;
        }
        // The row that crosses the share goes to whichever side it overshoots less.
        if (i < n && share - prefix > prefix + cost[i] - share) {
            prefix += cost[i];
            ++i;
        }
        bounds[r] = i;
    }
    return bounds;
}

}  // namespace femrad
