// femrad — the discontinuity mesher: each receiver polygon triangulated with its
// discontinuity segments as constraints, then given degree-p nodes [TM93, §3.2, §5.2].
//
// Triangulation: CGAL's constrained Delaunay triangulation with exact predicates
// (constraints may cross: their intersections become vertices), refined by CGAL's
// Delaunay mesher (Ruppert/Shewchuk refinement) to edges ≤ h and angles ≥ the shape
// bound, except where constraints meeting at a small angle force smaller ones.
// Before insertion every segment end within the snapping tolerance of another end, of
// another segment or of the polygon's boundary is moved onto it and splits it, so that
// touching constraints meet exactly instead of leaving slivers.
//
// Nodes: the degree-p lattice of each triangle (basis.hpp's local order). A vertex's
// node is shared by the triangles around it that can be reached from one another
// without crossing a D0 edge (a union–find over triangle corners), and an edge's
// interior nodes by its two triangles unless the edge is D0. So nodes are shared across
// D1/D2 edges (C0) and duplicated across D0 edges (C−1); at the end of a D0 line that
// stops inside the surface the fan is not split, and the jump closes to zero there.
//
// Closed-off regions: the triangles of a receiver fall into regions separated by D0
// edges. A region bounded in part by D0 edges is dropped when no ray from it reaches
// the front of any surface (64 directions over the hemisphere from each of up to three
// of its triangles' centroids): then no light path reaches it at all (the floor under a
// block standing on it sees only the block's back faces) and its radiosity is E.
// The ray test is a sampling test, which is exact for regions sealed by the surfaces
// touching them, the case D0 lines detect.
#include "discontinuity_internal.hpp"
#include "union_find.hpp"

#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/mesher.hpp>

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Delaunay_mesh_face_base_2.h>
#include <CGAL/Delaunay_mesh_size_criteria_2.h>
#include <CGAL/Delaunay_mesh_vertex_base_2.h>
#include <CGAL/Delaunay_mesher_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <numbers>
#include <numeric>
#include <sstream>
#include <tuple>

