// EQ 10 error metric, reference solutions and the EQ 4 residual estimate
// [TM93, §5.1; docs/equations.md, "EQ 10: error metric", "EQ 4: residual"].
#include <femrad/analytic.hpp>
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>

#include "support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <random>

namespace femrad {
namespace {

using test::run;

Surface square(double z0, const std::string& name, int axis_flip = 0) {
    Surface s;
    s.name = name;
    if (axis_flip == 0)
        s.vertices = {{0, 0, z0}, {1, 0, z0}, {1, 1, z0}, {0, 1, z0}};
    else
        s.vertices = {{0, 0, z0}, {0, 1, z0}, {1, 1, z0}, {1, 0, z0}};
    s.reflectance = {0.5, 0.5, 0.5};
    return s;
}

// Two unit squares, a known reference field 1 + x on the first and 2 on the second
// against a test field of 1 everywhere. At spacing 0.1 the centred samples are
// x = (i + 0.5)/10: the mean of x² is 0.3325, so e² = (0.3325 + 1) / 2.
TEST(Metrics, HandComputedTwoSurfaces) {
    Scene scene;
    scene.surfaces = {square(0.0, "a"), square(1.0, "b", 1)};
    SampleOptions o;
    o.spacing = 0.1;
    const auto samples = surface_samples(scene, o);
    ASSERT_EQ(samples.size(), 200u);
    const Field test = [](int, const Vec3&) -> std::optional<Rgb> {
        return Rgb{1, 1, 1};
    };
    const Field ref = [](int s, const Vec3& x) -> std::optional<Rgb> {
        const double b = s == 0 ? 1.0 + x.x : 2.0;
        return Rgb{b, b, b};
    };
    const ErrorMetrics m = compare(scene, samples, test, ref);
    EXPECT_EQ(m.samples, 200);
    EXPECT_EQ(m.skipped, 0);
    EXPECT_NEAR(m.rms_abs_luminance, std::sqrt((0.3325 + 1.0) / 2.0), 1e-12);
    for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(m.rms_abs[c], std::sqrt((0.3325 + 1.0) / 2.0), 1e-12);
    // Mean of (1 + x)² = 1 + 2·0.5 + 0.3325; of 2² = 4.
    EXPECT_NEAR(m.rms_ref_luminance, std::sqrt((2.3325 + 4.0) / 2.0), 1e-12);
    EXPECT_NEAR(m.rms_rel_luminance, m.rms_abs_luminance / m.rms_ref_luminance, 1e-15);
    ASSERT_EQ(m.surfaces.size(), 2u);
    EXPECT_NEAR(m.surfaces[0].rms_abs_luminance, std::sqrt(0.3325), 1e-12);
    EXPECT_NEAR(m.surfaces[1].rms_abs_luminance, 1.0, 1e-12);
    // The largest difference: 1 on the second surface, above any x < 1 on the first.
    EXPECT_NEAR(m.max_abs, 1.0, 1e-12);
    EXPECT_EQ(m.max_surface, 1);
    EXPECT_EQ(m.max_surface_name, "b");
}

TEST(Metrics, ZeroAgainstItself) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = 2;
    job.max_edge = 0.3;
    job.form_factors.resolution = 16;
    const Result r = run(job);
    const Field f = mesh_field(r.mesh, r.nodes);
    SampleOptions o;
    o.pattern = SamplePattern::kJittered;
    const ErrorMetrics m = compare(job.scene, surface_samples(job.scene, o), f, f);
    EXPECT_GT(m.samples, 1000);
    EXPECT_EQ(m.skipped, 0);
    EXPECT_EQ(m.rms_abs_luminance, 0.0);
    EXPECT_EQ(m.max_abs, 0.0);
    EXPECT_GT(m.rms_ref_luminance, 0.0);
}

// The metric depends on where the samples are, not on the order of the surfaces.
TEST(Metrics, InvariantToSurfaceOrder) {
    const Scene scene = builtin_scene("fig1");
    Scene reversed = scene;
    std::reverse(reversed.surfaces.begin(), reversed.surfaces.end());
    const int n = static_cast<int>(scene.surfaces.size());
    // A smooth field of position alone, and a test field that differs from it by a
    // function of position: the same fields whatever a surface's index.
    const auto ref_at = [](const Vec3& x) {
        return Rgb{1.0 + x.x, 2.0 - x.y, 0.5 + x.z * x.x};
    };
    const auto test_at = [](const Vec3& x) {
        return Rgb{1.0 + x.x + 0.1 * x.y, 2.0 - x.y, 0.4 + x.z * x.x};
    };
    const Field ref = [&](int, const Vec3& x) -> std::optional<Rgb> { return ref_at(x); };
    const Field test = [&](int, const Vec3& x) -> std::optional<Rgb> {
        return test_at(x);
    };
    SampleOptions o;
    o.spacing = 0.02;
    const ErrorMetrics a = compare(scene, surface_samples(scene, o), test, ref);
    const ErrorMetrics b = compare(reversed, surface_samples(reversed, o), test, ref);
    EXPECT_EQ(a.samples, b.samples);
    EXPECT_NEAR(a.rms_abs_luminance, b.rms_abs_luminance, 1e-12);
    EXPECT_NEAR(a.rms_rel_luminance, b.rms_rel_luminance, 1e-12);
    for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(a.rms_abs[c], b.rms_abs[c], 1e-12);
    for (const SurfaceError& s : a.surfaces) {
        const auto it = std::find_if(
            b.surfaces.begin(), b.surfaces.end(),
            [&](const SurfaceError& t) { return t.surface == n - 1 - s.surface; });
        ASSERT_NE(it, b.surfaces.end());
        EXPECT_EQ(it->samples, s.samples);
        EXPECT_NEAR(it->rms_abs_luminance, s.rms_abs_luminance, 1e-12);
    }
}

// `plates` with the analytic kernel against its closed form B = ρ E F(x → emitter) on
// the receiver and E on the emitter: for p = 0..3 the EQ 10 error falls at the rate p + 1
// established for the solve (tests/engine/solve_test.cpp).
TEST(Metrics, PlatesConvergeAgainstTheClosedForm) {
    const Scene s = builtin_scene("plates");
    const Field exact = [&](int surface, const Vec3& x) -> std::optional<Rgb> {
        const double b = surface == 0 ? 1.0
                                      : 0.5 * point_polygon_form_factor(
                                                  x, {0, 1, 0}, s.surfaces[0].vertices);
        return Rgb{b, b, b};
    };
    SampleOptions o;
    o.spacing = 0.01;
    const auto samples = surface_samples(s, o);
    for (int p = 0; p <= 3; ++p) {
        std::vector<double> log_h, log_e;
        for (int n : {2, 4, 8}) {
            JobSpec job;
            job.scene = s;
            job.degree = p;
            job.max_edge = std::sqrt(2.0) / n;
            job.form_factors.kernel = FormFactorKernel::kAnalytic;
            job.solver.tolerance = 1e-13;
            const Result r = run(job);
            const ErrorMetrics m =
                compare(s, samples, mesh_field(r.mesh, r.nodes), exact);
            EXPECT_EQ(m.skipped, 0);
            log_h.push_back(std::log(job.max_edge));
            log_e.push_back(std::log(m.rms_abs_luminance));
        }
        const double order = (log_e[1] - log_e[2]) / (log_h[1] - log_h[2]);
        EXPECT_GE(order, p + 1 - 0.3) << "p = " << p << ", orders measured on n = 4, 8";
        EXPECT_LT(log_e[2], log_e[0]);
    }
}

TEST(Metrics, SamplesCoverTheAreaAtTheSpacing) {
    const Scene s = builtin_scene("fig1");
    SampleOptions o;
    o.spacing = 0.01;
    const auto samples = surface_samples(s, o);
    double area = 0.0;
    for (const Surface& surface : s.surfaces)
        area += polygon_frame(surface.vertices).area;
    // One sample per spacing² of area, up to the cells cut by the polygon edges.
    EXPECT_NEAR(static_cast<double>(samples.size()) * o.spacing * o.spacing, area,
                0.02 * area);
    for (const SurfaceSample& p : samples) {
        const PolygonFrame f = polygon_frame(s.surfaces[p.surface].vertices);
        EXPECT_NEAR(glm::dot(p.position - f.centroid, f.normal), 0.0, 1e-12);
    }
    // Jittered samples are as many (one per cell inside) and differ.
    o.pattern = SamplePattern::kJittered;
    const auto jittered = surface_samples(s, o);
    EXPECT_NEAR(static_cast<double>(jittered.size()), static_cast<double>(samples.size()),
                0.02 * static_cast<double>(samples.size()));
    o.spacing = -1.0;  // a precondition (check_parameters refuses a job's)
    EXPECT_THROW(surface_samples(s, o), InternalError);
}

// A closed furnace: the exact B = E/(1 − ρ) is reproduced by every degree, and its rows
// sum to 1, so the residual of EQ 4 vanishes to rounding at any point.
TEST(Metrics, ResidualVanishesForTheExactSolution) {
    JobSpec job;
    job.scene = builtin_scene("furnace");
    job.degree = 1;
    job.target_elements = 200;
    job.form_factors.resolution = 32;
    const Result r = run(job);
    CancelToken cancel;
    const ResidualEstimate e =
        residual_estimate(job.scene, r.mesh, r.nodes, 100, 64, 7, 0, cancel);
    EXPECT_EQ(e.points, 100);
    EXPECT_LT(e.rms_rel_luminance, 1e-6);
}

// On `plates` the residual estimate falls under refinement, as the true error does.
TEST(Metrics, ResidualFallsWithTheError) {
    const Scene s = builtin_scene("plates");
    double previous = 1e300;
    for (int n : {2, 4, 8}) {
        JobSpec job;
        job.scene = s;
        job.degree = 1;
        job.max_edge = std::sqrt(2.0) / n;
        job.form_factors.kernel = FormFactorKernel::kAnalytic;
        const Result r = run(job);
        CancelToken cancel;
        const ResidualEstimate e =
            residual_estimate(s, r.mesh, r.nodes, 200, 256, 3, 0, cancel);
        EXPECT_LT(e.rms_abs_luminance, previous) << "n = " << n;
        previous = e.rms_abs_luminance;
    }
}

// A job with an error block: the reference is averaged over its solves, its spread is
// reported, and a solution measured against a reference of the same recipe is exact
// only up to that spread.
TEST(Metrics, JobMeasuresAgainstAReference) {
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.degree = 1;
    job.target_elements = 32;
    job.form_factors.resolution = 32;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.degree = 2;
    job.error.recipe.target_elements = 128;
    job.error.recipe.resolution = 64;
    job.error.recipe.solves = 3;
    job.error.residual_points = 50;
    job.error.residual_resolution = 64;
    const Result r = run(job);
    ASSERT_TRUE(r.metrics);
    const Metrics& m = *r.metrics;
    ASSERT_TRUE(m.error);
    ASSERT_TRUE(m.uncertainty);
    ASSERT_TRUE(m.residual);
    EXPECT_EQ(m.reference_origin, "computed");
    EXPECT_GT(m.reference_nodes, r.counts.nodes);
    EXPECT_GT(m.error->samples, 0);
    EXPECT_GT(m.error->rms_rel_luminance, 0.0);
    // Random rotations differ per seed: the spread is positive and small.
    ASSERT_TRUE(m.uncertainty->uncertainty_rel_luminance);
    EXPECT_GT(*m.uncertainty->uncertainty_rel_luminance, 0.0);
    EXPECT_LT(*m.uncertainty->uncertainty_rel_luminance, 0.05);
    EXPECT_EQ(m.residual->points, 50);
}

// While a job computes its reference, progress counts the hemicubes of all the
// reference's solves as one total, and only grows.
TEST(Metrics, ReferenceProgressCountsEverySolve) {
    struct Recorder : ProgressSink {
        std::vector<Phase> phases;
        std::vector<std::pair<std::size_t, std::size_t>> counts;
        bool in_reference = false;
        std::mutex mutex;
        void phase(Phase p) override {
            std::lock_guard lock(mutex);
            phases.push_back(p);
            in_reference = p == Phase::kReference;
        }
        void hemicubes(std::size_t done, std::size_t total) override {
            std::lock_guard lock(mutex);
            if (in_reference)
                counts.emplace_back(done, total);
        }
    } rec;
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.degree = 1;
    job.target_elements = 16;
    job.form_factors.resolution = 16;
    job.form_factors.threads = 1;  // one thread reports in order
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.degree = 1;
    job.error.recipe.target_elements = 32;
    job.error.recipe.resolution = 16;
    job.error.recipe.solves = 3;
    CancelToken cancel;
    const Result r = solve(job, rec, cancel);
    ASSERT_TRUE(r.metrics);
    const std::size_t rows = static_cast<std::size_t>(r.metrics->reference_nodes);
    ASSERT_FALSE(rec.counts.empty());
    for (size_t i = 0; i < rec.counts.size(); ++i) {
        EXPECT_EQ(rec.counts[i].second, 3 * rows);
        if (i > 0) {
            EXPECT_GE(rec.counts[i].first, rec.counts[i - 1].first);
        }
    }
    EXPECT_EQ(rec.counts.back().first, 3 * rows);
    // The reference's own phases are not the job's.
    EXPECT_EQ(std::count(rec.phases.begin(), rec.phases.end(), Phase::kMesh), 1);
}

// A reference runs on the asking job's threads (the reference does not depend on them):
// solve() hands them to the reference source, and reference_job puts them in each
// solve's form-factor options.
TEST(Metrics, ReferenceRunsOnTheJobsThreads) {
    class Recording : public ReferenceSource {
      public:
        std::shared_ptr<const Reference> get(const Scene& scene,
                                             const ReferenceRecipe& recipe,
                                             ProgressSink& progress,
                                             const CancelToken& cancel,
                                             std::string& origin, int threads) override {
            asked.push_back(threads);
            return m_compute.get(scene, recipe, progress, cancel, origin, threads);
        }
        std::vector<int> asked;

      private:
        ComputeReferences m_compute;
    };
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.target_elements = 16;
    job.form_factors.resolution = 16;
    job.form_factors.threads = 1;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.degree = 1;
    job.error.recipe.target_elements = 32;
    job.error.recipe.resolution = 16;
    job.error.recipe.solves = 2;
    Recording source;
    CancelToken cancel;
    const Result r = solve(job, test::no_progress(), cancel, source);
    ASSERT_TRUE(r.metrics && r.metrics->error);
    EXPECT_EQ(source.asked, std::vector<int>{1});
    for (int k = 0; k < 2; ++k) {
        const JobSpec ref = reference_job(job.scene, job.error.recipe, k, 3);
        EXPECT_EQ(ref.form_factors.threads, 3);
        EXPECT_EQ(ref.seed, job.error.recipe.seed + static_cast<std::uint64_t>(k));
    }
}

// Expects solve() to refuse `job` at `field` before it meshes anything (no phase
// reported), with a reason containing `reason_part`, and estimate() to refuse it at the
// same field.
void expect_refused_before_meshing(const JobSpec& job, JobField field,
                                   const std::string& reason_part = "") {
    const std::string_view pointer = name(field);
    struct Phases : ProgressSink {
        std::vector<Phase> seen;
        void phase(Phase p) override { seen.push_back(p); }
    } sink;
    CancelToken cancel;
    try {
        solve(job, sink, cancel);
        ADD_FAILURE() << "accepted " << pointer;
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), field) << e.what();
        EXPECT_NE(e.reason().find(reason_part), std::string::npos) << e.what();
    }
    EXPECT_TRUE(sink.seen.empty()) << pointer << ": refused before the job is meshed";
    try {
        estimate(job, kMaxMeshElements);
        ADD_FAILURE() << "estimated " << pointer;
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), field) << e.what();
    }
}

