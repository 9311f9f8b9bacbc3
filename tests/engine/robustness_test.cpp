// Jobs at the extremes of what the validator accepts: each is either solved right or
// refused with the pointer of the field at fault, never solved wrongly in silence.
#include <femrad/error.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/names.hpp>

#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <random>

namespace femrad {
namespace {

using test::furnace;
using test::run;

// The pointer of the InputError that f throws ("<none>" when it throws none).
template <typename F>
std::string refusal(F&& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.field() ? std::string(name(*e.field())) : e.pointer();
    }
    return "<none>";
}

// Counts never wrap: from 100 mm down to the smallest subnormal the element count of
// the Cornell box never falls as the edge shrinks, and saturates at kSaturatedCount.
TEST(Robustness, ElementCountsSaturateInsteadOfWrapping) {
    const Scene cornell = builtin_scene("cornell");
    std::int64_t previous = 0;
    for (double h = 100.0; h > 0.0; h /= 7.0) {
        const std::int64_t n = uniform_element_count(cornell, h);
        EXPECT_GE(n, previous) << "h=" << h;
        EXPECT_LE(n, kSaturatedCount) << "h=" << h;
        previous = n;
    }
    EXPECT_EQ(previous, kSaturatedCount);
    EXPECT_EQ(uniform_element_count(cornell, std::numeric_limits<double>::denorm_min()),
              kSaturatedCount);
    EXPECT_EQ(saturated_count(std::numeric_limits<double>::infinity()), kSaturatedCount);
    EXPECT_EQ(saturated_count(std::numeric_limits<double>::quiet_NaN()), kSaturatedCount);
}

// A tiny max_edge is refused at max_edge by solve() and estimated above every
// limit (never a wrapped or negative count), for both meshers.
TEST(Robustness, TinyEdgesAreRefusedAtTheirPointer) {
    for (double h : {1e-3, 2.5e-7, 1e-7, 1e-8, 1e-100, 4.9e-324})
        for (MeshType type : {MeshType::kUniform, MeshType::kDiscontinuity}) {
            JobSpec job;
            job.scene = builtin_scene("cornell");
            job.mesh_type = type;
            job.max_edge = h;
            job.degree = 3;
            job.method = Method::kGalerkin;
            const JobEstimate e = estimate(job, 1000);
            EXPECT_FALSE(e.meshed) << h;
            EXPECT_GT(e.elements, kMaxMeshElements) << h;
            EXPECT_GE(e.nodes, e.elements) << h;
            EXPECT_GE(e.hemicubes, e.elements) << h;
            EXPECT_GT(e.k_bytes, 0) << h;
            EXPECT_EQ(refusal([&] { run(job); }), "max_edge") << h;
            EXPECT_EQ(refusal([&] { mesh_for(job); }), "max_edge") << h;
        }
}

// The midpoint cells sum to T > 1: where ρ·T ≥ 1 the closed box has no physical
// solution (B = −39.5 for an exact 100 at ρ = 0.99, N = 4), and the job is refused at
// form_factors.cells; below, the solution is positive. Exact cells always solve.
TEST(Robustness, MidpointCellsNearRhoOneAreRefusedOrPositive) {
    for (int N : {2, 4, 6, 8, 16, 64})
        for (double rho : {0.5, 0.9, 0.97, 0.99, 0.999}) {
            const double T = hemicube_cells(N, CellFormFactors::kMidpoint)->total();
            JobSpec job;
            job.scene = furnace(rho);
            job.max_edge = 0.75;
            job.form_factors.resolution = N;
            job.form_factors.cells = CellFormFactors::kMidpoint;
            job.solver.tolerance = 1e-10;
            job.solver.max_iterations = 200000;
            if (rho * T >= 1.0) {
                EXPECT_EQ(refusal([&] { run(job); }), "form_factors.cells")
                    << "N=" << N << " rho=" << rho;
                EXPECT_EQ(refusal([&] { estimate(job, 1000); }), "form_factors.cells");
                job.form_factors.cells = CellFormFactors::kExact;
            }
            const Result r = run(job);
            double lowest = 1e300;
            for (const NodeResult& n : r.nodes)
                lowest = std::min(lowest, n.radiosity[0]);
            EXPECT_GT(lowest, 0.0) << "N=" << N << " rho=" << rho;
            if (job.form_factors.cells == CellFormFactors::kExact) {
                EXPECT_NEAR(lowest, 1.0 / (1.0 - rho), 1e-6 / (1.0 - rho))
                    << "N=" << N << " rho=" << rho;
            }
        }
}

// A lamp 2 cm over a floor casts a step the mesh does not follow: Galerkin (any degree)
// and collocation of degree ≥ 2 may then give negative nodal radiosity, and the result
// says so with the surface's pointer; collocation at degree 1 stays non-negative.
TEST(Robustness, NegativeRadiosityIsWarnedAbout) {
    Scene s;
    Surface floor, lamp;
    floor.name = "floor";
    floor.vertices = {Vec3(-1.5, 0, -1.5), Vec3(-1.5, 0, 1.5), Vec3(1.5, 0, 1.5),
                      Vec3(1.5, 0, -1.5)};
    floor.reflectance = {0.5, 0.5, 0.5};
    lamp.name = "lamp";
    lamp.vertices = {Vec3(-0.5, 0.02, -0.5), Vec3(0.5, 0.02, -0.5), Vec3(0.5, 0.02, 0.5),
                     Vec3(-0.5, 0.02, 0.5)};
    lamp.emission = {1.0, 1.0, 1.0};
    s.surfaces = {floor, lamp};
    for (Method method : {Method::kCollocation, Method::kGalerkin})
        for (int p = 1; p <= 3; ++p) {
            JobSpec job;
            job.scene = s;
            job.max_edge = 0.7;
            job.degree = p;
            job.method = method;
            job.form_factors.resolution = 64;
            const Result r = run(job);
            double lowest = 0.0;
            for (const NodeResult& n : r.nodes)
                lowest = std::min(lowest, n.radiosity[0]);
            std::string warning;
            std::optional<JobField> about;
            for (const Warning& w : r.warnings)
                if (w.message.find("negative radiosity") != std::string::npos) {
                    warning = w.message;
                    about = w.field;
                }
            const std::string what =
                std::string(method == Method::kGalerkin ? "galerkin" : "collocation") +
                " p=" + std::to_string(p);
            if (lowest < 0.0) {
                EXPECT_NE(warning.find("/surfaces/0"), std::string::npos) << what;
                EXPECT_EQ(about, method == Method::kGalerkin ? JobField::kMethod
                                                             : JobField::kDegree)
                    << what << ": " << warning;
            } else {
                EXPECT_TRUE(warning.empty()) << what << ": " << warning;
            }
            if (method == Method::kCollocation && p == 1) {
                EXPECT_GE(lowest, 0.0) << what;
            }
            if (method == Method::kGalerkin) {
                EXPECT_LT(lowest, 0.0)
                    << what << ": the scene no longer tests the warning";
            }
        }
}

Scene translated(Scene s, const Vec3& d) {
    for (Surface& surface : s.surfaces)
        for (Vec3& v : surface.vertices)
            v += d;
    return s;
}

// A translation changes nothing beyond rounding: fig1 moved by up to 1e8 (where a
// coordinate keeps 1e-8 of the room) gives the radiosity of fig1 at the origin, node by
// node, for random directions of the move.
TEST(Robustness, TranslationChangesNothing) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.max_edge = 0.25;
    job.form_factors.resolution = 32;
    const Result base = run(job);
    std::mt19937_64 rng(5);
    std::normal_distribution<double> g(0.0, 1.0);
    for (double distance : {1e3, 3e7, 1e8}) {
        const Vec3 d = distance * glm::normalize(Vec3(g(rng), g(rng), g(rng)));
        JobSpec moved = job;
        moved.scene = translated(job.scene, d);
        const Result r = run(moved);
        ASSERT_EQ(r.nodes.size(), base.nodes.size());
        double worst = 0.0, largest = 0.0, sum = 0.0;
        for (size_t i = 0; i < r.nodes.size(); ++i)
            for (int c = 0; c < 3; ++c) {
                largest = std::max(largest, base.nodes[i].radiosity[c]);
                const double e =
                    std::abs(r.nodes[i].radiosity[c] - base.nodes[i].radiosity[c]);
                worst = std::max(worst, e);
                sum += e;
            }
        std::cout << "fig1 moved by " << distance << ": largest nodal change "
                  << worst / largest << " of the largest B, mean "
                  << sum / (3.0 * r.nodes.size()) / largest << "\n";
        EXPECT_LT(worst, 1e-8 * largest) << "moved by " << distance;
        EXPECT_LT(sum / (3.0 * r.nodes.size()), 1e-9 * largest)
            << "moved by " << distance;
        // The nodes are where they were, moved.
        EXPECT_LT(glm::length(r.nodes[7].position - d - base.nodes[7].position),
                  1e-7 * distance);
    }
}