namespace femrad {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Vb = CGAL::Delaunay_mesh_vertex_base_2<K>;
using Fb = CGAL::Delaunay_mesh_face_base_2<K>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using CDT =
    CGAL::Constrained_Delaunay_triangulation_2<K, Tds, CGAL::Exact_predicates_tag>;
using Criteria = CGAL::Delaunay_mesh_size_criteria_2<CDT>;
using Point = CDT::Point;
using detail::Vec2;

constexpr double kSnap = 1e-6;      // relative to the receiver's diameter
constexpr int kRegionRays = 8;      // × 8 directions per probe point
constexpr int kRegionProbes = 3;    // probe points per region
constexpr double kEdgeSlack = 1.6;  // a refined mesh's elements per uniform one (below)

// One receiver's triangulation, flattened out of CGAL.
struct Triangulation {
    std::vector<Vec2> vertices;
    std::vector<std::array<int, 3>> faces;       // counter-clockwise
    std::vector<std::array<int, 3>> neighbours;  // across the edge opposite corner
                                                 // k; −1 outside the domain
    std::vector<std::array<bool, 3>> contact;    // that edge is D0
    std::vector<bool> dropped;
};

struct SnappedSegment {
    detail::Segment2 segment;
    std::vector<Vec2> points;  // its ends and every snapped point on it, in order
};

Triangulation triangulate(const detail::PlaneFrame& frame,
                          const std::vector<detail::Segment2>& segments, double h,
                          double min_angle_degrees) {
    const double snap = kSnap * frame.diameter;
    // Segment ends: clustered, then snapped onto the boundary and other segments.
    std::vector<Vec2> ends;
    auto cluster = [&](const Vec2& p) {
        for (const Vec2& q : frame.polygon)
            if (glm::distance(p, q) <= snap)
                return q;
        for (const Vec2& q : ends)
            if (glm::distance(p, q) <= snap)
                return q;
        ends.push_back(p);
        return p;
    };
    std::vector<SnappedSegment> lines;
    for (const detail::Segment2& s : segments) {
        detail::Segment2 c = s;
        c.a = cluster(s.a);
        c.b = cluster(s.b);
        if (glm::distance(c.a, c.b) > snap)
            lines.push_back({c, {c.a, c.b}});
    }
    // Crossings: computed here and clustered like the ends, so that the constraints
    // CGAL receives meet only at shared points. (Left to the triangulation, three
    // shadow lines through one point give three slightly different intersections,
    // and the refinement then works on slivers far below any meaningful size.)
    for (size_t i = 0; i < lines.size(); ++i)
        for (size_t j = i + 1; j < lines.size(); ++j) {
            const Vec2 p = lines[i].segment.a, r = lines[i].segment.b - p;
            const Vec2 q = lines[j].segment.a, w = lines[j].segment.b - q;
            const double den = r.x * w.y - r.y * w.x;
            if (std::abs(den) <= 1e-12 * glm::length(r) * glm::length(w))
                continue;  // parallel (collinear ones were merged)
            const Vec2 qp = q - p;
            const double t = (qp.x * w.y - qp.y * w.x) / den;
            const double u = (qp.x * r.y - qp.y * r.x) / den;
            if (t <= 0.0 || t >= 1.0 || u <= 0.0 || u >= 1.0)
                continue;
            (void)cluster(p + t * r);
        }
    const size_t nb = frame.polygon.size();
    std::vector<std::vector<Vec2>> boundary(nb);
    for (size_t i = 0; i < nb; ++i)
        boundary[i] = {frame.polygon[i], frame.polygon[(i + 1) % nb]};
    auto on_interior = [&](const Vec2& p, const Vec2& a, const Vec2& b) {
        const Vec2 ab = b - a;
        const double len2 = glm::dot(ab, ab);
        const double t = glm::dot(p - a, ab) / len2;
        if (t <= 0.0 || t >= 1.0)
            return false;
        return glm::distance(p, a + t * ab) <= snap && glm::distance(p, a) > snap &&
               glm::distance(p, b) > snap;
    };
    for (const Vec2& p : ends) {
        for (auto& chain : boundary)
            if (on_interior(p, chain[0], chain[1]))
                chain.push_back(p);
        for (auto& l : lines)
            if (on_interior(p, l.segment.a, l.segment.b))
                l.points.push_back(p);
    }
    auto sort_along = [](std::vector<Vec2>& pts) {
        const Vec2 a = pts[0], d = pts[1] - pts[0];
        std::sort(pts.begin() + 1, pts.end(), [&](const Vec2& p, const Vec2& q) {
            return glm::dot(p - a, d) < glm::dot(q - a, d);
        });
    };
    CDT cdt;
    auto insert_chain = [&](std::vector<Vec2> pts) {
        sort_along(pts);
        for (size_t k = 0; k + 1 < pts.size(); ++k)
            cdt.insert_constraint(Point(pts[k].x, pts[k].y),
                                  Point(pts[k + 1].x, pts[k + 1].y));
    };
    for (auto& chain : boundary) {
        // The chain's far end is its second entry: keep it last after sorting.
        std::vector<Vec2> pts{chain[0]};
        pts.insert(pts.end(), chain.begin() + 2, chain.end());
        pts.push_back(chain[1]);
        const Vec2 a = pts.front(), d = pts.back() - pts.front();
        std::sort(pts.begin(), pts.end(), [&](const Vec2& p, const Vec2& q) {
            return glm::dot(p - a, d) < glm::dot(q - a, d);
        });
        for (size_t k = 0; k + 1 < pts.size(); ++k)
            cdt.insert_constraint(Point(pts[k].x, pts[k].y),
                                  Point(pts[k + 1].x, pts[k + 1].y));
    }
    for (auto& l : lines)
        insert_chain(l.points);

    const double s = std::sin(min_angle_degrees * std::numbers::pi / 180.0);
    CGAL::refine_Delaunay_mesh_2(cdt, Criteria(s * s, h));

    // Flatten.
    Triangulation t;
    std::map<CDT::Vertex_handle, int> vid;
    std::map<CDT::Face_handle, int> fid;
    for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
        if (!f->is_in_domain())
            continue;
        fid[f] = static_cast<int>(t.faces.size());
        std::array<int, 3> ids{};
        for (int k = 0; k < 3; ++k) {
            auto [it, inserted] =
                vid.try_emplace(f->vertex(k), static_cast<int>(t.vertices.size()));
            if (inserted)
                t.vertices.emplace_back(CGAL::to_double(f->vertex(k)->point().x()),
                                        CGAL::to_double(f->vertex(k)->point().y()));
            ids[static_cast<size_t>(k)] = it->second;
        }
        t.faces.push_back(ids);
    }
    std::vector<const detail::Segment2*> d0;
    for (const auto& l : lines)
        if (l.segment.kind == SegmentKind::kD0)
            d0.push_back(&l.segment);
    auto is_contact = [&](const Vec2& a, const Vec2& b) {
        for (const detail::Segment2* s2 : d0) {
            const Vec2 d = s2->b - s2->a;
            const double len = glm::length(d);
            auto off = [&](const Vec2& p) {
                const Vec2 r = p - s2->a;
                const double along = glm::dot(r, d) / len;
                return std::abs(r.x * d.y - r.y * d.x) / len <= 4.0 * snap &&
                       along >= -4.0 * snap && along <= len + 4.0 * snap;
            };
            if (off(a) && off(b))
                return true;
        }
        return false;
    };
    t.neighbours.resize(t.faces.size());
    t.contact.resize(t.faces.size());
    for (const auto& [f, i] : fid) {
        for (int k = 0; k < 3; ++k) {
            const auto g = f->neighbor(k);
            const auto it = fid.find(g);
            t.neighbours[static_cast<size_t>(i)][static_cast<size_t>(k)] =
                it == fid.end() ? -1 : it->second;
            const auto& face = t.faces[static_cast<size_t>(i)];
            t.contact[static_cast<size_t>(i)][static_cast<size_t>(k)] =
                f->is_constrained(k) &&
                is_contact(t.vertices[static_cast<size_t>(face[(k + 1) % 3])],
                           t.vertices[static_cast<size_t>(face[(k + 2) % 3])]);
        }
    }
    t.dropped.assign(t.faces.size(), false);
    return t;
}

