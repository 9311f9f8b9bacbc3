// Conforming refinement (femrad/refine.hpp) by Rivara's longest-edge algorithm
// [Riv84, Riv87]: refined meshes conform, keep every surface's area, stay inside their
// parents, keep angles above half the input's smallest [RS75, RI96], and rebuild the
// degree-p nodes with the input's structure: shared (C0) where the input shared them,
// duplicated (C−1) along the discontinuity mesher's D0 contact lines. Degree-p
// polynomials given at the nodes are reproduced exactly on the refined mesh.
//
// Each family is drawn from a fixed seed, so a failure reproduces; FEMRAD_PROPERTY_SCALE
// (default 1) multiplies the number of random members.
#include <femrad/basis.hpp>
#include <femrad/discontinuity.hpp>
#include <femrad/error.hpp>
#include <femrad/mesher.hpp>
#include <femrad/refine.hpp>

#include "solids.hpp"
#include "support.hpp"

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <random>
#include <set>
#include <string>
#include <tuple>
#include <unordered_map>
#include <vector>

namespace femrad {
namespace {

using test::members;

// ---- Scenes ---------------------------------------------------------------------

using test::horizontal;

// A vertical rectangle over a → b, height h, front normal up × (b − a).
Surface wall(const std::string& name, Vec3 a, Vec3 b, double h) {
    Surface w;
    w.name = name;
    const Vec3 up(0, h, 0);
    w.vertices = {a, a + up, b + up, b};
    w.reflectance = {0.5, 0.5, 0.5};
    return w;
}

// A floor, a light and a ceiling around `walls` standing on the floor.
Scene lit_floor(const std::string& name, std::vector<Surface> walls) {
    const Rgb grey{0.5, 0.5, 0.5};
    Scene s;
    s.name = name;
    s.surfaces.push_back(horizontal("floor", 0, 4, 0, 4, 0.0, true, grey));
    for (Surface& w : walls)
        s.surfaces.push_back(std::move(w));
    s.surfaces.push_back(
        horizontal("light", 1.6, 2.4, 1.6, 2.4, 3.0, false, {0, 0, 0}, {10, 10, 10}));
    s.surfaces.push_back(horizontal("ceiling", 0, 4, 0, 4, 3.2, false, grey));
    return s;
}

// An open-topped box of four walls on the floor: its footprint, four D0 lines of
// total length 4, encloses a lit region, so both sides of each line are meshed.
Scene open_box() {
    return lit_floor("open-box", {wall("wall-z0", {1.5, 0, 1.5}, {2.5, 0, 1.5}, 0.5),
                                  wall("wall-x1", {2.5, 0, 1.5}, {2.5, 0, 2.5}, 0.5),
                                  wall("wall-z1", {2.5, 0, 2.5}, {1.5, 0, 2.5}, 0.5),
                                  wall("wall-x0", {1.5, 0, 2.5}, {1.5, 0, 1.5}, 0.5)});
}

// One wall standing on the floor: a D0 line of length 2 that stops inside the floor
// at both ends, where the discontinuity mesher leaves the vertex fan whole.
Scene fence() {
    return lit_floor("fence", {wall("fence", {1, 0, 2}, {3, 0, 2}, 1.0)});
}

Scene scene_named(const std::string& name) {
    if (name == "open-box")
        return open_box();
    if (name == "fence")
        return fence();
    return builtin_scene(name);
}

enum class Mesher { kUniform, kDiscontinuity };

const char* to_string(Mesher m) {
    return m == Mesher::kUniform ? "uniform" : "discontinuity";
}

// The mesh of a scene at edge length `relative` × the scene's diagonal.
Mesh mesh_of(const Scene& scene, Mesher mesher, int p, double relative) {
    return test::mesh_at(scene, mesher == Mesher::kDiscontinuity, p, relative);
}

// A random subset of about `fraction` of the elements, shuffled, with a few
// duplicates (refine allows both).
std::vector<int> random_marks(const Mesh& mesh, double fraction, std::mt19937_64& rng) {
    std::bernoulli_distribution pick(fraction);
    std::vector<int> marked;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e)
        if (pick(rng)) {
            marked.push_back(e);
            if (pick(rng) && pick(rng))
                marked.push_back(e);
        }
    std::shuffle(marked.begin(), marked.end(), rng);
    return marked;
}

// ---- Mesh facts, from vertex positions ------------------------------------------

using Point = std::tuple<double, double, double>;
using Place = std::pair<int, Point>;  // surface, exact position

Point point_of(const Vec3& v) {
    return {v.x, v.y, v.z};
}
Vec3 vec_of(const Point& p) {
    return {std::get<0>(p), std::get<1>(p), std::get<2>(p)};
}

// A hash of an exact position (−0 and +0 alike, as Point's == has them).
struct PlaceHash {
    size_t operator()(const Place& p) const {
        const auto [x, y, z] = p.second;
        size_t h = std::hash<int>()(p.first);
        for (double c : {x + 0.0, y + 0.0, z + 0.0})
            h = h * 1000003u ^ std::hash<double>()(c);
        return h;
    }
};

// One position per vertex: positions of one surface within 1e-10 of its largest
// coordinate magnitude are one (the first seen). Exact for every mesher but the uniform
// one at degree 0, which computes a coarse edge's points from each coarse triangle.
class Canon {
  public:
    explicit Canon(std::initializer_list<const Mesh*> meshes) {
        for (const Mesh* m : meshes)
            for (const Element& el : m->elements) {
                const auto s = static_cast<size_t>(el.surface);
                if (s >= m_tol.size())
                    m_tol.resize(s + 1, 0.0);
                for (const Vec3& v : el.vertices)
                    m_tol[s] = std::max(
                        m_tol[s],
                        1e-10 * std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)}));
            }
        for (const Mesh* m : meshes)
            for (const Element& el : m->elements)
                for (const Vec3& v : el.vertices) {
                    const Place place{el.surface, point_of(v)};
                    if (m_known.count(place))
                        continue;
                    const Vec3* w = find(el.surface, v);
                    if (!w)
                        w = &m_cells[cell(el.surface, v)].emplace_back(v);
                    m_known[place] = point_of(*w);
                }
    }
    Point operator()(int surface, const Vec3& v) const {
        const auto it = m_known.find({surface, point_of(v)});
        if (it != m_known.end())
            return it->second;
        const Vec3* w = find(surface, v);
        return point_of(w ? *w : v);
    }

  private:
    using Cell = std::tuple<int, long long, long long, long long>;
    double width(int surface) const {
        const double tol = m_tol[static_cast<size_t>(surface)];
        return tol > 0.0 ? 2.0 * tol : 1.0;
    }
    Cell cell(int surface, const Vec3& v) const {
        const double w = width(surface);
        return {surface, std::llround(std::floor(v.x / w)),
                std::llround(std::floor(v.y / w)), std::llround(std::floor(v.z / w))};
    }
    const Vec3* find(int surface, const Vec3& v) const {
        if (static_cast<size_t>(surface) >= m_tol.size())
            return nullptr;
        const auto [s, i, j, k] = cell(surface, v);
        for (long long di = -1; di <= 1; ++di)
            for (long long dj = -1; dj <= 1; ++dj)
                for (long long dk = -1; dk <= 1; ++dk) {
                    const auto it = m_cells.find({s, i + di, j + dj, k + dk});
                    if (it == m_cells.end())
                        continue;
                    for (const Vec3& w : it->second)
                        if (glm::length(w - v) <= m_tol[static_cast<size_t>(surface)])
                            return &w;
                }
        return nullptr;
    }
    std::vector<double> m_tol;                            // per surface
    std::map<Cell, std::deque<Vec3>> m_cells;             // stable addresses
    std::unordered_map<Place, Point, PlaceHash> m_known;  // the meshes' positions
};

