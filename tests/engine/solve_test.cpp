// Tests of assembly, the solvers and solve() against exact radiosity values
// (docs/equations.md, "Exact oracles for tests" and "Convergence to expect").
#include <femrad/analytic.hpp>
#include <femrad/assembly.hpp>
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>

#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <chrono>
#include <cmath>
#include <numeric>
#include <thread>

namespace femrad {
namespace {

using test::furnace;
using test::no_progress;
using test::run;

double max_relative_error(const Result& r, double exact) {
    double worst = 0.0;
    for (const NodeResult& n : r.nodes)
        for (int c = 0; c < 3; ++c)
            worst = std::max(worst, std::abs(n.radiosity[c] - exact) / exact);
    return worst;
}

// [docs/equations.md, "Closed scenes"] Uniform E and ρ: B = E/(1 − ρ) exactly, for
// every degree and method whose form-factor rows sum to 1.
TEST(Solve, FurnaceIsExactForEveryDegreeAndMethod) {
    for (double rho : {0.0, 0.5, 0.99, 0.999})
        for (int p = 0; p <= 3; ++p)
            for (Method method : {Method::kCollocation, Method::kGalerkin}) {
                JobSpec job;
                job.scene = furnace(rho);
                job.max_edge = 0.75;
                job.degree = p;
                job.method = method;
                job.precision = method == Method::kGalerkin ? std::max(p, 1) : 0;
                job.form_factors.resolution = 16;
                // The relative residual cannot fall much below ε·cond ≈ 1e-16/(1 − ρ).
                job.solver.tolerance = 1e-12;
                job.solver.max_iterations = 100000;
                const Result r = run(job);
                EXPECT_TRUE(r.solver.converged) << "rho=" << rho << " p=" << p;
                EXPECT_LT(max_relative_error(r, 1.0 / (1.0 - rho)), 1e-9)
                    << "rho=" << rho << " p=" << p << " method "
                    << (method == Method::kGalerkin ? "galerkin" : "collocation")
                    << " solver " << r.solver.name << " iterations "
                    << r.solver.iterations;
            }
}

TEST(Solve, GalerkinBelowTheDegreeIsWarnedAbout) {
    JobSpec job;
    job.scene = furnace(0.5);
    job.max_edge = 0.75;
    job.degree = 3;
    job.method = Method::kGalerkin;
    job.precision = 1;
    job.form_factors.resolution = 16;
    job.solver.tolerance = 1e-12;
    const Result r = run(job);
    bool warned = false;
    for (const auto& w : r.warnings)
        warned = warned || w.field == JobField::kPrecision;
    EXPECT_TRUE(warned);
    // The constant is no longer reproduced; by how much is printed for the record.
    const double err = max_relative_error(r, 2.0);
    std::cout << "furnace rho=0.5, p=3, Galerkin precision 1: max relative error " << err
              << "\n";
    EXPECT_GT(err, 1e-6);
}

// The receiver of `plates` (ρ = 0.5 under a black emitter with E = 1) has the exact
// radiosity B(x) = ρ E F(x → emitter).
double plates_exact(const Scene& s, const Vec3& x) {
    return 0.5 * point_polygon_form_factor(x, {0, 1, 0}, s.surfaces[0].vertices);
}

// RMS of B̃ − B over a centred grid of the receiver (EQ 10's metric on one surface).
double receiver_rms_error(const Scene& s, const Result& r) {
    const int receiver = 1, samples = 40;
    double sq = 0.0;
    int count = 0;
    for (int e = 0; e < static_cast<int>(r.mesh.elements.size()); ++e) {
        if (r.mesh.elements[e].surface != receiver)
            continue;
        // Sample each element on a barycentric grid weighted equally per area.
        const int m = std::max(
            2, samples / static_cast<int>(
                             std::sqrt(static_cast<double>(r.mesh.elements.size()))));
        for (int i = 0; i < m; ++i)
            for (int j = 0; i + j < m; ++j) {
                const std::array<double, 3> L = {(i + 1.0 / 3) / m, (j + 1.0 / 3) / m,
                                                 1.0 - (i + j + 2.0 / 3) / m};
                const Vec3 x = r.mesh.point(e, L);
                const double d =
                    reconstruct(r.mesh, r.nodes, e, L)[2] - plates_exact(s, x);
                sq += d * d * r.mesh.elements[e].area;
                ++count;
            }
    }
    (void)count;
    return std::sqrt(sq);  // the receiver has unit area
}

TEST(Solve, PlatesCollocationNodesMatchTheOracle) {
    const Scene s = builtin_scene("plates");
    for (int p = 0; p <= 3; ++p) {
        JobSpec job;
        job.scene = s;
        job.degree = p;
        job.max_edge = 0.4;
        job.form_factors.kernel = FormFactorKernel::kAnalytic;
        job.solver.tolerance = 1e-13;
        const Result r = run(job);
        double worst = 0.0;
        for (const NodeResult& n : r.nodes)
            if (n.surface == 1)
                worst = std::max(worst,
                                 std::abs(n.radiosity[2] - plates_exact(s, n.position)));
        EXPECT_LT(worst, 1e-8) << "p=" << p;
    }
}

// Smooth data: the RMS error falls as h^(p+1)
// (docs/equations.md, "Convergence to expect").
TEST(Solve, AnalyticKernelConvergesWithOrderPPlusOne) {
    const Scene s = builtin_scene("plates");
    for (Method method : {Method::kCollocation, Method::kGalerkin})
        for (int p = 0; p <= 3; ++p) {
            std::vector<double> log_h, log_e;
            for (int n : {2, 4, 8}) {
                JobSpec job;
                job.scene = s;
                job.degree = p;
                job.method = method;
                job.max_edge = std::sqrt(2.0) / n;  // n × n sub-triangles per half square
                job.form_factors.kernel = FormFactorKernel::kAnalytic;
                job.solver.tolerance = 1e-13;
                const Result r = run(job);
                log_h.push_back(std::log(job.max_edge));
                log_e.push_back(std::log(receiver_rms_error(s, r)));
            }
            const double order_last = (log_e[1] - log_e[2]) / (log_h[1] - log_h[2]);
            const double order_first = (log_e[0] - log_e[1]) / (log_h[0] - log_h[1]);
            std::cout << (method == Method::kGalerkin ? "galerkin" : "collocation")
                      << " p=" << p << ": orders " << order_first << ", " << order_last
                      << "\n";
            EXPECT_GE(order_last, p + 1 - 0.3)
                << (method == Method::kGalerkin ? "galerkin" : "collocation")
                << " p=" << p;
        }
}

// docs/equations.md, "One element per face": unit cube, one constant element per
// face, top E = 1, all ρ = 0.5.
// femrad's meshes have triangles, so the one-element-per-face system is built here
// from the analytic form factors and solved by the engine's solver.
TEST(Solve, OneElementPerFaceCube) {
    const Scene cube = builtin_scene("furnace");  // faces: bottom, top, x0, x1, z0, z1
    auto solve_with = [&](auto form_factor) {
        CsrMatrix F;
        F.n = 6;
        F.row_start.push_back(0);
        for (int i = 0; i < 6; ++i) {
            for (int j = 0; j < 6; ++j)
                if (i != j) {
                    F.col.push_back(j);
                    F.val.push_back(form_factor(i, j));
                }
            F.row_start.push_back(static_cast<std::int64_t>(F.col.size()));
        }
        std::vector<double> rho(6, 0.5), b(6, 0.0), x(6, 0.0);
        b[1] = 1.0;  // the top emits
        SolverOptions o;
        o.tolerance = 1e-14;
        const ChannelReport rep = solve_channel({}, true, F, rho, b, x, o);
        EXPECT_TRUE(rep.converged);
        return x;
    };
    const auto galerkin = solve_with([&](int i, int j) {
        return polygon_polygon_form_factor(cube.surfaces[i].vertices,
                                           cube.surfaces[j].vertices);
    });
    const auto collocation = solve_with([&](int i, int j) {
        const PolygonFrame f = polygon_frame(cube.surfaces[i].vertices);
        return point_polygon_form_factor(f.centroid, f.normal, cube.surfaces[j].vertices);
    });
    // The analytic form factors are good to ~1e-9 (C-14 edges), so 1e-8 here.
    EXPECT_NEAR(galerkin[1], 1.0909090981, 1e-8);
    EXPECT_NEAR(galerkin[0], 0.1817458261, 1e-8);
    EXPECT_NEAR(galerkin[2], 0.1818362689, 1e-8);
    EXPECT_NEAR(collocation[1], 1.0912780957, 1e-8);
    EXPECT_NEAR(collocation[0], 0.1982042510, 1e-8);
    EXPECT_NEAR(collocation[2], 0.1776294133, 1e-8);
}

// emitted = absorbed + escaped. Where no contact edge cuts an element the balance is
// tight; in `cornell` the blocks' footprints cut floor elements of a uniform mesh (a
// value discontinuity off the mesh edges), so the imbalance there falls only as O(h)
// until the discontinuity mesh puts those edges into the mesh.
TEST(Solve, EnergyBalances) {
    for (const char* name : {"plates", "perpendicular"})
        for (Method method : {Method::kCollocation, Method::kGalerkin}) {
            JobSpec job;
            job.scene = builtin_scene(name);
            job.degree = 1;
            job.method = method;
            job.max_edge = 0.15;
            const Result r = run(job);
            for (int c = 0; c < 3; ++c)
                EXPECT_LT(r.energy.imbalance[c], 1e-3)
                    << name << " channel " << c << " emitted " << r.energy.emitted[c]
                    << " absorbed " << r.energy.absorbed[c] << " escaped "
                    << r.energy.escaped[c];
        }
}

TEST(Solve, CornellEnergyImbalanceFallsWithH) {
    std::vector<double> imbalance;
    for (double h : {120.0, 60.0}) {
        JobSpec job;
        job.scene = builtin_scene("cornell");
        job.degree = 1;
        job.max_edge = h;
        job.form_factors.resolution = 100;
        const Result r = run(job);
        EXPECT_GT(r.energy.escaped[0], 0.0);  // the open front
        imbalance.push_back(r.energy.imbalance[0]);
        std::cout << "cornell h=" << h << " mm: imbalance " << r.energy.imbalance[0]
                  << "\n";
    }
    EXPECT_LT(imbalance[0], 0.05);
    EXPECT_LT(imbalance[1], 0.6 * imbalance[0]);
}

TEST(Solve, SymmetricSceneGivesSymmetricRadiosity) {
    // plates is symmetric under x → 1 − x; the analytic kernel has no hemicube noise.
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.degree = 2;
    job.max_edge = 0.3;
    job.form_factors.kernel = FormFactorKernel::kAnalytic;
    job.solver.tolerance = 1e-13;
    const Result r = run(job);
    int pairs = 0;
    for (const NodeResult& a : r.nodes)
        for (const NodeResult& b : r.nodes)
            if (a.surface == 1 && b.surface == 1 &&
                glm::length(a.position - Vec3(1.0 - b.position.x, b.position.y,
                                              b.position.z)) < 1e-12) {
                // The analytic kernel integrates each element to 1e-9 relative.
                EXPECT_NEAR(a.radiosity[0], b.radiosity[0], 3e-8 * a.radiosity[0]);
                ++pairs;
            }
    EXPECT_GT(pairs, 10);
}

TEST(Solve, DeterministicForSeedAndThreads) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.degree = 2;
    job.max_edge = 150;
    job.form_factors.resolution = 40;
    job.seed = 7;
    job.form_factors.threads = 1;
    const Result a = run(job), b = run(job);
    job.form_factors.threads = 2;
    const Result c = run(job);
    ASSERT_EQ(a.nodes.size(), c.nodes.size());
    for (size_t i = 0; i < a.nodes.size(); ++i) {
        EXPECT_EQ(a.nodes[i].radiosity, b.nodes[i].radiosity);
        EXPECT_EQ(a.nodes[i].radiosity, c.nodes[i].radiosity);
    }
}

TEST(Solve, CancelStopsWithinASecond) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.degree = 3;
    job.max_edge = 30;  // tens of thousands of hemicubes: minutes of work
    job.form_factors.resolution = 200;
    CancelToken cancel;
    std::chrono::steady_clock::time_point cancelled_at;
    std::thread canceller([&] {
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        cancelled_at = std::chrono::steady_clock::now();
        cancel.cancel();
    });
    EXPECT_THROW(solve(job, no_progress(), cancel), Cancelled);
    const double latency =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - cancelled_at)
            .count();
    canceller.join();
    EXPECT_LT(latency, 1.0);
}