Scene scaled(Scene s, double k) {
    for (Surface& surface : s.surfaces)
        for (Vec3& v : surface.vertices)
            v *= k;
    if (s.camera) {
        s.camera->position *= k;
        s.camera->look_at *= k;
    }
    return s;
}

// A change of units changes nothing: fig1 scaled by 1e-300 to 1e300 (its lengths, the
// element edge and the sample spacing with it) gives the radiosity of fig1 node by node,
// its nodes scaled, the same error figures, and power scaled by k².
TEST(Robustness, ScaleChangesNothing) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.max_edge = 0.25;
    job.form_factors.resolution = 32;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.mesh_type = MeshType::kUniform;
    job.error.recipe.max_edge = 0.2;
    job.error.recipe.resolution = 32;
    job.error.recipe.solves = 1;
    job.error.sampling.spacing = 0.1;
    // The centred grid (the default) puts samples exactly on the edges of surfaces.
    const Result base = run(job);
    ASSERT_TRUE(base.metrics && base.metrics->error);
    for (double k : {1e-300, 1e-200, 1e-100, 1e-20, 1e-15, 3.0, 1e15, 1e20, 1e78, 1e100,
                     1e200, 1e300}) {
        JobSpec big = job;
        big.scene = scaled(job.scene, k);
        big.max_edge = job.max_edge * k;
        big.error.recipe.max_edge = job.error.recipe.max_edge * k;
        big.error.sampling.spacing = job.error.sampling.spacing * k;
        Result r;
        try {
            r = run(big);
        } catch (const std::exception& e) {
            ADD_FAILURE() << "scaled by " << k << ": " << e.what();
            continue;
        }
        ASSERT_EQ(r.nodes.size(), base.nodes.size()) << k;
        double worst = 0.0, largest = 0.0, where = 0.0;
        for (size_t i = 0; i < r.nodes.size(); ++i) {
            for (int c = 0; c < 3; ++c) {
                largest = std::max(largest, base.nodes[i].radiosity[c]);
                worst = std::max(worst, std::abs(r.nodes[i].radiosity[c] -
                                                 base.nodes[i].radiosity[c]));
            }
            where = std::max(
                where, glm::length(r.nodes[i].position / k - base.nodes[i].position));
        }
        std::cout << "fig1 scaled by " << k << ": largest nodal change "
                  << worst / largest << " of the largest B\n";
        EXPECT_LT(worst, 1e-8 * largest) << "scaled by " << k;
        EXPECT_LT(where, 1e-12) << "scaled by " << k;
        EXPECT_TRUE(r.solver.converged) << "scaled by " << k;
        // Power is radiosity × area: in the scene's units while k² is a double, and in
        // the frame's units (with a warning) beyond.
        const bool representable = k * k > 1e-290 && k * k < 1e290;
        for (int c = 0; c < 3; ++c) {
            if (representable) {
                EXPECT_NEAR(r.energy.emitted[c] / (k * k), base.energy.emitted[c],
                            1e-12 * base.energy.emitted[c])
                    << k;
            }
            EXPECT_TRUE(std::isfinite(r.energy.emitted[c]) && r.energy.emitted[c] > 0.0)
                << k;
            EXPECT_NEAR(r.energy.imbalance[c], base.energy.imbalance[c], 1e-9) << k;
        }
        std::vector<Warning> expected = base.warnings;
        if (!representable)
            expected.push_back(r.warnings.empty() ? Warning{} : r.warnings.back());
        EXPECT_TRUE(r.warnings == expected) << "scaled by " << k;
        if (!representable) {
            EXPECT_EQ(r.warnings.back().result_member, "energy") << k;
        }
        ASSERT_TRUE(r.metrics && r.metrics->error) << k;
        EXPECT_NEAR(r.metrics->error->rms_rel_luminance,
                    base.metrics->error->rms_rel_luminance,
                    1e-8 * base.metrics->error->rms_rel_luminance)
            << k;
        EXPECT_EQ(r.metrics->error->samples, base.metrics->error->samples) << k;
    }
}

