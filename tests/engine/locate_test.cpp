// Tests of point location (locate.hpp): B̃(x) at any point of a surface comes from the
// element containing x and its barycentric coordinates [TM93, EQ 1]. Points drawn
// inside known elements must be found there with their own barycentrics; points
// outside the polygon (a concave notch, beyond an edge, off the bounding box) must not
// be found; and nodal values set to a polynomial of degree p, which degree-p Lagrange
// elements reproduce exactly, must come back at every point to rounding.
#include <femrad/error.hpp>
#include <femrad/locate.hpp>
#include <femrad/mesher.hpp>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace femrad {
namespace {

Surface surface(std::string name, std::vector<Vec3> v) {
    return Surface{std::move(name), std::move(v), {0, 0, 0}, {0.5, 0.5, 0.5}};
}

// An L-shaped (concave) polygon in a tilted plane: the 2 × 2 square minus its top-right
// 1 × 1 notch, in the orthonormal in-plane axes a, b from the corner `origin`.
struct LShape {
    Vec3 origin{0.3, -0.2, 0.5};
    Vec3 a = glm::normalize(Vec3(1.0, 0.4, -0.3));
    Vec3 b = glm::normalize(glm::cross(glm::normalize(Vec3(0.2, -0.5, 1.0)), a));
    Vec3 at(double x, double y) const { return origin + x * a + y * b; }
    bool in_notch(double x, double y) const { return x > 1.0 && y > 1.0; }
};

Scene l_scene() {
    const LShape L;
    Scene scene;
    scene.name = "L";
    // A first surface, so that the L is not surface 0.
    scene.surfaces.push_back(
        surface("plate", {{5, 5, 5}, {6, 5, 5}, {6, 6, 5}, {5, 6, 5}}));
    scene.surfaces.push_back(surface("floor-L", {L.at(0, 0), L.at(2, 0), L.at(2, 1),
                                                 L.at(1, 1), L.at(1, 2), L.at(0, 2)}));
    return scene;
}

int surface_named(const Scene& scene, const std::string& name) {
    for (int s = 0; s < static_cast<int>(scene.surfaces.size()); ++s)
        if (scene.surfaces[s].name == name)
            return s;
    ADD_FAILURE() << "no surface " << name << " in " << scene.name;
    return -1;
}

Mesh mesh_of(const Scene& scene, int p, double h) {
    UniformMeshOptions o;
    o.degree = p;
    o.max_edge = h;
    return uniform_mesh(scene, o);
}

// One surface of a scene, meshed with edge length h.
struct Case {
    std::string label;
    Scene scene;
    int surface = -1;
    double h = 0.0;
};

std::vector<Case> cases() {
    std::vector<Case> out;
    const Scene cornell = builtin_scene("cornell");
    out.push_back({"cornell floor", cornell, surface_named(cornell, "floor"), 90.0});
    const Scene fig1 = builtin_scene("fig1");
    out.push_back({"fig1 floor", fig1, surface_named(fig1, "floor"), 0.13});
    const Scene l = l_scene();
    out.push_back({"L", l, surface_named(l, "floor-L"), 0.3});
    return out;
}

// The polygon's diameter: the length scale of the tolerances.
double diameter(const Surface& s) {
    double d = 0.0;
    for (const Vec3& p : s.vertices)
        for (const Vec3& q : s.vertices)
            d = std::max(d, glm::length(p - q));
    return d;
}

// A uniformly random point of the triangle, as barycentric coordinates.
std::array<double, 3> random_barycentric(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    double r2 = unit(rng), r3 = unit(rng);
    if (r2 + r3 > 1.0) {
        r2 = 1.0 - r2;
        r3 = 1.0 - r3;
    }
    return {1.0 - r2 - r3, r2, r3};
}

bool share_a_vertex(const Element& a, const Element& b) {
    for (const Vec3& p : a.vertices)
        for (const Vec3& q : b.vertices)
            if (p == q)
                return true;
    return false;
}

// A polynomial of total degree p in position, different per channel, in coordinates
// scaled by the surface's size so that its values are of order 1.
struct Polynomial {
    int p = 0;
    Vec3 centre{0.0};
    double scale = 1.0;