struct Side {
    int element;
    int k;  // the element's edge k, from vertex k to vertex k + 1
};
using EdgeKey = std::tuple<int, Point, Point>;  // surface, lower and higher end

std::map<EdgeKey, std::vector<Side>> edges_of(const Mesh& m, const Canon& canon) {
    std::map<EdgeKey, std::vector<Side>> edges;
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e) {
        const Element& el = m.elements[static_cast<size_t>(e)];
        for (int k = 0; k < 3; ++k) {
            const Point a = canon(el.surface, el.vertices[static_cast<size_t>(k)]);
            const Point b =
                canon(el.surface, el.vertices[static_cast<size_t>((k + 1) % 3)]);
            edges[{el.surface, std::min(a, b), std::max(a, b)}].push_back({e, k});
        }
    }
    return edges;
}

double length_of(const EdgeKey& key) {
    return glm::length(vec_of(std::get<2>(key)) - vec_of(std::get<1>(key)));
}

// The node ids along a side of an edge, from its lower end, ends included (p ≥ 1).
std::vector<int> nodes_along(const Mesh& m, const Canon& canon, const Side& s,
                             const Point& lower) {
    const int p = m.degree;
    const auto local = lattice(p);
    const int b = (s.k + 1) % 3, c = (s.k + 2) % 3;
    const Element& el = m.elements[static_cast<size_t>(s.element)];
    std::vector<int> ids(static_cast<size_t>(p + 1), -1);
    for (size_t l = 0; l < local.size(); ++l)
        if (local[l][static_cast<size_t>(c)] == 0)
            ids[static_cast<size_t>(local[l][static_cast<size_t>(b)])] = el.nodes[l];
    if (canon(el.surface, el.vertices[static_cast<size_t>(s.k)]) != lower)
        std::reverse(ids.begin(), ids.end());
    return ids;
}

// An edge is C−1 when its two sides do not use the same nodes along it (p ≥ 1).
bool c_minus_1(const Mesh& m, const Canon& canon, const EdgeKey& key,
               const std::vector<Side>& sides) {
    return m.degree >= 1 && sides.size() == 2 &&
           nodes_along(m, canon, sides[0], std::get<1>(key)) !=
               nodes_along(m, canon, sides[1], std::get<1>(key));
}

// Per surface: the length of the one-sided edges and of the C−1 edges.
struct Lengths {
    std::vector<double> boundary, c_minus_1;
};
Lengths lengths_of(const Mesh& m, const Canon& canon,
                   const std::map<EdgeKey, std::vector<Side>>& edges) {
    Lengths L;
    L.boundary.assign(m.surface_normals.size(), 0.0);
    L.c_minus_1.assign(m.surface_normals.size(), 0.0);
    for (const auto& [key, sides] : edges) {
        const auto s = static_cast<size_t>(std::get<0>(key));
        if (sides.size() == 1)
            L.boundary[s] += length_of(key);
        if (c_minus_1(m, canon, key, sides))
            L.c_minus_1[s] += length_of(key);
    }
    return L;
}

