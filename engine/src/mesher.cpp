// femrad — the uniform mesher.
//
// Each surface polygon is ear-clipped into coarse triangles (triangulate.cpp), and every
// coarse triangle is split into n × n congruent sub-triangles with one n per surface, n =
// ⌈L_max / h⌉ (L_max: the surface's longest coarse edge). Coarse triangles of a surface
// share their edges, and with one n per surface the subdivision points of a shared edge
// coincide, so the elements of a surface conform (no hanging nodes) and every edge is ≤
// h. This is the paper's "uniform mesh" [TM93, §5.2]; its discontinuity mesh is a
// separate mesher.
//
// Degree-p nodes are the points of the lattice of resolution R = n p on each coarse
// triangle; lattice points on coarse vertices and coarse edges are shared through
// per-surface tables, which gives C0 continuity inside a surface [TM93, §2.2]. Nodes
// are never shared between surfaces (C−1 boundaries).
#include <femrad/mesher.hpp>

#include <femrad/error.hpp>

#include "memory.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <utility>

namespace femrad {
namespace {

// Relative slack so that L / h = 3 exactly does not become n = 4 by rounding.
constexpr double kCeilSlack = 1e-12;

// Subdivisions of a coarse triangle's edges for edge length h, as a real number so that
// no h (down to the smallest subnormal) can overflow it: +inf when longest/h does.
double subdivisions_real(double longest_edge, double h) {
    return std::max(1.0, std::ceil(longest_edge / h * (1.0 - kCeilSlack)));
}

// The same as an int, for a mesh that is actually built (its count is within the
// element limit, so the subdivision count fits).
int subdivisions(double longest_edge, double h) {
    const double n = subdivisions_real(longest_edge, h);
    FEMRAD_CHECK(n <= static_cast<double>(std::numeric_limits<int>::max()));
    return static_cast<int>(n);
}

double longest_edge(const std::vector<Vec3>& v,
                    const std::vector<std::array<int, 3>>& tris) {
    double longest = 0.0;
    for (const auto& t : tris)
        for (int k = 0; k < 3; ++k)
            longest = std::max(longest, glm::length(v[t[(k + 1) % 3]] - v[t[k]]));
    return longest;
}

// The coarse triangulation of every surface, computed once per mesh call.
struct CoarseSurface {
    Vec3 normal;
    std::vector<std::array<int, 3>> triangles;
    double longest = 0.0;
};

std::vector<CoarseSurface> coarse_triangulation(const Scene& scene) {
    std::vector<CoarseSurface> out;
    out.reserve(scene.surfaces.size());
    for (const Surface& s : scene.surfaces) {
        CoarseSurface c;
        c.normal = polygon_frame(s.vertices).normal;
        c.triangles = triangulate_polygon(s.vertices, c.normal);
        c.longest = longest_edge(s.vertices, c.triangles);
        out.push_back(std::move(c));
    }
    return out;
}

// Counted in double and saturated at kSaturatedCount, so that no edge length wraps the
// count (1e-8 on the Cornell box gives about 1e23 elements).
std::int64_t element_count(const std::vector<CoarseSurface>& coarse, double h) {
    double count = 0.0;
    for (const CoarseSurface& c : coarse) {
        const double n = subdivisions_real(c.longest, h);
        count += static_cast<double>(c.triangles.size()) * n * n;
    }
    return saturated_count(count);
}

// The h whose element count is closest to `target` (ties: the finer mesh).
double edge_for_target(const std::vector<CoarseSurface>& coarse, std::int64_t target) {
    double coarsest = 0.0;
    for (const CoarseSurface& c : coarse)
        coarsest = std::max(coarsest, c.longest);
    if (element_count(coarse, coarsest) >= target)
        return coarsest;
    // Bisect in log h between a fine h (count ≥ target) and a coarse one (< target).
    double fine = coarsest, coarse_h = coarsest;
    while (element_count(coarse, fine) < target)
        fine *= 0.5;
    for (int it = 0; it < 200 && coarse_h / fine > 1.0 + 1e-13; ++it) {
        const double mid = std::sqrt(fine * coarse_h);
        (element_count(coarse, mid) >= target ? fine : coarse_h) = mid;
    }
    const std::int64_t above = element_count(coarse, fine);
    const std::int64_t below = element_count(coarse, coarse_h);
    return (above - target <= target - below) ? fine : coarse_h;
}

// Meshes one surface into `mesh`, appending its nodes and elements.
void mesh_surface(const Surface& surface, int surface_index, const CoarseSurface& coarse,
                  int n, Mesh& mesh) {
    const int p = mesh.degree;
    const auto local = lattice(p);
    const std::vector<Vec3>& V = surface.vertices;

    auto add_node = [&](const Vec3& position) {
        mesh.nodes.push_back({position, surface_index});
        return static_cast<int>(mesh.nodes.size()) - 1;
    };

    if (p == 0) {
        // One node per element at its centroid [TM93, §4.1: classic hemicube patch].
        // A point of a coarse edge is computed from the edge alone, as for p ≥ 1
        // (edge_node below), so that the two coarse triangles sharing the edge give
        // their elements the same vertex, not two a rounding apart.
        auto on_edge = [&](int u, int w, int k) {
            const int lo = std::min(u, w), hi = std::max(u, w);
            const int from_lo = u < w ? k : n - k;
            return V[lo] + (static_cast<double>(from_lo) / n) * (V[hi] - V[lo]);
        };
        for (const auto& t : coarse.triangles) {
            const Vec3 &A = V[t[0]], &B = V[t[1]], &C = V[t[2]];
            auto at = [&](int i, int j) {
                if (i == 0 && j == 0)
                    return A;
                if (i == n)
                    return B;
                if (j == n)
                    return C;
                if (j == 0)
                    return on_edge(t[0], t[1], i);
                if (i == 0)
                    return on_edge(t[0], t[2], j);
                if (i + j == n)
                    return on_edge(t[1], t[2], j);
                return A + (static_cast<double>(i) / n) * (B - A) +
                       (static_cast<double>(j) / n) * (C - A);
            };
            auto emit = [&](const Vec3& a, const Vec3& b, const Vec3& c) {
                Element e;
                e.surface = surface_index;
                e.vertices = {a, b, c};
                e.area = 0.5 * glm::length(glm::cross(b - a, c - a));
                e.nodes[0] = add_node((a + b + c) / 3.0);
                mesh.elements.push_back(e);
            };
            for (int j = 0; j < n; ++j)
                for (int i = 0; i + j < n; ++i) {
                    emit(at(i, j), at(i + 1, j), at(i, j + 1));
                    if (i + j + 2 <= n)
                        emit(at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                }
        }
        return;
    }

    const int R = n * p;  // node lattice resolution on a coarse triangle
    std::vector<int> corner_node(V.size(), -1);
    std::map<std::pair<int, int>, int> edge_base;  // first node id of a coarse edge

    auto corner = [&](int v) {
        if (corner_node[v] < 0)
            corner_node[v] = add_node(V[v]);
        return corner_node[v];
    };
    // The s-th of the R − 1 interior lattice points of coarse edge (a, b), counted from
    // a.
    auto edge_node = [&](int a, int b, int s) {
        const bool forward = a < b;
        const int lo = forward ? a : b, hi = forward ? b : a;
        const int t = forward ? s : R - s;  // position counted from lo
        auto [it, inserted] = edge_base.try_emplace({lo, hi}, -1);
        if (inserted) {
            it->second = static_cast<int>(mesh.nodes.size());
            for (int k = 1; k < R; ++k)
                add_node(V[lo] + (static_cast<double>(k) / R) * (V[hi] - V[lo]));
        }
        return it->second + t - 1;
    };

    std::vector<int> ids;
    for (const auto& t : coarse.triangles) {
        const int a = t[0], b = t[1], c = t[2];
        const Vec3 &A = V[a], &B = V[b], &C = V[c];
        // Lattice point (i, j) = A + i/R (B − A) + j/R (C − A), 0 ≤ i + j ≤ R, stored
        // row by row in j.
        auto row_start = [R](int j) { return j * (R + 1) - j * (j - 1) / 2; };
        ids.assign(static_cast<size_t>(row_start(R + 1)), -1);
        for (int j = 0; j <= R; ++j)
            for (int i = 0; i + j <= R; ++i) {
                int id;
                if (i == 0 && j == 0)
                    id = corner(a);
                else if (i == R)
                    id = corner(b);
                else if (j == R)
                    id = corner(c);
                else if (j == 0)
                    id = edge_node(a, b, i);
                else if (i == 0)
                    id = edge_node(a, c, j);
                else if (i + j == R)
                    id = edge_node(b, c, j);
                else
                    id = add_node(A + (static_cast<double>(i) / R) * (B - A) +
                                  (static_cast<double>(j) / R) * (C - A));
                ids[row_start(j) + i] = id;
            }
        auto lattice_id = [&](int i, int j) { return ids[row_start(j) + i]; };

        // Sub-triangles of the n-grid; corners in lattice units (i, j) × p.
        auto emit = [&](std::array<std::array<int, 2>, 3> P) {
            Element e;
            e.surface = surface_index;
            for (size_t k = 0; k < local.size(); ++k) {
                const auto& m = local[k];  // local node (x, y, z)/p
                const int i = (m[0] * P[0][0] + m[1] * P[1][0] + m[2] * P[2][0]) / p;
                const int j = (m[0] * P[0][1] + m[1] * P[1][1] + m[2] * P[2][1]) / p;
                e.nodes[k] = lattice_id(i, j);
            }
            for (int k = 0; k < 3; ++k)
                e.vertices[k] = mesh.nodes[e.nodes[k]].position;
            e.area = 0.5 * glm::length(glm::cross(e.vertices[1] - e.vertices[0],
                                                  e.vertices[2] - e.vertices[0]));
            mesh.elements.push_back(e);
        };
        for (int j = 0; j < n; ++j)
            for (int i = 0; i + j < n; ++i) {
                const int I = i * p, J = j * p;
                emit({{{I, J}, {I + p, J}, {I, J + p}}});
                if (i + j + 2 <= n)
                    emit({{{I + p, J}, {I + p, J + p}, {I, J + p}}});
            }
    }
}

}  // namespace

std::string format_count(std::int64_t n) {
    std::ostringstream os;
    if (n >= kSaturatedCount)
        os << "more than " << kSaturatedCount;
    else
        os << n;
    return os.str();
}

std::string format_length(double h) {
    std::ostringstream os;
    os.precision(6);
    os << h;
    return os.str();
}

std::int64_t uniform_element_count(const Scene& scene, double h) {
    return element_count(coarse_triangulation(scene), h);
}

namespace {

// The edge length h a mesh is built with: max_edge, or the h whose element count is
// closest to target_elements, or the default fraction of the scene's diagonal.
double resolve_edge(const Scene& scene, const std::vector<CoarseSurface>& coarse,
                    const UniformMeshOptions& options) {
    if (options.target_elements > 0)
        return edge_for_target(coarse, options.target_elements);
    if (options.max_edge > 0.0)
        return options.max_edge;
    return kDefaultRelativeEdge * scene_diagonal(scene);
}

}  // namespace

UniformMeshSize uniform_mesh_size(const Scene& scene, const UniformMeshOptions& options) {
    const std::vector<CoarseSurface> coarse = coarse_triangulation(scene);
    const double h = resolve_edge(scene, coarse, options);
    return {h, element_count(coarse, h)};
}

void check_mesh_options(const Scene& scene, int degree, double max_edge,
                        std::int64_t target_elements, std::int64_t max_elements) {
    // check_parameters (femrad/job.hpp) refuses these for a job.
    FEMRAD_CHECK(degree >= 0 && degree <= kMaxDegree);
    FEMRAD_CHECK(std::isfinite(max_edge) && max_edge >= 0.0);
    FEMRAD_CHECK_GE(target_elements, 0);
    FEMRAD_CHECK(max_edge == 0.0 || target_elements == 0);
    // The caller's limit, which may be below the job's (kMaxMeshElements).
    if (target_elements > max_elements)
        throw InputError(JobField::kTargetElements,
                         format_count(target_elements) + " is above the limit of " +
                             format_count(max_elements) + " elements");
    if (scene.surfaces.empty())
        throw InputError("scene", "/surfaces", "the scene is empty");
}

Mesh uniform_mesh(const Scene& scene, const UniformMeshOptions& options) {
    check_mesh_options(scene, options.degree, options.max_edge, options.target_elements,
                       options.max_elements);

    const std::vector<CoarseSurface> coarse = coarse_triangulation(scene);
    const double h = resolve_edge(scene, coarse, options);
    const std::int64_t count = element_count(coarse, h);
    if (count > options.max_elements)
        throw InputError(JobField::kMaxEdge, "an edge length of " + format_length(h) +
                                                 " gives " + format_count(count) +
                                                 " elements, above the limit of " +
                                                 format_count(options.max_elements));

    Mesh mesh;
    mesh.degree = options.degree;
    mesh.max_edge = h;
    detail::reserve_large(mesh.elements, static_cast<size_t>(count));
    const double per_element =
        options.degree == 0 ? 1.0 : options.degree * options.degree / 2.0;
    detail::reserve_large(mesh.nodes,
                          static_cast<size_t>(count * per_element + 3.0 * coarse.size()));
    for (size_t s = 0; s < scene.surfaces.size(); ++s) {
        mesh.surface_normals.push_back(coarse[s].normal);
        mesh_surface(scene.surfaces[s], static_cast<int>(s), coarse[s],
                     subdivisions(coarse[s].longest, h), mesh);
    }
    build_adjacency(mesh);
    return mesh;
}

}  // namespace femrad
