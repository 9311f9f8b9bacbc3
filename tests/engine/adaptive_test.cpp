// Adaptive refinement (femrad/adaptive.hpp and solve()'s rounds): the residual
// indicator, bulk marking, the carrying of a solution to a refined mesh, and the
// convergence it buys against closed forms.
#include <femrad/adaptive.hpp>
#include <femrad/analytic.hpp>
#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/montecarlo.hpp>
#include <femrad/refine.hpp>
#include <femrad/scene.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace femrad {
namespace {

// Dörfler's set is the smallest that holds the fraction: its sum reaches θ of the
// total, and without its smallest member it would not; no unmarked element is larger
// than a marked one. Random indicators, ties included.
TEST(Adaptive, DorflerMarksTheFewestThatHoldTheFraction) {
    std::mt19937_64 rng(7);
    for (int member = 0; member < test::members(200); ++member) {
        const int n = std::uniform_int_distribution<int>(1, 300)(rng);
        std::vector<double> eta2(static_cast<std::size_t>(n));
        std::uniform_real_distribution<double> u(0.0, 1.0);
        for (double& x : eta2)
            x = u(rng) < 0.2 ? 0.25 : std::pow(u(rng), 4.0);  // ties and a long tail
        const double theta = std::uniform_real_distribution<double>(0.05, 1.0)(rng);
        const std::vector<int> marked = dorfler_mark(eta2, theta);
        ASSERT_TRUE(std::is_sorted(marked.begin(), marked.end()));
        const double total = std::accumulate(eta2.begin(), eta2.end(), 0.0);
        double sum = 0.0, smallest = 1e300;
        std::vector<bool> is_marked(eta2.size(), false);
        for (int e : marked) {
            sum += eta2[static_cast<std::size_t>(e)];
            smallest = std::min(smallest, eta2[static_cast<std::size_t>(e)]);
            is_marked[static_cast<std::size_t>(e)] = true;
        }
        EXPECT_GE(sum, theta * total * (1 - 1e-12)) << "member " << member;
        EXPECT_LT(sum - smallest, theta * total) << "member " << member;
        for (std::size_t e = 0; e < eta2.size(); ++e) {
            if (!is_marked[e]) {
                EXPECT_LE(eta2[e], smallest) << "member " << member;
            }
        }
    }
    EXPECT_TRUE(dorfler_mark(std::vector<double>(5, 0.0), 0.5).empty());
    EXPECT_EQ(dorfler_mark(std::vector<double>{1, 2, 3}, 1.0).size(), 3u);
}

// The residual vanishes at collocation nodes, so its points must be none: no point of
// the rule is a lattice point of any degree.
TEST(Adaptive, IndicatorPointsAreNodesOfNoDegree) {
    for (int points : {1, 3})
        for (int round = 0; round < 3; ++round)
            for (int element = 0; element < 3; ++element)
                for (const auto& L : indicator_points(element, round, points)) {
                    EXPECT_NEAR(L[0] + L[1] + L[2], 1.0, 1e-15);
                    for (int p = 0; p <= kMaxDegree; ++p)
                        for (const auto& m : lattice(p)) {
                            double d = 0.0;
                            for (int c = 0; c < 3; ++c)
                                d += std::abs(L[static_cast<std::size_t>(c)] -
                                              (p == 0
                                                   ? 1.0 / 3.0
                                                   : static_cast<double>(
                                                         m[static_cast<std::size_t>(c)]) /
                                                         p));
                            EXPECT_GT(d, 0.1) << "p=" << p;
                        }
                }
    // One point a round, in turn: over three rounds an element gets the whole rule.
    std::vector<std::array<double, 3>> seen;
    for (int round = 0; round < 3; ++round)
        seen.push_back(indicator_points(5, round, 1).front());
    std::sort(seen.begin(), seen.end());
    EXPECT_EQ(std::unique(seen.begin(), seen.end()), seen.end());
}

// Inside a closed convex solid with E = 1 and one ρ everywhere, B = 1/(1 − ρ) is the
// exact solution of every discretisation the analytic kernel gives (its rows sum to 1),
// so the residual is zero at every point: the indicator of random convex hulls, every
// degree, is rounding.
TEST(Adaptive, IndicatorVanishesForTheExactFurnace) {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int member = 0; member < test::members(4); ++member) {
        std::vector<Vec3> pts(static_cast<std::size_t>(5 + member % 3));
        for (Vec3& q : pts)
            q = Vec3(u(rng), u(rng), 0.6 * u(rng));
        Scene scene;
        const double rho = 0.3 + 0.2 * (u(rng) + 1.0);
        for (const auto& face : test::convex_hull(pts)) {
            Surface s;
            s.name = "face " + std::to_string(scene.surfaces.size());
            s.vertices = face;
            s.emission = {1, 1, 1};
            s.reflectance = {rho, rho, rho};
            scene.surfaces.push_back(s);
        }
        {
            const int p = member % (kMaxDegree + 1);  // every degree over the family
            JobSpec job;
            job.scene = scene;
            job.degree = p;
            job.target_elements = 40;
            job.form_factors.kernel = FormFactorKernel::kAnalytic;
            job.solver.tolerance = 1e-13;
            const Result r = test::run(job);
            const ElementIndicator ind =
                residual_indicator(scene, r.mesh, r.nodes, job.form_factors, 3, 0);
            EXPECT_LT(ind.rms_rel(), 1e-9) << "member " << member << " p=" << p;
            EXPECT_EQ(ind.hemicubes,
                      3 * static_cast<std::int64_t>(r.mesh.elements.size()));
            EXPECT_EQ(ind.undershoot.negative, 0);
        }
    }
}