double area2(const Vec2& a, const Vec2& b, const Vec2& c) {
    return 0.5 * ((b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x));
}

// Drops the regions D0 edges close off from every light path; returns their area.
void drop_closed_regions(Triangulation& t, const detail::PlaneFrame& frame,
                         const detail::SceneRays& rays, DiscontinuityStats& stats) {
    const size_t nf = t.faces.size();
    std::vector<int> region(nf, -1);
    int regions = 0;
    for (size_t seed = 0; seed < nf; ++seed) {
        if (region[seed] >= 0)
            continue;
        std::vector<size_t> stack{seed}, members;
        region[seed] = regions;
        bool bounded_by_contact = false;
        while (!stack.empty()) {
            const size_t f = stack.back();
            stack.pop_back();
            members.push_back(f);
            for (size_t k = 0; k < 3; ++k) {
                if (t.contact[f][k]) {
                    bounded_by_contact = true;
                    continue;
                }
                const int g = t.neighbours[f][k];
                if (g >= 0 && region[static_cast<size_t>(g)] < 0) {
                    region[static_cast<size_t>(g)] = regions;
                    stack.push_back(static_cast<size_t>(g));
                }
            }
        }
        ++regions;
        if (!bounded_by_contact)
            continue;
        auto area_of = [&](size_t f) {
            const auto& v = t.faces[f];
            return area2(t.vertices[static_cast<size_t>(v[0])],
                         t.vertices[static_cast<size_t>(v[1])],
                         t.vertices[static_cast<size_t>(v[2])]);
        };
        std::vector<size_t> probes = members;
        std::sort(probes.begin(), probes.end(),
                  [&](size_t a, size_t b) { return area_of(a) > area_of(b); });
        probes.resize(std::min<size_t>(probes.size(), kRegionProbes));
        // Directions: an 8 × 8 grid, uniform in cos θ and φ, about the normal.
        const Vec3 n = frame.n, u = frame.u, v = frame.v;
        bool lit = false;
        for (size_t f : probes) {
            if (lit)
                break;
            const auto& fv = t.faces[f];
            const Vec2 c = (t.vertices[static_cast<size_t>(fv[0])] +
                            t.vertices[static_cast<size_t>(fv[1])] +
                            t.vertices[static_cast<size_t>(fv[2])]) /
                           3.0;
            const Vec3 x = frame.to3(c);
            for (int i = 0; i < kRegionRays && !lit; ++i)
                for (int j = 0; j < kRegionRays && !lit; ++j) {
                    const double ct = (i + 0.5) / kRegionRays;
                    const double st = std::sqrt(1.0 - ct * ct);
                    const double phi = 2.0 * std::numbers::pi * (j + 0.5) / kRegionRays;
                    const Vec3 dir =
                        ct * n + st * (std::cos(phi) * u + std::sin(phi) * v);
                    lit = rays.first_front(x, dir, 10.0 * rays.tolerance()) >= 0;
                }
        }
        if (lit)
            continue;
        ++stats.regions_dropped;
        for (size_t f : members) {
            t.dropped[f] = true;
            stats.area_dropped += area_of(f);
        }
    }
}