// The discontinuity mesher (CGAL's constrained Delaunay refinement) builds the same mesh
// at any scale. Scaled by a power of two the frame's scene is the base's, bit for bit
// (a factor like 3 rounds the input, and Delaunay ties among co-circular points then
// fall another way: another triangulation of the same quality).
TEST(Robustness, ScaleChangesNothingOnADiscontinuityMesh) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.mesh_type = MeshType::kDiscontinuity;
    job.max_edge = 0.3;
    job.form_factors.resolution = 32;
    const Result base = run(job);
    for (double k : {std::ldexp(1.0, -800), std::ldexp(1.0, -70), std::ldexp(1.0, 70),
                     std::ldexp(1.0, 800)}) {
        JobSpec big = job;
        big.scene = scaled(job.scene, k);
        big.max_edge = job.max_edge * k;
        const Result r = run(big);
        ASSERT_EQ(r.mesh.elements.size(), base.mesh.elements.size()) << k;
        ASSERT_EQ(r.nodes.size(), base.nodes.size()) << k;
        double worst = 0.0, largest = 0.0;
        for (size_t i = 0; i < r.nodes.size(); ++i)
            for (int c = 0; c < 3; ++c) {
                largest = std::max(largest, base.nodes[i].radiosity[c]);
                worst = std::max(worst, std::abs(r.nodes[i].radiosity[c] -
                                                 base.nodes[i].radiosity[c]));
            }
        EXPECT_LT(worst, 1e-8 * largest) << "scaled by " << k;
        // The same elements, in the scene's units (areas where k² is a double).
        for (size_t e = 0; e < r.mesh.elements.size(); ++e) {
            for (int v = 0; v < 3; ++v)
                ASSERT_EQ(r.mesh.elements[e].vertices[v] / k,
                          base.mesh.elements[e].vertices[v])
                    << k;
            if (std::abs(std::log2(k)) < 400) {
                ASSERT_EQ(r.mesh.elements[e].area / (k * k), base.mesh.elements[e].area)
                    << k;
            }
        }
    }
}

