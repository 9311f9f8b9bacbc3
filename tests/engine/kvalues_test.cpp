// K in single precision (solver.k_values, docs/solver.md "K in single precision"):
// each value rounded by at most 2⁻²⁴ of itself must change the solution far below the
// hemicube's own sampling error, for every degree, method and solver, and the automatic
// choice must switch only where K is large, to exactly what single precision from the
// start gives.
#include <femrad/assembly.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>

#include "support.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace femrad {
namespace {

using test::run;

// The largest nodal change between two results, relative to each node's radiosity
// (floored at 1e-3 of the largest, so that a black node does not divide by zero).
double largest_change(const Result& a, const Result& b) {
    double largest = 0.0;
    for (const NodeResult& n : a.nodes)
        for (int c = 0; c < 3; ++c)
            largest = std::max(largest, std::abs(n.radiosity[c]));
    double worst = 0.0;
    for (size_t i = 0; i < a.nodes.size(); ++i)
        for (int c = 0; c < 3; ++c) {
            const double B = std::max(std::abs(a.nodes[i].radiosity[c]), 1e-3 * largest);
            worst = std::max(
                worst, std::abs(a.nodes[i].radiosity[c] - b.nodes[i].radiosity[c]) / B);
        }
    return worst;
}

// Float against double on the Cornell box and fig1, every degree and method: no node
// changes by 1e-6 of its radiosity, and the change is below a thousandth of what
// another hemicube rotation (seed) changes, the sampling error itself.
TEST(KValues, SinglePrecisionChangesTheSolutionFarBelowTheSamplingError) {
    for (const char* name : {"cornell", "fig1"})
        for (int p = 0; p <= 3; ++p)
            for (Method method : {Method::kCollocation, Method::kGalerkin}) {
                JobSpec job;
                job.scene = builtin_scene(name);
                job.target_elements = 150;
                job.degree = p;
                job.method = method;
                job.form_factors.resolution = 32;
                job.solver.tolerance = 1e-12;
                job.solver.k_values = KValues::kDouble;
                const Result d = run(job);
                job.solver.k_values = KValues::kFloat;
                const Result f = run(job);
                job.solver.k_values = KValues::kDouble;
                job.seed = 2;
                const Result other_seed = run(job);
                EXPECT_EQ(d.counts.k_value_bytes, 8);
                EXPECT_EQ(f.counts.k_value_bytes, 4);
                EXPECT_EQ(d.counts.k_nonzeros, f.counts.k_nonzeros);
                EXPECT_LT(f.counts.k_bytes, d.counts.k_bytes);
                const double change = largest_change(d, f);
                const double sampling = largest_change(d, other_seed);
                const std::string what = std::string(name) + " p=" + std::to_string(p) +
                                         (method == Method::kGalerkin ? " galerkin" : "");
                EXPECT_LT(change, 1e-6) << what;
                EXPECT_LT(change, 1e-3 * sampling)
                    << what << ": seed change " << sampling;
            }
}

// The furnace: every row of K sums to 1 in double; rounded to float each sum moves by
// at most about 2⁻²⁴, so B = E/(1 − ρ·s) moves by at most ρ/(1 − ρ) of that, relative.
TEST(KValues, FurnaceInSinglePrecisionWithinItsRoundingBound) {
    for (double rho : {0.5, 0.9, 0.99})
        for (SolverKind kind : {SolverKind::kGaussSeidel, SolverKind::kMassIteration,
                                SolverKind::kBiCGStab}) {
            JobSpec job;
            job.scene = test::furnace(rho);
            job.max_edge = 0.5;
            job.degree = 2;
            job.form_factors.resolution = 16;
            job.solver.kind = kind;
            job.solver.tolerance = 1e-13;
            job.solver.max_iterations = 100000;
            job.solver.k_values = KValues::kFloat;
            const Result r = run(job);
            ASSERT_TRUE(r.solver.converged) << rho;
            const double exact = 1.0 / (1.0 - rho);
            const double bound = 4.0 * 0x1p-24 * rho / (1.0 - rho);
            for (const NodeResult& n : r.nodes)
                ASSERT_NEAR(n.radiosity[0], exact, bound * exact)
                    << "ρ = " << rho << ", " << r.solver.name;
        }
}

// kAuto keeps double below the threshold; past it, K is single precision for all of it:
// the same matrix, bit for bit, as kFloat from the start (collocation switches while the
// rows arrive, Galerkin before it stacks them).
TEST(KValues, AutoSwitchesToExactlyWhatFloatGives) {
    UniformMeshOptions mo;
    mo.degree = 1;
    mo.target_elements = 200;
    const Scene scene = builtin_scene("cornell");
    const Mesh mesh = uniform_mesh(scene, mo);
    FormFactorOptions o;
    o.resolution = 24;
    for (bool galerkin : {false, true}) {
        auto assemble = [&](KValues k, std::size_t above) {
            return galerkin ? assemble_galerkin(scene, mesh, 3, o, {}, k, above)
                            : assemble_collocation(scene, mesh, o, {}, k, above);
        };
        const RadiositySystem d = assemble(KValues::kDouble, 0);
        const RadiositySystem f = assemble(KValues::kFloat, 0);
        const RadiositySystem below = assemble(KValues::kAuto, std::size_t{1} << 40);
        const std::size_t half = d.F.bytes() / 2;  // switches half-way through the rows
        const RadiositySystem past = assemble(KValues::kAuto, half);
        EXPECT_FALSE(d.F.single());
        EXPECT_TRUE(f.F.single());
        EXPECT_FALSE(below.F.single());
        EXPECT_TRUE(past.F.single()) << galerkin;
        EXPECT_TRUE(below.F.val == d.F.val);
        EXPECT_TRUE(past.F.val_single == f.F.val_single) << galerkin;
        EXPECT_TRUE(past.F.col == d.F.col);
        EXPECT_EQ(past.F.row_start, d.F.row_start);
        for (std::size_t k = 0; k < d.F.nonzeros(); ++k)
            ASSERT_EQ(f.F.value(static_cast<std::int64_t>(k)),
                      static_cast<double>(static_cast<float>(d.F.val[k])));
    }
}

}  // namespace
}  // namespace femrad
