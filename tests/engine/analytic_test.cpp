// Tests of the analytic form factors (engine/src/analytic.cpp).
//
// Oracles, from docs/equations.md ("Exact oracles for tests") unless said otherwise:
// - a point on the normal through a corner of an a × b rectangle, closed form;
// - Howell's C-11 (parallel opposed rectangles) and C-14 (perpendicular rectangles on a
//   common edge) area-averaged values, and their closed forms [How];
// - unit cube, face centre to the opposite and to an adjacent face;
// - partition of unity [TM93, EQ 1]: Σ_j F_j(x) over an element's nodes is the point-to-
//   triangle form factor, so basis form factors are checked against Lambert's formula;
// - an independent brute-force quadrature of [TM93, EQ 7] (collapsed Gauss–Legendre
//   product rule on a fine uniform subdivision).
#include <femrad/analytic.hpp>
#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/mesher.hpp>
#include <femrad/scene.hpp>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <vector>

namespace femrad {
namespace {

constexpr double kPi = std::numbers::pi;

// docs/equations.md, "Point on the normal through a rectangle corner": a point on the
// normal through a corner of an a × b rectangle at distance c.
double corner_closed_form(double a, double b, double c) {
    const double X = a / c, Y = b / c;
    const double sx = std::sqrt(1 + X * X), sy = std::sqrt(1 + Y * Y);
    return (X / sx * std::atan(Y / sx) + Y / sy * std::atan(X / sy)) / (2 * kPi);
}

// [How] C-11: parallel opposed a × b rectangles at distance c, X = a/c, Y = b/c.
double howell_c11(double a, double b, double c) {
    const double X = a / c, Y = b / c;
    const double sx = std::sqrt(1 + X * X), sy = std::sqrt(1 + Y * Y);
    return 2 / (kPi * X * Y) *
           (0.5 * std::log((1 + X * X) * (1 + Y * Y) / (1 + X * X + Y * Y)) +
            X * sy * std::atan(X / sy) + Y * sx * std::atan(Y / sx) - X * std::atan(X) -
            Y * std::atan(Y));
}

// [How] C-14: from a w × l rectangle to an h × l rectangle at 90° sharing the edge of
// length l; W = w/l, H = h/l.
double howell_c14(double w, double h, double l) {
    const double W = w / l, H = h / l, W2 = W * W, H2 = H * H, S = std::sqrt(W2 + H2);
    const double logs = std::log((1 + W2) * (1 + H2) / (1 + W2 + H2)) +
                        W2 * std::log(W2 * (1 + W2 + H2) / ((1 + W2) * (W2 + H2))) +
                        H2 * std::log(H2 * (1 + H2 + W2) / ((1 + H2) * (H2 + W2)));
    return (W * std::atan(1 / W) + H * std::atan(1 / H) - S * std::atan(1 / S) +
            0.25 * logs) /
           (kPi * W);
}

// The rectangle origin + [0,1] a + [0,1] b with its front normal along `facing`.
std::vector<Vec3> rectangle(const Vec3& origin, const Vec3& a, const Vec3& b,
                            const Vec3& facing) {
    if (glm::dot(glm::cross(a, b), facing) > 0.0)
        return {origin, origin + a, origin + a + b, origin + b};
    return {origin, origin + b, origin + a + b, origin + a};
}

std::vector<Vec3> reversed(std::vector<Vec3> v) {
    std::reverse(v.begin(), v.end());
    return v;
}

Mesh mesh_of(const std::string& scene, int degree, double max_edge) {
    UniformMeshOptions o;
    o.degree = degree;
    o.max_edge = max_edge;
    return uniform_mesh(builtin_scene(scene), o);
}

// Σ_j F_j over every element of `surface` and its local nodes.
double basis_sum(const Vec3& x, const Vec3& n, const Mesh& mesh, int surface) {
    std::vector<double> F(static_cast<size_t>(mesh.nodes_per_element()));
    double sum = 0.0;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        if (mesh.elements[e].surface != surface)
            continue;
        point_element_basis_form_factors(x, n, mesh, e, F);
        for (double f : F)
            sum += f;
    }
    return sum;
}

// Gauss–Legendre nodes and weights on [0, 1]: Newton on the Legendre recurrence for the
// roots of P_k; Christoffel numbers w = 2 / ((1 − z²) P_k'(z)²) [Sze75, §15.3], halved
// for [0, 1].
void gauss_legendre(int k, std::vector<double>& t, std::vector<double>& w) {
    t.assign(static_cast<size_t>(k), 0.0);
    w.assign(static_cast<size_t>(k), 0.0);
    for (int i = 0; i < k; ++i) {
        double z = std::cos(kPi * (i + 0.75) / (k + 0.5)), dp = 0.0;
        for (int it = 0; it < 100; ++it) {
            double p0 = 1.0, p1 = z;
            for (int m = 2; m <= k; ++m) {
                const double p2 = ((2 * m - 1) * z * p1 - (m - 1) * p0) / m;
                p0 = p1;
                p1 = p2;
            }
            dp = k * (z * p1 - p0) / (z * z - 1);
            const double dz = p1 / dp;
            z -= dz;
            if (std::abs(dz) < 1e-16)
                break;
        }
        t[i] = 0.5 * (1 - z);
        w[i] = 1.0 / ((1 - z * z) * dp * dp);
    }
}

// Brute-force F_j of [TM93, EQ 7] for a degree-p element: the element cut into m × m
// congruent triangles, each integrated by a k × k collapsed (Duffy) Gauss–Legendre
// product rule, ξ = u, η = (1 − u) v, dξ dη = (1 − u) du dv. Independent of
// quadrature.hpp and of the adaptive split; for an integrand smooth on the element (x
// well away from it and the element in front of x's tangent plane) it converges
// spectrally.
std::vector<double> brute_force(const Vec3& x, const Vec3& n, const Mesh& mesh, int e,
                                int m, int k) {
    const auto& v = mesh.elements[e].vertices;
    const Vec3 n_e = glm::normalize(glm::cross(v[1] - v[0], v[2] - v[0]));
    const int nodes = mesh.nodes_per_element();
    std::vector<double> F(static_cast<size_t>(nodes), 0.0), N(F.size());
    std::vector<double> t, w;
    gauss_legendre(k, t, w);
    const double sub_area = mesh.elements[e].area / (m * m);
    auto integrate = [&](const std::array<double, 2>& a, const std::array<double, 2>& b,
                         const std::array<double, 2>& c) {
        // Sub-triangle (a, b, c) in reference coordinates (ξ, η).
        for (int i = 0; i < k; ++i)
            for (int j = 0; j < k; ++j) {
                const double u = t[i], vv = (1 - u) * t[j];
                const double wt = 2.0 * w[i] * w[j] * (1 - u) * sub_area;
                const double xi = a[0] + u * (b[0] - a[0]) + vv * (c[0] - a[0]);
                const double eta = a[1] + u * (b[1] - a[1]) + vv * (c[1] - a[1]);
                const std::array<double, 3> L = {1 - xi - eta, xi, eta};
                const Vec3 d = mesh.point(e, L) - x;
                const double r2 = glm::dot(d, d);
                const double G = std::max(0.0, glm::dot(n, d)) *
                                 std::max(0.0, -glm::dot(n_e, d)) / (kPi * r2 * r2);
                shape_functions(mesh.degree, L, N);
                for (int q = 0; q < nodes; ++q)
                    F[q] += wt * G * N[q];
            }
    };
    const double h = 1.0 / m;
    for (int i = 0; i < m; ++i)
        for (int j = 0; i + j < m; ++j) {
            integrate({i * h, j * h}, {(i + 1) * h, j * h}, {i * h, (j + 1) * h});
            if (i + j + 1 < m)
                integrate({(i + 1) * h, j * h}, {(i + 1) * h, (j + 1) * h},
                          {i * h, (j + 1) * h});
        }
    return F;
}

TEST(Analytic, PointToRectangleCornerMatchesClosedForm) {
    // x at the origin facing +z; the rectangle [0,a] × [0,b] at height c facing −z.
    const Vec3 x{0, 0, 0}, n{0, 0, 1};
    EXPECT_NEAR(corner_closed_form(1, 1, 1), 0.138531605995, 5e-13);
    const std::array<std::array<double, 3>, 7> cases = {{{1, 1, 1},
                                                         {2, 0.5, 1},
                                                         {0.1, 0.2, 3},
                                                         {5, 7, 0.25},
                                                         {1e-2, 1e-2, 1},
                                                         {100, 100, 1},
                                                         {0.3, 4, 0.7}}};
    for (const auto& [a, b, c] : cases) {
        const auto rect = rectangle({0, 0, c}, {a, 0, 0}, {0, b, 0}, {0, 0, -1});
        const double F = point_polygon_form_factor(x, n, rect);
        const double exact = corner_closed_form(a, b, c);
        EXPECT_NEAR(F, exact, 1e-10 * std::max(exact, 1e-2))
            << "a=" << a << " b=" << b << " c=" << c << " F=" << F << " exact=" << exact;
    }
    const auto unit = rectangle({0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1});
    EXPECT_NEAR(point_polygon_form_factor(x, n, unit), 0.138531605995, 1e-12);
}

TEST(Analytic, ParallelSquaresMatchHowellC11) {
    // Area-averaged, from the lower a × b rectangle (facing up) to the upper one at c.
    // The integrand is analytic over `from`: the degree-20 rule on 32² sub-triangles per
    // fan triangle is exact to rounding. Tabulated values carry 10 decimals (±5e-11).
    struct Case {
        double a, b, c, table;
    };
    for (const Case& k : {Case{1, 1, 1, 0.1998248957}, Case{1, 1.5, 0.5, 0.4755764365}}) {
        const auto from = rectangle({0, 0, 0}, {k.a, 0, 0}, {0, k.b, 0}, {0, 0, 1});
        const auto to = rectangle({0, 0, k.c}, {k.a, 0, 0}, {0, k.b, 0}, {0, 0, -1});
        const double F = polygon_polygon_form_factor(from, to);
        EXPECT_NEAR(F, k.table, 1e-10) << "a=" << k.a << " b=" << k.b << " c=" << k.c;
        EXPECT_NEAR(F, howell_c11(k.a, k.b, k.c), 1e-12)
            << "a=" << k.a << " b=" << k.b << " c=" << k.c << " F=" << F
            << " closed form=" << howell_c11(k.a, k.b, k.c);
    }
}

TEST(Analytic, PerpendicularRectanglesMatchHowellC14) {
    // Howell's C-14: l is the length of the common edge, w the extent of `from` and h
    // that of `to` perpendicular to it (F_{1→2}, surface 1 of width w). Common edge on
    // the x axis; `from` = [0,l] × [0,w] in the floor z = 0 facing up, `to` = [0,l] ×
    // [0,h] in the wall y = 0 facing +y. F(x → to) is not smooth up to the common edge
    // (on it x lies in the wall's plane), so uniform quadrature loses its spectral
    // accuracy: the error falls as m⁻² with m = 32 subdivisions per edge
    // (measured: 5.5e−10 and 2.1e−9 for the two cases), hence a tolerance of 5e−9 instead
    // of 1e−12.
    struct Case {
        double w, h, l, table;
    };
    for (const Case& k : {Case{1, 1, 1, 0.2000437761}, Case{2, 0.5, 1.5, 0.0870694427}}) {
        const auto from = rectangle({0, 0, 0}, {k.l, 0, 0}, {0, k.w, 0}, {0, 0, 1});
        const auto to = rectangle({0, 0, 0}, {k.l, 0, 0}, {0, 0, k.h}, {0, 1, 0});
        const double F = polygon_polygon_form_factor(from, to);
        const double exact = howell_c14(k.w, k.h, k.l);
        EXPECT_NEAR(exact, k.table, 5e-11) << "w=" << k.w << " h=" << k.h << " l=" << k.l;
        EXPECT_NEAR(F, exact, 5e-9) << "w=" << k.w << " h=" << k.h << " l=" << k.l
                                    << " F=" << F << " closed form=" << exact;
    }
}

TEST(Analytic, CubeFaceCentreToOtherFaces) {
    // The furnace scene: the unit cube, faces facing in; x at the bottom's centre.
    const Scene cube = builtin_scene("furnace");
    const Vec3 x{0.5, 0, 0.5}, n{0, 1, 0};
    double sum = 0.0;
    for (const Surface& face : cube.surfaces) {
        const double F = point_polygon_form_factor(x, n, face.vertices);
        sum += F;
        if (face.name == "bottom")
            EXPECT_EQ(F, 0.0) << "x lies in the bottom face's plane";
        else if (face.name == "top")
            EXPECT_NEAR(F, 0.2394564705, 1e-10) << face.name << " F=" << F;
        else
            EXPECT_NEAR(F, 0.1901358824, 1e-10) << face.name << " F=" << F;
    }
    EXPECT_NEAR(sum, 1.0, 1e-14);
}

TEST(Analytic, BackSideAndBehindGiveZero) {
    const auto down = rectangle({0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1});
    const Vec3 up{0, 0, 1};
    ASSERT_GT(point_polygon_form_factor({0.3, 0.4, 0}, up, down), 0.1);
    // x above the polygon: it sees the polygon's back.
    EXPECT_EQ(point_polygon_form_factor({0.3, 0.4, 2}, {0, 0, -1}, down), 0.0);
    // x in the polygon's plane.
    EXPECT_EQ(point_polygon_form_factor({3, 0.4, 1}, {-1, 0, 0}, down), 0.0);
    // The polygon faces x but lies behind x's tangent plane.
    EXPECT_EQ(point_polygon_form_factor({0.3, 0.4, 0}, {0, 0, -1}, down), 0.0);
    EXPECT_EQ(point_polygon_form_factor({0.3, 0.4, 0.9}, {0, 0, -1}, down), 0.0);
    // Reversed vertex order: the front now faces away from x (one-sided).
    EXPECT_EQ(point_polygon_form_factor({0.3, 0.4, 0}, up, reversed(down)), 0.0);
    // Fewer than three vertices.
    EXPECT_EQ(point_polygon_form_factor({0, 0, 0}, up, std::vector<Vec3>{{0, 0, 1}}),
              0.0);
}

TEST(Analytic, StraddlingPolygonIsClipped) {
    const Vec3 x{0, 0, 0}, up{0, 0, 1};
    // A wall y = 1 facing −y, spanning z ∈ [−1, 1]: x sees only its upper half, the
    // rectangle [−1, 2] × [0, 1].
    {
        const auto wall = rectangle({-1, 1, -1}, {3, 0, 0}, {0, 0, 2}, {0, -1, 0});
        const auto upper = rectangle({-1, 1, 0}, {3, 0, 0}, {0, 0, 1}, {0, -1, 0});
        const double F = point_polygon_form_factor(x, up, wall);
        const double F_clip = point_polygon_form_factor(x, up, upper);
        EXPECT_GT(F_clip, 0.05);
        EXPECT_NEAR(F, F_clip, 1e-14) << "F=" << F << " clipped by hand=" << F_clip;
    }
    // A tilted triangle in the plane x + y = 1, facing x, with one vertex below z = 0 and
    // two above; the visible part is a quadrilateral with corners on z = 0 at t = 1/3
    // and t = 1/4 along the edges from the low vertex a.
    {
        const Vec3 a{1, 0, -1}, b{0, 1, 2}, c{0.5, 0.5, 3};
        const std::vector<Vec3> tri = {a, c, b};
        ASSERT_GT(glm::dot(glm::cross(c - a, b - a), Vec3{-1, -1, 0}), 0.0) << "faces x";
        const Vec3 p_ab = a + (1.0 / 3.0) * (b - a);  // z = −1 + 3t = 0
        const Vec3 p_ac = a + 0.25 * (c - a);         // z = −1 + 4t = 0
        // The visible part, in the vertex order of `tri`.
        const std::vector<Vec3> quad = {p_ac, c, b, p_ab};
        const double F = point_polygon_form_factor(x, up, tri);
        const double F_clip = point_polygon_form_factor(x, up, quad);
        EXPECT_GT(F_clip, 0.01);
        EXPECT_NEAR(F, F_clip, 1e-14) << "F=" << F << " clipped by hand=" << F_clip;
        EXPECT_EQ(point_polygon_form_factor(x, up, reversed(tri)), 0.0);
    }
    // A large floor z = −1 (facing up) seen from the origin with the normal tilted by
    // α = 45° towards +y: x sees the part y > 1. An infinite plane at angle α to x's
    // tangent plane fills the projected half-disc less a half-ellipse of semi-axes 1 and
    // cos α, so F → (1 − cos α) / 2; the floor's missing far part is O(1/L).
    {
        const double alpha = kPi / 4;
        const Vec3 n{0, std::sin(alpha), std::cos(alpha)};
        const double limit = 0.5 * (1 - std::cos(alpha));
        for (double L : {1e2, 1e4, 1e6}) {
            const auto floor = rectangle({-L, -L, -1}, {2 * L, 0, 0}, {0, 2 * L, 0}, up);
            const double F = point_polygon_form_factor(x, n, floor);
            EXPECT_LT(F, limit) << "L=" << L;
            EXPECT_NEAR(F, limit, 2.0 / L)
                << "L=" << L << " F=" << F << " limit=" << limit;
        }
    }
}

TEST(Analytic, BasisFormFactorsSumToEmitterFormFactor) {
    // plates: surface 0 is the emitter (y = 1, facing down), surface 1 the receiver.
    const Scene plates = builtin_scene("plates");
    const auto& emitter = plates.surfaces[0].vertices;
    struct Receiver {
        Vec3 x, n;
    };
    const std::vector<Receiver> receivers = {
        {{0.5, 0, 0.5}, {0, 1, 0}},
        {{0.1, 0, 0.9}, {0, 1, 0}},
        {{1.7, 0.2, -0.4}, {0, 1, 0}},
        // tilted normals: x's tangent plane cuts the emitter and some elements
        {{0.5, 0.5, 0.5}, glm::normalize(Vec3{1, 0.5, 0})},
        {{1.2, 0.2, 0.5}, glm::normalize(Vec3{-1, 0.3, 0.2})},
        // close under the emitter: many elements near x
        {{0.3, 0.97, 0.6}, {0, 1, 0}},
    };
    for (int p = 0; p <= kMaxDegree; ++p) {
        const Mesh mesh = mesh_of("plates", p, 0.25);
        for (const Receiver& r : receivers) {
            const double exact = point_polygon_form_factor(r.x, r.n, emitter);
            ASSERT_GT(exact, 0.0);
            const double sum = basis_sum(r.x, r.n, mesh, 0);
            EXPECT_NEAR(sum, exact, 1e-9 * exact)
                << "p=" << p << " x=(" << r.x.x << "," << r.x.y << "," << r.x.z
                << ") sum=" << sum << " polygon=" << exact;
        }
    }
}

TEST(Analytic, BasisFormFactorsSumToTriangleFormFactorPerElement) {
    // Element by element, including elements cut by x's tangent plane.
    const Mesh mesh = mesh_of("plates", 2, 0.25);
    // x's tangent plane meets the emitter plane y = 1 on the line x = 0.25.
    const Vec3 x{0.5, 0.5, 0.5}, n = glm::normalize(Vec3{1, 0.5, 0});
    std::vector<double> F(static_cast<size_t>(mesh.nodes_per_element()));
    int straddling = 0;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        const auto& v = mesh.elements[e].vertices;
        const double exact = point_polygon_form_factor(x, n, v);
        point_element_basis_form_factors(x, n, mesh, e, F);
        double sum = 0.0;
        for (double f : F)
            sum += f;
        EXPECT_NEAR(sum, exact, 1e-9 * exact) << "element " << e;
        const double s0 = glm::dot(n, v[0] - x), s1 = glm::dot(n, v[1] - x),
                     s2 = glm::dot(n, v[2] - x);
        if (std::min({s0, s1, s2}) < 0 && std::max({s0, s1, s2}) > 0 && exact > 0)
            ++straddling;
    }
    EXPECT_GT(straddling, 0) << "the test should cover elements cut by the tangent plane";
}