// A scene is refused at any scale for what is wrong with it, at the same pointer, and
// the lengths in the message are in the scene's own units.
TEST(Robustness, RefusalsAtAnyScaleSpeakInTheScenesUnits) {
    Scene bent = builtin_scene("fig1");
    Surface& s = bent.surfaces[0];
    const PolygonFrame f = polygon_frame(s.vertices);
    s.vertices[2] += 1e-3 * f.diameter * f.normal;  // 100× the planarity tolerance
    const auto reason = [](const Scene& scene, std::string& pointer) {
        try {
            validate(scene);
        } catch (const InputError& e) {
            pointer = e.pointer();
            return e.reason();
        }
        return std::string("<none>");
    };
    std::string base_pointer;
    const std::string base = reason(bent, base_pointer);
    ASSERT_NE(base.find("off the polygon's plane"), std::string::npos) << base;
    const double base_distance = std::stod(base.substr(base.find("lies ") + 5));
    for (double k : {1e-300, 1e-100, 1e100, 1e300}) {
        std::string pointer;
        const std::string r = reason(scaled(bent, k), pointer);
        // The fitted plane leaves all four vertices of the quad equally far off: which
        // one is named is a tie that rounding breaks.
        EXPECT_EQ(pointer.substr(0, 21), base_pointer.substr(0, 21)) << k << ": " << r;
        ASSERT_NE(r.find("lies "), std::string::npos) << k << ": " << r;
        const double distance = std::stod(r.substr(r.find("lies ") + 5));
        EXPECT_NEAR(distance / k, base_distance, 1e-5 * base_distance) << r;
    }
    // The same scene without the bend is accepted at every scale.
    for (double k : {1e-300, 1e300})
        EXPECT_NO_THROW(validate(scaled(builtin_scene("fig1"), k))) << k;
}