using detail::UnionFind;

// Appends one receiver's elements and nodes to the mesh.
void add_elements(const Triangulation& t, const detail::PlaneFrame& frame, int surface,
                  Mesh& mesh, DiscontinuityStats& stats) {
    const int p = mesh.degree;
    auto add_node = [&](const Vec2& q) {
        mesh.nodes.push_back({frame.to3(q), surface});
        return static_cast<int>(mesh.nodes.size()) - 1;
    };
    auto kept = [&](int f) { return f >= 0 && !t.dropped[static_cast<size_t>(f)]; };
    const size_t nf = t.faces.size();
    if (p == 0) {
        for (size_t f = 0; f < nf; ++f) {
            if (t.dropped[f])
                continue;
            Element e;
            e.surface = surface;
            Vec2 c(0.0);
            for (size_t k = 0; k < 3; ++k) {
                const Vec2 q = t.vertices[static_cast<size_t>(t.faces[f][k])];
                e.vertices[k] = frame.to3(q);
                c += q / 3.0;
            }
            e.area = 0.5 * glm::length(glm::cross(e.vertices[1] - e.vertices[0],
                                                  e.vertices[2] - e.vertices[0]));
            e.nodes[0] = add_node(c);
            mesh.elements.push_back(e);
        }
        return;
    }
    // Corners (3 f + k) joined across every shared edge that is not D0.
    UnionFind corners(3 * nf);
    for (size_t f = 0; f < nf; ++f) {
        if (t.dropped[f])
            continue;
        for (size_t k = 0; k < 3; ++k) {
            const int g = t.neighbours[f][k];
            if (!kept(g) || t.contact[f][k])
                continue;
            const auto& gv = t.faces[static_cast<size_t>(g)];
            for (size_t c : {(k + 1) % 3, (k + 2) % 3}) {
                const int vtx = t.faces[f][c];
                const size_t gc = static_cast<size_t>(
                    std::find(gv.begin(), gv.end(), vtx) - gv.begin());
                corners.unite(static_cast<int>(3 * f + c), static_cast<int>(3 * g + gc));
            }
        }
    }
    std::map<int, int> corner_node;
    std::map<std::tuple<int, int, int>, int> edge_base;  // (lo, hi, side) → first node
    std::map<std::pair<int, int>, bool> distinct_edges;
    std::vector<bool> vertex_used(t.vertices.size(), false);
    const auto local = lattice(p);
    for (size_t f = 0; f < nf; ++f) {
        if (t.dropped[f])
            continue;
        const auto& fv = t.faces[f];
        Element e;
        e.surface = surface;
        for (size_t k = 0; k < 3; ++k) {
            e.vertices[k] = frame.to3(t.vertices[static_cast<size_t>(fv[k])]);
            vertex_used[static_cast<size_t>(fv[k])] = true;
        }
        e.area = 0.5 * glm::length(glm::cross(e.vertices[1] - e.vertices[0],
                                              e.vertices[2] - e.vertices[0]));
        for (size_t l = 0; l < local.size(); ++l) {
            const auto& m = local[l];
            int zeros = 0, at_p = -1;
            for (int c = 0; c < 3; ++c) {
                zeros += m[static_cast<size_t>(c)] == 0;
                if (m[static_cast<size_t>(c)] == p)
                    at_p = c;
            }
            int id;
            if (at_p >= 0) {
                const int root = corners.find(static_cast<int>(3 * f) + at_p);
                auto [it, inserted] = corner_node.try_emplace(root, -1);
                if (inserted)
                    it->second = add_node(
                        t.vertices[static_cast<size_t>(fv[static_cast<size_t>(at_p)])]);
                id = it->second;
            } else if (zeros == 1) {
                // On the edge between corners i and j (the two nonzero indices).
                int i = -1, j = -1;
                for (int c = 0; c < 3; ++c)
                    if (m[static_cast<size_t>(c)] != 0)
                        (i < 0 ? i : j) = c;
                const int opposite = 3 - i - j;
                const int vi = fv[static_cast<size_t>(i)],
                          vj = fv[static_cast<size_t>(j)];
                const bool shared =
                    kept(t.neighbours[f][static_cast<size_t>(opposite)]) &&
                    !t.contact[f][static_cast<size_t>(opposite)];
                const int lo = std::min(vi, vj), hi = std::max(vi, vj);
                distinct_edges[{lo, hi}] = true;
                const int side = shared ? -1 : static_cast<int>(f);
                // Steps from lo along the edge.
                const int s_lo =
                    lo == vi ? m[static_cast<size_t>(j)] : m[static_cast<size_t>(i)];
                auto [it, inserted] = edge_base.try_emplace({lo, hi, side}, -1);
                if (inserted) {
                    it->second = static_cast<int>(mesh.nodes.size());
                    const Vec2 a = t.vertices[static_cast<size_t>(lo)],
                               b = t.vertices[static_cast<size_t>(hi)];
                    for (int s = 1; s < p; ++s)
                        add_node(a + (static_cast<double>(s) / p) * (b - a));
                }
                id = it->second + s_lo - 1;
            } else {
                Vec2 q(0.0);
                for (size_t c = 0; c < 3; ++c)
                    q += (static_cast<double>(m[c]) / p) *
                         t.vertices[static_cast<size_t>(fv[c])];
                id = add_node(q);
            }
            e.nodes[l] = id;
        }
        mesh.elements.push_back(e);
    }
    const auto used = static_cast<std::int64_t>(
        std::count(vertex_used.begin(), vertex_used.end(), true));
    stats.duplicated_nodes +=
        static_cast<std::int64_t>(corner_node.size()) - used +
        static_cast<std::int64_t>(edge_base.size() - distinct_edges.size()) * (p - 1);
}