double total(const std::vector<double>& v) {
    double t = 0.0;
    for (double x : v)
        t += x;
    return t;
}

// The distinct vertex nodes at each vertex position (p ≥ 1).
std::map<Place, std::set<int>> vertex_nodes(const Mesh& m, const Canon& canon) {
    std::map<Place, std::set<int>> at;
    for (const Element& el : m.elements)
        for (size_t k = 0; k < 3; ++k)
            at[{el.surface, canon(el.surface, el.vertices[k])}].insert(el.nodes[k]);
    return at;
}

// Barycentric coordinates of x in triangle v (least squares in the triangle's plane).
std::array<double, 3> barycentric(const std::array<Vec3, 3>& v, const Vec3& x) {
    const Vec3 e1 = v[1] - v[0], e2 = v[2] - v[0], d = x - v[0];
    const double a = glm::dot(e1, e1), b = glm::dot(e1, e2), c = glm::dot(e2, e2);
    const double r = glm::dot(d, e1), s = glm::dot(d, e2);
    const double det = a * c - b * b;
    const double L2 = (c * r - b * s) / det, L3 = (a * s - b * r) / det;
    return {1.0 - L2 - L3, L2, L3};
}

double scale_of(const Mesh& m) {
    double s = 0.0;
    for (const Node& n : m.nodes)
        s = std::max(
            {s, std::abs(n.position.x), std::abs(n.position.y), std::abs(n.position.z)});
    return s;
}

// ---- The invariants of one refinement ---------------------------------------------

// Every element of `out` in its parent, the parents covered in order, the marked ones
// split into 4, unrefined ones unchanged, areas kept, orientation kept, Rivara's angle
// bound (`angle_floor`, degrees).
void check_elements(const Mesh& in, const std::vector<int>& marked,
                    const RefinedMesh& out, double angle_floor, const Canon& canon) {
    const Mesh& m = out.mesh;
    ASSERT_EQ(m.degree, in.degree);
    ASSERT_EQ(m.max_edge, in.max_edge);
    ASSERT_EQ(m.surface_normals, in.surface_normals);
    ASSERT_EQ(m.discontinuity.get(), in.discontinuity.get());
    ASSERT_EQ(out.parent.size(), m.elements.size());

    const size_t n_in = in.elements.size();
    const double scale = std::max(1.0, scale_of(in));
    std::vector<int> children(n_in, 0);
    std::vector<double> child_area(n_in, 0.0);
    std::vector<std::set<Point>> child_vertices(n_in);
    std::vector<size_t> first_child(n_in, 0);
    for (size_t c = 0; c < m.elements.size(); ++c) {
        const int P = out.parent[c];
        ASSERT_TRUE(P >= 0 && static_cast<size_t>(P) < n_in) << P;
        if (c > 0) {
            ASSERT_LE(out.parent[c - 1], P) << "children out of the input's order";
        }
        if (c == 0 || out.parent[c - 1] != P)
            first_child[static_cast<size_t>(P)] = c;
        const Element& parent = in.elements[static_cast<size_t>(P)];
        const Element& child = m.elements[c];
        ++children[static_cast<size_t>(P)];
        child_area[static_cast<size_t>(P)] += child.area;
        ASSERT_EQ(child.surface, parent.surface);
        const Vec3 cross = glm::cross(child.vertices[1] - child.vertices[0],
                                      child.vertices[2] - child.vertices[0]);
        ASSERT_EQ(child.area, 0.5 * glm::length(cross));
        ASSERT_GT(glm::dot(cross, in.surface_normals[static_cast<size_t>(child.surface)]),
                  0.0)
            << "a child is not counter-clockwise seen from the front";
        for (const Vec3& v : child.vertices) {
            const auto L = barycentric(parent.vertices, v);
            for (double l : L) {
                ASSERT_GE(l, -1e-12) << "a child vertex outside its parent";
                ASSERT_LE(l, 1.0 + 1e-12) << "a child vertex outside its parent";
            }
            ASSERT_LE(glm::length(in.point(P, L) - v), 1e-12 * scale)
                << "a child vertex off its parent's plane";
            child_vertices[static_cast<size_t>(P)].insert(canon(child.surface, v));
        }
    }
    for (int e : marked)
        ASSERT_EQ(children[static_cast<size_t>(e)], 4) << "marked element " << e;
    std::vector<double> area_in(in.surface_normals.size(), 0.0), area_out = area_in;
    for (size_t e = 0; e < n_in; ++e) {
        const Element& parent = in.elements[e];
        ASSERT_GE(children[e], 1);
        ASSERT_LE(children[e], 4);
        ASSERT_NEAR(child_area[e], parent.area, 1e-12 * parent.area) << "element " << e;
        area_in[static_cast<size_t>(parent.surface)] += parent.area;
        area_out[static_cast<size_t>(parent.surface)] += child_area[e];
        // The children's vertices: the parent's and the midpoints of its bisected
        // edges, one of them a longest edge [Riv84]; 1 + (bisected edges) children.
        int bisected = 0;
        bool longest_bisected = false;
        double longest = 0.0;
        for (size_t k = 0; k < 3; ++k)
            longest = std::max(
                longest, glm::length(parent.vertices[(k + 1) % 3] - parent.vertices[k]));
        for (size_t k = 0; k < 3; ++k) {
            const Vec3 a = parent.vertices[k], b = parent.vertices[(k + 1) % 3];
            ASSERT_TRUE(child_vertices[e].count(canon(parent.surface, a)));
            if (child_vertices[e].count(canon(parent.surface, 0.5 * (a + b)))) {
                ++bisected;
                longest_bisected |= glm::length(b - a) >= longest * (1.0 - 1e-14);
            }
        }
        ASSERT_EQ(child_vertices[e].size(), static_cast<size_t>(3 + bisected));
        ASSERT_EQ(children[e], 1 + bisected) << "element " << e;
        if (bisected > 0) {
            ASSERT_TRUE(longest_bisected) << "element " << e << ": longest edge kept";
        }
        if (children[e] == 1) {
            const Element& child = m.elements[first_child[e]];
            ASSERT_EQ(child.vertices, parent.vertices) << "an unrefined element moved";
            ASSERT_EQ(child.area, parent.area);
        }
    }
    for (size_t s = 0; s < area_in.size(); ++s)
        EXPECT_NEAR(area_out[s], area_in[s], 1e-12 * area_in[s]) << "surface " << s;
    EXPECT_GE(mesh_stats(m).min_angle_degrees, angle_floor - 1e-9);
}