// The scene turned about the unit cube's centre by a random rotation (none for seed 0).
Scene turned(Scene s, std::uint64_t seed) {
    if (seed == 0)
        return s;
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    const glm::dvec4 q = glm::normalize(glm::dvec4(g(rng), g(rng), g(rng), g(rng)));
    const glm::dquat r(q.w, q.x, q.y, q.z);
    for (Surface& f : s.surfaces)
        for (Vec3& v : f.vertices)
            v = Vec3(0.5) + r * (v - Vec3(0.5));
    return s;
}

// A closed unit cube lit from its floor (E = 1, every ρ = 0.5) with a square plate at
// mid-height, turned by a random rotation about the cube's centre. `kind`: 0 a plate
// facing up alone; 1 a two-sided plate, two coincident surfaces back to back; 2 the same
// with the lower surface `gap` below the upper.
Scene lit_cube_with_plate(int kind, double gap, std::uint64_t seed) {
    Scene s = builtin_scene("furnace");
    s.camera.reset();
    for (Surface& f : s.surfaces) {
        f.emission = {0.0, 0.0, 0.0};
        f.reflectance = {0.5, 0.5, 0.5};
    }
    s.surfaces[0].emission = {1.0, 1.0, 1.0};  // "bottom", y = 0, facing +y
    const auto plate = [](double y, bool up, const std::string& name) {
        Surface p;
        p.name = name;
        p.reflectance = {0.5, 0.5, 0.5};
        // Not a square: its ear clipping has no tie between the diagonals for rounding
        // to break, so both plates of a pair are meshed alike.
        p.vertices = {{0.2, y, 0.25}, {0.3, y, 0.8}, {0.75, y, 0.7}, {0.8, y, 0.3}};
        if (!up)
            std::reverse(p.vertices.begin(), p.vertices.end());
        return p;
    };
    s.surfaces.push_back(plate(0.5, true, "plate top"));
    if (kind >= 1)
        s.surfaces.push_back(plate(kind == 2 ? 0.5 - gap : 0.5, false, "plate bottom"));
    return turned(s, seed);
}

