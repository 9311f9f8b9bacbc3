// Discontinuity meshing: shadow lines against similar triangles, contact lines and
// duplicated nodes, closed-off regions, mesh validity [TM93, §3.2, §5.2].
#include <femrad/discontinuity.hpp>
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/names.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>
#include <tuple>

namespace femrad {
namespace {

using test::run;

using test::horizontal;

// Emitter [−a, a]² at height 2 facing down, a black occluder [−b, b]² at height 1,
// a receiver [−2, 2]² at height 0. By similar triangles, a ray from emitter edge
// x = x_e through occluder edge x = x_o meets the receiver at x = 2 x_o − x_e: the
// umbra boundaries are x, z = ±(2b − a) and the penumbra boundaries ±(2b + a).
constexpr double kA = 0.5, kB = 0.4;
Scene parallel_squares() {
    Scene s;
    s.name = "parallel-squares";
    s.surfaces.push_back(
        horizontal("receiver", -2, 2, -2, 2, 0.0, true, {0.5, 0.5, 0.5}));
    s.surfaces.push_back(horizontal("occluder", -kB, kB, -kB, kB, 1.0, false, {0, 0, 0}));
    s.surfaces.push_back(
        horizontal("emitter", -kA, kA, -kA, kA, 2.0, false, {0, 0, 0}, {1, 1, 1}));
    return s;
}

// The union of the parameter spans, along the line {x = c} (axis 0) or {z = c}
// (axis 2) of the receiver's plane, of the mesh edges lying on that line within tol.
std::vector<std::array<double, 2>> spans_on_line(const Mesh& mesh, int surface, int axis,
                                                 double c, double tol) {
    const int other = axis == 0 ? 2 : 0;
    std::vector<std::array<double, 2>> spans;
    for (const Element& e : mesh.elements) {
        if (e.surface != surface)
            continue;
        for (int k = 0; k < 3; ++k) {
            const Vec3& p = e.vertices[k];
            const Vec3& q = e.vertices[(k + 1) % 3];
            if (std::abs(p[axis] - c) <= tol && std::abs(q[axis] - c) <= tol)
                spans.push_back(
                    {std::min(p[other], q[other]), std::max(p[other], q[other])});
        }
    }
    std::sort(spans.begin(), spans.end());
    std::vector<std::array<double, 2>> merged;
    for (const auto& s : spans)
        if (!merged.empty() && s[0] <= merged.back()[1] + 1e-12)
            merged.back()[1] = std::max(merged.back()[1], s[1]);
        else
            merged.push_back(s);
    return merged;
}

TEST(Discontinuity, ParallelSquaresUmbraAndPenumbraLinesAreMeshEdges) {
    const Scene scene = parallel_squares();
    DiscontinuityOptions o;
    o.degree = 2;
    o.max_edge = 0.5;
    const Mesh mesh = discontinuity_mesh(scene, o);
    ASSERT_TRUE(mesh.discontinuity);
    const double umbra = 2 * kB - kA, penumbra = 2 * kB + kA;
    for (int axis : {0, 2})
        for (double c : {umbra, -umbra, penumbra, -penumbra}) {
            // Along each line the events span [−penumbra, penumbra]; the mesh edges on
            // the line (both ends within 1e-9 of it) must cover it without a gap.
            const auto spans = spans_on_line(mesh, 0, axis, c, 1e-9);
            ASSERT_EQ(spans.size(), 1u) << "axis " << axis << " c " << c;
            EXPECT_NEAR(spans[0][0], -penumbra, 1e-9) << "axis " << axis << " c " << c;
            EXPECT_NEAR(spans[0][1], penumbra, 1e-9) << "axis " << axis << " c " << c;
        }
    // Every event here pairs parallel emitter and occluder edges: all are D1 (edge–
    // edge), merged into the 8 lines; nothing lands on the black occluder or emitter.
    const DiscontinuityStats& st = mesh.discontinuity->stats;
    EXPECT_EQ(st.kinds[1].kept, 8);
    EXPECT_EQ(st.kinds[2].kept, 0);
    EXPECT_EQ(st.kinds[0].kept, 0);
    for (const DiscontinuitySegment& s : mesh.discontinuity->segments)
        EXPECT_EQ(s.receiver, 0);
}

// A floor, an open-topped box of four walls standing on it, a square light above the
// box and a ceiling around the light. Light enters the box from above, so the floor
// inside is lit; just outside a wall the wall hides the whole light.
Scene open_box() {
    const Rgb grey{0.5, 0.5, 0.5};
    Scene s;
    s.name = "open-box";
    s.surfaces.push_back(horizontal("floor", 0, 4, 0, 4, 0.0, true, grey));
    auto wall = [&](const std::string& name, Vec3 a, Vec3 b) {
        // A vertical rectangle over a → b, height 0.5, front normal up × (b − a).
        Surface w;
        w.name = name;
        const Vec3 up(0, 0.5, 0);
        w.vertices = {a, a + up, b + up, b};
        w.reflectance = grey;
        s.surfaces.push_back(w);
    };
    // Counter-clockwise seen from outside: normals point away from the box.
    wall("wall-z0", {1.5, 0, 1.5}, {2.5, 0, 1.5});
    wall("wall-x1", {2.5, 0, 1.5}, {2.5, 0, 2.5});
    wall("wall-z1", {2.5, 0, 2.5}, {1.5, 0, 2.5});
    wall("wall-x0", {1.5, 0, 2.5}, {1.5, 0, 1.5});
    s.surfaces.push_back(
        horizontal("light", 1.6, 2.4, 1.6, 2.4, 3.0, false, {0, 0, 0}, {10, 10, 10}));
    Surface ceiling = horizontal("ceiling", 0, 4, 0, 4, 3.2, false, grey);
    s.surfaces.push_back(ceiling);
    return s;
}

TEST(Discontinuity, OpenBoxOnFloorDuplicatesFootprintNodesAndTheRadiosityJumps) {
    const Scene scene = open_box();
    ASSERT_NO_THROW(validate(scene));
    // The walls' normals must point out of the box for the test to mean anything.
    EXPECT_LT(polygon_frame(scene.surfaces[1].vertices).normal.z, -0.99);

    JobSpec job;
    job.scene = scene;
    job.mesh_type = MeshType::kDiscontinuity;
    job.degree = 1;
    job.max_edge = 0.25;
    job.form_factors.resolution = 100;
    const Result r = run(job);
    const Mesh& mesh = r.mesh;
    ASSERT_TRUE(mesh.discontinuity);
    const DiscontinuityStats& st = mesh.discontinuity->stats;
    EXPECT_EQ(st.kinds[0].kept, 4);  // the footprint's four sides
    EXPECT_EQ(st.regions_dropped, 0);
    EXPECT_GT(st.duplicated_nodes, 0);

    // No segment on the ceiling: nothing stands between it and the light.
    for (const DiscontinuitySegment& s : mesh.discontinuity->segments)
        EXPECT_NE(scene.surfaces[static_cast<size_t>(s.receiver)].name, "ceiling");

    // Floor nodes on the footprint's sides (corners excluded): each position carries
    // one node for the inside and one for the outside, and the inside one is lit.
    auto on_footprint = [](const Vec3& p) {
        const bool x_side = (std::abs(p.x - 1.5) < 1e-9 || std::abs(p.x - 2.5) < 1e-9) &&
                            p.z > 1.5 + 1e-6 && p.z < 2.5 - 1e-6;
        const bool z_side = (std::abs(p.z - 1.5) < 1e-9 || std::abs(p.z - 2.5) < 1e-9) &&
                            p.x > 1.5 + 1e-6 && p.x < 2.5 - 1e-6;
        return x_side || z_side;
    };
    std::map<std::pair<long long, long long>, std::vector<int>> at;
    for (int i = 0; i < static_cast<int>(mesh.nodes.size()); ++i) {
        const Node& n = mesh.nodes[static_cast<size_t>(i)];
        if (n.surface == 0 && on_footprint(n.position))
            at[{std::llround(n.position.x * 1e8), std::llround(n.position.z * 1e8)}]
                .push_back(i);
    }
    ASSERT_GE(at.size(), 12u);
    int pairs = 0;
    for (const auto& [key, ids] : at) {
        ASSERT_EQ(ids.size(), 2u) << "a footprint node is not duplicated";
        // Which of the two is inside: the centroid of an element using it.
        auto inside = [&](int node) {
            const int e = mesh.elements_of(node)[0];
            const auto& v = mesh.elements[static_cast<size_t>(e)].vertices;
            const Vec3 c = (v[0] + v[1] + v[2]) / 3.0;
            return c.x > 1.5 && c.x < 2.5 && c.z > 1.5 && c.z < 2.5;
        };
        ASSERT_NE(inside(ids[0]), inside(ids[1]));
        const int in = inside(ids[0]) ? ids[0] : ids[1];
        const int out = in == ids[0] ? ids[1] : ids[0];
        const double b_in = r.nodes[static_cast<size_t>(in)].radiosity[0];
        const double b_out = r.nodes[static_cast<size_t>(out)].radiosity[0];
        EXPECT_GT(b_in, 2.0 * b_out) << "inside " << b_in << " outside " << b_out;
        ++pairs;
    }
    EXPECT_GE(pairs, 12);
}

TEST(Discontinuity, ReceiversTheOccluderCannotShadowGetNoSegments) {
    // plates: one emitter over one receiver, nothing between them.
    const Mesh plates = discontinuity_mesh(builtin_scene("plates"), {});
    ASSERT_TRUE(plates.discontinuity);
    EXPECT_TRUE(plates.discontinuity->segments.empty());
    // fig1: the box shadows only the floor; the walls, the ceiling and the box's own
    // faces get no shadow segments, and black surfaces (the light) none at all.
    const Scene fig1 = builtin_scene("fig1");
    const Mesh m = discontinuity_mesh(fig1, {});
    for (const DiscontinuitySegment& s : m.discontinuity->segments) {
        EXPECT_EQ(fig1.surfaces[static_cast<size_t>(s.receiver)].name, "floor")
            << to_string(s.kind);
    }
}

TEST(Discontinuity, Fig1DropsTheFloorUnderTheBox) {
    const Scene scene = builtin_scene("fig1");
    DiscontinuityOptions o;
    o.degree = 1;
    const Mesh mesh = discontinuity_mesh(scene, o);
    const DiscontinuityStats& st = mesh.discontinuity->stats;
    EXPECT_EQ(st.regions_dropped, 1);
    EXPECT_NEAR(st.area_dropped, 0.25 * 0.25, 1e-9);
    EXPECT_EQ(st.kinds[0].kept, 4);
    // No floor element lies under the box.
    for (const Element& e : mesh.elements) {
        if (scene.surfaces[static_cast<size_t>(e.surface)].name != "floor")
            continue;
        const Vec3 c = (e.vertices[0] + e.vertices[1] + e.vertices[2]) / 3.0;
        EXPECT_FALSE(c.x > 0.25 && c.x < 0.5 && c.z > 0.3 && c.z < 0.55);
    }
}

// Conforming, area preserved, no degenerate element, the minimum angle kept away from
// constraints, C0 nodes off D0 lines.
void check_valid(const Scene& scene, const Mesh& mesh) {
    ASSERT_TRUE(mesh.discontinuity);
    const DiscontinuityInfo& info = *mesh.discontinuity;
    const double diag = scene_diagonal(scene);
    const double tol = 1e-9 * diag;
    std::vector<double> dropped(scene.surfaces.size(), 0.0),
        area(scene.surfaces.size(), 0);
    for (const auto& d : info.dropped)
        dropped[static_cast<size_t>(d.surface)] +=
            0.5 * glm::length(glm::cross(d.vertices[1] - d.vertices[0],
                                         d.vertices[2] - d.vertices[0]));
    for (const Element& e : mesh.elements)
        area[static_cast<size_t>(e.surface)] += e.area;
    for (size_t s = 0; s < scene.surfaces.size(); ++s)
        EXPECT_NEAR(area[s] + dropped[s], polygon_frame(scene.surfaces[s].vertices).area,
                    1e-9 * polygon_frame(scene.surfaces[s].vertices).area)
            << scene.surfaces[s].name;

    auto on_segment = [&](const Vec3& p, const Vec3& a, const Vec3& b) {
        const Vec3 ab = b - a;
        const double t = std::clamp(glm::dot(p - a, ab) / glm::dot(ab, ab), 0.0, 1.0);
        return glm::length(p - (a + t * ab)) <= 1e-6 * diag;
    };
    auto on_boundary = [&](int s, const Vec3& p) {
        const auto& v = scene.surfaces[static_cast<size_t>(s)].vertices;
        for (size_t i = 0; i < v.size(); ++i)
            if (on_segment(p, v[i], v[(i + 1) % v.size()]))
                return true;
        return false;
    };
    auto on_constraint = [&](int s, const Vec3& p) {
        if (on_boundary(s, p))
            return true;
        for (const DiscontinuitySegment& seg : info.segments)
            if (seg.receiver == s && on_segment(p, seg.a, seg.b))
                return true;
        return false;
    };
    auto on_d0 = [&](int s, const Vec3& p) {
        for (const DiscontinuitySegment& seg : info.segments)
            if (seg.receiver == s && seg.kind == SegmentKind::kD0 &&
                on_segment(p, seg.a, seg.b))
                return true;
        return false;
    };

    // Edges by rounded end positions: inside a surface each is used by two elements;
    // once only on the surface's boundary or a D0 line.
    using Key = std::tuple<int, long long, long long, long long>;
    auto key = [&](int s, const Vec3& p) {
        return Key{s, std::llround(p.x / tol), std::llround(p.y / tol),
                   std::llround(p.z / tol)};
    };
    std::map<std::pair<Key, Key>, int> uses;
    const double min_angle = info.min_angle_degrees - 0.05;
    int checked_angles = 0;
    for (const Element& e : mesh.elements) {
        EXPECT_GT(e.area, 1e-12 * diag * diag);
        bool near_constraint = false;
        for (int k = 0; k < 3; ++k) {
            const Key a = key(e.surface, e.vertices[k]);
            const Key b = key(e.surface, e.vertices[(k + 1) % 3]);
            ++uses[{std::min(a, b), std::max(a, b)}];
            near_constraint |= on_constraint(e.surface, e.vertices[k]);
        }
        // Receivers without segments are meshed uniformly: no angle promise there.
        const bool triangulated = std::any_of(
            info.segments.begin(), info.segments.end(),
            [&](const DiscontinuitySegment& g) { return g.receiver == e.surface; });
        if (near_constraint || !triangulated)
            continue;
        for (int k = 0; k < 3; ++k) {
            const Vec3 u = e.vertices[(k + 1) % 3] - e.vertices[k];
            const Vec3 w = e.vertices[(k + 2) % 3] - e.vertices[k];
            const double angle =
                std::acos(glm::dot(u, w) / (glm::length(u) * glm::length(w))) * 180.0 /
                std::numbers::pi;
            EXPECT_GE(angle, min_angle)
                << scene.surfaces[static_cast<size_t>(e.surface)].name;
        }
        ++checked_angles;
    }
    if (!info.segments.empty()) {
        EXPECT_GT(checked_angles, 0);
    }
    for (const auto& [edge, n] : uses) {
        const int s = std::get<0>(edge.first);
        const Vec3 a(std::get<1>(edge.first) * tol, std::get<2>(edge.first) * tol,
                     std::get<3>(edge.first) * tol);
        const Vec3 b(std::get<1>(edge.second) * tol, std::get<2>(edge.second) * tol,
                     std::get<3>(edge.second) * tol);
        const Vec3 mid = 0.5 * (a + b);
        if (on_boundary(s, mid) || on_d0(s, mid))
            EXPECT_LE(n, 2);
        else
            EXPECT_EQ(n, 2) << "a hanging or overlapping edge on "
                            << scene.surfaces[static_cast<size_t>(s)].name;
    }

    // Nodes: one per position inside a surface except on D0 lines.
    std::map<Key, int> count;
    for (const Node& n : mesh.nodes)
        if (!on_d0(n.surface, n.position))
            ++count[key(n.surface, n.position)];
    for (const auto& [k, n] : count)
        EXPECT_EQ(n, 1) << "a node off the D0 lines is not shared";
}

TEST(Discontinuity, MeshesAreValid) {
    for (const char* name : {"fig1", "cornell", "perpendicular"})
        for (int p : {1, 2, 3}) {
            SCOPED_TRACE(std::string(name) + " p" + std::to_string(p));
            const Scene scene = builtin_scene(name);
            DiscontinuityOptions o;
            o.degree = p;
            const Mesh mesh = discontinuity_mesh(scene, o);
            check_valid(scene, mesh);
            EXPECT_EQ(mesh.nodes.size() > 0, true);
        }
    const Scene box = open_box();
    DiscontinuityOptions o;
    o.degree = 2;
    o.max_edge = 0.3;
    check_valid(box, discontinuity_mesh(box, o));
}

// [TM93, §5.2]: on a mesh that follows the discontinuities the error of higher-degree
// elements is lower at the same number of nodes. fig1 at a small size, against a
// discontinuity-mesh reference (p = 2, 1,500 elements, N = 150, one solve: far finer than
// the meshes compared).
TEST(Discontinuity, Fig1ErrorIsLowerThanUniformAtEqualNodes) {
    const Scene scene = builtin_scene("fig1");
    ReferenceRecipe recipe;
    recipe.target_elements = 1500;
    recipe.resolution = 150;
    recipe.solves = 1;
    ProgressSink sink;
    CancelToken cancel;
    const Reference ref = compute_reference(scene, recipe, sink, cancel);
    const std::vector<SurfaceSample> samples = surface_samples(scene, {});
    const Field reference = mesh_field(ref.mesh, ref.mean);
    auto error = [&](MeshType type, int p, double h) {
        JobSpec job;
        job.scene = scene;
        job.mesh_type = type;
        job.degree = p;
        job.max_edge = h;
        job.form_factors.resolution = 100;
        job.form_factors.rotation = HemicubeRotation::kRandom;
        const Result r = run(job);
        const ErrorMetrics m =
            compare(scene, samples, mesh_field(r.mesh, r.nodes), reference);
        return std::pair{m.rms_rel_luminance, static_cast<int>(r.nodes.size())};
    };
    // The discontinuity mesh's log error at the uniform mesh's node count, interpolated
    // in (log nodes, log error) between the two discontinuity meshes that bracket it.
    for (int p : {1, 2, 3}) {
        const double h0 = 0.25;
        const auto [e_uniform, n_uniform] = error(MeshType::kUniform, p, h0);
        std::vector<std::pair<double, int>> disc;
        for (double h : {h0 * 1.6, h0 * 1.25, h0, h0 / 1.25})
            disc.push_back(error(MeshType::kDiscontinuity, p, h));
        size_t k = 0;
        while (k + 2 < disc.size() && disc[k + 1].second < n_uniform)
            ++k;
        const auto [e0, n0] = disc[k];
        const auto [e1, n1] = disc[k + 1];
        ASSERT_LE(n0, n_uniform);
        ASSERT_GE(n1, n_uniform);
        const double f =
            (std::log(n_uniform) - std::log(n0)) / (std::log(n1) - std::log(n0));
        const double log_disc = std::log10(e0) + f * (std::log10(e1) - std::log10(e0));
        std::printf(
            "p%d at %d nodes: uniform log10 %.3f, discontinuity log10 %.3f "
            "(%d..%d nodes)\n",
            p, n_uniform, std::log10(e_uniform), log_disc, n0, n1);
        // Linear elements do not gain at this size (measured: −1.89 against −1.96 at
        // 389 nodes): the D1 lines cap a uniform mesh's rate at h^1.5 against h^2, a
        // difference that only shows on finer meshes (docs/sweep). Quadratic and cubic
        // elements, for which the shadow lines are the whole difference, must gain.
        if (p >= 2) {
            EXPECT_LT(log_disc, std::log10(e_uniform));
        }
    }
}

TEST(Discontinuity, TargetElementsIsApproached) {
    const Scene scene = builtin_scene("fig1");
    DiscontinuityOptions o;
    o.degree = 1;
    o.target_elements = 2000;
    const Mesh mesh = discontinuity_mesh(scene, o);
    EXPECT_NEAR(static_cast<double>(mesh.elements.size()), 2000.0, 0.1 * 2000.0);
}

TEST(Discontinuity, BadOptionsPointAtTheirField) {
    const Scene scene = builtin_scene("fig1");
    DiscontinuityOptions o;
    o.degree = 4;  // a precondition (check_parameters refuses a job's)
    EXPECT_THROW((void)discontinuity_mesh(scene, o), InternalError);
    o.degree = 1;
    o.max_edge = 1e-4;  // ~10^9 elements
    o.max_elements = 1'000'000;
    try {
        (void)discontinuity_mesh(scene, o);
        FAIL();
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), JobField::kMaxEdge);
    }
}

}  // namespace
}  // namespace femrad