// Conformity: each edge within a surface has one side (on the input's boundary) or
// two with the same end positions; no vertex inside another element's edge.
void check_conforming(const Mesh& in, const RefinedMesh& out, const Canon& canon) {
    const Mesh& m = out.mesh;
    const auto edges_in = edges_of(in, canon), edges_out = edges_of(m, canon);
    const Lengths L_in = lengths_of(in, canon, edges_in);
    const Lengths L_out = lengths_of(m, canon, edges_out);
    std::map<Place, std::vector<Point>> one_sided;  // vertex → far ends of its 1-sided
    for (const auto& [key, sides] : edges_out) {
        ASSERT_LE(sides.size(), 2u) << "three elements on one edge";
        if (sides.size() == 1) {
            one_sided[{std::get<0>(key), std::get<1>(key)}].push_back(std::get<2>(key));
            one_sided[{std::get<0>(key), std::get<2>(key)}].push_back(std::get<1>(key));
        }
    }
    // A hanging vertex w on edge u–v leaves u–v and u–w one-sided and collinear.
    for (const auto& [u, far] : one_sided) {
        const Vec3 U = vec_of(u.second);
        for (const Point& v : far)
            for (const Point& w : far) {
                if (v == w)
                    continue;
                const Vec3 uv = vec_of(v) - U, uw = vec_of(w) - U;
                const double t = glm::dot(uw, uv) / glm::dot(uv, uv);
                const double off = glm::length(uw - t * uv);
                ASSERT_FALSE(t > 0.0 && t < 1.0 && off <= 1e-9 * glm::length(uv))
                    << "a hanging vertex on surface " << u.first;
            }
    }
    for (size_t s = 0; s < L_in.boundary.size(); ++s) {
        EXPECT_NEAR(L_out.boundary[s], L_in.boundary[s], 1e-12 * L_in.boundary[s])
            << "surface " << s << ": one-sided edges off the boundary";
        EXPECT_NEAR(L_out.c_minus_1[s], L_in.c_minus_1[s], 1e-12 * L_in.c_minus_1[s])
            << "surface " << s << ": C−1 edges lost or gained";
    }
}