TEST(Solve, HemicubeResolutionExtremes) {
    for (int N : {2, 2048}) {
        JobSpec job;
        job.scene = furnace(0.5);
        job.degree = 0;
        job.max_edge = 2.0;  // two elements per face
        job.form_factors.resolution = N;
        job.solver.tolerance = 1e-13;
        const Result r = run(job);
        EXPECT_LT(max_relative_error(r, 2.0), 1e-9) << "N=" << N;
    }
    JobSpec bad;
    bad.scene = furnace(0.5);
    bad.form_factors.resolution = 4096;
    try {
        run(bad);
        ADD_FAILURE();
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), JobField::kResolution);
    }
}

Scene scaled(Scene s, double k) {
    for (Surface& surface : s.surfaces)
        for (Vec3& v : surface.vertices)
            v *= k;
    return s;
}

TEST(Solve, ScaleFree) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = 1;
    job.target_elements = 600;
    job.form_factors.resolution = 50;
    job.solver.tolerance = 1e-13;
    const Result base = run(job);
    for (double k : {1e-4, 1e4}) {
        job.scene = scaled(builtin_scene("fig1"), k);
        const Result r = run(job);
        ASSERT_EQ(r.nodes.size(), base.nodes.size());
        double worst = 0.0;
        for (size_t i = 0; i < r.nodes.size(); ++i)
            for (int c = 0; c < 3; ++c)
                worst = std::max(worst, std::abs(r.nodes[i].radiosity[c] -
                                                 base.nodes[i].radiosity[c]) /
                                            std::max(base.nodes[i].radiosity[c], 1e-300));
        EXPECT_LT(worst, 1e-9) << "scale " << k;
    }
}

