// The ray-cast hemicube kernel against the rasterizer (docs/formfactors.md, "Kernels").
//
// Both kernels find, through every cell centre, the nearest element by the same exact
// tests (the ray caster's hits are decided in double precision, Embree only proposes
// candidates), so their rows must agree to rounding: on every built-in scene and degree,
// and on closed solids with creases of any dihedral angle, moved anywhere and scaled by
// any power of two. With either kernel the rows of a closed solid sum to 1. Families
// are drawn from fixed seeds; FEMRAD_PROPERTY_SCALE multiplies their members.
#include <femrad/formfactor.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/names.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <sstream>

namespace femrad {
namespace {

constexpr double kPi = std::numbers::pi;

// Σ |a_e − b_e| over the union of two sparse rows' indices.
double l1_difference(const SparseRow& a, const SparseRow& b) {
    double d = 0.0;
    size_t i = 0, j = 0;
    while (i < a.index.size() || j < b.index.size()) {
        if (j == b.index.size() || (i < a.index.size() && a.index[i] < b.index[j]))
            d += std::abs(a.value[i++]);
        else if (i == a.index.size() || b.index[j] < a.index[i])
            d += std::abs(b.value[j++]);
        else
            d += std::abs(a.value[i++] - b.value[j++]);
    }
    return d;
}

struct Comparison {
    double worst_basis = 0.0, worst_element = 0.0;  // largest L1 row difference
    size_t rows = 0;
};

// Both kernels' rows at `points`, compared.
Comparison compare_kernels(const Mesh& mesh, const std::vector<FormFactorPoint>& points,
                           FormFactorOptions o) {
    o.hemicube_kernel = HemicubeKernel::kRaster;
    const FormFactorRows raster = form_factor_rows(mesh, points, o, true);
    o.hemicube_kernel = HemicubeKernel::kRaycast;
    const FormFactorRows rays = form_factor_rows(mesh, points, o, true);
    Comparison c;
    c.rows = points.size();
    for (size_t i = 0; i < points.size(); ++i) {
        c.worst_basis =
            std::max(c.worst_basis, l1_difference(raster.basis[i], rays.basis[i]));
        c.worst_element =
            std::max(c.worst_element, l1_difference(raster.element[i], rays.element[i]));
    }
    return c;
}

// Every node, and `extra` random points inside random elements.
std::vector<FormFactorPoint> points_of(const Mesh& mesh, int extra, std::mt19937_64& rng,
                                       size_t max_nodes = 200) {
    std::vector<FormFactorPoint> nodes = node_points(mesh), points;
    const size_t stride = std::max<size_t>(1, nodes.size() / max_nodes);
    for (size_t i = 0; i < nodes.size(); i += stride)
        points.push_back(nodes[i]);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::uniform_int_distribution<int> pick(0,
                                            static_cast<int>(mesh.elements.size()) - 1);
    for (int k = 0; k < extra; ++k) {
        const int e = pick(rng);
        double a = u(rng), b = u(rng);
        if (a + b > 1.0) {
            a = 1.0 - a;
            b = 1.0 - b;
        }
        const auto& v = mesh.elements[e].vertices;
        points.push_back({v[0] + a * (v[1] - v[0]) + b * (v[2] - v[0]), e});
    }
    return points;
}

TEST(Raycast, RowsEqualTheRasterizersOnEveryBuiltinScene) {
    std::mt19937_64 rng(20261220);
    for (const BuiltinSceneInfo& info : builtin_scenes())
        for (int p = 0; p <= 3; ++p) {
            UniformMeshOptions mo;
            mo.degree = p;
            mo.target_elements = 400;
            const Mesh mesh = uniform_mesh(builtin_scene(info.name), mo);
            FormFactorOptions o;
            o.resolution = 48;
            o.seed = 7 + p;
            const Comparison c = compare_kernels(mesh, points_of(mesh, 40, rng), o);
            // Rows sum to at most 1: a difference of 1e-9 is far below one cell
            // (ΔF ≈ 4/(πN²) ≈ 5e-4 at N = 48) seen differently.
            EXPECT_LT(c.worst_basis, 1e-9) << info.name << " p=" << p;
            EXPECT_LT(c.worst_element, 1e-9) << info.name << " p=" << p;
        }
}

// Closed solids of every kind, scaled by 2^k (|k| ≤ 60) and moved by up to 1000 times
// their size: both kernels give the same rows, and every node's row sums to 1 (the
// exact cells' total is 1 to 1e-12, and every cell sees a face's front). A solve first
// moves any scene to a frame of unit size (so its kernels never meet coordinates whose
// products underflow); there the furnace identity B = E/(1 − ρ) holds with the ray
// caster at any scale 2^k, |k| ≤ 900.
TEST(Raycast, ClosedSolidsAnywhereAtAnyScale) {
    std::mt19937_64 rng(1993);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int m = 0; m < test::members(12); ++m) {
        std::string what;
        std::vector<test::Polygon> faces = test::random_solid(rng, what);
        const int k = std::uniform_int_distribution<int>(-60, 60)(rng);
        const double scale = std::ldexp(1.0, k);
        const Vec3 shift = 1000.0 * scale * Vec3(u(rng), u(rng), u(rng));
        Scene s;
        for (size_t f = 0; f < faces.size(); ++f) {
            Surface surface{"face " + std::to_string(f), {}, {1, 1, 1}, {0.5, 0.5, 0.5}};
            for (const Vec3& v : faces[f])
                surface.vertices.push_back(v * scale + shift);
            s.surfaces.push_back(std::move(surface));
        }
        UniformMeshOptions mo;
        mo.degree = std::uniform_int_distribution<int>(0, 3)(rng);
        mo.max_edge = 0.4 * scale;
        const Mesh mesh = uniform_mesh(s, mo);
        FormFactorOptions o;
        o.resolution = 2 * std::uniform_int_distribution<int>(4, 32)(rng);
        o.seed = static_cast<std::uint64_t>(m);
        const std::vector<FormFactorPoint> points = points_of(mesh, 20, rng);
        std::ostringstream where;
        where << what << " ×2^" << k << ", p=" << mo.degree << ", N=" << o.resolution;
        const Comparison c = compare_kernels(mesh, points, o);
        EXPECT_LT(c.worst_basis, 1e-9) << where.str();
        EXPECT_LT(c.worst_element, 1e-9) << where.str();
        o.hemicube_kernel = HemicubeKernel::kRaycast;
        const FormFactorRows rows = form_factor_rows(mesh, points, o);
        double worst = 0.0;
        for (const SparseRow& r : rows.basis)
            worst = std::max(worst, std::abs(r.sum() - 1.0));
        EXPECT_LT(worst, 1e-12) << where.str();

        const int K = std::uniform_int_distribution<int>(-900, 900)(rng);
        JobSpec job;
        job.scene = s;
        for (Surface& surface : job.scene.surfaces)
            for (Vec3& v : surface.vertices)
                v = (v - shift) / scale * std::ldexp(1.0, K);
        job.max_edge = 0.4 * std::ldexp(1.0, K);
        job.degree = mo.degree;
        job.method = m % 2 ? Method::kGalerkin : Method::kCollocation;
        job.form_factors.resolution = o.resolution;
        job.form_factors.hemicube_kernel = HemicubeKernel::kRaycast;
        job.solver.tolerance = 1e-13;
        const Result r = test::run(job);
        double furnace = 0.0;
        for (const NodeResult& n : r.nodes)
            furnace = std::max(furnace, std::abs(n.radiosity[0] - 2.0) / 2.0);  // ρ = ½
        EXPECT_LT(furnace, 1e-9)
            << what << " ×2^" << K << ", p=" << mo.degree << " " << to_string(job.method);
    }
}

// Whole solves: the same radiosity from either kernel on the Cornell box and fig1
// (rows equal to rounding give solutions equal to rounding), and the kernel reported.
TEST(Raycast, SolvesEqualTheRasterizers) {
    for (const char* name : {"cornell", "fig1"})
        for (Method method : {Method::kCollocation, Method::kGalerkin}) {
            JobSpec job;
            job.scene = builtin_scene(name);
            job.target_elements = 300;
            job.degree = 2;
            job.method = method;
            job.form_factors.resolution = 40;
            job.solver.tolerance = 1e-12;
            job.form_factors.hemicube_kernel = HemicubeKernel::kRaster;
            const Result a = test::run(job);
            job.form_factors.hemicube_kernel = HemicubeKernel::kRaycast;
            const Result b = test::run(job);
            ASSERT_EQ(a.hemicube_kernel, HemicubeKernel::kRaster);
            ASSERT_EQ(b.hemicube_kernel, HemicubeKernel::kRaycast);
            ASSERT_EQ(a.nodes.size(), b.nodes.size());
            double worst = 0.0, largest = 0.0;
            for (size_t i = 0; i < a.nodes.size(); ++i)
                for (int ch = 0; ch < 3; ++ch) {
                    worst = std::max(worst, std::abs(a.nodes[i].radiosity[ch] -
                                                     b.nodes[i].radiosity[ch]));
                    largest = std::max(largest, std::abs(a.nodes[i].radiosity[ch]));
                }
            EXPECT_LT(worst, 1e-9 * largest) << name << " " << to_string(method);
        }
}

TEST(Raycast, AutoChoosesByTheMeasuredCrossover) {
    // The measured points (docs/performance.md, "Kernels").
    for (auto [N, crossover] : {std::pair{32, 2'500}, {100, 80'000}, {200, 250'000}}) {
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kAuto, crossover * 9 / 10, N),
                  HemicubeKernel::kRaster)
            << N;
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kAuto, crossover * 11 / 10, N),
                  HemicubeKernel::kRaycast)
            << N;
    }
    // The crossover grows with N: a mesh the ray caster is chosen for at some N is
    // ray cast at every smaller N.
    for (std::size_t e : {100u, 5'000u, 60'000u, 1'000'000u}) {
        bool raycast = true;
        for (int N = kMinHemicubeResolution; N <= kMaxHemicubeResolution; N += 2) {
            const bool now = choose_hemicube_kernel(HemicubeKernel::kAuto, e, N) ==
                             HemicubeKernel::kRaycast;
            EXPECT_TRUE(raycast || !now) << e << " elements, N=" << N;
            raycast = now;
        }
    }
    // Explicit kernels are kept; kAuto is the rasterizer on small meshes and the ray
    // caster on large ones, at every resolution.
    for (int N : {kMinHemicubeResolution, 100, kMaxHemicubeResolution}) {
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kRaster, 10'000'000, N),
                  HemicubeKernel::kRaster);
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kRaycast, 1, N),
                  HemicubeKernel::kRaycast);
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kAuto, 10, N),
                  HemicubeKernel::kRaster);
        EXPECT_EQ(choose_hemicube_kernel(HemicubeKernel::kAuto, 100'000'000, N),
                  HemicubeKernel::kRaycast);
    }
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.target_elements = 100;
    EXPECT_EQ(test::run(job).hemicube_kernel, HemicubeKernel::kRaster);
    job.form_factors.kernel = FormFactorKernel::kAnalytic;
    EXPECT_FALSE(test::run(job).hemicube_kernel.has_value());
}

}  // namespace
}  // namespace femrad
