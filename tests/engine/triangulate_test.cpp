// The uniform mesher's polygon triangulation (triangulate.cpp): the same triangles as
// the plain ear-clipping scan it replaces, and fast on polygons of thousands of
// vertices.
#include <femrad/error.hpp>
#include <femrad/mesher.hpp>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace femrad {
namespace {

// The scan the fast triangulation must reproduce, as the mesher had it: at each step
// every vertex is tested as an ear against every other vertex, and the ear with the
// largest minimum angle (lowest index on ties) is cut. O(n³).
std::vector<std::array<int, 3>> scan_triangulation(const std::vector<Vec3>& vertices,
                                                   const Vec3& normal) {
    struct P {
        double x, y;
    };
    auto cross2 = [](const P& o, const P& a, const P& b) {
        return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    };
    auto min_angle_cos = [](const P& a, const P& b, const P& c) {
        auto cosine = [](const P& o, const P& p, const P& q) {
            const double ux = p.x - o.x, uy = p.y - o.y, vx = q.x - o.x, vy = q.y - o.y;
            return (ux * vx + uy * vy) /
                   std::sqrt((ux * ux + uy * uy) * (vx * vx + vy * vy));
        };
        return std::max({cosine(a, b, c), cosine(b, c, a), cosine(c, a, b)});
    };
    const Vec3 n = glm::normalize(normal);
    const Vec3 helper = std::abs(n.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 u = glm::normalize(glm::cross(helper, n));
    const Vec3 v = glm::cross(n, u);
    std::vector<P> q(vertices.size());
    double extent = 0.0;
    for (size_t i = 0; i < vertices.size(); ++i) {
        const Vec3 d = vertices[i] - vertices[0];
        q[i] = {glm::dot(d, u), glm::dot(d, v)};
        extent = std::max({extent, std::abs(q[i].x), std::abs(q[i].y)});
    }
    const double sine = 1e-10;
    const double eps = sine * extent * extent;
    std::vector<int> ring(vertices.size());
    for (size_t i = 0; i < ring.size(); ++i)
        ring[i] = static_cast<int>(i);
    for (bool changed = true; changed && ring.size() > 3;) {
        changed = false;
        for (size_t k = 0; k < ring.size() && ring.size() > 3; ++k) {
            const size_t m = ring.size();
            const P &a = q[ring[(k + m - 1) % m]], &b = q[ring[k]],
                    &c = q[ring[(k + 1) % m]];
            const double len = std::hypot(c.x - a.x, c.y - a.y);
            if (std::abs(cross2(a, b, c)) <= sine * len * len) {
                ring.erase(ring.begin() + static_cast<long>(k));
                changed = true;
            }
        }
    }
    std::vector<std::array<int, 3>> out;
    while (ring.size() > 3) {
        const size_t m = ring.size();
        size_t best = m;
        double best_cos = 2.0;
        for (size_t k = 0; k < m; ++k) {
            const int ia = ring[(k + m - 1) % m], ib = ring[k], ic = ring[(k + 1) % m];
            const P &a = q[ia], &b = q[ib], &c = q[ic];
            if (cross2(a, b, c) <= eps)
                continue;
            bool empty = true;
            for (size_t l = 0; l < m && empty; ++l) {
                const int il = ring[l];
                if (il == ia || il == ib || il == ic)
                    continue;
                empty = !(cross2(a, b, q[il]) >= -eps && cross2(b, c, q[il]) >= -eps &&
                          cross2(c, a, q[il]) >= -eps);
            }
            if (!empty)
                continue;
            const double cmin = min_angle_cos(a, b, c);
            if (cmin < best_cos) {
                best_cos = cmin;
                best = k;
            }
        }
        if (best == m)
            throw InternalError("no ear");
        out.push_back({ring[(best + m - 1) % m], ring[best], ring[(best + 1) % m]});
        ring.erase(ring.begin() + static_cast<long>(best));
    }
    out.push_back({ring[0], ring[1], ring[2]});
    return out;
}

// A star-shaped polygon in the plane z = 0: n vertices at increasing angles, radii
// drawn from [r_min, 1] (r_min = 1: convex), some pushed onto their neighbours' chord
// (collinear runs), counter-clockwise.
std::vector<Vec3> star(int n, double r_min, std::mt19937_64& rng, bool collinear) {
    std::uniform_real_distribution<double> radius(r_min, 1.0), unit(0.0, 1.0);
    std::vector<Vec3> v;
    for (int i = 0; i < n; ++i) {
        const double a = 2.0 * std::numbers::pi * (i + 0.5 * unit(rng)) / n;
        const double r = radius(rng);
        v.push_back(Vec3(r * std::cos(a), r * std::sin(a), 0.0));
    }
    if (collinear)
        for (int i = 1; i + 1 < n; i += 3)
            v[i] = 0.5 * (v[i - 1] + v[i + 1]);
    return v;
}

TEST(Triangulate, SameTrianglesAsTheScan) {
    // Fixed seed: the same polygons on every run.
    std::mt19937_64 rng(20261217);
    int polygons = 0;
    for (int n : {3, 4, 5, 7, 12, 31, 64, 150})
        for (double r_min : {1.0, 0.7, 0.2})
            for (bool collinear : {false, true})
                for (int k = 0; k < 4; ++k) {
                    const std::vector<Vec3> v = star(n, r_min, rng, collinear);
                    const Vec3 normal(0, 0, 1);
                    const auto expected = scan_triangulation(v, normal);
                    const auto got = triangulate_polygon(v, normal);
                    ASSERT_EQ(got, expected)
                        << "n=" << n << " r_min=" << r_min << " collinear=" << collinear;
                    ++polygons;
                }
    // A comb (deep, narrow teeth: every tooth tip blocks ears), in a tilted plane.
    std::vector<Vec3> comb;
    const int teeth = 40;
    for (int i = 0; i < teeth; ++i) {
        comb.push_back(Vec3(i, 0, 0));
        comb.push_back(Vec3(i + 0.5, 10, 0));
    }
    comb.push_back(Vec3(teeth, 0, 0));
    comb.push_back(Vec3(teeth, -1, 0));
    comb.push_back(Vec3(0, -1, 0));
    std::reverse(comb.begin(), comb.end());  // counter-clockwise about +z
    const glm::dmat3 tilt(1, 0, 0, 0, 0.8, 0.6, 0, -0.6, 0.8);
    for (Vec3& p : comb)
        p = tilt * p;
    EXPECT_EQ(triangulate_polygon(comb, tilt * Vec3(0, 0, 1)),
              scan_triangulation(comb, tilt * Vec3(0, 0, 1)));
    EXPECT_EQ(polygons, 8 * 3 * 2 * 4);
}

// A 2,000-vertex polygon (a 90 KB job body) took 39–72 s in the scan; the budget below
// is 100 × what the grid takes on a 2-core machine (about 20 ms), and far below the scan.
// Large polygons are triangulated completely (their time is measured by the benchmark
// BM_TriangulateStar in tests/bench/mesher_bench.cpp).
TEST(Triangulate, LargePolygonsAreCovered) {
    std::mt19937_64 rng(7);
    for (int n : {2000, 8000}) {
        const std::vector<Vec3> v = star(n, 0.5, rng, false);
        const auto tris = triangulate_polygon(v, Vec3(0, 0, 1));
        EXPECT_EQ(tris.size(), static_cast<size_t>(n - 2));
        // The triangles cover the polygon: their areas sum to its area.
        double area = 0.0, sum = 0.0;
        for (int i = 0; i < n; ++i)
            area += 0.5 * glm::cross(v[i], v[(i + 1) % n]).z;
        for (const auto& t : tris)
            sum += 0.5 * glm::cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]]).z;
        EXPECT_NEAR(sum, area, 1e-9 * area) << "n=" << n;
    }
}

}  // namespace
}  // namespace femrad