// The prepared scene: segments found once, triangulated at any h.
struct Prepared {
    detail::SceneRays rays;
    std::vector<std::vector<detail::Segment2>> segments;
    DiscontinuityStats stats;
};

// A receiver without discontinuity segments needs nothing a uniform mesh lacks, and
// the uniform mesher's structured subdivision resolves it better per node than a
// Delaunay refinement of the same h (its triangles follow the polygon's shape: a long
// strip is subdivided finer across than along). Such receivers are meshed uniformly.
bool plain(const Prepared& prep, size_t r) {
    return prep.segments[r].empty();
}

Scene one_surface(const Scene& scene, size_t r) {
    Scene s;
    s.surfaces = {scene.surfaces[r]};
    return s;
}

// Triangulates every receiver with segments at h; the statistics go to `stats`.
std::vector<Triangulation> triangulate_all(const Scene& scene, const Prepared& prep,
                                           double h, double min_angle,
                                           DiscontinuityStats& stats) {
    std::vector<Triangulation> out(scene.surfaces.size());
    for (size_t r = 0; r < scene.surfaces.size(); ++r) {
        if (plain(prep, r))
            continue;
        const detail::PlaneFrame& frame = prep.rays.frame(static_cast<int>(r));
        out[r] = triangulate(frame, prep.segments[r], h, min_angle);
        drop_closed_regions(out[r], frame, prep.rays, stats);
    }
    return out;
}