// Nodes: at their lattice points, on their element's surface, each used; shared
// exactly where the input shared them: an edge inside a parent is C0, an edge on a
// parent's edge has that edge's flag, the sides of a C−1 edge share no interior node;
// a vertex has as many nodes as in the input, a new vertex one (two on a C−1 edge);
// and nothing else is duplicated (the node count follows).
void check_nodes(const Mesh& in, const RefinedMesh& out, const Canon& canon) {
    const Mesh& m = out.mesh;
    const int p = m.degree;
    const double tol = 1e-12 * std::max(1.0, scale_of(m));
    std::vector<int> uses(m.nodes.size(), 0);
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e) {
        const Element& el = m.elements[static_cast<size_t>(e)];
        for (int k = 0; k < m.nodes_per_element(); ++k) {
            const int id = el.nodes[static_cast<size_t>(k)];
            ASSERT_TRUE(id >= 0 && static_cast<size_t>(id) < m.nodes.size()) << id;
            ++uses[static_cast<size_t>(id)];
            const Node& n = m.nodes[static_cast<size_t>(id)];
            ASSERT_EQ(n.surface, el.surface);
            ASSERT_LE(glm::length(n.position - m.point(e, node_barycentric(p, k))), tol)
                << "node " << k << " of element " << e << " off its lattice point";
        }
    }
    for (size_t i = 0; i < uses.size(); ++i)
        ASSERT_GT(uses[i], 0) << "node " << i << " is used by no element";
    // The adjacency was rebuilt.
    ASSERT_EQ(m.node_element_offsets.size(), m.nodes.size() + 1);
    ASSERT_EQ(static_cast<size_t>(m.node_element_offsets.back()),
              m.elements.size() * static_cast<size_t>(m.nodes_per_element()));
    if (p == 0) {
        ASSERT_EQ(m.nodes.size(), m.elements.size());
        return;
    }

    const auto edges_in = edges_of(in, canon), edges_out = edges_of(m, canon);
    std::map<std::pair<int, int>, bool> flag_between;  // input neighbours → C−1
    std::map<Place, bool> midpoint_flag;               // input edge midpoint → C−1
    for (const auto& [key, sides] : edges_in) {
        const bool flag = c_minus_1(in, canon, key, sides);
        if (sides.size() == 2)
            flag_between[{std::min(sides[0].element, sides[1].element),
                          std::max(sides[0].element, sides[1].element)}] = flag;
        const Vec3 mid = 0.5 * (vec_of(std::get<1>(key)) + vec_of(std::get<2>(key)));
        midpoint_flag[{std::get<0>(key), canon(std::get<0>(key), mid)}] = flag;
    }
    const auto groups_in = vertex_nodes(in, canon), groups_out = vertex_nodes(m, canon);
    size_t edge_slots = 0;
    for (const auto& [key, sides] : edges_out) {
        const bool flag = c_minus_1(m, canon, key, sides);
        edge_slots += flag ? 2 : 1;
        const std::vector<int> a = nodes_along(m, canon, sides[0], std::get<1>(key));
        ASSERT_EQ(std::set<int>(a.begin(), a.end()).size(), static_cast<size_t>(p + 1));
        if (sides.size() == 1)
            continue;
        const int P0 = out.parent[static_cast<size_t>(sides[0].element)];
        const int P1 = out.parent[static_cast<size_t>(sides[1].element)];
        if (P0 == P1) {
            ASSERT_FALSE(flag) << "an edge inside element " << P0 << " is C−1";
            continue;
        }
        const auto it = flag_between.find({std::min(P0, P1), std::max(P0, P1)});
        ASSERT_NE(it, flag_between.end()) << "neighbours whose parents were not";
        ASSERT_EQ(flag, it->second) << "an edge's C0/C−1 kind changed";
        // C0: one side's p + 1 nodes. C−1: disjoint sides but for a vertex whose fan
        // the D0 line does not split (the end of a line stopping inside the surface).
        const std::vector<int> b = nodes_along(m, canon, sides[1], std::get<1>(key));
        std::set<int> both(a.begin(), a.end());
        both.insert(b.begin(), b.end());
        const size_t shared_ends = (a.front() == b.front()) + (a.back() == b.back());
        if (!flag) {
            ASSERT_EQ(both.size(), static_cast<size_t>(p + 1));
        } else {
            ASSERT_EQ(both.size(), 2 * static_cast<size_t>(p + 1) - shared_ends)
                << "a C−1 edge's sides share an edge node";
            for (size_t end : {size_t{0}, static_cast<size_t>(p)})
                if (a[end] == b[end]) {
                    ASSERT_EQ(groups_out
                                  .at({std::get<0>(key),
                                       end == 0 ? std::get<1>(key) : std::get<2>(key)})
                                  .size(),
                              1u)
                        << "a C−1 edge shares a vertex node its fan splits";
                }
        }
    }
    size_t vertex_count = 0;
    for (const auto& [place, ids] : groups_out) {
        vertex_count += ids.size();
        const auto old = groups_in.find(place);
        if (old != groups_in.end()) {
            ASSERT_EQ(ids.size(), old->second.size())
                << "an input vertex's node sharing changed (surface " << place.first
                << ")";
            continue;
        }
        const auto mid = midpoint_flag.find(place);
        ASSERT_NE(mid, midpoint_flag.end())
            << "a new vertex off every input edge's midpoint";
        ASSERT_EQ(ids.size(), mid->second ? 2u : 1u) << "a new vertex's nodes";
    }
    for (const auto& [place, ids] : groups_in)
        ASSERT_TRUE(groups_out.count(place)) << "an input vertex disappeared";
    const size_t interior = static_cast<size_t>((p - 1) * (p - 2) / 2);
    EXPECT_EQ(m.nodes.size(), vertex_count + static_cast<size_t>(p - 1) * edge_slots +
                                  interior * m.elements.size())
        << "nodes duplicated or shared beyond the edges' kinds";
}

void check_refinement(const Mesh& in, const std::vector<int>& marked,
                      const RefinedMesh& out, double angle_floor) {
    const Canon canon{&in, &out.mesh};
    ASSERT_NO_FATAL_FAILURE(check_elements(in, marked, out, angle_floor, canon));
    ASSERT_NO_FATAL_FAILURE(check_conforming(in, out, canon));
    ASSERT_NO_FATAL_FAILURE(check_nodes(in, out, canon));
}

struct Case {
    const char* scene;
    Mesher mesher;
    double relative_edge;
};
// The required built-ins, and two scenes whose D0 lines have both sides meshed (the
// built-ins' D0 lines close off the floor under their boxes, which is dropped).
const Case kCases[] = {{"cornell", Mesher::kUniform, 0.1},
                       {"cornell", Mesher::kDiscontinuity, 0.1},
                       {"fig1", Mesher::kUniform, 0.1},
                       {"fig1", Mesher::kDiscontinuity, 0.1},
                       {"open-box", Mesher::kDiscontinuity, 0.08},
                       {"fence", Mesher::kDiscontinuity, 0.08}};

std::string name_of(const Case& c, int p) {
    return std::string(c.scene) + " " + to_string(c.mesher) + " p=" + std::to_string(p);
}

// ---- Tests ------------------------------------------------------------------------

