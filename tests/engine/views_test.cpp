// Hemicube views kept from one mesh for a refinement of it (Hemicube::record / replay,
// FormFactorViews) and the adaptive rounds that carry them: a replayed view is the row
// that rendering the same frame on the refined mesh gives, and an adaptive job that
// reuses its views solves the same system as one that renders every hemicube.
#include <femrad/adaptive.hpp>
#include <femrad/discontinuity.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/refine.hpp>
#include <femrad/scene.hpp>

#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

namespace femrad {
namespace {

std::vector<int> random_marks(const Mesh& mesh, double fraction, std::mt19937_64& rng) {
    std::bernoulli_distribution pick(fraction);
    std::vector<int> marked;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e)
        if (pick(rng))
            marked.push_back(e);
    return marked;
}

// Points of `mesh`, half inside random elements and half at random nodes, with frames:
// the eye of their element, a rotation index of their own.
struct Probe {
    std::vector<FormFactorPoint> points;
    std::vector<ViewFrame> frames;
};
Probe random_points(const Mesh& mesh, int count, std::mt19937_64& rng) {
    Probe p;
    std::uniform_int_distribution<int> element(
        0, static_cast<int>(mesh.elements.size()) - 1);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const std::vector<FormFactorPoint> nodes = node_points(mesh);
    for (int i = 0; i < count; ++i) {
        if (i % 2 == 1) {
            // A node: on element edges and vertices, where the children meet.
            const FormFactorPoint& q = nodes[std::uniform_int_distribution<std::size_t>(
                0, nodes.size() - 1)(rng)];
            p.points.push_back({q.position, q.element, i});
            p.frames.push_back({hemicube_eye(mesh, q.element, q.position),
                                static_cast<std::uint64_t>(1000 + i), -1});
            continue;
        }
        const int e = element(rng);
        double a = u(rng), b = u(rng);
        if (a + b > 1.0) {
            a = 1.0 - a;
            b = 1.0 - b;
        }
        const Vec3 x = mesh.point(e, {1.0 - a - b, a, b});
        p.points.push_back({x, e, i});
        p.frames.push_back(
            {hemicube_eye(mesh, e, x), static_cast<std::uint64_t>(1000 + i), -1});
    }
    return p;
}

// The rows of `probe` on `mesh`: rendered, or (with `previous`) replayed from views of
// a mesh it refines; the views of this call are kept into `kept`.
std::vector<SparseRow> rows_of(const Mesh& mesh, const Probe& probe,
                               const FormFactorOptions& options,
                               const std::vector<HemicubeView>* previous,
                               std::span<const int> first_child,
                               std::vector<HemicubeView>* kept, std::int64_t* replayed) {
    std::vector<ViewFrame> frames = probe.frames;
    for (std::size_t i = 0; i < frames.size(); ++i)
        frames[i].view = previous ? static_cast<std::int64_t>(i) : -1;
    FormFactorViews views;
    views.frames = frames;
    views.previous = previous;
    views.first_child = first_child;
    if (kept)
        kept->assign(frames.size(), HemicubeView{});
    views.kept = kept;
    views.budget = std::size_t{1} << 30;
    FormFactorHooks hooks;
    hooks.views = &views;
    FormFactorRows rows = form_factor_rows(mesh, probe.points, options, false, hooks);
    if (replayed)
        *replayed = views.replayed.load();
    return std::move(rows.basis);
}

// Two rows agree: the same row sum to 1e−12, and every entry to `tol` (a cell centre
// exactly on an edge between two children may go to either: none did in these
// families, so the entries are held to rounding).
void expect_same_row(const SparseRow& a, const SparseRow& b, double tol,
                     const std::string& where) {
    EXPECT_NEAR(a.sum(), b.sum(), 1e-12) << where;
    std::size_t i = 0, j = 0;
    double worst = 0.0;
    while (i < a.index.size() || j < b.index.size()) {
        if (j == b.index.size() || (i < a.index.size() && a.index[i] < b.index[j]))
            worst = std::max(worst, std::abs(a.value[i++]));
        else if (i == a.index.size() || b.index[j] < a.index[i])
            worst = std::max(worst, std::abs(b.value[j++]));
        else
            worst = std::max(worst, std::abs(a.value[i++] - b.value[j++]));
    }
    EXPECT_LE(worst, tol) << where;
}

// The family: fig1 and cornell, both meshers, degrees 0–3, both kernels, random marks
// over two refinements. At each mesh a probe's row replayed from the last mesh's view
// is the row rendered from the same frame; a view replayed on its own mesh is its row.
TEST(Views, ReplayOnARefinementIsTheRenderedRow) {
    std::mt19937_64 rng(20261222);  // fixed: a failing member reproduces
    int members = 0;
    for (const char* name : {"fig1", "cornell"})
        for (bool discontinuity : {false, true})
            for (int p = 0; p <= 3; ++p)
                for (HemicubeKernel kernel :
                     {HemicubeKernel::kRaster, HemicubeKernel::kRaycast}) {
                    const Scene scene = builtin_scene(name);
                    const std::string where =
                        std::string(name) + (discontinuity ? " disc" : " uniform") +
                        " p=" + std::to_string(p) +
                        (kernel == HemicubeKernel::kRaster ? " raster" : " raycast");
                    FormFactorOptions o;
                    o.resolution = 32;
                    o.hemicube_kernel = kernel;
                    o.seed = rng();
                    Mesh coarse = test::mesh_at(scene, discontinuity, p, 0.35);
                    const Probe probe = random_points(coarse, 24, rng);
                    std::vector<HemicubeView> views, again;
                    const std::vector<SparseRow> rendered =
                        rows_of(coarse, probe, o, nullptr, {}, &views, nullptr);
                    std::int64_t replayed = 0;
                    const std::vector<SparseRow> same =
                        rows_of(coarse, probe, o, &views, {}, nullptr, &replayed);
                    EXPECT_EQ(replayed, static_cast<std::int64_t>(probe.points.size()));
                    for (std::size_t i = 0; i < same.size(); ++i)
                        expect_same_row(rendered[i], same[i], 1e-12,
                                        where + " same mesh");
                    Probe moving = probe;
                    for (int round = 0; round < 2; ++round) {
                        const RefinedMesh fine =
                            refine(coarse, random_marks(coarse, 0.3, rng));
                        const std::vector<int> first =
                            first_children(fine.parent, coarse.elements.size());
                        // The probe's points now lie in children of their elements: the
                        // first child stands for the home (its plane and normal).
                        for (FormFactorPoint& pt : moving.points)
                            pt.element = first[static_cast<std::size_t>(pt.element)];
                        const std::vector<SparseRow> fresh =
                            rows_of(fine.mesh, moving, o, nullptr, {}, nullptr, nullptr);
                        const std::vector<SparseRow> reused = rows_of(
                            fine.mesh, moving, o, &views, first, &again, &replayed);
                        EXPECT_EQ(replayed,
                                  static_cast<std::int64_t>(probe.points.size()));
                        for (std::size_t i = 0; i < fresh.size(); ++i)
                            expect_same_row(fresh[i], reused[i], 1e-12,
                                            where + " round " + std::to_string(round) +
                                                " point " + std::to_string(i));
                        views = std::move(again);
                        coarse = fine.mesh;
                        ++members;
                    }
                }
    EXPECT_EQ(members, 64);
}

// first_children and kept_nodes on random refinements: children are where parent says;
// every coarse node that is still a node (each vertex, and at p ≤ 2 every node) is
// matched at its position, by the fine nodes of its own side.
TEST(Views, KeptNodesAreTheCoarseNodesAtTheirPlaces) {
    std::mt19937_64 rng(4711);
    for (const char* name : {"fig1", "cornell"})
        for (bool discontinuity : {false, true})
            for (int p = 0; p <= 3; ++p) {
                const Scene scene = builtin_scene(name);
                const Mesh coarse = test::mesh_at(scene, discontinuity, p, 0.3);
                const RefinedMesh fine = refine(coarse, random_marks(coarse, 0.3, rng));
                const std::vector<int> first =
                    first_children(fine.parent, coarse.elements.size());
                ASSERT_EQ(first.size(), coarse.elements.size() + 1);
                for (std::size_t P = 0; P < coarse.elements.size(); ++P)
                    for (int e = first[P]; e < first[P + 1]; ++e)
                        EXPECT_EQ(fine.parent[static_cast<std::size_t>(e)],
                                  static_cast<int>(P));
                const std::vector<int> kept = kept_nodes(coarse, fine.mesh, fine.parent);
                ASSERT_EQ(kept.size(), fine.mesh.nodes.size());
                std::vector<int> times(coarse.nodes.size(), 0);
                for (std::size_t i = 0; i < kept.size(); ++i) {
                    if (kept[i] < 0)
                        continue;
                    ++times[static_cast<std::size_t>(kept[i])];
                    const Node& a = fine.mesh.nodes[i];
                    const Node& b = coarse.nodes[static_cast<std::size_t>(kept[i])];
                    EXPECT_EQ(a.surface, b.surface);
                    EXPECT_LE(glm::length(a.position - b.position),
                              1e-9 * scene_diagonal(scene));
                }
                const std::string where = std::string(name) + " p=" + std::to_string(p);
                for (std::size_t j = 0; j < coarse.nodes.size(); ++j) {
                    EXPECT_LE(times[j], 1) << where << " node " << j;
                    if (p >= 1 && p <= 2) {
                        EXPECT_EQ(times[j], 1) << where << " node " << j << " lost";
                    }
                }
            }
}

// K in double: in single precision a row that differs by rounding may round to a
// neighbouring float, 6e−8 of the entry, and the answers would differ by that.
JobSpec adaptive_job(Method method, int degree, int indicator_points,
                     MeshType start = MeshType::kUniform) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.degree = degree;
    job.method = method;
    job.target_elements = 150;
    job.mesh_type = MeshType::kAdaptive;
    job.adaptive.start = start;
    job.solver.k_values = KValues::kDouble;
    job.adaptive.target_error = 1e-6;
    job.adaptive.max_rounds = 3;
    job.adaptive.fraction = 0.6;
    job.adaptive.indicator_points = indicator_points;
    job.form_factors.resolution = 32;
    return job;
}