TEST(Analytic, LinearBasisFormFactorsMatchBruteForce) {
    // Elements in front of x's tangent plane: the integrand is smooth on the element and
    // 16² sub-triangles × 8² points converge to rounding (measured ≲ 1.5e−14 relative).
    const Mesh mesh = mesh_of("plates", 1, 0.25);
    const Vec3 x{0.3, 0, 0.6}, n = glm::normalize(Vec3{0.1, 1, -0.2});
    std::vector<double> F(3);
    int checked = 0;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); e += 7) {
        if (mesh.elements[e].surface != 0)
            continue;
        point_element_basis_form_factors(x, n, mesh, e, F);
        const std::vector<double> ref = brute_force(x, n, mesh, e, 16, 8);
        for (int j = 0; j < 3; ++j)
            EXPECT_NEAR(F[j], ref[j], 1e-10 * std::abs(ref[j]))
                << "element " << e << " node " << j << " F=" << F[j]
                << " brute=" << ref[j];
        ++checked;
    }
    EXPECT_GT(checked, 3);
}

TEST(Analytic, ClippedBasisFormFactorsMatchBruteForce) {
    // x's tangent plane cuts the element along the line L1 = 1/2 (through the midpoints
    // of v1v2 and v1v3). That line is a lattice line of the brute force's even
    // subdivision, so its integrand is smooth (or zero) on every sub-triangle and it
    // converges to rounding; partition of unity alone would not notice wrong barycentrics
    // at the cut.
    for (int p : {1, 2}) {
        const Mesh mesh = mesh_of("plates", p, 0.25);
        const int e = 5;
        ASSERT_EQ(mesh.elements[e].surface, 0);
        const auto& v = mesh.elements[e].vertices;
        const Vec3 m12 = 0.5 * (v[0] + v[1]), m13 = 0.5 * (v[0] + v[2]);
        const Vec3 x = (v[0] + v[1] + v[2]) / 3.0 + Vec3{0.05, -0.3, 0.02};
        const Vec3 cut_normal = glm::normalize(glm::cross(m13 - m12, m12 - x));
        std::vector<double> F(static_cast<size_t>(mesh.nodes_per_element()));
        for (const Vec3& n : {cut_normal, -cut_normal}) {
            point_element_basis_form_factors(x, n, mesh, e, F);
            const std::vector<double> ref = brute_force(x, n, mesh, e, 16, 8);
            double scale = 0.0, sum = 0.0;
            for (double r : ref)
                scale += std::abs(r);
            for (double f : F)
                sum += f;
            ASSERT_GT(scale, 1e-5);  // both halves are seen
            for (size_t j = 0; j < F.size(); ++j)
                EXPECT_NEAR(F[j], ref[j], 1e-10 * scale)
                    << "p=" << p << " node " << j << " F=" << F[j] << " brute=" << ref[j];
            EXPECT_NEAR(sum, point_polygon_form_factor(x, n, v), 1e-9 * scale);
        }
    }
}