    Rgb operator()(const Vec3& q) const {
        const Vec3 r = (q - centre) / scale;
        const double x = r.x, y = r.y, z = r.z;
        Rgb B{1.0 + 0.5 * x - 0.25 * y + 0.1 * z, 2.0 - x + 0.1 * y + 0.3 * z, 0.3 + y};
        if (p >= 2) {
            B[0] += 0.8 * x * x - 0.6 * x * y + 0.3 * y * y + 0.2 * z * z;
            B[1] += -x * x + 0.7 * y * z;
            B[2] += x * y - 0.4 * x * z;
        }
        if (p >= 3) {
            B[0] += x * x * x - 0.5 * x * x * y + 0.25 * y * y * y + 0.3 * x * y * z;
            B[1] += 0.4 * x * y * y - 0.2 * z * z * z;
            B[2] += -0.3 * y * y * y + x * x * z;
        }
        return B;
    }
};

std::vector<NodeResult> nodes_of(const Mesh& mesh, const Polynomial& f) {
    std::vector<NodeResult> out;
    for (const Node& n : mesh.nodes)
        out.push_back({n.position, n.surface, f(n.position)});
    return out;
}

TEST(Locate, RandomPointsAreFoundInTheirElementWithTheirBarycentrics) {
    std::mt19937_64 rng(20240611);
    for (const Case& c : cases()) {
        SCOPED_TRACE(c.label);
        const Mesh mesh = mesh_of(c.scene, 1, c.h);
        const SurfaceLocator locator(mesh, c.surface);
        ASSERT_EQ(locator.surface(), c.surface);
        const double tol = 1e-12 * diameter(c.scene.surfaces[c.surface]);
        int elements = 0, points = 0, neighbours = 0;
        for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
            if (mesh.elements[e].surface != c.surface)
                continue;
            ++elements;
            for (int k = 0; k < 16; ++k, ++points) {
                const auto L = random_barycentric(rng);
                const Vec3 x = mesh.point(e, L);
                const auto found = locator.locate(x);
                ASSERT_TRUE(found.has_value()) << "element " << e;
                const auto& b = found->bary;
                EXPECT_GE(std::min({b[0], b[1], b[2]}), 0.0);
                EXPECT_NEAR(b[0] + b[1] + b[2], 1.0, 1e-15);
                if (found->element == e) {
                    for (int i = 0; i < 3; ++i)
                        EXPECT_NEAR(b[i], L[i], 1e-12) << "element " << e;
                } else {
                    // Only a point on a shared edge (to rounding) may go to a neighbour.
                    ++neighbours;
                    const Element& other = mesh.elements[found->element];
                    EXPECT_EQ(other.surface, c.surface);
                    EXPECT_TRUE(share_a_vertex(other, mesh.elements[e]));
                    EXPECT_LE(glm::length(mesh.point(found->element, b) - x), tol);
                }
            }
        }
        EXPECT_GT(elements, 20);
        EXPECT_LE(neighbours, points / 1000);
    }
}

TEST(Locate, VerticesEdgesAndNodesAreFoundOnSomeElementThere) {
    // Points shared by several elements, and the polygon's own boundary, are in the
    // surface: some element containing them must be returned, at the right point.
    for (const Case& c : cases()) {
        SCOPED_TRACE(c.label);
        const Mesh mesh = mesh_of(c.scene, 3, c.h);
        const SurfaceLocator locator(mesh, c.surface);
        const double tol = 1e-12 * diameter(c.scene.surfaces[c.surface]);
        int count = 0;
        for (const Node& n : mesh.nodes) {
            if (n.surface != c.surface)
                continue;
            const auto found = locator.locate(n.position);
            ASSERT_TRUE(found.has_value());
            EXPECT_LE(glm::length(mesh.point(found->element, found->bary) - n.position),
                      tol);
            ++count;
        }
        EXPECT_GT(count, 100);
        const auto& poly = c.scene.surfaces[c.surface].vertices;
        for (size_t k = 0; k < poly.size(); ++k)
            for (const double t : {0.0, 0.123, 0.5, 0.9}) {
                const Vec3 x = poly[k] + t * (poly[(k + 1) % poly.size()] - poly[k]);
                const auto found = locator.locate(x);
                ASSERT_TRUE(found.has_value()) << "boundary edge " << k << " at " << t;
                EXPECT_LE(glm::length(mesh.point(found->element, found->bary) - x), tol);
            }
    }
}

