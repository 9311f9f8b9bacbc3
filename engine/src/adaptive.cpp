// femrad — the residual indicator of adaptive refinement, bulk marking, and the carrying
// of a solution to a refined mesh [TM93, EQ 4; Dör96].
#include <femrad/adaptive.hpp>

#include <femrad/error.hpp>

#include "barycentric.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace femrad {

std::vector<std::array<double, 3>> indicator_points(int element, int round, int points) {
    FEMRAD_CHECK(points == 1 || points == 3);
    // The degree-2 Gauss rule's points [Dun85]: every permutation of (2/3, 1/6, 1/6).
    constexpr double kA = 2.0 / 3.0, kB = 1.0 / 6.0;
    static constexpr std::array<std::array<double, 3>, 3> kRule{
        {{kA, kB, kB}, {kB, kA, kB}, {kB, kB, kA}}};
    if (points == 3)
        return {kRule.begin(), kRule.end()};
    const auto k =
        static_cast<std::size_t>((static_cast<std::int64_t>(element) + round) % 3);
    return {kRule[k]};
}

double ElementIndicator::rms() const {
    return area > 0.0 ? std::sqrt(std::accumulate(eta2.begin(), eta2.end(), 0.0) / area)
                      : 0.0;
}

double ElementIndicator::rms_rel() const {
    const double b = area > 0.0 ? std::sqrt(reconstructed2 / area) : 0.0;
    return b > 0.0 ? rms() / b : 0.0;
}