std::int64_t element_count(const Scene& scene, const Prepared& prep,
                           const std::vector<Triangulation>& ts, double h) {
    double n = 0.0;  // saturating: a plain receiver's count may be kSaturatedCount
    for (size_t r = 0; r < ts.size(); ++r)
        n += plain(prep, r)
                 ? static_cast<double>(uniform_element_count(one_surface(scene, r), h))
                 : static_cast<double>(
                       std::count(ts[r].dropped.begin(), ts[r].dropped.end(), false));
    return saturated_count(n);
}

// Appends the uniform mesh of receiver r to the mesh.
void add_uniform(const Scene& scene, size_t r, double h, Mesh& mesh) {
    UniformMeshOptions o;
    o.degree = mesh.degree;
    o.max_edge = h;
    const Mesh part = uniform_mesh(one_surface(scene, r), o);
    const int offset = static_cast<int>(mesh.nodes.size());
    for (Node n : part.nodes) {
        n.surface = static_cast<int>(r);
        mesh.nodes.push_back(n);
    }
    const int per = part.nodes_per_element();
    for (Element e : part.elements) {
        e.surface = static_cast<int>(r);
        for (int k = 0; k < per; ++k)
            e.nodes[static_cast<size_t>(k)] += offset;
        mesh.elements.push_back(e);
    }
}

}  // namespace