// A two-sided wall is two coincident surfaces back to back (what many exporters write).
// Seen from a point of the one, the other lies in the point's own plane, at its horizon,
// and has no form factor; rounding used to put its front just above the eye, where it
// filled the hemisphere: 8.5 % of the power escaped the closed cube. Now the wall gives
// what a wall of two surfaces 1e-7 apart gives, for random orientations, every degree and
// both methods, and the power balances as well as with a one-sided plate.
TEST(Robustness, TwoSidedWallsOfCoincidentSurfaces) {
    for (HemicubeKernel kernel : {HemicubeKernel::kRaster, HemicubeKernel::kRaycast})
        for (std::uint64_t seed : {1u, 2u})
            for (int degree : {0, 1, 2})
                for (Method method : {Method::kCollocation, Method::kGalerkin}) {
                    JobSpec job;
                    job.form_factors.hemicube_kernel = kernel;
                    job.max_edge = 0.25;
                    job.degree = degree;
                    job.method = method;
                    job.form_factors.resolution = 32;
                    job.seed = seed;
                    job.scene = lit_cube_with_plate(1, 0.0, seed);
                    const Result wall = run(job);
                    job.scene = lit_cube_with_plate(2, 1e-7, seed);
                    const Result apart = run(job);
                    const std::string what =
                        std::string(to_string(kernel)) + ", seed " +
                        std::to_string(seed) + ", degree " + std::to_string(degree) +
                        ", " + (method == Method::kGalerkin ? "galerkin" : "collocation");
                    ASSERT_EQ(wall.nodes.size(), apart.nodes.size()) << what;
                    double worst = 0.0, largest = 0.0;
                    size_t at = 0;
                    for (size_t i = 0; i < wall.nodes.size(); ++i) {
                        largest = std::max(largest, apart.nodes[i].radiosity[0]);
                        const double d = std::abs(wall.nodes[i].radiosity[0] -
                                                  apart.nodes[i].radiosity[0]);
                        if (d > worst)
                            worst = d, at = i;
                    }
                    std::cout << what << ": largest change " << worst / largest
                              << " of the largest B, on surface "
                              << wall.nodes[at].surface << "; power escaped "
                              << wall.energy.escaped[0] << "\n";
                    EXPECT_LT(
                        glm::length(wall.nodes[at].position - apart.nodes[at].position),
                        1e-6)
                        << what;
                    EXPECT_LT(worst, 1e-3 * largest) << what;
                    EXPECT_LT(wall.energy.escaped[0], 1e-6) << what;
                    EXPECT_LT(wall.energy.imbalance[0], 0.01) << what;
                }
}

// The warnings about surfaces too close to be solved right (docs/scenes.md), in the lit
// cube of lit_cube_with_plate turned at random, plus a second plate: each case is warned
// about at the later surface's pointer, naming the other; the cases that are fine are
// not, nor is any built-in scene (the Cornell ceiling's pieces share edges around the
// light, which hangs just below them).
TEST(Robustness, SurfacesTooCloseToSolveAreWarnedAbout) {
    const double diagonal = std::sqrt(3.0);
    const auto warnings_of = [](const Scene& s) {
        std::vector<std::string> out;
        for (const SceneWarning& w : validate(s))
            out.push_back(w.pointer + ": " + w.message);
        return out;
    };
    // A second plate in the plane y = 0.5 + dy, facing up or down, shifted by dx.
    const auto with_plate = [](bool up, double dy, double dx, std::uint64_t seed) {
        Scene s = lit_cube_with_plate(0, 0.0, 0);  // plate top: /surfaces/6
        Surface p = s.surfaces[6];
        p.name = "second";
        for (Vec3& v : p.vertices)
            v += Vec3(dx, dy, 0.0);
        if (!up)
            std::reverse(p.vertices.begin(), p.vertices.end());
        s.surfaces.push_back(p);
        return turned(s, seed);
    };
    for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
        const std::string what = "seed " + std::to_string(seed);
        // Warned about: overlapping in one plane, facing the same way (also 1e-7 apart).
        for (double dy : {0.0, 1e-7}) {
            const auto w = warnings_of(with_plate(true, dy, 0.2, seed));
            ASSERT_EQ(w.size(), 1u) << what << ", dy " << dy;
            EXPECT_EQ(w[0].rfind("/surfaces/7: overlaps /surfaces/6", 0), 0u) << w[0];
        }
        // Warned about: face to face across a gap the hemicube cannot resolve.
        for (double gap : {1e-10, 1e-8, 5e-7}) {
            const auto w = warnings_of(with_plate(false, gap * diagonal, 0.1, seed));
            ASSERT_EQ(w.size(), 1u) << what << ", gap " << gap;
            EXPECT_EQ(w[0].rfind("/surfaces/7: faces /surfaces/6", 0), 0u) << w[0];
        }
        // Fine: face to face 1e-4 apart, back to back (coincident or not), side by side
        // in one plane, sharing an edge.
        EXPECT_TRUE(warnings_of(with_plate(false, 1e-4 * diagonal, 0.1, seed)).empty())
            << what;
        EXPECT_TRUE(warnings_of(with_plate(false, 0.0, 0.0, seed)).empty()) << what;
        EXPECT_TRUE(warnings_of(with_plate(false, -1e-7, 0.0, seed)).empty()) << what;
        EXPECT_TRUE(warnings_of(with_plate(true, 0.0, 0.6, seed)).empty()) << what;
    }
    for (const BuiltinSceneInfo& info : builtin_scenes())
        EXPECT_TRUE(warnings_of(builtin_scene(info.name)).empty()) << info.name;
    // The solve reports them too.
    JobSpec job;
    job.scene = with_plate(true, 0.0, 0.2, 1);
    job.max_edge = 0.3;
    job.form_factors.resolution = 16;
    const Result r = run(job);
    EXPECT_EQ(std::count_if(r.warnings.begin(), r.warnings.end(),
                            [](const Warning& w) {
                                return w.scene_pointer == "/surfaces/7" &&
                                       w.message.rfind("overlaps", 0) == 0;
                            }),
              1);
}