TEST(Locate, PointsOutsideThePolygonAreNotFound) {
    for (const Case& c : cases()) {
        SCOPED_TRACE(c.label);
        const Mesh mesh = mesh_of(c.scene, 2, c.h);
        const SurfaceLocator locator(mesh, c.surface);
        const auto& poly = c.scene.surfaces[c.surface].vertices;
        const Vec3 n = locator.normal();
        const double d = diameter(c.scene.surfaces[c.surface]);
        // Just beyond every boundary edge, outwards (the polygon runs counter-clockwise
        // about n, so edge × n points out), and well beyond it.
        for (size_t k = 0; k < poly.size(); ++k) {
            const Vec3 edge = poly[(k + 1) % poly.size()] - poly[k];
            const Vec3 out = glm::normalize(glm::cross(edge, n));
            for (const double t : {0.01, 0.5, 0.97})
                for (const double delta : {1e-6, 1e-3, 0.5, 10.0}) {
                    const Vec3 x = poly[k] + t * edge + delta * d * out;
                    EXPECT_FALSE(locator.locate(x).has_value())
                        << "edge " << k << " t " << t << " delta " << delta;
                    // Just inside is found.
                    EXPECT_TRUE(
                        locator.locate(poly[k] + t * edge - 1e-6 * d * out).has_value())
                        << "edge " << k << " t " << t;
                }
        }
        const double nan = std::numeric_limits<double>::quiet_NaN();
        EXPECT_FALSE(locator.locate(Vec3(nan, 0.0, 0.0)).has_value());
        EXPECT_FALSE(locator.locate_plane(nan, 0.0).has_value());
        EXPECT_FALSE(locator.locate_plane(locator.u_min() - 1e-6 * d, locator.v_min())
                         .has_value());
        EXPECT_FALSE(locator.locate_plane(std::numeric_limits<double>::infinity(), 0.0)
                         .has_value());
    }

    // The L's notch is inside its bounding box but not in the polygon.
    const Scene scene = l_scene();
    const LShape L;
    const Mesh mesh = mesh_of(scene, 3, 0.3);
    const SurfaceLocator locator(mesh, 1);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> coordinate(-0.5, 2.5);
    int notch = 0, inside = 0;
    for (int k = 0; k < 4000; ++k) {
        const double x = coordinate(rng), y = coordinate(rng);
        const bool in_box = x > 0.0 && x < 2.0 && y > 0.0 && y < 2.0;
        // Keep clear of the boundary: within 1e-9 of it either answer is right.
        const double clearance =
            std::min({std::abs(x), std::abs(y), std::abs(x - 1.0), std::abs(y - 1.0),
                      std::abs(x - 2.0), std::abs(y - 2.0)});
        if (clearance < 1e-6)
            continue;
        const bool in_polygon = in_box && !L.in_notch(x, y);
        notch += in_box && L.in_notch(x, y);
        inside += in_polygon;
        EXPECT_EQ(locator.locate(L.at(x, y)).has_value(), in_polygon)
            << "(" << x << ", " << y << ")";
    }
    EXPECT_GT(notch, 200);
    EXPECT_GT(inside, 600);
}