TEST(Solve, EmissionExtremesScaleLinearly) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = 1;
    job.target_elements = 400;
    job.form_factors.resolution = 40;
    job.solver.tolerance = 1e-12;
    const Result base = run(job);
    for (double k : {1e-30, 1e30}) {
        Scene s = builtin_scene("fig1");
        for (Surface& surface : s.surfaces)
            for (double& e : surface.emission)
                e *= k;
        job.scene = s;
        const Result r = run(job);
        EXPECT_TRUE(r.solver.converged) << k;
        for (size_t i = 0; i < r.nodes.size(); ++i)
            EXPECT_NEAR(r.nodes[i].radiosity[0] / k, base.nodes[i].radiosity[0],
                        1e-9 * base.nodes[i].radiosity[0] + 1e-300)
                << "scale " << k;
    }
}

TEST(Solve, SliversAndAHairlineGap) {
    // A long thin strip (aspect 1e4) under a light 1e-6 (relative) below a ceiling.
    Scene s;
    s.name = "slivers";
    s.surfaces.push_back(Surface{"strip",
                                 {{0, 0, 0}, {0, 0, 1e-4}, {1, 0, 1e-4}, {1, 0, 0}},
                                 {0, 0, 0},
                                 {0.5, 0.5, 0.5}});
    s.surfaces.push_back(Surface{"ceiling",
                                 {{-1, 1, -1}, {2, 1, -1}, {2, 1, 2}, {-1, 1, 2}},
                                 {0, 0, 0},
                                 {0.5, 0.5, 0.5}});
    s.surfaces.push_back(Surface{"light",
                                 {{0.2, 1 - 3e-6, 0.2},
                                  {0.8, 1 - 3e-6, 0.2},
                                  {0.8, 1 - 3e-6, 0.8},
                                  {0.2, 1 - 3e-6, 0.8}},
                                 {1, 1, 1},
                                 {0, 0, 0}});
    JobSpec job;
    job.scene = s;
    job.degree = 1;
    job.max_edge = 0.2;
    job.form_factors.resolution = 100;
    const Result r = run(job);
    EXPECT_TRUE(r.solver.converged);
    for (const NodeResult& n : r.nodes) {
        for (int c = 0; c < 3; ++c)
            EXPECT_TRUE(std::isfinite(n.radiosity[c]));
        if (n.surface == 0) {  // the strip under the light: direct light ≈ ρ E F
            const double F =
                point_polygon_form_factor(n.position, {0, 1, 0}, s.surfaces[2].vertices);
            EXPECT_GT(n.radiosity[0], 0.5 * F * 0.95);
        }
    }
}