// A reference that cannot be solved is refused before the job is, at the recipe's own
// field (its solve is a job whose checks name a job's fields: max_edge was reported
// for a job that had set only target_elements). A recipe's value out of range is
// refused by check_parameters at its field; a mesh too large for the limit is found by
// the reference's own checks, which say so.
TEST(Metrics, ReferenceRefusalsPointAtTheRecipe) {
    JobSpec job;
    job.scene = builtin_scene("plates");
    job.target_elements = 20;
    job.form_factors.resolution = 16;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    struct Case {
        MeshType type;
        double max_edge;
        std::int64_t target;
        JobField field;
        const char* reason;
    };
    for (const Case& c :
         {Case{MeshType::kUniform, 1e-9, 0, JobField::kReferenceMaxEdge,
               "the reference: "},
          Case{MeshType::kDiscontinuity, 1e-9, 0, JobField::kReferenceMaxEdge,
               "the reference: "},
          Case{MeshType::kUniform, 0.0, 60'000'000, JobField::kReferenceTargetElements,
               "60000000 is not in [1, 50000000]"}}) {
        job.error.recipe.mesh_type = c.type;
        job.error.recipe.max_edge = c.max_edge;
        job.error.recipe.target_elements = c.target;
        expect_refused_before_meshing(job, c.field, c.reason);
    }
}