TEST(Analytic, FootOfPerpendicularWall) {
    // perpendicular: surface 0 the wall z = 0 (facing +z), surface 1 the floor y = 0;
    // they share the edge y = z = 0. x on the floor at distance δ from the wall: G peaks
    // on a patch of size ~δ around the foot of x, which the adaptive split resolves down
    // to δ ~ 1e−15 (kMaxDepth in analytic.cpp). Measured: Σ F_j within 6e−15 relative
    // of Lambert's value for every δ here, so the tolerance is the same 1e−9 as away
    // from the wall.
    const Scene scene = builtin_scene("perpendicular");
    const auto& wall = scene.surfaces[0].vertices;
    const Vec3 up{0, 1, 0};
    for (int p : {1, 2}) {
        const Mesh mesh = mesh_of("perpendicular", p, 0.25);
        // A mesh vertex on the shared edge, and a point between vertices.
        Vec3 vertex{0.5, 0, 0};
        double best = 1e300;
        for (const Element& el : mesh.elements)
            for (const Vec3& v : el.vertices)
                if (v.y == 0 && v.z == 0 && std::abs(v.x - 0.5) < best) {
                    best = std::abs(v.x - 0.5);
                    vertex = v;
                }
        for (const Vec3& foot : {vertex, Vec3{0.4321, 0, 0}})
            for (double delta : {1e-2, 1e-4, 1e-6, 1e-8, 1e-12}) {
                const Vec3 x = foot + Vec3{0, 0, delta};
                const double exact = point_polygon_form_factor(x, up, wall);
                const double sum = basis_sum(x, up, mesh, 0);
                EXPECT_TRUE(std::isfinite(sum));
                EXPECT_GT(exact, 0.3);
                EXPECT_LT(exact, 0.5);
                EXPECT_NEAR(sum, exact, 1e-9 * exact)
                    << "p=" << p << " foot.x=" << foot.x << " delta=" << delta
                    << " sum=" << sum << " polygon=" << exact;
            }
        // On the shared edge itself x lies in the wall's plane: cosθ_y = 0, F = 0.
        EXPECT_EQ(point_polygon_form_factor(vertex, up, wall), 0.0);
        EXPECT_EQ(basis_sum(vertex, up, mesh, 0), 0.0);
    }
}

TEST(Analytic, BasisFormFactorsCheckTheirArguments) {
    const Mesh mesh = mesh_of("plates", 1, 0.5);
    std::vector<double> F(2);
    EXPECT_THROW(point_element_basis_form_factors({0.5, 0, 0.5}, {0, 1, 0}, mesh, 0, F),
                 InternalError);
    F.resize(3);
    EXPECT_THROW(point_element_basis_form_factors({0.5, 0, 0.5}, {0, 1, 0}, mesh, -1, F),
                 InternalError);
    EXPECT_THROW(
        point_element_basis_form_factors({0.5, 0, 0.5}, {0, 1, 0}, mesh,
                                         static_cast<int>(mesh.elements.size()), F),
        InternalError);
}

}  // namespace
}  // namespace femrad