// Reusing views changes the cost, not the answer: the same rounds, indicators and
// radiosity as rendering every hemicube of the same frames; and the replays are the
// points that stayed (at p ≤ 2 collocation every node of the last mesh).
TEST(Views, AdaptiveReuseSolvesTheSameSystem) {
    struct Case {
        Method method;
        int degree, points;
        MeshType start;
    };
    for (const Case c : {Case{Method::kCollocation, 1, 1, MeshType::kDiscontinuity},
                         Case{Method::kCollocation, 2, 3, MeshType::kUniform},
                         Case{Method::kCollocation, 3, 1, MeshType::kUniform},
                         Case{Method::kGalerkin, 2, 1, MeshType::kUniform}}) {
        JobSpec reuse = adaptive_job(c.method, c.degree, c.points, c.start),
                render = reuse;
        render.adaptive.reuse = false;
        const Result a = test::run(reuse), b = test::run(render);
        const std::string where =
            std::string(c.method == Method::kGalerkin ? "galerkin" : "collocation") +
            " p=" + std::to_string(c.degree) + " points=" + std::to_string(c.points);
        ASSERT_TRUE(a.adaptive && b.adaptive) << where;
        ASSERT_EQ(a.adaptive->rounds.size(), b.adaptive->rounds.size()) << where;
        ASSERT_EQ(a.nodes.size(), b.nodes.size()) << where;
        double largest = 0.0, worst = 0.0;
        for (std::size_t i = 0; i < a.nodes.size(); ++i)
            for (int ch = 0; ch < 3; ++ch) {
                largest = std::max(largest, std::abs(b.nodes[i].radiosity[ch]));
                worst = std::max(
                    worst, std::abs(a.nodes[i].radiosity[ch] - b.nodes[i].radiosity[ch]));
            }
        EXPECT_LE(worst, 1e-9 * largest) << where;
        const auto& ra = a.adaptive->rounds;
        const auto& rb = b.adaptive->rounds;
        for (std::size_t k = 0; k < ra.size(); ++k) {
            EXPECT_EQ(ra[k].nodes, rb[k].nodes) << where;
            EXPECT_NEAR(ra[k].indicator_rel, rb[k].indicator_rel,
                        1e-9 * rb[k].indicator_rel)
                << where;
            EXPECT_EQ(rb[k].replayed, 0) << where;
            EXPECT_EQ(rb[k].indicator_replayed, 0) << where;
            EXPECT_LE(ra[k].replayed, ra[k].hemicubes) << where;
            EXPECT_LE(ra[k].indicator_replayed, ra[k].indicator_hemicubes) << where;
            if (k == 0) {
                EXPECT_EQ(ra[k].replayed, 0) << where;
                continue;
            }
            EXPECT_GT(ra[k].replayed, 0) << where;
            if (c.method == Method::kCollocation && c.degree <= 2) {
                EXPECT_EQ(ra[k].replayed, ra[k - 1].nodes) << where << " round " << k;
            }
            if (c.points == 3) {
                EXPECT_GT(ra[k].indicator_replayed, 0) << where;
            } else {
                EXPECT_EQ(ra[k].indicator_replayed, 0) << where;  // a single point moves
            }
        }
    }
}