ElementIndicator residual_indicator(const Scene& scene, const Mesh& mesh,
                                    const std::vector<NodeResult>& nodes,
                                    const FormFactorOptions& options, int points,
                                    int round, const FormFactorHooks& hooks,
                                    const Cluster* cluster,
                                    std::span<const std::uint8_t> chosen) {
    FEMRAD_CHECK(points == 1 || points == 3);
    FEMRAD_CHECK_EQ(nodes.size(), mesh.nodes.size());
    ElementIndicator ind;
    const std::size_t n_elements = mesh.elements.size();
    ind.eta2.assign(n_elements, 0.0);
    // This process's elements: all, or its contiguous range of equal shares.
    std::size_t first = 0, last = n_elements;
    if (cluster) {
        const std::vector<double> cost(n_elements, 1.0);
        const std::vector<std::vector<int>> parts =
            rows_of_each(partition_rows(cost, cluster->size(), 1), cluster->size());
        const std::vector<int>& mine = parts[static_cast<std::size_t>(cluster->rank())];
        first = mine.empty() ? 0 : static_cast<std::size_t>(mine.front());
        last = mine.empty() ? 0 : static_cast<std::size_t>(mine.back()) + 1;
        FEMRAD_CHECK_EQ(last - first, mine.size());  // contiguous (partition_rows)
    }
    std::vector<FormFactorPoint> pts;
    std::vector<std::array<double, 3>> bary;
    pts.reserve((last - first) * static_cast<std::size_t>(points));
    bary.reserve(pts.capacity());
    for (std::size_t e = 0; e < n_elements; ++e)
        ind.area += mesh.elements[e].area;
    FEMRAD_CHECK(chosen.empty() || chosen.size() == n_elements);
    for (std::size_t e = first; e < last; ++e) {
        std::int64_t index = static_cast<std::int64_t>(e) * points;
        // A chosen point k is the rule's point k (indicator_points of "element" k at
        // round 0).
        const auto Ls = chosen.empty() || points != 1
                            ? indicator_points(static_cast<int>(e), round, points)
                            : indicator_points(chosen[e], 0, 1);
        for (const auto& L : Ls) {
            pts.push_back(
                {mesh.point(static_cast<int>(e), L), static_cast<int>(e), index++});
            bary.push_back(L);
        }
    }
    // A round's hemicubes are rotated afresh: the seed of round k is the job's mixed
    // with k (SplitMix64's increment), so that no two rounds share a rotation.
    // With view frames the caller keeps the rotation indices unique across rounds.
    const bool framed = hooks.views && !hooks.views->frames.empty();
    FormFactorOptions ff = options;
    ff.seed = options.seed +
              0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(framed ? 1 : round + 1);
    const double weight = 1.0 / points;
    form_factor_rows(
        mesh, pts, ff, false,
        [&](std::size_t i, SparseRow& row, SparseRow&) {
            const int e = pts[i].element;
            const Element& el = mesh.elements[static_cast<std::size_t>(e)];
            const Surface& s = scene.surfaces[static_cast<std::size_t>(el.surface)];
            const Rgb bt = reconstruct(mesh, nodes, e, bary[i]);
            // ∫ G B̃ dA = Σ_j F_j(x) B_j [TM93, EQ 7].
            Rgb gathered{};
            for (std::size_t k = 0; k < row.index.size(); ++k)
                for (int c = 0; c < 3; ++c)
                    gathered[c] +=
                        row.value[k] *
                        nodes[static_cast<std::size_t>(row.index[k])].radiosity[c];
            Rgb r{};
            for (int c = 0; c < 3; ++c)
                r[c] = bt[c] - s.emission[c] - s.reflectance[c] * gathered[c];  // EQ 4
            const double y = luminance(r), b = luminance(bt);
            ind.eta2[static_cast<std::size_t>(e)] += el.area * weight * y * y;
            ind.reconstructed2 += el.area * weight * b * b;
            ++ind.hemicubes;
            Undershoot& u = ind.undershoot;
            ++u.points;
            double lowest = 0.0;
            for (int c = 0; c < 3; ++c) {
                ind.largest = std::max(ind.largest, std::abs(bt[c]));
                lowest = std::min(lowest, bt[c]);
            }
            if (lowest < 0.0) {
                ++u.negative;
                if (lowest < u.lowest) {
                    u.lowest = lowest;
                    u.surface = el.surface;
                    u.position = pts[i].position;
                }
            }
        },
        hooks);
    if (cluster) {
        // η² lives on one process each (the others hold 0); the sums and counts add up;
        // the lowest point is the first process's that holds the group's lowest value,
        // as one process would have found it first in element order.
        cluster->sum(ind.eta2);
        Undershoot& u = ind.undershoot;
        std::array<double, 4> sums{ind.reconstructed2, static_cast<double>(ind.hemicubes),
                                   static_cast<double>(u.points),
                                   static_cast<double>(u.negative)};
        cluster->sum(sums);
        ind.reconstructed2 = sums[0];
        ind.hemicubes = static_cast<std::int64_t>(sums[1]);
        u.points = static_cast<std::int64_t>(sums[2]);
        u.negative = static_cast<std::int64_t>(sums[3]);
        std::array<double, 1> largest{ind.largest};
        cluster->max(largest);
        ind.largest = largest[0];
        const int P = cluster->size();
        const std::array<double, 5> mine{u.lowest, static_cast<double>(u.surface),
                                         u.position.x, u.position.y, u.position.z};
        std::vector<double> all(5 * static_cast<std::size_t>(P));
        const std::vector<int> counts(P, 5);
        cluster->gather(mine, all, counts);
        u.lowest = 0.0;
        u.surface = -1;
        u.position = Vec3(0.0);
        for (int q = 0; q < P; ++q) {
            const double* v = &all[5 * static_cast<std::size_t>(q)];
            if (v[0] < u.lowest) {
                u.lowest = v[0];
                u.surface = static_cast<int>(v[1]);
                u.position = Vec3(v[2], v[3], v[4]);
            }
        }
    }
    ind.undershoot.lowest_rel =
        ind.largest > 0.0 ? ind.undershoot.lowest / ind.largest : 0.0;
    return ind;
}

std::vector<int> dorfler_mark(std::span<const double> eta2, double fraction) {
    FEMRAD_CHECK(fraction > 0.0 && fraction <= 1.0);
    std::vector<int> order(eta2.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
        return eta2[static_cast<std::size_t>(a)] > eta2[static_cast<std::size_t>(b)];
    });
    const double total = std::accumulate(eta2.begin(), eta2.end(), 0.0);
    std::vector<int> marked;
    if (!(total > 0.0))
        return marked;
    double sum = 0.0;
    for (int e : order) {
        if (sum >= fraction * total)
            break;
        marked.push_back(e);
        sum += eta2[static_cast<std::size_t>(e)];
    }
    std::sort(marked.begin(), marked.end());
    return marked;
}