// A degree-p polynomial given at the nodes of a mesh is reproduced at the nodes of any
// refinement of it (its interpolant is the polynomial itself).
TEST(Adaptive, TransferReproducesPolynomialsOfTheDegree) {
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const Scene scene = builtin_scene("fig1");
    for (int p = 0; p <= kMaxDegree; ++p) {
        UniformMeshOptions o;
        o.degree = p;
        o.target_elements = 400;
        const Mesh coarse = uniform_mesh(scene, o);
        // A polynomial of degree p in the scene's coordinates (a plane's restriction
        // of it is one of degree p in the plane's).
        const Vec3 a(u(rng), u(rng), u(rng));
        auto f = [&](const Vec3& x) {
            const double s = glm::dot(a, x) + 0.5;
            double v = 1.0;
            for (int k = 0; k < p; ++k)
                v *= s;
            return v;
        };
        std::vector<NodeResult> nodes;
        for (const Node& n : coarse.nodes) {
            const double v = f(n.position);
            nodes.push_back({n.position, n.surface, {v, 2 * v, -v}});
        }
        std::vector<int> marked;
        for (int e = 0; e < static_cast<int>(coarse.elements.size()); ++e)
            if (u(rng) < 0.3)
                marked.push_back(e);
        const RefinedMesh fine = refine(coarse, marked);
        const auto B = transfer(coarse, nodes, fine.mesh, fine.parent);
        double worst = 0.0;
        for (std::size_t i = 0; i < fine.mesh.nodes.size(); ++i) {
            // Degree 0: the piecewise constant of the parent's centroid.
            if (p == 0)
                continue;
            const double v = f(fine.mesh.nodes[i].position);
            worst = std::max({worst, std::abs(B[0][i] - v), std::abs(B[1][i] - 2 * v),
                              std::abs(B[2][i] + v)});
        }
        EXPECT_LT(worst, 1e-12) << "p=" << p;
        if (p == 0) {
            for (std::size_t e = 0; e < fine.mesh.elements.size(); ++e) {
                const int parent = fine.parent[e];
                const auto i = static_cast<std::size_t>(fine.mesh.elements[e].nodes[0]);
                const auto j = static_cast<std::size_t>(
                    coarse.elements[static_cast<std::size_t>(parent)].nodes[0]);
                EXPECT_EQ(B[0][i], nodes[j].radiosity[0]);
            }
        }
    }
}

// The perpendicular pair (a unit emitter wall over a unit floor of ρ = 0.5, sharing an
// edge; scenes.cpp): on the floor B(x) = ρ F(x → wall) exactly [How, C-14's integrand;
// docs/equations.md], whose derivative grows as log(1/d) toward the shared edge, where
// uniform meshes lose their order. The analytic kernel makes the discretisation the
// only error.
Field perpendicular_exact(const Scene& scene) {
    return [scene](int surface, const Vec3& x) -> std::optional<Rgb> {
        const Surface& s = scene.surfaces[static_cast<std::size_t>(surface)];
        if (surface == 0)
            return s.emission;
        const double F =
            point_polygon_form_factor(x, Vec3(0, 1, 0), scene.surfaces[0].vertices);
        const double b = s.reflectance[0] * F;
        return Rgb{b, b, b};
    };
}

double error_against_exact(const Scene& scene, const Result& r) {
    SampleOptions so;
    so.spacing = 1.0 / 128;
    const ErrorMetrics e =
        compare(scene, surface_samples(scene, so), mesh_field(r.mesh, r.nodes),
                perpendicular_exact(scene));
    return e.rms_rel_luminance;
}