TEST(Solve, NoEmitterGivesZero) {
    Scene s = builtin_scene("furnace");
    for (Surface& surface : s.surfaces)
        surface.emission = {0, 0, 0};
    JobSpec job;
    job.scene = s;
    job.form_factors.resolution = 16;
    const Result r = run(job);
    EXPECT_TRUE(r.solver.converged);
    for (const NodeResult& n : r.nodes)
        EXPECT_EQ(n.radiosity, (Rgb{0, 0, 0}));
    EXPECT_FALSE(r.warnings.empty());
}

TEST(Solve, ReportsHemicubeCounts) {
    // [TM93, §5.3]: Galerkin needs elements × points hemicubes, collocation one per node.
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = 2;
    job.max_edge = 0.3;
    job.form_factors.resolution = 16;
    const Result c = run(job);
    EXPECT_EQ(c.counts.hemicubes, c.counts.nodes);
    job.method = Method::kGalerkin;
    const Result g = run(job);
    EXPECT_EQ(g.precision, 4);
    EXPECT_EQ(g.counts.hemicubes, g.counts.elements * 6);
    EXPECT_GT(g.counts.k_bytes, 0);
}

// The estimate a service admits jobs by: exact counts when it meshes, and an upper
// bound on K's entries.
TEST(Solve, EstimateMatchesTheSolve) {
    for (Method method : {Method::kCollocation, Method::kGalerkin}) {
        for (int degree : {0, 1, 3}) {
            JobSpec job;
            job.scene = builtin_scene("fig1");
            job.degree = degree;
            job.method = method;
            job.max_edge = 0.3;
            job.form_factors.resolution = 16;
            const JobEstimate e = estimate(job, 1'000'000);
            const Result r = run(job);
            EXPECT_TRUE(e.meshed);
            EXPECT_EQ(e.elements, r.counts.elements);
            EXPECT_EQ(e.nodes, r.counts.nodes);
            EXPECT_EQ(e.hemicubes, r.counts.hemicubes);
            EXPECT_EQ(e.cells_per_hemicube, 3 * 16 * 16);
            EXPECT_GE(e.k_bytes, r.counts.k_nonzeros * 12);
        }
    }
}

TEST(Solve, EstimateAboveTheMeshLimitExtrapolates) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.degree = 2;
    job.max_edge = 20.0;
    const JobEstimate exact = estimate(job, 10'000'000);
    const JobEstimate guess = estimate(job, 10);
    ASSERT_TRUE(exact.meshed);
    EXPECT_FALSE(guess.meshed);
    EXPECT_EQ(guess.elements, exact.elements);
    // p²/2 nodes per element leaves out the surfaces' boundaries: within 10 %.
    EXPECT_NEAR(static_cast<double>(guess.nodes), static_cast<double>(exact.nodes),
                0.1 * static_cast<double>(exact.nodes));
    // A huge job is estimated without being meshed.
    job.max_edge = 0.05;
    const JobEstimate huge = estimate(job, 1'000'000);
    EXPECT_FALSE(huge.meshed);
    EXPECT_GT(huge.elements, 100'000'000);
    job.degree = 7;
    EXPECT_THROW(estimate(job, 10), InputError);
}

}  // namespace
}  // namespace femrad
