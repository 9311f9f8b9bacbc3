// Property tests over families of closed solids and open wedges: creases of every
// dihedral angle must not change the answer (docs/formfactors.md, "Where the eye sits").
//
// Furnace identity [docs/equations.md, "Closed scenes"]: inside any closed solid whose
// faces all point inward, with uniform E and ρ, B = E/(1 − ρ) exactly, whatever the
// shape, for every degree and method whose form-factor rows sum to 1. Each family is
// drawn from a fixed seed; FEMRAD_PROPERTY_SCALE (default 1) multiplies the number of
// members (the `slow` CTest variant runs 8×).
#include <femrad/analytic.hpp>
#include <femrad/job.hpp>
#include <femrad/names.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numbers>
#include <random>
#include <sstream>

namespace femrad {
namespace {

using test::convex_hull;
using test::members;
using test::newell;
using test::Polygon;
using test::prism;

using test::no_progress;

constexpr double kPi = std::numbers::pi;

// The largest dihedral angle below 180° that any two faces sharing an edge make inside
// the solid, and the smallest (degrees).
std::pair<double, double> interior_dihedral_range(const std::vector<Polygon>& faces) {
    double lo = 180.0, hi = 0.0;
    for (size_t i = 0; i < faces.size(); ++i)
        for (size_t j = i + 1; j < faces.size(); ++j) {
            int shared = 0;
            for (const Vec3& a : faces[i])
                for (const Vec3& b : faces[j])
                    shared += glm::length(a - b) < 1e-12;
            if (shared < 2)
                continue;
            // Inward normals n_i, n_j: the interior angle is π − angle(n_i, n_j).
            const double c =
                std::clamp(glm::dot(newell(faces[i]), newell(faces[j])), -1.0, 1.0);
            const double theta = 180.0 - std::acos(c) * 180.0 / kPi;
            lo = std::min(lo, theta);
            hi = std::max(hi, theta);
        }
    return {lo, hi};
}

Scene furnace_scene(const std::vector<Polygon>& faces, double rho) {
    Scene s;
    s.name = "closed solid";
    for (size_t i = 0; i < faces.size(); ++i) {
        Surface f;
        f.name = "face " + std::to_string(i);
        f.vertices = faces[i];
        f.emission = {1.0, 1.0, 1.0};
        f.reflectance = {rho, rho, rho};
        s.surfaces.push_back(std::move(f));
    }
    return s;
}

// Solves the furnace in every degree and method; returns the worst relative error.
void expect_furnace(const std::vector<Polygon>& faces, double size,
                    const std::string& what) {
    const double rho = 0.9, exact = 1.0 / (1.0 - rho);
    const auto [lo, hi] = interior_dihedral_range(faces);
    for (HemicubeKernel kernel : {HemicubeKernel::kRaster, HemicubeKernel::kRaycast})
        for (int p = 0; p <= 3; ++p)
            for (Method method : {Method::kCollocation, Method::kGalerkin}) {
                JobSpec job;
                job.scene = furnace_scene(faces, rho);
                job.form_factors.hemicube_kernel = kernel;
                job.max_edge = 0.45 * size;
                job.degree = p;
                job.method = method;
                job.form_factors.resolution = 16;
                job.solver.tolerance = 1e-12;
                job.solver.max_iterations = 100000;
                CancelToken cancel;
                const Result r = solve(job, no_progress(), cancel);
                double worst = 0.0;
                Vec3 where(0.0);
                for (const NodeResult& n : r.nodes) {
                    const double e = std::abs(n.radiosity[0] - exact) / exact;
                    if (e > worst) {
                        worst = e;
                        where = n.position;
                    }
                }
                EXPECT_LT(worst, 1e-6)
                    << what << ": " << to_string(kernel) << ", p=" << p << " "
                    << (method == Method::kGalerkin ? "galerkin" : "collocation")
                    << ", interior dihedral angles " << lo << "°–" << hi
                    << "°, worst node at (" << where.x << ", " << where.y << ", "
                    << where.z << ")";
            }
}

// The identity on random convex polyhedra: hulls of 5 to 9 random points.
TEST(Creases, FurnaceOnRandomConvexPolyhedra) {
    std::mt19937_64 rng(20261217);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_int_distribution<int> count(5, 9);
    for (int m = 0; m < members(3); ++m) {
        std::vector<Vec3> pts(count(rng));
        for (Vec3& p : pts)
            p = Vec3(u(rng), u(rng), 0.6 * u(rng));  // flattened: sharper edges
        const auto faces = convex_hull(pts);
        ASSERT_GE(faces.size(), 4u);
        expect_furnace(faces, 2.0, "convex hull " + std::to_string(m));
    }
}

// Parallelogram prisms with a vertical edge of every angle from 5° to 175°, their
// extrusion tilted so that the sides meet the base at other angles too.
TEST(Creases, FurnaceOnPrismsFrom5To175Degrees) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> angles = {5.0, 45.0, 175.0};
    for (int m = 0; m < members(3); ++m)
        angles.push_back(5.0 + 170.0 * u(rng));
    for (double deg : angles) {
        const double t = deg * kPi / 180.0;
        const double a = 0.6 + 0.8 * u(rng), b = 0.6 + 0.8 * u(rng);
        const std::vector<Vec3> base = {Vec3(0, 0, 0), Vec3(a, 0, 0),
                                        Vec3(a + b * std::cos(t), b * std::sin(t), 0),
                                        Vec3(b * std::cos(t), b * std::sin(t), 0)};
        const Vec3 axis(0.4 * (u(rng) - 0.5), 0.4 * (u(rng) - 0.5), 0.5 + u(rng));
        std::ostringstream what;
        what << "prism with a " << deg << "° edge";
        expect_furnace(prism(base, axis), std::max(a, b), what.str());
    }
}

// Tetrahedra: random ones, and ones built around an edge of a chosen dihedral angle.
TEST(Creases, FurnaceOnTetrahedra) {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> angles = {5.0, 175.0};
    for (int m = 0; m < members(3); ++m)
        angles.push_back(5.0 + 170.0 * u(rng));
    for (double deg : angles) {
        // Edge from (0,0,0) to (0,0,1); the two other vertices at angle `deg` apart
        // about it, at random heights along it.
        const double t = deg * kPi / 180.0;
        const double r1 = 0.5 + u(rng), r2 = 0.5 + u(rng);
        const std::vector<Vec3> v = {
            Vec3(0, 0, 0), Vec3(0, 0, 1), Vec3(r1, 0, 0.2 + 0.6 * u(rng)),
            Vec3(r2 * std::cos(t), r2 * std::sin(t), 0.2 + 0.6 * u(rng))};
        std::ostringstream what;
        what << "tetrahedron with a " << deg << "° edge";
        expect_furnace(convex_hull(v), 1.0, what.str());
    }
    for (int m = 0; m < members(2); ++m) {
        std::vector<Vec3> v(4);
        for (Vec3& p : v)
            p = Vec3(u(rng), u(rng), u(rng));
        expect_furnace(convex_hull(v), 1.0, "random tetrahedron " + std::to_string(m));
    }
}

// A non-convex closed solid: a prism over a random star polygon, whose vertices
// alternate between acute crests and reflex notches (some faces then hide others).
TEST(Creases, FurnaceOnStarPrisms) {
    std::mt19937_64 rng(13);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int m = 0; m < members(2); ++m) {
        const int points = 4 + m % 3;
        std::vector<Vec3> base;
        for (int k = 0; k < 2 * points; ++k) {
            const double phi = 2.0 * kPi * (k + 0.3 * (u(rng) - 0.5)) / (2 * points);
            const double r = k % 2 == 0 ? 1.0 + 0.3 * u(rng) : 0.25 + 0.2 * u(rng);
            base.push_back(Vec3(r * std::cos(phi), r * std::sin(phi), 0.0));
        }
        expect_furnace(prism(base, Vec3(0.1, -0.1, 0.7 + 0.5 * u(rng))), 1.0,
                       "star prism " + std::to_string(m));
    }
}

