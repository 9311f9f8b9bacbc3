// Tests of the hemicube and the differential-area-to-basis form factors
// [TM93, EQ 7, §4.1] against the exact values of docs/equations.md, "Hemicube".
#include <femrad/analytic.hpp>
#include <femrad/error.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/mesher.hpp>
#include <femrad/names.hpp>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <cmath>
#include <numeric>
#include <vector>

namespace femrad {
namespace {

Surface quad(std::string name, std::vector<Vec3> v, Rgb E = {0, 0, 0}) {
    return Surface{std::move(name), std::move(v), E, {0.5, 0.5, 0.5}};
}

Mesh mesh_of(const Scene& s, int p, double h) {
    UniformMeshOptions o;
    o.degree = p;
    o.max_edge = h;
    return uniform_mesh(s, o);
}

// Sum of an element row over the elements of one surface.
double surface_total(const Mesh& m, const SparseRow& row, int surface) {
    double t = 0.0;
    for (size_t k = 0; k < row.index.size(); ++k)
        if (m.elements[row.index[k]].surface == surface)
            t += row.value[k];
    return t;
}

int element_on(const Mesh& m, int surface) {
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e)
        if (m.elements[e].surface == surface)
            return e;
    return -1;
}

TEST(Hemicube, ExactCellFormFactorsSumToOne) {
    for (int N : {2, 10, 100, 314}) {
        const auto cells = hemicube_cells(N, CellFormFactors::kExact);
        EXPECT_NEAR(cells->total(), 1.0, 1e-12) << "N=" << N;
        EXPECT_EQ(cells->top.size(), static_cast<size_t>(N * N));
        EXPECT_EQ(cells->side.size(), static_cast<size_t>(N * N / 2));
    }
}

TEST(Hemicube, MidpointCellFormFactorsMatchThePaper) {
    // docs/equations.md, "Hemicube delta form factors": midpoint values sum to about
    // 1 + 0.542/N².
    const std::vector<std::pair<int, double>> expected = {
        {2, 1.1317684842}, {10, 1.0054603503}, {100, 1.0000542003}, {314, 1.0000054968}};
    for (auto [N, total] : expected)
        EXPECT_NEAR(hemicube_cells(N, CellFormFactors::kMidpoint)->total(), total, 1e-9)
            << "N=" << N;
}

TEST(Hemicube, FaceTotalsAreResolutionIndependent) {
    // docs/equations.md, "Hemicube delta form factors", gives 10 digits: top
    // 0.5541264240, each side 0.1114683940.
    const auto ref = hemicube_cells(314, CellFormFactors::kExact);
    EXPECT_NEAR(ref->top_total, 0.5541264240, 1e-10);
    EXPECT_NEAR(ref->side_total, 0.1114683940, 1e-10);
    // Exact cells tile each face, so its total does not depend on N.
    for (int N : {2, 10, 100}) {
        const auto c = hemicube_cells(N, CellFormFactors::kExact);
        EXPECT_NEAR(c->top_total, ref->top_total, 1e-12) << "N=" << N;
        EXPECT_NEAR(c->side_total, ref->side_total, 1e-12) << "N=" << N;
    }
}

// A bad N is a precondition: a job's is refused by check_parameters (check_test.cpp).
TEST(Hemicube, RejectsBadResolution) {
    for (int N : {0, 3, 2050, -4})
        EXPECT_THROW(hemicube_cells(N, CellFormFactors::kExact), InternalError) << N;
}

TEST(Hemicube, RotationIsSeededAndInRange) {
    EXPECT_EQ(hemicube_rotation(7, 3), hemicube_rotation(7, 3));
    EXPECT_NE(hemicube_rotation(7, 3), hemicube_rotation(7, 4));
    EXPECT_NE(hemicube_rotation(7, 3), hemicube_rotation(8, 3));
    for (std::uint64_t i = 0; i < 1000; ++i) {
        const double a = hemicube_rotation(1, i);
        EXPECT_GE(a, 0.0);
        EXPECT_LT(a, 2.0 * M_PI);
    }
}

// The closed forms and identities below hold for both hemicube kernels.
class EveryKernel : public testing::TestWithParam<HemicubeKernel> {
  protected:
    FormFactorOptions options() const {
        FormFactorOptions o;
        o.hemicube_kernel = GetParam();
        return o;
    }
};

// A receiver point below a small tilted emitter: the hemicube's error against the
// point-to-polygon formula, RMS over random rotations, must fall at least as N^-1.
TEST_P(EveryKernel, ErrorFallsWithResolution) {
    Scene s;
    s.surfaces.push_back(quad("floor", {{-2, 0, -2}, {-2, 0, 2}, {2, 0, 2}, {2, 0, -2}}));
    s.surfaces.push_back(quad(
        "emitter", {{0.3, 1.0, 0.2}, {0.9, 1.2, 0.2}, {0.9, 1.2, 0.9}, {0.3, 1.0, 0.9}}));
    const Mesh m = mesh_of(s, 0, 100.0);
    const int home = element_on(m, 0);
    const Vec3 x(0.1, 0.0, 0.1);
    const Vec3 eye = hemicube_eye(m, home, x);
    const double exact =
        point_polygon_form_factor(eye, {0, 1, 0}, s.surfaces[1].vertices);
    ASSERT_GT(exact, 0.01);

    std::vector<double> logN, logE;
    for (int N : {16, 32, 64, 128, 314}) {
        double sq = 0.0;
        const int trials = 24;
        for (int t = 0; t < trials; ++t) {
            FormFactorOptions o = options();
            o.resolution = N;
            o.seed = 1000 + t;  // fixed seeds: 24 independent rotations
            const FormFactorPoint pt{x, home};
            const auto rows = form_factor_rows(m, {&pt, 1}, o, true);
            const double F = surface_total(m, rows.element[0], 1);
            sq += (F - exact) * (F - exact);
        }
        const double rms = std::sqrt(sq / trials);
        logN.push_back(std::log(N));
        logE.push_back(std::log(rms));
    }
    // Least-squares slope of log RMS error against log N.
    const double n = static_cast<double>(logN.size());
    const double mx = std::accumulate(logN.begin(), logN.end(), 0.0) / n;
    const double my = std::accumulate(logE.begin(), logE.end(), 0.0) / n;
    double sxy = 0.0, sxx = 0.0;
    for (size_t k = 0; k < logN.size(); ++k) {
        sxy += (logN[k] - mx) * (logE[k] - my);
        sxx += (logN[k] - mx) * (logN[k] - mx);
    }
    EXPECT_LE(sxy / sxx, -1.0) << "RMS error at N=314: " << std::exp(logE.back());
}

TEST_P(EveryKernel, UnitCubeFaceCentre) {
    const Scene s = builtin_scene("furnace");
    const Mesh m = mesh_of(s, 0, 100.0);
    const FormFactorPoint pt{{0.5, 0.0, 0.5}, element_on(m, 0)};  // centre of the bottom
    FormFactorOptions o = options();
    o.resolution = 100;
    const auto rows = form_factor_rows(m, {&pt, 1}, o, true);
    EXPECT_NEAR(surface_total(m, rows.element[0], 1), 0.2394564705, 0.01 * 0.2394564705);
    for (int side = 2; side < 6; ++side)
        EXPECT_NEAR(surface_total(m, rows.element[0], side), 0.1901358824,
                    0.01 * 0.1901358824)
            << "side " << side;
    EXPECT_NEAR(rows.element[0].sum(), 1.0, 1e-12);
}

TEST_P(EveryKernel, FootOfALargeWallSeesHalf) {
    Scene s;
    s.surfaces.push_back(quad("floor", {{0, 0, 0}, {0, 0, 1}, {1, 0, 1}, {1, 0, 0}}));
    // A wall at x = 0, 1000 units high and 2000 wide, facing +x.
    s.surfaces.push_back(
        quad("wall", {{0, 0, -1000}, {0, 1000, -1000}, {0, 1000, 1000}, {0, 0, 1000}}));
    const Mesh m = mesh_of(s, 0, 1e4);
    const int home = element_on(m, 0);
    for (double offset : {1e-3, 1e-6, 0.0}) {
        const FormFactorPoint pt{{offset, 0.0, 0.5}, home};
        FormFactorOptions o = options();
        o.resolution = 100;
        o.rotation = HemicubeRotation::kNone;
        const auto r0 = form_factor_rows(m, {&pt, 1}, o, true);
        EXPECT_NEAR(surface_total(m, r0.element[0], 1), 0.5, 1e-6) << "offset " << offset;
        o.rotation = HemicubeRotation::kRandom;
        const auto r1 = form_factor_rows(m, {&pt, 1}, o, true);
        EXPECT_NEAR(surface_total(m, r1.element[0], 1), 0.5, 0.01) << "offset " << offset;
    }
}

TEST_P(EveryKernel, ClosedBoxRowsSumToOneAtEveryNode) {
    const Scene s = builtin_scene("furnace");
    for (int p = 0; p <= 3; ++p) {
        const Mesh m = mesh_of(s, p, 0.5);
        const auto points = node_points(m);
        FormFactorOptions o = options();
        o.resolution = 50;
        const auto rows = form_factor_rows(m, points, o);
        double worst = 0.0;
        for (const SparseRow& r : rows.basis)
            worst = std::max(worst, std::abs(r.sum() - 1.0));
        EXPECT_LT(worst, 1e-9) << "p=" << p << " (" << points.size() << " nodes)";
    }
}

TEST_P(EveryKernel, BasisRowsSumToTheElementRow) {
    const Scene s = builtin_scene("fig1");
    for (int p = 0; p <= 3; ++p) {
        const Mesh m = mesh_of(s, p, 0.3);
        std::vector<FormFactorPoint> points = node_points(m);
        points.resize(std::min<size_t>(points.size(), 40));
        FormFactorOptions o = options();
        o.resolution = 64;
        const auto rows = form_factor_rows(m, points, o, true);
        for (size_t i = 0; i < points.size(); ++i)
            EXPECT_NEAR(rows.basis[i].sum(), rows.element[i].sum(), 1e-12)
                << "p=" << p << " point " << i;
    }
}

Scene plates_with(std::optional<double> blocker_height) {
    Scene s = builtin_scene("plates");
    if (blocker_height) {
        // A 3 × 3 square facing down (toward the receiver), centred over the plates.
        const double y = *blocker_height;
        s.surfaces.push_back(
            quad("blocker", {{-1, y, -1}, {2, y, -1}, {2, y, 2}, {-1, y, 2}}));
    }
    return s;
}

TEST_P(EveryKernel, BlockerBetweenRemovesTheEmitter) {
    const Scene open = plates_with(std::nullopt), blocked = plates_with(0.5);
    ASSERT_LT(polygon_frame(blocked.surfaces[2].vertices).normal.y, 0.0);
    const Mesh m0 = mesh_of(open, 1, 0.5), m1 = mesh_of(blocked, 1, 0.5);
    const FormFactorPoint pt{{0.4, 0.0, 0.6}, element_on(m0, 1)};
    ASSERT_EQ(element_on(m0, 1), element_on(m1, 1));
    FormFactorOptions o = options();
    const auto r0 = form_factor_rows(m0, {&pt, 1}, o, true);
    const auto r1 = form_factor_rows(m1, {&pt, 1}, o, true);
    EXPECT_GT(surface_total(m0, r0.element[0], 0), 0.1);
    EXPECT_EQ(surface_total(m1, r1.element[0], 0), 0.0);
    EXPECT_GT(surface_total(m1, r1.element[0], 2), 0.5);
}

TEST_P(EveryKernel, BlockerBehindTheEmitterChangesNothing) {
    const Scene open = plates_with(std::nullopt), behind = plates_with(2.0);
    const Mesh m0 = mesh_of(open, 2, 0.5), m1 = mesh_of(behind, 2, 0.5);
    const FormFactorPoint pt{{0.4, 0.0, 0.6}, element_on(m0, 1)};
    FormFactorOptions o = options();
    const auto r0 = form_factor_rows(m0, {&pt, 1}, o);
    const auto r1 = form_factor_rows(m1, {&pt, 1}, o);
    // Emitter nodes come first in both meshes (surface 0): identical entries.
    const int emitter_nodes = static_cast<int>(std::count_if(
        m0.nodes.begin(), m0.nodes.end(), [](const Node& n) { return n.surface == 0; }));
    std::vector<std::pair<int, double>> e0, e1;
    for (size_t k = 0; k < r0.basis[0].index.size(); ++k)
        if (r0.basis[0].index[k] < emitter_nodes)
            e0.push_back({r0.basis[0].index[k], r0.basis[0].value[k]});
    for (size_t k = 0; k < r1.basis[0].index.size(); ++k)
        if (r1.basis[0].index[k] < emitter_nodes)
            e1.push_back({r1.basis[0].index[k], r1.basis[0].value[k]});
    EXPECT_FALSE(e0.empty());
    // Equal up to the order of summation: runs of emitter cells are split where the
    // blocker shows beside the emitter, which can move the last bit.
    ASSERT_EQ(e0.size(), e1.size());
    for (size_t k = 0; k < e0.size(); ++k) {
        EXPECT_EQ(e0[k].first, e1[k].first);
        EXPECT_NEAR(e0[k].second, e1[k].second, 1e-15) << "node " << e0[k].first;
    }
}

TEST_P(EveryKernel, DeterministicForSeedAndThreads) {
    const Mesh m = mesh_of(builtin_scene("cornell"), 2, 120.0);
    const auto points = node_points(m);
    FormFactorOptions o = options();
    o.resolution = 32;
    o.seed = 42;
    o.threads = 1;
    const auto a = form_factor_rows(m, points, o);
    const auto b = form_factor_rows(m, points, o);
    o.threads = 2;
    const auto c = form_factor_rows(m, points, o);
    o.seed = 43;
    const auto d = form_factor_rows(m, points, o);
    bool any_differs = false;
    for (size_t i = 0; i < points.size(); ++i) {
        EXPECT_EQ(a.basis[i].index, b.basis[i].index);
        EXPECT_EQ(a.basis[i].value, b.basis[i].value);
        EXPECT_EQ(a.basis[i].index, c.basis[i].index);
        EXPECT_EQ(a.basis[i].value, c.basis[i].value);
        any_differs = any_differs || a.basis[i].value != d.basis[i].value;
    }
    EXPECT_TRUE(any_differs) << "another seed must turn the hemicubes";
}

TEST(Hemicube, CancelStopsTheComputation) {
    const Mesh m = mesh_of(builtin_scene("cornell"), 1, 60.0);
    const auto points = node_points(m);
    std::atomic<bool> cancel{true};
    FormFactorHooks hooks;
    hooks.cancel = &cancel;
    EXPECT_THROW(form_factor_rows(m, points, {}, false, hooks), Cancelled);
}

INSTANTIATE_TEST_SUITE_P(Hemicube, EveryKernel,
                         testing::Values(HemicubeKernel::kRaster,
                                         HemicubeKernel::kRaycast),
                         [](const testing::TestParamInfo<HemicubeKernel>& info) {
                             return std::string(to_string(info.param));
                         });

}  // namespace
}  // namespace femrad