TEST(Locate, PointsOffThePlaneAreProjectedOntoIt) {
    std::mt19937_64 rng(99);
    for (const Case& c : cases()) {
        SCOPED_TRACE(c.label);
        const Mesh mesh = mesh_of(c.scene, 1, c.h);
        const SurfaceLocator locator(mesh, c.surface);
        const double d = diameter(c.scene.surfaces[c.surface]);
        for (int e = 0; e < static_cast<int>(mesh.elements.size()); e += 3) {
            if (mesh.elements[e].surface != c.surface)
                continue;
            const auto L = random_barycentric(rng);
            const Vec3 x = mesh.point(e, L);
            const auto on = locator.locate(x);
            ASSERT_TRUE(on.has_value());
            for (const double offset : {1e-7, -1e-3, 0.25, -2.0}) {
                const auto off = locator.locate(x + offset * d * locator.normal());
                ASSERT_TRUE(off.has_value()) << "offset " << offset;
                EXPECT_EQ(off->element, on->element);
                for (int i = 0; i < 3; ++i)
                    EXPECT_NEAR(off->bary[i], on->bary[i], 1e-12);
            }
        }
    }
}

TEST(Locate, PlaneFrameFollowsTheGivenAxisOrTheFirstEdge) {
    const Scene scene = l_scene();
    const LShape L;
    const Mesh mesh = mesh_of(scene, 2, 0.3);
    int first = 0;
    while (mesh.elements[first].surface != 1)
        ++first;
    const auto& v = mesh.elements[first].vertices;
    const Vec3 n = glm::cross(L.a, L.b);

    // u along the scene polygon's first edge (plus a component along n, projected out).
    const SurfaceLocator along(mesh, 1, 3.0 * L.a + 0.7 * n);
    EXPECT_LE(glm::length(along.normal() - n), 1e-15);
    EXPECT_LE(glm::length(along.u() - L.a), 1e-15);
    EXPECT_LE(glm::length(along.v() - L.b), 1e-15);
    EXPECT_EQ(along.origin(), v[0]);
    // The L's bounding box in (u, v): its 2 × 2 square.
    const auto corner = along.plane_coordinates(L.origin);
    EXPECT_NEAR(along.u_min(), corner[0], 1e-14);
    EXPECT_NEAR(along.u_max(), corner[0] + 2.0, 1e-14);
    EXPECT_NEAR(along.v_min(), corner[1], 1e-14);
    EXPECT_NEAR(along.v_max(), corner[1] + 2.0, 1e-14);
    // locate_plane takes those coordinates: the centre of the L's lower-left square.
    const auto a = along.locate_plane(corner[0] + 0.5, corner[1] + 0.5);
    ASSERT_TRUE(a.has_value());
    EXPECT_LE(glm::length(mesh.point(a->element, a->bary) - L.at(0.5, 0.5)), 1e-14);
    EXPECT_FALSE(along.locate_plane(corner[0] + 1.5, corner[1] + 1.5).has_value());

    // Without an axis (or with one along n), u runs along the first element's first edge.
    for (const Vec3& axis : {Vec3(0.0), -2.0 * n}) {
        const SurfaceLocator own(mesh, 1, axis);
        const Vec3 u = glm::normalize(v[1] - v[0]);
        EXPECT_LE(glm::length(own.u() - u), 1e-15);
        EXPECT_LE(glm::length(own.v() - glm::cross(n, u)), 1e-15);
        EXPECT_LE(glm::length(own.normal() - n), 1e-15);
        EXPECT_NEAR(glm::dot(glm::cross(own.u(), own.v()), own.normal()), 1.0, 1e-15);
    }
}

TEST(Locate, SurfacesWithoutElementsThrowInputError) {
    const Mesh mesh = mesh_of(l_scene(), 1, 0.5);
    for (const int s : {-1, 2, 100}) {
        try {
            const SurfaceLocator locator(mesh, s);
            ADD_FAILURE() << "surface " << s << " accepted";
        } catch (const InputError& e) {
            EXPECT_EQ(e.context(), "mesh");
        }
    }
}