Mesh discontinuity_mesh(const Scene& scene, const DiscontinuityOptions& options) {
    check_mesh_options(scene, options.degree, options.max_edge, options.target_elements,
                       options.max_elements);
    // Not a job field: the mesher's own setting, in (0, 20.7] degrees, where Delaunay
    // refinement terminates. A value outside is a caller's bug, not bad input.
    FEMRAD_CHECK(options.min_angle_degrees > 0.0 && options.min_angle_degrees <= 20.7);

    const auto t0 = std::chrono::steady_clock::now();
    Prepared prep{detail::SceneRays(scene), {}, {}};
    prep.segments = detail::receiver_segments(scene, prep.rays, options, prep.stats);
    const auto t1 = std::chrono::steady_clock::now();

    double total_area = 0.0;
    for (const Surface& s : scene.surfaces)
        total_area += polygon_frame(s.vertices).area;
    // Elements a refinement to edge h gives, about: kEdgeSlack × area / (√3/4 h²),
    // measured on the built-in scenes; used for the memory guard and the first guess
    // of a target count.
    auto expected = [&](double edge) {
        return kEdgeSlack * total_area / (std::sqrt(3.0) / 4.0 * edge * edge);
    };
    double h = options.max_edge > 0.0 ? options.max_edge
                                      : kDefaultRelativeEdge * scene_diagonal(scene);
    std::vector<Triangulation> tris;
    DiscontinuityStats stats = prep.stats;
    if (options.target_elements > 0) {
        // Secant steps in log h on the real count (count ∝ h⁻²), keeping the closest.
        const double target = static_cast<double>(options.target_elements);
        h = std::sqrt(kEdgeSlack * total_area / (std::sqrt(3.0) / 4.0 * target));
        double best_gap = std::numeric_limits<double>::infinity(), best_h = h;
        for (int it = 0; it < 8; ++it) {
            DiscontinuityStats trial = prep.stats;
            auto ts = triangulate_all(scene, prep, h, options.min_angle_degrees, trial);
            const auto n = static_cast<double>(element_count(scene, prep, ts, h));
            const double gap = std::abs(n - target);
            if (gap < best_gap) {
                best_gap = gap;
                tris = std::move(ts);
                stats = trial;
                best_h = h;
            }
            if (gap <= 0.02 * target || n <= 0.0)
                break;
            h *= std::sqrt(n / target);
        }
        h = best_h;
    } else {
        if (expected(h) > static_cast<double>(options.max_elements))
            throw InputError(JobField::kMaxEdge,
                             "an edge length of " + format_length(h) + " gives about " +
                                 format_count(saturated_count(expected(h))) +
                                 " elements, above the limit of " +
                                 format_count(options.max_elements));
        tris = triangulate_all(scene, prep, h, options.min_angle_degrees, stats);
    }
    const auto t2 = std::chrono::steady_clock::now();

    Mesh mesh;
    mesh.degree = options.degree;
    mesh.max_edge = h;
    for (size_t r = 0; r < scene.surfaces.size(); ++r) {
        const detail::PlaneFrame& frame = prep.rays.frame(static_cast<int>(r));
        mesh.surface_normals.push_back(frame.n);
        if (plain(prep, r))
            add_uniform(scene, r, h, mesh);
        else
            add_elements(tris[r], frame, static_cast<int>(r), mesh, stats);
    }
    if (static_cast<std::int64_t>(mesh.elements.size()) > options.max_elements)
        throw InputError(JobField::kMaxEdge,
                         format_count(static_cast<std::int64_t>(mesh.elements.size())) +
                             " elements, above the limit of " +
                             format_count(options.max_elements));
    build_adjacency(mesh);

    auto info = std::make_shared<DiscontinuityInfo>();
    for (size_t r = 0; r < scene.surfaces.size(); ++r) {
        const detail::PlaneFrame& frame = prep.rays.frame(static_cast<int>(r));
        for (const detail::Segment2& s : prep.segments[r]) {
            info->segments.push_back({static_cast<int>(r), s.kind, frame.to3(s.a),
                                      frame.to3(s.b), s.emitter, s.occluder});
            ++stats.kinds[static_cast<size_t>(s.kind)].kept;
        }
        const Triangulation& t = tris[r];
        for (size_t f = 0; f < t.faces.size(); ++f)
            if (t.dropped[f])
                info->dropped.push_back(
                    {static_cast<int>(r),
                     {frame.to3(t.vertices[static_cast<size_t>(t.faces[f][0])]),
                      frame.to3(t.vertices[static_cast<size_t>(t.faces[f][1])]),
                      frame.to3(t.vertices[static_cast<size_t>(t.faces[f][2])])}});
    }
    stats.segments_s = std::chrono::duration<double>(t1 - t0).count();
    stats.triangulation_s = std::chrono::duration<double>(t2 - t1).count();
    info->stats = stats;
    info->min_angle_degrees = options.min_angle_degrees;
    mesh.discontinuity = std::move(info);
    return mesh;
}

}  // namespace femrad