// The slope of log e against log n, least squares.
double slope(const std::vector<double>& n, const std::vector<double>& e) {
    double mx = 0, my = 0;
    for (std::size_t i = 0; i < n.size(); ++i) {
        mx += std::log(n[i]) / n.size();
        my += std::log(e[i]) / n.size();
    }
    double sxy = 0, sxx = 0;
    for (std::size_t i = 0; i < n.size(); ++i) {
        sxy += (std::log(n[i]) - mx) * (std::log(e[i]) - my);
        sxx += (std::log(n[i]) - mx) * (std::log(n[i]) - mx);
    }
    return sxy / sxx;
}

TEST(Adaptive, PerpendicularConvergesFasterThanUniform) {
    const Scene scene = builtin_scene("perpendicular");
    for (int p = 1; p <= 2; ++p) {
        // Uniform: the error against the closed form by nodes.
        std::vector<double> un, ue;
        for (std::int64_t target : {32, 128, 512}) {
            JobSpec job;
            job.scene = scene;
            job.degree = p;
            job.target_elements = target;
            job.form_factors.kernel = FormFactorKernel::kAnalytic;
            const Result r = test::run(job);
            un.push_back(static_cast<double>(r.nodes.size()));
            ue.push_back(error_against_exact(scene, r));
        }
        // Adaptive from the coarsest uniform mesh, to about the finest one's nodes.
        JobSpec job;
        job.scene = scene;
        job.degree = p;
        job.target_elements = 32;
        job.mesh_type = MeshType::kAdaptive;
        job.adaptive.start = MeshType::kUniform;
        job.adaptive.target_error = 1e-6;
        job.adaptive.max_nodes = static_cast<std::int64_t>(un.back());
        job.adaptive.max_rounds = 12;
        job.form_factors.kernel = FormFactorKernel::kAnalytic;
        const Result r = test::run(job);
        ASSERT_TRUE(r.adaptive);
        const double e_adaptive = error_against_exact(scene, r);
        const double n_adaptive = static_cast<double>(r.nodes.size());
        std::printf("p=%d uniform:", p);
        for (std::size_t i = 0; i < un.size(); ++i)
            std::printf(" (%g nodes, %.3g)", un[i], ue[i]);
        std::printf("\n  adaptive: %zu rounds, %g nodes, %.3g (stop %s)\n",
                    r.adaptive->rounds.size(), n_adaptive, e_adaptive,
                    r.adaptive->stop.c_str());
        for (const AdaptiveRound& round : r.adaptive->rounds)
            std::printf("    %lld nodes, indicator %.3g\n",
                        static_cast<long long>(round.nodes), round.indicator_rel);
        // Fewer nodes than the finest uniform mesh, and a smaller error: measured 125
        // nodes at 8.4e−4 against 288 at 1.9e−3 (p = 1), 621 at 5.5e−5 against 1058 at
        // 8.1e−4 (p = 2).
        EXPECT_LE(n_adaptive, un.back());
        EXPECT_LT(e_adaptive, 0.5 * ue.back()) << "p=" << p;
        // The indicator falls at the rate of the basis degree in nodes, n^−(p+1)/2 (in
        // 2D, h ~ n^−1/2), where uniform meshes lose it at the shared edge (measured:
        // error slopes −0.60 and −0.57; the indicator's −1.6 and −2.0).
        std::vector<double> rn, ri;
        for (const AdaptiveRound& round : r.adaptive->rounds) {
            rn.push_back(static_cast<double>(round.nodes));
            ri.push_back(round.indicator_rel);
        }
        const double rate = slope(rn, ri);
        EXPECT_LT(rate, -0.9 * (p + 1) / 2.0) << "p=" << p;
        EXPECT_GT(slope(un, ue), -0.75)
            << "p=" << p << ": uniform meshes kept their order";
    }
}

}  // namespace
}  // namespace femrad