// A sample spacing that gives too many samples, and a residual hemicube that cannot be,
// are refused before the job is meshed, by solve() and estimate() alike: the spacing
// used to be refused after the solve and the reference, and admitted by the service.
TEST(Metrics, MeasuringIsCheckedBeforeTheJobRuns) {
    JobSpec base;
    base.scene = builtin_scene("plates");
    base.target_elements = 20;
    base.form_factors.resolution = 16;
    base.error.reference = ErrorSpec::Reference::kRecipe;
    base.error.recipe.mesh_type = MeshType::kUniform;
    base.error.recipe.target_elements = 50;
    base.error.recipe.resolution = 16;
    base.error.recipe.solves = 1;
    JobSpec spacing = base;
    spacing.error.sampling.spacing = 1e-300;
    expect_refused_before_meshing(spacing, JobField::kSampleSpacing);
    JobSpec residual = base;
    residual.error.residual_points = 10;
    residual.error.residual_resolution = 3;  // odd: no hemicube
    expect_refused_before_meshing(residual, JobField::kResidualResolution);
}

TEST(Metrics, ReferenceIsTheMeanOfItsSolves) {
    ReferenceRecipe recipe;
    recipe.degree = 1;
    recipe.target_elements = 40;
    recipe.resolution = 16;
    recipe.solves = 3;
    ProgressSink sink;
    CancelToken cancel;
    const Reference ref =
        compute_reference(builtin_scene("plates"), recipe, sink, cancel);
    ASSERT_EQ(ref.solves.size(), 3u);
    for (size_t i = 0; i < ref.mean.size(); ++i)
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(
                ref.mean[i].radiosity[c],
                (ref.solves[0][i][c] + ref.solves[1][i][c] + ref.solves[2][i][c]) / 3,
                1e-15);
    recipe.solves = 0;  // a precondition (check_parameters refuses a job's)
    EXPECT_THROW(compute_reference(builtin_scene("plates"), recipe, sink, cancel),
                 InternalError);
}

}  // namespace
}  // namespace femrad