// An open wedge of two unit plates sharing an edge at 2° to 20°: a black emitter (E = 1)
// and a receiver with E = 0.2, ρ = 0.5, so the receiver's exact radiosity at a node x is
// E + ρ F(x → emitter) (partition of unity [TM93, EQ 7]), with Lambert's formula for F
// evaluated at the point the hemicube looks from. The nodes on the shared edge are the
// ones a misplaced eye gets wrong.
TEST(Creases, OpenWedgeMatchesLambertsFormula) {
    for (double deg : {2.0, 5.0, 10.0, 15.0, 20.0}) {
        const double t = deg * kPi / 180.0;
        Scene s;
        Surface receiver, emitter;
        receiver.name = "receiver";
        receiver.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0)};
        receiver.emission = {0.2, 0.2, 0.2};
        receiver.reflectance = {0.5, 0.5, 0.5};
        emitter.name = "emitter";
        emitter.vertices = {Vec3(0, 0, 0), Vec3(0, std::cos(t), std::sin(t)),
                            Vec3(1, std::cos(t), std::sin(t)), Vec3(1, 0, 0)};
        emitter.emission = {1.0, 1.0, 1.0};
        s.surfaces = {receiver, emitter};
        for (int p = 1; p <= 3; ++p) {
            JobSpec job;
            job.scene = s;
            job.max_edge = 0.3;
            job.degree = p;
            job.form_factors.resolution = 256;
            job.solver.tolerance = 1e-12;
            CancelToken cancel;
            const Result r = solve(job, no_progress(), cancel);
            double worst = 0.0, worst_edge = 0.0;
            for (size_t i = 0; i < r.nodes.size(); ++i) {
                const NodeResult& n = r.nodes[i];
                if (n.surface != 0)
                    continue;
                // At the wedge's corners F(x) has a different limit from each direction:
                // the oracle takes the one from inside the node's first element, a step
                // of 1e-7 toward its centroid, within the receiver's plane.
                const Element& home =
                    r.mesh.elements[r.mesh.elements_of(static_cast<int>(i)).front()];
                const Vec3 centroid =
                    (home.vertices[0] + home.vertices[1] + home.vertices[2]) / 3.0;
                const double exact =
                    0.2 + 0.5 * point_polygon_form_factor(
                                    n.position + 1e-7 * (centroid - n.position),
                                    Vec3(0, 0, 1), emitter.vertices);
                const double e = std::abs(n.radiosity[0] - exact) / exact;
                worst = std::max(worst, e);
                if (n.position.y < 1e-12)
                    worst_edge = std::max(worst_edge, e);
            }
            // The hemicube's own sampling error at N = 256 is a few 1e-4 here.
            EXPECT_LT(worst, 3e-3)
                << deg << "° wedge, p=" << p << " (edge nodes " << worst_edge << ")";
        }
    }
}

}  // namespace
}  // namespace femrad