std::array<std::vector<double>, 3> transfer(const Mesh& coarse,
                                            const std::vector<NodeResult>& coarse_nodes,
                                            const Mesh& fine,
                                            std::span<const int> parent) {
    FEMRAD_CHECK_EQ(parent.size(), fine.elements.size());
    std::array<std::vector<double>, 3> B;
    for (auto& b : B)
        b.assign(fine.nodes.size(), 0.0);
    std::vector<bool> done(fine.nodes.size(), false);
    const int per = fine.nodes_per_element();
    for (std::size_t e = 0; e < fine.elements.size(); ++e) {
        const int P = parent[e];
        for (int k = 0; k < per; ++k) {
            const auto i = static_cast<std::size_t>(fine.elements[e].nodes[k]);
            if (done[i])
                continue;
            done[i] = true;
            // Inside the parent up to rounding: the projection, clamped into it.
            const auto l = detail::projected_barycentric(
                coarse.elements[static_cast<std::size_t>(P)].vertices,
                fine.nodes[i].position);
            const auto L = l ? detail::clamp_barycentric((*l)[0], (*l)[1])
                             : std::array<double, 3>{1.0, 0.0, 0.0};
            const Rgb b = reconstruct(coarse, coarse_nodes, P, L);
            for (int c = 0; c < 3; ++c)
                B[c][i] = b[c];
        }
    }
    return B;
}

std::vector<int> first_children(std::span<const int> parent,
                                std::size_t coarse_elements) {
    std::vector<int> first(coarse_elements + 1, 0);
    for (std::size_t e = 0; e < parent.size(); ++e) {
        const int P = parent[e];
        FEMRAD_CHECK(P >= 0 && static_cast<std::size_t>(P) < coarse_elements);
        // Consecutive and in order: every coarse element has one child at least.
        FEMRAD_CHECK(e == 0 ? P == 0 : (P == parent[e - 1] || P == parent[e - 1] + 1));
        if (e == 0 || P != parent[e - 1])
            first[static_cast<std::size_t>(P)] = static_cast<int>(e);
    }
    FEMRAD_CHECK(parent.empty()
                     ? coarse_elements == 0
                     : static_cast<std::size_t>(parent.back()) + 1 == coarse_elements);
    first[coarse_elements] = static_cast<int>(parent.size());
    return first;
}

std::vector<int> kept_nodes(const Mesh& coarse, const Mesh& fine,
                            std::span<const int> parent) {
    FEMRAD_CHECK_EQ(parent.size(), fine.elements.size());
    FEMRAD_CHECK_EQ(coarse.degree, fine.degree);
    std::vector<int> kept(fine.nodes.size(), -1);
    const int per = fine.nodes_per_element();
    for (std::size_t e = 0; e < fine.elements.size(); ++e) {
        const auto P = static_cast<std::size_t>(parent[e]);
        const auto& v = coarse.elements[P].vertices;
        const double longest =
            std::max({glm::length(v[1] - v[0]), glm::length(v[2] - v[1]),
                      glm::length(v[0] - v[2])});
        const double tol2 = (1e-9 * longest) * (1e-9 * longest);
        const auto coarse_ids = coarse.element_nodes(static_cast<int>(P));
        for (int k = 0; k < per; ++k) {
            const auto i = static_cast<std::size_t>(fine.elements[e].nodes[k]);
            if (kept[i] >= 0)
                continue;  // matched through another element already
            const Vec3& x = fine.nodes[i].position;
            for (int j : coarse_ids) {
                const Vec3 d = coarse.nodes[static_cast<std::size_t>(j)].position - x;
                if (glm::dot(d, d) <= tol2) {
                    kept[i] = j;
                    break;
                }
            }
        }
    }
    return kept;
}

}  // namespace femrad