// The residual's own resolution: the job's N by default (the same rounds as naming it),
// another N gives another indicator, and admission counts the indicator's cells at it.
TEST(Views, IndicatorResolutionIsTheResidualsHemicube) {
    JobSpec job = adaptive_job(Method::kCollocation, 1, 1);
    job.adaptive.max_rounds = 2;
    JobSpec same = job, coarse = job;
    same.adaptive.indicator_resolution = job.form_factors.resolution;
    coarse.adaptive.indicator_resolution = 8;
    const Result a = test::run(job), b = test::run(same), c = test::run(coarse);
    ASSERT_TRUE(a.adaptive && b.adaptive && c.adaptive);
    ASSERT_EQ(a.adaptive->rounds.size(), b.adaptive->rounds.size());
    for (std::size_t k = 0; k < a.adaptive->rounds.size(); ++k)
        EXPECT_EQ(a.adaptive->rounds[k].indicator_rel,
                  b.adaptive->rounds[k].indicator_rel);
    EXPECT_EQ(a.adaptive->rounds[0].nodes, c.adaptive->rounds[0].nodes);
    EXPECT_NE(a.adaptive->rounds[0].indicator_rel, c.adaptive->rounds[0].indicator_rel);
    const JobEstimate ea = estimate(job, 1'000'000), ec = estimate(coarse, 1'000'000);
    EXPECT_LT(ec.cell_visits, ea.cell_visits);
    EXPECT_EQ(ec.hemicubes, ea.hemicubes);
}

// A minimum growth marks at least its share of the elements every round.
TEST(Views, MinGrowthMarksAtLeastItsShare) {
    JobSpec job = adaptive_job(Method::kCollocation, 1, 1);
    job.adaptive.fraction = 0.05;  // Dörfler's set alone is a handful of elements
    job.adaptive.min_growth = 0.25;
    const Result r = test::run(job);
    ASSERT_TRUE(r.adaptive);
    const auto& rounds = r.adaptive->rounds;
    ASSERT_EQ(rounds.size(), 3u);
    for (std::size_t k = 0; k + 1 < rounds.size(); ++k)
        EXPECT_GE(rounds[k].marked, static_cast<std::int64_t>(std::ceil(
                                        0.25 * static_cast<double>(rounds[k].elements))));
    JobSpec dorfler = job;
    dorfler.adaptive.min_growth = 0.0;
    const Result d = test::run(dorfler);
    EXPECT_LT(d.adaptive->rounds[0].marked, rounds[0].marked);
}

}  // namespace
}  // namespace femrad