TEST(Locate, ReconstructAtReproducesPolynomialsOfTheElementDegree) {
    // Degree-p Lagrange elements reproduce every polynomial of degree ≤ p, so B̃ at any
    // point equals the polynomial there [TM93, EQ 1]; for p = 0 B̃ is the element's
    // constant, its value at the centroid node.
    for (const Case& c : cases()) {
        SCOPED_TRACE(c.label);
        const auto& poly = c.scene.surfaces[c.surface].vertices;
        Polynomial f;
        for (const Vec3& q : poly)
            f.centre += q / static_cast<double>(poly.size());
        f.scale = 0.5 * diameter(c.scene.surfaces[c.surface]);
        for (int p = 0; p <= kMaxDegree; ++p) {
            SCOPED_TRACE("p = " + std::to_string(p));
            f.p = p;
            const Mesh mesh = mesh_of(c.scene, p, c.h);
            const auto nodes = nodes_of(mesh, f);
            const SurfaceLocator locator(mesh, c.surface);
            std::mt19937_64 rng(1000 + static_cast<std::uint64_t>(p));
            double worst = 0.0;
            for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
                if (mesh.elements[e].surface != c.surface)
                    continue;
                for (int k = 0; k < 6; ++k) {
                    const Vec3 x = mesh.point(e, random_barycentric(rng));
                    const auto B = reconstruct_at(mesh, nodes, locator, x);
                    ASSERT_TRUE(B.has_value());
                    const Rgb expected =
                        p == 0 ? nodes[mesh.element_nodes(e)[0]].radiosity : f(x);
                    for (int ch = 0; ch < 3; ++ch)
                        worst = std::max(worst, std::abs((*B)[ch] - expected[ch]));
                }
            }
            EXPECT_LE(worst, 1e-12);
            // Outside the surface there is no value.
            const Vec3 edge = poly[1] - poly[0];
            const Vec3 out = glm::normalize(glm::cross(edge, locator.normal()));
            EXPECT_FALSE(reconstruct_at(mesh, nodes, locator,
                                        poly[0] + 0.5 * edge + 0.01 * f.scale * out)
                             .has_value());
        }
    }
}

TEST(Locate, ConcurrentQueriesAgreeWithSerialOnes) {
    const Case c = cases()[0];
    const Mesh mesh = mesh_of(c.scene, 2, c.h);
    const SurfaceLocator locator(mesh, c.surface);
    // Points over the bounding box, some outside the (non-rectangular) floor.
    std::vector<Vec3> points;
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> s(-0.05, 1.05);
    for (int k = 0; k < 20000; ++k)
        points.push_back(
            locator.origin() +
            (locator.u_min() + s(rng) * (locator.u_max() - locator.u_min())) *
                locator.u() +
            (locator.v_min() + s(rng) * (locator.v_max() - locator.v_min())) *
                locator.v());
    std::vector<std::optional<Location>> serial;
    for (const Vec3& x : points)
        serial.push_back(locator.locate(x));
    constexpr int kThreads = 4;
    std::vector<std::vector<std::optional<Location>>> parallel(kThreads);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
        threads.emplace_back([&, t] {
            // Each thread walks the points from its own start.
            const size_t n = points.size();
            parallel[t].resize(n);
            for (size_t i = 0; i < n; ++i) {
                const size_t j = (i + static_cast<size_t>(t) * n / kThreads) % n;
                parallel[t][j] = locator.locate(points[j]);
            }
        });
    for (auto& thread : threads)
        thread.join();
    int found = 0;
    for (size_t i = 0; i < points.size(); ++i) {
        found += serial[i].has_value();
        for (int t = 0; t < kThreads; ++t) {
            ASSERT_EQ(parallel[t][i].has_value(), serial[i].has_value());
            if (serial[i]) {
                EXPECT_EQ(parallel[t][i]->element, serial[i]->element);
                EXPECT_EQ(parallel[t][i]->bary, serial[i]->bary);
            }
        }
    }
    EXPECT_GT(found, static_cast<int>(points.size()) / 2);
    EXPECT_LT(found, static_cast<int>(points.size()));
}

}  // namespace
}  // namespace femrad
