// femrad::estimate (job.cpp), the admission estimate, against what solve() measures:
// exact counts for uniform meshes, and an upper bound on K within a stated factor; and
// what it must not do (build hemicube tables, mesh) on the thread that admits a job.
#include <femrad/error.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/scene.hpp>

#include "support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

namespace femrad {
namespace {

using test::run;

double seconds(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The estimate of K (and A) is an upper bound, and no more than kKFactor × the measured
// bytes over these jobs (a row is bounded by the nodes in front of its surface; what
// occlusion hides is not known before the hemicubes run).
constexpr double kKFactor = 4.0;

TEST(Estimate, CountsAreExactAndKIsAnUpperBound) {
    struct Case {
        const char* scene;
        double max_edge;
        std::int64_t target;
        int resolution;
    };
    const Case cases[] = {{"cornell", 0.0, 120, 16},
                          {"fig1", 0.3, 0, 16},
                          {"furnace", 0.5, 0, 24},
                          {"plates", 0.0, 60, 16},
                          {"perpendicular", 0.0, 60, 32}};
    double worst = 0.0;
    for (const Case& c : cases)
        for (Method method : {Method::kCollocation, Method::kGalerkin})
            for (int degree : {0, 1, 2, 3}) {
                JobSpec job;
                job.scene = builtin_scene(c.scene);
                job.max_edge = c.max_edge * scene_diagonal(job.scene) / std::sqrt(3.0);
                job.target_elements = c.target;
                if (c.target > 0)
                    job.max_edge = 0.0;
                job.degree = degree;
                job.method = method;
                job.form_factors.resolution = c.resolution;
                const std::string what = std::string(c.scene) +
                                         " p=" + std::to_string(degree) +
                                         (method == Method::kGalerkin ? " galerkin" : "");
                const JobEstimate e = estimate(job, 1'000'000);
                const Result r = run(job);
                EXPECT_TRUE(e.meshed) << what;
                EXPECT_EQ(e.elements, r.counts.elements) << what;
                EXPECT_EQ(e.nodes, r.counts.nodes) << what;
                EXPECT_EQ(e.hemicubes, r.counts.hemicubes) << what;
                EXPECT_EQ(e.cells_per_hemicube, 3 * c.resolution * c.resolution) << what;
                EXPECT_GE(e.k_bytes, r.counts.k_bytes) << what;
                const double ratio = static_cast<double>(e.k_bytes) /
                                     static_cast<double>(r.counts.k_bytes);
                EXPECT_LE(ratio, kKFactor) << what << ": estimate " << e.k_bytes
                                           << ", measured " << r.counts.k_bytes;
                EXPECT_GE(e.memory_bytes, e.k_bytes) << what;
                worst = std::max(worst, ratio);
            }
    std::printf("largest estimate / measured K bytes: %.2f\n", worst);
}

// At 26,000 nodes the old estimate (nodes² entries) was 8 GB; the rows of a closed box
// cannot see their own face, so the bound is below it.
TEST(Estimate, KDoesNotAssumeEveryNodeSeesEveryNode) {
    JobSpec job;
    job.scene = builtin_scene("furnace");
    job.degree = 1;
    job.target_elements = 50'000;
    job.form_factors.resolution = 200;
    const JobEstimate e = estimate(job, 10'000'000);
    const double square = static_cast<double>(e.nodes) * static_cast<double>(e.nodes);
    EXPECT_LT(static_cast<double>(e.k_bytes), 12.0 * square * 0.9)
        << "nodes " << e.nodes << ", k_bytes " << e.k_bytes;
}

// Admission builds no hemicube table (2 s and 50 MB at N = 2048) and meshes nothing:
// the estimate of a job at N = 2048 allocates no table and takes well under a second.
TEST(Estimate, BuildsNoHemicubeTable) {
    for (CellFormFactors cells : {CellFormFactors::kExact, CellFormFactors::kMidpoint}) {
        JobSpec job;
        job.scene = builtin_scene("cornell");
        job.target_elements = 200'000;  // 200,000 elements: a mesh of ~60 MB
        job.form_factors.resolution = 2046;
        job.form_factors.cells = cells;
        const std::size_t before = hemicube_cells_cached_bytes();
        const auto t0 = std::chrono::steady_clock::now();
        const JobEstimate e = estimate(job, 10'000'000);
        const double s = seconds(t0);
        EXPECT_EQ(hemicube_cells_cached_bytes(), before);
        EXPECT_GT(e.elements, 100'000);
        EXPECT_LT(s, 1.0);
    }
}

// The midpoint total without the table is the table's total, to the bit; exact cells
// are bounded by kExactHemicubeTotalBound.
TEST(Estimate, HemicubeTotalIsTheTablesTotal) {
    for (int N : {2, 4, 6, 8, 16, 64, 100, 314}) {
        EXPECT_EQ(hemicube_total(N, CellFormFactors::kMidpoint),
                  hemicube_cells(N, CellFormFactors::kMidpoint)->total())
            << "N=" << N;
        EXPECT_LE(hemicube_cells(N, CellFormFactors::kExact)->total(),
                  hemicube_total(N, CellFormFactors::kExact))
            << "N=" << N;
    }
    // A precondition: a job's odd N is refused by check_parameters (check_test.cpp).
    EXPECT_THROW(hemicube_total(3, CellFormFactors::kMidpoint), InternalError);
}

// The cell tables are cached within kHemicubeCacheBytes (each N used to stay forever:
// 17 GB over every allowed N).
TEST(Estimate, HemicubeCacheIsBoundedByBytes) {
    for (int N = 2048; N >= 2030; N -= 2)
        (void)hemicube_cells(N, CellFormFactors::kMidpoint);
    EXPECT_LE(hemicube_cells_cached_bytes(), kHemicubeCacheBytes);
    EXPECT_GT(hemicube_cells_cached_bytes(), 0u);
    // One in use stays valid after it has been evicted.
    const auto held = hemicube_cells(2028, CellFormFactors::kMidpoint);
    for (int N = 2026; N >= 2020; N -= 2)
        (void)hemicube_cells(N, CellFormFactors::kMidpoint);
    EXPECT_EQ(held->top.size(), static_cast<size_t>(2028) * 2028);
    EXPECT_LE(hemicube_cells_cached_bytes(), kHemicubeCacheBytes);
}

// The rest of a job's work is estimated: the EQ 4 residual, the reference's solves and
// the camera's image.
TEST(Estimate, CountsResidualReferenceAndImage) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.target_elements = 100;
    job.form_factors.resolution = 32;
    const JobEstimate plain = estimate(job, 1'000'000);
    EXPECT_EQ(plain.reference_elements, 0);
    EXPECT_DOUBLE_EQ(plain.cell_visits,
                     static_cast<double>(plain.hemicubes) * 3 * 32 * 32);

    JobSpec residual = job;
    residual.error.residual_points = 1'000'000;
    residual.error.residual_resolution = 2048;
    const JobEstimate r = estimate(residual, 1'000'000);
    EXPECT_DOUBLE_EQ(r.residual_cell_visits, 1e6 * 3.0 * 2048.0 * 2048.0);
    EXPECT_GT(r.cell_visits, 1e13);

    JobSpec reference = job;
    reference.error.reference = ErrorSpec::Reference::kRecipe;
    reference.error.recipe.mesh_type = MeshType::kUniform;
    reference.error.recipe.target_elements = 20'000'000;
    reference.error.recipe.solves = 64;
    const JobEstimate f = estimate(reference, 1'000'000);
    EXPECT_GE(f.reference_elements, 19'000'000);
    EXPECT_EQ(f.reference_solves, 64);
    EXPECT_GT(f.cell_visits,
              64.0 * static_cast<double>(f.reference_hemicubes) * 3 * 314 * 314 * 0.99);
    EXPECT_GT(f.memory_bytes, std::int64_t{3} << 30);

    JobSpec image = job;
    Camera camera;
    camera.width = camera.height = 16384;
    image.scene.camera = camera;
    const JobEstimate i = estimate(image, 1'000'000);
    EXPECT_EQ(i.image_pixels, std::int64_t{16384} * 16384);
    EXPECT_GT(i.memory_bytes, std::int64_t{3} << 30);
}

// A sink that refuses the job once it is meshed stops the solve before the form factors.
TEST(Estimate, MeshedCostCanRefuseTheJob) {
    class Refuse : public ProgressSink {
      public:
        void meshed(const JobEstimate& cost) override {
            seen = cost;
            throw InputError(JobField::kMesh, "too large");
        }
        void hemicubes(std::size_t, std::size_t) override { rows = true; }
        JobEstimate seen;
        bool rows = false;
    };
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.target_elements = 80;
    job.form_factors.resolution = 16;
    Refuse sink;
    CancelToken cancel;
    EXPECT_THROW(solve(job, sink, cancel), InputError);
    EXPECT_FALSE(sink.rows);
    const JobEstimate e = estimate(job, 1'000'000);
    EXPECT_EQ(sink.seen.elements, e.elements);
    EXPECT_EQ(sink.seen.nodes, e.nodes);
    EXPECT_EQ(sink.seen.k_bytes, e.k_bytes);
}

// The reference's solves report their real mesh too, as the reference's share (the
// reference_* fields and the cells of all its solves), so that a caller can hold a
// reference whose mesh was only guessed at admission to its limits.
TEST(Estimate, ReferenceMeshIsReportedAsTheReferencesShare) {
    class Record : public ProgressSink {
      public:
        void meshed(const JobEstimate& cost) override { seen.push_back(cost); }
        std::vector<JobEstimate> seen;
    };
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.target_elements = 20;
    job.form_factors.resolution = 16;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.mesh_type = MeshType::kUniform;
    job.error.recipe.degree = 1;
    job.error.recipe.target_elements = 200;
    job.error.recipe.resolution = 16;
    job.error.recipe.solves = 2;
    Record sink;
    CancelToken cancel;
    solve(job, sink, cancel);
    const JobEstimate e = estimate(job, 1'000'000);
    ASSERT_EQ(sink.seen.size(), 3u) << "the job, then each reference solve";
    EXPECT_EQ(sink.seen[0].reference_solves, 0);
    EXPECT_EQ(sink.seen[0].elements, e.elements);
    for (size_t k = 1; k < 3; ++k) {
        const JobEstimate& r = sink.seen[k];
        EXPECT_EQ(r.reference_solves, 2);
        EXPECT_EQ(r.elements, 0) << "no elements of the job's own";
        EXPECT_EQ(r.reference_elements, e.reference_elements);
        EXPECT_EQ(r.reference_hemicubes, e.reference_hemicubes);
        EXPECT_EQ(r.reference_k_bytes, e.reference_k_bytes);
        EXPECT_DOUBLE_EQ(r.cell_visits, 2.0 * 3 * 16 * 16 * e.reference_hemicubes);
    }
}

}  // namespace
}  // namespace femrad