// The neighbour rule's premise: a vertex that elements of one surface share is one
// exact position, at every degree (the uniform mesher computes a point of a coarse edge
// from the edge alone, also at degree 0, and so do the discontinuity mesher's receivers
// without segments, meshed uniformly). Nothing is left for the 1e-12 of the largest
// coordinate magnitude within which refine merges positions.
TEST(Refine, MeshersGiveSharedVerticesOneExactPosition) {
    for (const Case& c : kCases)
        for (int p = 0; p <= kMaxDegree; ++p) {
            SCOPED_TRACE(name_of(c, p));
            const Scene scene = scene_named(c.scene);
            const Mesh m = mesh_of(scene, c.mesher, p, c.relative_edge);
            const double diag = scene_diagonal(scene);
            std::vector<double> magnitude(m.surface_normals.size(), 0.0);
            for (const Element& el : m.elements)
                for (const Vec3& v : el.vertices)
                    magnitude[static_cast<size_t>(el.surface)] =
                        std::max({magnitude[static_cast<size_t>(el.surface)],
                                  std::abs(v.x), std::abs(v.y), std::abs(v.z)});
            // Distinct exact positions binned in cells of 1e-6 diag; two closer than
            // 1e-9 diag are one vertex at two positions.
            const double cell = 1e-6 * diag, near = 1e-9 * diag;
            using Cell = std::tuple<int, long long, long long, long long>;
            std::map<Cell, std::vector<Vec3>> bins;
            std::set<Place> seen;
            for (const Element& el : m.elements)
                for (const Vec3& v : el.vertices)
                    if (seen.insert({el.surface, point_of(v)}).second)
                        bins[{el.surface, std::llround(v.x / cell),
                              std::llround(v.y / cell), std::llround(v.z / cell)}]
                            .push_back(v);
            int split = 0;
            double worst = 0.0;  // the largest such distance, / the surface's magnitude
            for (const auto& [key, points] : bins) {
                const auto [s, i, j, k] = key;
                for (const Vec3& v : points)
                    for (long long di = -1; di <= 1; ++di)
                        for (long long dj = -1; dj <= 1; ++dj)
                            for (long long dk = -1; dk <= 1; ++dk) {
                                const auto it = bins.find({s, i + di, j + dj, k + dk});
                                if (it == bins.end())
                                    continue;
                                for (const Vec3& w : it->second) {
                                    const double d = glm::length(w - v);
                                    if (w == v || d > near)
                                        continue;
                                    ++split;
                                    worst = std::max(
                                        worst, d / magnitude[static_cast<size_t>(s)]);
                                }
                            }
            }
            EXPECT_EQ(split, 0) << "a shared vertex at two positions";
            EXPECT_LE(worst, 1e-12) << split << " positions a rounding apart";
        }
}

// The contact scenes exercise what they are here for: C−1 edges of the D0 lines'
// length, and at the fence's ends a vertex whose node is shared although the D0 edge
// ending there is C−1.
TEST(Refine, ContactScenesHaveC1EdgesAndSharedFanEnds) {
    for (int p = 1; p <= kMaxDegree; ++p) {
        for (const auto& [name, length] : {std::pair{"open-box", 4.0}, {"fence", 2.0}}) {
            SCOPED_TRACE(std::string(name) + " p=" + std::to_string(p));
            const Mesh m = mesh_of(scene_named(name), Mesher::kDiscontinuity, p, 0.08);
            const Canon canon{&m};
            const auto edges = edges_of(m, canon);
            EXPECT_NEAR(total(lengths_of(m, canon, edges).c_minus_1), length, 1e-9);
            const auto groups = vertex_nodes(m, canon);
            int fan_ends = 0;
            for (const auto& [key, sides] : edges) {
                if (!c_minus_1(m, canon, key, sides))
                    continue;
                for (const Point& end : {std::get<1>(key), std::get<2>(key)})
                    fan_ends += groups.at({std::get<0>(key), end}).size() == 1;
            }
            EXPECT_EQ(fan_ends, std::string(name) == "fence" ? 2 : 0);
        }
    }
}

// Random subsets of 2 %–40 % of the elements, every degree, both meshers.
TEST(Refine, RandomMarksKeepEveryInvariant) {
    std::mt19937_64 rng(20261231);  // fixed: a failing member reproduces
    std::uniform_real_distribution<double> fraction(0.02, 0.4);
    for (const Case& c : kCases)
        for (int p = 0; p <= kMaxDegree; ++p) {
            const Mesh in = mesh_of(scene_named(c.scene), c.mesher, p, c.relative_edge);
            const double floor = 0.5 * mesh_stats(in).min_angle_degrees;  // [RS75, RI96]
            for (int member = 0; member < members(2); ++member) {
                SCOPED_TRACE(name_of(c, p) + " member " + std::to_string(member));
                const std::vector<int> marked = random_marks(in, fraction(rng), rng);
                const RefinedMesh out = refine(in, marked);
                ASSERT_NO_FATAL_FAILURE(check_refinement(in, marked, out, floor));
            }
        }
}