namespace femrad {
namespace {

JobSpec small_adaptive_job() {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.degree = 1;
    job.target_elements = 150;
    job.mesh_type = MeshType::kAdaptive;
    job.adaptive.start = MeshType::kUniform;
    job.adaptive.target_error = 1e-6;
    job.adaptive.max_rounds = 3;
    job.form_factors.resolution = 32;
    return job;
}

// The rounds a job reports: one per solve, meshes growing, the marked counts, the
// result being the last round's, every stop reason where it applies, and the same
// answer on any thread count.
TEST(Adaptive, JobReportsItsRoundsAndStops) {
    JobSpec job = small_adaptive_job();
    job.error.reference = ErrorSpec::Reference::kNone;
    job.error.monte_carlo.emplace();
    job.error.monte_carlo->points = 64;
    job.error.monte_carlo->options.samples = 64;
    const Result r = test::run(job);
    ASSERT_TRUE(r.adaptive);
    const AdaptiveReport& a = *r.adaptive;
    ASSERT_EQ(a.rounds.size(), 3u);
    EXPECT_EQ(a.stop, "max_rounds");
    for (std::size_t k = 0; k < a.rounds.size(); ++k) {
        const AdaptiveRound& round = a.rounds[k];
        EXPECT_GT(round.indicator_rel, 0.0);
        EXPECT_EQ(round.indicator_hemicubes, round.elements);
        EXPECT_TRUE(round.monte_carlo_rel.has_value());
        EXPECT_FALSE(round.error_rel.has_value());
        if (k + 1 < a.rounds.size()) {
            EXPECT_GT(round.marked, 0);
            EXPECT_GT(a.rounds[k + 1].elements, round.elements + round.marked);
            EXPECT_GT(a.rounds[k + 1].nodes, round.nodes);
        } else {
            EXPECT_EQ(round.marked, 0);
        }
    }
    EXPECT_EQ(r.counts.nodes, a.rounds.back().nodes);
    EXPECT_EQ(static_cast<std::int64_t>(r.nodes.size()), a.rounds.back().nodes);
    EXPECT_EQ(a.indicator.size(), r.mesh.elements.size());
    EXPECT_GT(r.timings.adapt_s, 0.0);
    ASSERT_TRUE(r.metrics && r.metrics->monte_carlo);
    EXPECT_EQ(r.metrics->monte_carlo->rms_rel_luminance,
              *a.rounds.back().monte_carlo_rel);

    // The same on one thread and on two.
    JobSpec one = job, two = job;
    one.form_factors.threads = 1;
    two.form_factors.threads = 2;
    const Result r1 = test::run(one), r2 = test::run(two);
    ASSERT_EQ(r1.nodes.size(), r2.nodes.size());
    for (std::size_t i = 0; i < r1.nodes.size(); ++i)
        EXPECT_EQ(r1.nodes[i].radiosity, r2.nodes[i].radiosity) << "node " << i;

    // A target met at once: one round.
    JobSpec easy = small_adaptive_job();
    easy.adaptive.target_error = 0.9;
    const Result re = test::run(easy);
    ASSERT_EQ(re.adaptive->rounds.size(), 1u);
    EXPECT_EQ(re.adaptive->stop, "target_error");

    // A node budget: never passed, and the job stops at it.
    JobSpec tight = small_adaptive_job();
    tight.adaptive.max_rounds = 10;
    tight.adaptive.max_nodes = a.rounds[0].nodes + 20;
    const Result rt = test::run(tight);
    EXPECT_EQ(rt.adaptive->stop, "max_nodes");
    for (const AdaptiveRound& round : rt.adaptive->rounds)
        EXPECT_LE(round.nodes, tight.adaptive.max_nodes);
    EXPECT_GE(rt.adaptive->rounds.size(), 2u);
}

// Refusals at their fields: a start that is itself adaptive, out-of-range options, an
// adaptive reference.
TEST(Adaptive, RefusesBadOptionsAtTheirFields) {
    auto field_of = [](const JobSpec& job) -> std::optional<JobField> {
        try {
            check_parameters(job);
        } catch (const InputError& e) {
            return e.field();
        }
        return std::nullopt;
    };
    JobSpec job = small_adaptive_job();
    EXPECT_EQ(field_of(job), std::nullopt);
    JobSpec bad = job;
    bad.adaptive.start = MeshType::kAdaptive;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveStart);
    bad = job;
    bad.adaptive.fraction = 0.0;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveFraction);
    bad.adaptive.fraction = 1.0;
    EXPECT_EQ(field_of(bad), std::nullopt);
    bad.adaptive.indicator_points = 2;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveIndicatorPoints);
    bad = job;
    bad.adaptive.max_nodes = 0;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveMaxNodes);
    bad = job;
    bad.adaptive.target_error = 1.0;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveTargetError);
    bad = job;
    bad.adaptive.max_rounds = kMaxAdaptiveRounds + 1;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveMaxRounds);
    bad = job;
    bad.adaptive.min_growth = 1.0;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveMinGrowth);
    bad.adaptive.min_growth = -0.1;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveMinGrowth);
    bad = job;
    bad.adaptive.indicator_resolution = 33;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveIndicatorResolution);
    bad.adaptive.indicator_resolution = 4096;
    EXPECT_EQ(field_of(bad), JobField::kAdaptiveIndicatorResolution);
    bad.adaptive.indicator_resolution = 16;
    EXPECT_EQ(field_of(bad), std::nullopt);
    bad = job;
    bad.error = ErrorSpec::measuring();
    bad.error.reference = ErrorSpec::Reference::kRecipe;
    bad.error.recipe.mesh_type = MeshType::kAdaptive;
    EXPECT_EQ(field_of(bad), JobField::kReferenceMeshType);
}

}  // namespace
}  // namespace femrad