// EQ 10 from no samples would report zero error: a sample spacing that gives none (or
// too many to count) is refused at error.sampling.spacing, from 1e-300 to 1e308.
TEST(Robustness, SampleSpacingsThatGiveNoSamplesAreRefused) {
    const Scene fig1 = builtin_scene("fig1");
    for (double spacing : {1e-300, 1e-20, 1e10, 1e308}) {
        SampleOptions o;
        o.spacing = spacing;
        EXPECT_EQ(refusal([&] { surface_samples(fig1, o); }), "error.sampling.spacing")
            << spacing;
    }
    SampleOptions fine;
    fine.spacing = 0.05;
    EXPECT_GT(surface_samples(fig1, fine).size(), 1000u);
}

// The radiosity is linear in E: the closed furnace gives B = 2E for E from 1e-300 to
// 1e300 (1e-170 gave 0 and 1e154 failed as ‖E‖² left the double range), and an E whose
// radiosity cannot be a double is reported as not converged, with that reason.
TEST(Robustness, EmissionAtTheEndsOfTheDoubleRange) {
    for (double E : {1e-300, 1e-170, 1e-20, 1e154, 1e200, 1e300}) {
        JobSpec job;
        job.scene = furnace(0.5);
        for (Surface& s : job.scene.surfaces)
            s.emission = {E, E, E};
        job.max_edge = 0.75;
        job.form_factors.resolution = 16;
        job.solver.tolerance = 1e-12;
        const Result r = run(job);
        EXPECT_TRUE(r.solver.converged) << "E=" << E;
        for (const NodeResult& n : r.nodes)
            ASSERT_NEAR(n.radiosity[1] / (2.0 * E), 1.0, 1e-9) << "E=" << E;
    }
    JobSpec job;
    job.scene = furnace(0.9);
    for (Surface& s : job.scene.surfaces)
        s.emission = {1e308, 1e308, 1e308};
    job.max_edge = 0.75;
    job.form_factors.resolution = 16;
    const Result r = run(job);
    EXPECT_FALSE(r.solver.converged);
    EXPECT_NE(r.solver.channels[0].reason.find("overflows"), std::string::npos)
        << r.solver.channels[0].reason;
}

}  // namespace
}  // namespace femrad