// Marking every element along a D0 line and a few others: the halves of the line stay
// C−1 and the fan ends shared.
TEST(Refine, ContactLinesStayDuplicatedWhenRefinedAlong) {
    std::mt19937_64 rng(77);  // fixed: the few extra marks
    for (const char* name : {"open-box", "fence"})
        for (int p = 1; p <= kMaxDegree; ++p) {
            SCOPED_TRACE(std::string(name) + " p=" + std::to_string(p));
            const Mesh in = mesh_of(scene_named(name), Mesher::kDiscontinuity, p, 0.08);
            std::vector<int> marked = random_marks(in, 0.05, rng);
            const Canon canon{&in};
            for (const auto& [key, sides] : edges_of(in, canon))
                if (c_minus_1(in, canon, key, sides))
                    for (const Side& s : sides)
                        marked.push_back(s.element);
            const RefinedMesh out = refine(in, marked);
            ASSERT_NO_FATAL_FAILURE(check_refinement(
                in, marked, out, 0.5 * mesh_stats(in).min_angle_degrees));
            const Canon fine{&out.mesh};
            const auto edges = edges_of(out.mesh, fine);
            EXPECT_NEAR(total(lengths_of(out.mesh, fine, edges).c_minus_1),
                        std::string(name) == "fence" ? 2.0 : 4.0, 1e-9);
        }
}

// Nodal values of a polynomial of degree p in x, y, z are reproduced exactly by the
// refined mesh's interpolant Σ N_k(L) f(x_k) [TM93, EQ 1] at random points of every
// element: the nodes sit at their lattice points, in basis.hpp's local order.
TEST(Refine, InterpolatesDegreePPolynomialsExactly) {
    std::mt19937_64 rng(4242);  // fixed: marks, coefficients and sample points
    std::uniform_real_distribution<double> coefficient(-1.0, 1.0), unit(0.0, 1.0);
    for (const Case& c : kCases)
        for (int p = 0; p <= kMaxDegree; ++p) {
            SCOPED_TRACE(name_of(c, p));
            const Scene scene = scene_named(c.scene);
            const Mesh in = mesh_of(scene, c.mesher, p, c.relative_edge);
            const Mesh m = refine(in, random_marks(in, 0.25, rng)).mesh;
            const SceneBounds box = scene_bounds(scene);
            const Vec3 centre = 0.5 * (box.lo + box.hi);
            const double half = 0.5 * scene_diagonal(scene);
            // f = Σ c_abc u^a v^b w^c over a + b + c ≤ p, (u, v, w) the point scaled
            // into the unit ball about the scene's centre.
            std::map<std::array<int, 3>, double> coeff;
            for (int a = 0; a <= p; ++a)
                for (int b = 0; a + b <= p; ++b)
                    for (int d = 0; a + b + d <= p; ++d)
                        coeff[{a, b, d}] = coefficient(rng);
            auto f = [&](const Vec3& x) {
                const Vec3 u = (x - centre) / half;
                double sum = 0.0;
                for (const auto& [e, cf] : coeff)
                    sum += cf * std::pow(u.x, e[0]) * std::pow(u.y, e[1]) *
                           std::pow(u.z, e[2]);
                return sum;
            };
            std::vector<double> at_node(m.nodes.size());
            for (size_t i = 0; i < m.nodes.size(); ++i)
                at_node[i] = f(m.nodes[i].position);
            std::vector<double> N(static_cast<size_t>(m.nodes_per_element()));
            double worst = 0.0;
            for (int e = 0; e < static_cast<int>(m.elements.size()); ++e)
                for (int sample = 0; sample < 3; ++sample) {
                    double r = unit(rng), s = unit(rng);
                    if (r + s > 1.0) {
                        r = 1.0 - r;
                        s = 1.0 - s;
                    }
                    const std::array<double, 3> L{1.0 - r - s, r, s};
                    shape_functions(p, L, N);
                    double interpolant = 0.0;
                    for (size_t k = 0; k < N.size(); ++k)
                        interpolant +=
                            N[k] * at_node[static_cast<size_t>(
                                       m.elements[static_cast<size_t>(e)].nodes[k])];
                    worst = std::max(worst, std::abs(interpolant - f(m.point(e, L))));
                }
            EXPECT_LT(worst, 1e-11) << "the interpolant misses f by " << worst;
        }
}

// Five rounds of refining a random 30 %: each round keeps the invariants, and the
// angles stay above half the first mesh's smallest [RS75, RI96]. Coarse start meshes
// (a round triples the element count) and each degree on one of the meshers.
TEST(Refine, RepeatedRoundsKeepEveryInvariant) {
    std::mt19937_64 rng(5150);  // fixed: the marks of every round
    struct Run {
        Case c;
        int p;
    };
    const Run runs[] = {{{"cornell", Mesher::kUniform, 0.5}, 0},
                        {{"cornell", Mesher::kUniform, 0.5}, 3},
                        {{"fig1", Mesher::kUniform, 0.5}, 2},
                        {{"fig1", Mesher::kDiscontinuity, 0.8}, 1},
                        {{"fence", Mesher::kDiscontinuity, 0.5}, 3}};
    for (const auto& [c, p] : runs) {
        Mesh mesh = mesh_of(scene_named(c.scene), c.mesher, p, c.relative_edge);
        const double floor = 0.5 * mesh_stats(mesh).min_angle_degrees;
        for (int round = 0; round < 5; ++round) {
            SCOPED_TRACE(name_of(c, p) + " round " + std::to_string(round));
            const std::vector<int> marked = random_marks(mesh, 0.3, rng);
            RefinedMesh out = refine(mesh, marked);
            ASSERT_NO_FATAL_FAILURE(check_refinement(mesh, marked, out, floor));
            mesh = std::move(out.mesh);
        }
    }
}

// Marking every element bisects every edge: each element splits into its four
// midpoint children, a quarter of its area each, and on one plain square that is the
// uniform mesh of twice the subdivisions up to the diagonals (the same element count,
// node count and vertices).
TEST(Refine, MarkingEveryElementIsTheUniformFourWaySplit) {
    for (const Case& c : kCases)
        for (int p = 0; p <= kMaxDegree; ++p) {
            SCOPED_TRACE(name_of(c, p));
            const Mesh in = mesh_of(scene_named(c.scene), c.mesher, p, c.relative_edge);
            std::vector<int> all(in.elements.size());
            for (size_t e = 0; e < all.size(); ++e)
                all[e] = static_cast<int>(e);
            const RefinedMesh out = refine(in, all);
            ASSERT_EQ(out.mesh.elements.size(), 4 * in.elements.size());
            for (size_t c4 = 0; c4 < out.mesh.elements.size(); ++c4) {
                const double quarter =
                    0.25 * in.elements[static_cast<size_t>(out.parent[c4])].area;
                ASSERT_NEAR(out.mesh.elements[c4].area, quarter, 1e-12 * quarter);
            }
            ASSERT_NO_FATAL_FAILURE(
                check_refinement(in, all, out, 0.5 * mesh_stats(in).min_angle_degrees));
        }
    Scene square;
    square.name = "square";
    square.surfaces.push_back(horizontal("s", 0, 1, 0, 1, 0, true, {0.5, 0.5, 0.5}));
    for (int p = 0; p <= kMaxDegree; ++p) {
        SCOPED_TRACE("square p=" + std::to_string(p));
        // n = ⌈√2 / h⌉ subdivisions of the two coarse triangles: 2 at h, 4 at h/2.
        UniformMeshOptions o;
        o.degree = p;
        o.max_edge = 0.75;
        const Mesh coarse = uniform_mesh(square, o);
        o.max_edge = 0.375;
        const Mesh fine = uniform_mesh(square, o);
        std::vector<int> all(coarse.elements.size());
        for (size_t e = 0; e < all.size(); ++e)
            all[e] = static_cast<int>(e);
        const Mesh refined = refine(coarse, all).mesh;
        ASSERT_EQ(refined.elements.size(), fine.elements.size());
        EXPECT_EQ(refined.nodes.size(), fine.nodes.size());
        // The same vertices (to rounding). The triangles differ: the 4-T partition
        // cuts the quadrilateral between the midpoints and the opposite vertex along
        // the longest edge's median [Riv87], the uniform mesher along the midline.
        auto vertices = [](const Mesh& m) {
            std::set<std::array<long long, 3>> v;
            for (const Element& e : m.elements)
                for (const Vec3& x : e.vertices)
                    v.insert({std::llround(x.x * 1e9), std::llround(x.y * 1e9),
                              std::llround(x.z * 1e9)});
            return v;
        };
        EXPECT_EQ(vertices(refined), vertices(fine));
    }
}

// Nothing marked: the same elements, and the same nodes up to numbering, shared
// exactly as before.
TEST(Refine, NothingMarkedRebuildsTheSameMesh) {
    for (const Case& c : kCases)
        for (int p = 0; p <= kMaxDegree; ++p) {
            SCOPED_TRACE(name_of(c, p));
            const Mesh in = mesh_of(scene_named(c.scene), c.mesher, p, c.relative_edge);
            const RefinedMesh out = refine(in, {});
            ASSERT_EQ(out.mesh.elements.size(), in.elements.size());
            ASSERT_EQ(out.mesh.nodes.size(), in.nodes.size());
            std::vector<int> renumbered(in.nodes.size(), -1);
            const double tol = 1e-12 * std::max(1.0, scale_of(in));
            for (size_t e = 0; e < in.elements.size(); ++e) {
                ASSERT_EQ(out.parent[e], static_cast<int>(e));
                const Element &a = in.elements[e], &b = out.mesh.elements[e];
                ASSERT_EQ(a.vertices, b.vertices);
                for (int k = 0; k < in.nodes_per_element(); ++k) {
                    const int i = a.nodes[static_cast<size_t>(k)];
                    const int j = b.nodes[static_cast<size_t>(k)];
                    if (renumbered[static_cast<size_t>(i)] < 0)
                        renumbered[static_cast<size_t>(i)] = j;
                    ASSERT_EQ(renumbered[static_cast<size_t>(i)], j)
                        << "node " << i << " split or merged";
                    ASSERT_LE(
                        glm::length(in.nodes[static_cast<size_t>(i)].position -
                                    out.mesh.nodes[static_cast<size_t>(j)].position),
                        tol);
                }
            }
        }
}

// An index outside the mesh is a caller's bug: an internal error, never a crash.
TEST(Refine, OutOfRangeMarksAreInternalErrors) {
    const Mesh m = mesh_of(builtin_scene("plates"), Mesher::kUniform, 1, 0.5);
    const int n = static_cast<int>(m.elements.size());
    for (int bad : {-1, n, n + 10}) {
        const std::vector<int> marked{0, bad};
        EXPECT_THROW((void)refine(m, marked), InternalError) << bad;
    }
}

}  // namespace
}  // namespace femrad
