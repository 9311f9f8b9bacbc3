// femrad — conforming refinement by longest-edge bisection, Rivara's 4-T algorithm.
// M.-C. Rivara [Riv84, Riv87]: each marked triangle gets the 4-triangles longest-edge
// partition (all three edges bisected), and the conforming closure bisects the longest
// edge of every triangle that has a bisected edge, until none has a hanging vertex.
// Each triangle is then split by the longest-edge rule: its longest edge's midpoint is
// joined to the opposite vertex, and the midpoint of each other bisected edge to the
// longest edge's midpoint. That gives 2, 3 or 4 children (the 2-T, 3-T and 4-T
// longest-edge partitions), whose angles stay above half the smallest angle of the
// input [RS75 for bisection; Riv84; RI96 for the 3-T and 4-T partitions].
//
// Marking the three edges, not only the longest, makes a marked element's children at
// most half its size in every direction (its edges are all halved) and marking every
// element the uniform 4-way split; bisecting only the longest edge would leave the
// children of a marked element as long as its second-longest edge.
//
// Steps: (1) vertices deduplicated per surface by position into ids; (2) edges as
// sorted vertex-id pairs, with their one or two sides; (3) each two-sided edge's nodes
// compared (C0 when both sides use the same nodes along it, else C−1); (4) closure;
// (5) the children emitted in the input's element order with fresh degree-p nodes.
//
// Node sharing follows add_elements (discontinuity_mesh.cpp) [TM93, §2.2]: a vertex's
// node is shared by the corners that reach one another across C0 edges (a union–find
// over the input's corners: children of one element are joined across their interior
// edges, which are C0, and the halves of an input edge inherit its flag, so the input's
// grouping at its vertices is also the refined mesh's); a new vertex gets one node, or
// one per side on a C−1 edge; an edge's interior nodes are shared by its two sides
// unless it is (half of) a C−1 edge.
#include <femrad/refine.hpp>

#include <femrad/error.hpp>

#include "memory.hpp"
#include "union_find.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <tuple>
#include <unordered_map>
#include <utility>

namespace femrad {
namespace {

// A vector of n copies of `value`, backed by huge pages where it is large: most of
// refine's time on a big mesh is the first touch of fresh memory (memory.hpp).
template <typename T>
std::vector<T> large(size_t n, T value) {
    std::vector<T> v;
    detail::reserve_large(v, n);
    v.assign(n, value);
    return v;
}

using detail::UnionFind;

// Local indices of the degree-p nodes on edge k of an element (from vertex k to
// vertex k + 1), in order along it, ends included: the lattice points whose index at
// the opposite vertex is 0, by their index at vertex k + 1 (basis.hpp's `lattice`).
std::vector<int> nodes_along(int p, int k) {
    const auto local = lattice(p);
    const int b = (k + 1) % 3, c = (k + 2) % 3;
    std::vector<int> along(static_cast<size_t>(p + 1), -1);
    for (size_t l = 0; l < local.size(); ++l)
        if (local[l][static_cast<size_t>(c)] == 0)
            along[static_cast<size_t>(local[l][static_cast<size_t>(b)])] =
                static_cast<int>(l);
    return along;
}

// The input's topology: vertex ids, edges with their sides, C−1 flags.
struct Topology {
    std::vector<int> vertex;        // per corner 3 e + k: its vertex id
    std::vector<Vec3> position;     // per vertex id (then per new midpoint, appended)
    std::vector<int> surface;       // per input vertex id
    std::vector<double> magnitude;  // per surface: its largest |coordinate|
    std::vector<int> edge;          // per corner 3 e + k: the id of edge k (k → k + 1)
    std::vector<int> lo, hi;        // per edge: its vertex ids, lo < hi
    std::vector<int> side;          // per edge: 2 corners (the sides' edge starts), −1
    std::vector<char> c_minus_1;    // per edge: its two sides have distinct nodes
};

// Positions of one surface closer than this fraction of the largest coordinate
// magnitude of its vertices are one vertex: about 10⁴ ulps, far above the rounding
// that separates one lattice point computed from two coarse triangles (the uniform
// mesher's degree-0 elements, a few ulps apart) and far below any element's size.
constexpr double kSamePosition = 1e-12;

// (1) Vertex ids: the corners sorted by (surface, position); exactly equal positions
// of one surface are one vertex (merge_near_vertices joins nearly equal ones).
void number_vertices(const Mesh& mesh, Topology& t) {
    struct Corner {
        Vec3 p;
        int surface;
        int corner;
    };
    const size_t n = 3 * mesh.elements.size();
    std::vector<Corner> corners;
    detail::reserve_large(corners, n);
    for (size_t e = 0; e < mesh.elements.size(); ++e)
        for (size_t k = 0; k < 3; ++k) {
            const Element& el = mesh.elements[e];
            const Vec3& p = el.vertices[k];
            FEMRAD_CHECK(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
            FEMRAD_CHECK_GE(el.surface, 0);
            const auto s = static_cast<size_t>(el.surface);
            if (s >= t.magnitude.size())
                t.magnitude.resize(s + 1, 0.0);
            t.magnitude[s] =
                std::max({t.magnitude[s], std::abs(p.x), std::abs(p.y), std::abs(p.z)});
            corners.push_back({p, el.surface, static_cast<int>(3 * e + k)});
        }
    auto key = [](const Corner& c) { return std::tie(c.surface, c.p.x, c.p.y, c.p.z); };
    std::sort(corners.begin(), corners.end(),
              [&](const Corner& a, const Corner& b) { return key(a) < key(b); });
    t.vertex = large(n, -1);
    for (size_t i = 0; i < n; ++i) {
        if (i == 0 || key(corners[i - 1]) != key(corners[i])) {
            t.position.push_back(corners[i].p);
            t.surface.push_back(corners[i].surface);
        }
        t.vertex[static_cast<size_t>(corners[i].corner)] =
            static_cast<int>(t.position.size()) - 1;
    }
}

// A cell of the grid that finds nearly equal positions.
struct Cell {
    int surface;
    std::int64_t i, j, k;
    bool operator==(const Cell&) const = default;
};
struct CellHash {
    size_t operator()(const Cell& c) const {
        // Multiplicative mixing of the four integers (the 64-bit golden-ratio
        // constant of Fibonacci hashing, Knuth TAOCP vol. 3, §6.4).
        std::uint64_t h = static_cast<std::uint64_t>(c.surface);
        for (std::int64_t x : {c.i, c.j, c.k})
            h = (h ^ static_cast<std::uint64_t>(x)) * 0x9e3779b97f4a7c15ULL;
        return static_cast<size_t>(h ^ (h >> 32));
    }
};

// Joins vertices of one surface within kSamePosition of each other; true when any
// were joined (the edges must then be numbered again). One vertex at two positions
// leaves the edges between its two fans unmatched, so only the ends of one-sided
// edges can need it: those are looked up in a grid of cells 2 tol wide, where a
// vertex within tol lies in the point's cell or the next one toward the nearer face
// (8 cells to look at).
bool merge_near_vertices(Topology& t) {
    std::vector<char> candidate = large(t.position.size(), char{0});
    for (size_t ed = 0; ed < t.lo.size(); ++ed)
        if (t.side[2 * ed + 1] < 0)
            candidate[static_cast<size_t>(t.lo[ed])] =
                candidate[static_cast<size_t>(t.hi[ed])] = 1;
    std::vector<int> alias = large(t.position.size(), 0);
    std::iota(alias.begin(), alias.end(), 0);
    std::unordered_map<Cell, int, CellHash> first;         // cell → its first vertex
    std::vector<int> next = large(t.position.size(), -1);  // vertex → next in its cell
    bool merged = false;
    for (size_t v = 0; v < t.position.size(); ++v) {
        if (!candidate[v])
            continue;
        const Vec3& p = t.position[v];
        const int surface = t.surface[v];
        const double tol = kSamePosition * t.magnitude[static_cast<size_t>(surface)];
        const double width = tol > 0.0 ? 2.0 * tol : 1.0;  // all at the origin: any
        std::array<std::int64_t, 3> cell{}, step{};
        for (int a = 0; a < 3; ++a) {
            const double x = p[a] / width, f = std::floor(x);
            cell[static_cast<size_t>(a)] = static_cast<std::int64_t>(f);
            step[static_cast<size_t>(a)] = x - f < 0.5 ? -1 : 1;
        }
        int found = -1;
        for (int c = 0; c < 8 && found < 0; ++c) {
            const auto it = first.find({surface, cell[0] + ((c & 1) ? step[0] : 0),
                                        cell[1] + ((c & 2) ? step[1] : 0),
                                        cell[2] + ((c & 4) ? step[2] : 0)});
            for (int w = it == first.end() ? -1 : it->second; w >= 0 && found < 0;
                 w = next[static_cast<size_t>(w)])
                if (glm::length(t.position[static_cast<size_t>(w)] - p) <= tol)
                    found = w;
        }
        if (found >= 0) {
            alias[v] = found;
            merged = true;
        } else {
            auto [it, inserted] = first.try_emplace({surface, cell[0], cell[1], cell[2]},
                                                    static_cast<int>(v));
            if (!inserted) {
                next[v] = it->second;
                it->second = static_cast<int>(v);
            }
        }
    }
    if (merged)
        for (int& v : t.vertex)
            v = alias[static_cast<size_t>(v)];
    return merged;
}

// (2) Edges: the corners' edges sorted by their vertex-id pair. Within a surface
// (a polygon's mesh) an edge has one side (the boundary) or two.
void number_edges(const Mesh& mesh, Topology& t) {
    const size_t n = 3 * mesh.elements.size();
    std::vector<std::pair<std::uint64_t, int>> halves;
    detail::reserve_large(halves, n);
    for (size_t c = 0; c < n; ++c) {
        const int a = t.vertex[c], b = t.vertex[c - c % 3 + (c + 1) % 3];
        FEMRAD_CHECK_NE(a, b);  // an element with two equal vertices
        const auto lo = static_cast<std::uint64_t>(std::min(a, b));
        const auto hi = static_cast<std::uint64_t>(std::max(a, b));
        halves.push_back({lo << 32 | hi, static_cast<int>(c)});
    }
    std::sort(halves.begin(), halves.end());
    t.edge = large(n, -1);
    t.lo.clear();
    t.hi.clear();
    t.side.clear();
    for (size_t i = 0; i < n;) {
        size_t j = i + 1;
        while (j < n && halves[j].first == halves[i].first)
            ++j;
        FEMRAD_CHECK_LE(j - i, size_t{2});  // three elements on one edge
        const int id = static_cast<int>(t.lo.size());
        t.lo.push_back(static_cast<int>(halves[i].first >> 32));
        t.hi.push_back(static_cast<int>(halves[i].first & 0xffffffffu));
        t.side.push_back(halves[i].second);
        t.side.push_back(j - i == 2 ? halves[i + 1].second : -1);
        for (size_t k = i; k < j; ++k)
            t.edge[static_cast<size_t>(halves[k].second)] = id;
        i = j;
    }
}

// The corner of element `c / 3` at vertex id v (one of its three).
int corner_at(const Topology& t, int c, int v) {
    const int base = c - c % 3;
    for (int k = 0; k < 3; ++k)
        if (t.vertex[static_cast<size_t>(base + k)] == v)
            return base + k;
    FEMRAD_CHECK(false);
    return -1;
}

// (3) C−1 flags, and the union–find of corners joined across C0 edges.
void classify_edges(const Mesh& mesh, Topology& t, UnionFind& corners) {
    const int p = mesh.degree;
    const size_t n_edges = t.lo.size();
    t.c_minus_1 = large(n_edges, char{0});
    if (p == 0)
        return;  // no node on an edge: nothing to share or duplicate
    std::array<std::vector<int>, 3> along;
    for (int k = 0; k < 3; ++k)
        along[static_cast<size_t>(k)] = nodes_along(p, k);
    // The node ids along the edge starting at corner c, from vertex `from`.
    auto nodes_on = [&](int c, int from) {
        const Element& el = mesh.elements[static_cast<size_t>(c / 3)];
        std::array<int, kMaxDegree + 1> ids{};
        const std::vector<int>& l = along[static_cast<size_t>(c % 3)];
        const bool forward = t.vertex[static_cast<size_t>(c)] == from;
        for (size_t s = 0; s < l.size(); ++s)
            ids[forward ? s : l.size() - 1 - s] = el.nodes[static_cast<size_t>(l[s])];
        return ids;
    };
    for (size_t ed = 0; ed < n_edges; ++ed) {
        const int c0 = t.side[2 * ed], c1 = t.side[2 * ed + 1];
        if (c1 < 0)
            continue;
        const int a = t.lo[ed];
        if (nodes_on(c0, a) != nodes_on(c1, a)) {
            t.c_minus_1[ed] = 1;
            continue;
        }
        for (int v : {t.lo[ed], t.hi[ed]})
            corners.unite(corner_at(t, c0, v), corner_at(t, c1, v));
    }
}

// The local index (0, 1, 2) of element e's longest edge; equal lengths go to the lower
// edge id, so that both sides of an edge agree [RS75: any longest edge will do].
int longest_edge(const Topology& t, const std::vector<double>& length2, size_t e) {
    int best = 0;
    for (int k = 1; k < 3; ++k) {
        const int a = t.edge[3 * e + static_cast<size_t>(k)];
        const int b = t.edge[3 * e + static_cast<size_t>(best)];
        const double la = length2[static_cast<size_t>(a)];
        const double lb = length2[static_cast<size_t>(b)];
        if (la > lb || (la == lb && a < b))
            best = k;
    }
    return best;
}

// The children of an element as triples of parent-local vertices: 0, 1, 2 its
// vertices, 3 + j the midpoint of its edge j (vertex j → j + 1).
struct Children {
    std::array<std::array<int, 3>, 4> child{};
    int count = 0;
};

// The split of an element whose edges `bisected` are, `l` its longest (bisected).
// [Riv84, Riv87]: A B the longest edge, C the opposite vertex, M the midpoint of A B,
// N of B C, P of C A.
Children split(const std::array<bool, 3>& bisected, int l) {
    const int A = l, B = (l + 1) % 3, C = (l + 2) % 3;
    const int M = 3 + A, N = 3 + B, P = 3 + C;
    Children out;
    auto add = [&](int a, int b, int c) {
        out.child[static_cast<size_t>(out.count++)] = {a, b, c};
    };
    // The child on A's side of the median M C, then the one on B's side; each split
    // again where its outer edge (C A, B C) is bisected. Orientation is the parent's.
    if (bisected[static_cast<size_t>(C)]) {
        add(A, M, P);
        add(P, M, C);
    } else {
        add(A, M, C);
    }
    if (bisected[static_cast<size_t>(B)]) {
        add(M, B, N);
        add(M, N, C);
    } else {
        add(M, B, C);
    }
    return out;
}

}  // namespace

RefinedMesh refine(const Mesh& mesh, std::span<const int> marked) {
    const int p = mesh.degree;
    FEMRAD_CHECK(p >= 0 && p <= kMaxDegree);
    const size_t n_elements = mesh.elements.size();
    for (int m : marked) {
        FEMRAD_CHECK_GE(m, 0);
        FEMRAD_CHECK_LT(static_cast<size_t>(m), n_elements);
    }

    Topology t;
    number_vertices(mesh, t);
    number_edges(mesh, t);
    if (merge_near_vertices(t))
        number_edges(mesh, t);
    UnionFind corners(3 * n_elements);
    classify_edges(mesh, t, corners);
    const size_t n_edges = t.lo.size();

    // (4) Conforming closure [Riv84, Riv87]: bisect the marked elements' edges (all
    // three: the 4-T partition); every element next to a bisected edge bisects its own
    // longest edge. Each edge enters the work list once: O(elements).
    std::vector<double> length2 = large(n_edges, 0.0);
    for (size_t ed = 0; ed < n_edges; ++ed) {
        const Vec3 d = t.position[static_cast<size_t>(t.hi[ed])] -
                       t.position[static_cast<size_t>(t.lo[ed])];
        length2[ed] = glm::dot(d, d);
    }
    std::vector<int> longest = large(n_elements, 0);
    for (size_t e = 0; e < n_elements; ++e)
        longest[e] = longest_edge(t, length2, e);
    std::vector<char> bisected = large(n_edges, char{0});
    std::vector<int> work;
    auto bisect = [&](int ed) {
        if (!bisected[static_cast<size_t>(ed)]) {
            bisected[static_cast<size_t>(ed)] = 1;
            work.push_back(ed);
        }
    };
    for (int m : marked)
        for (size_t k = 0; k < 3; ++k)
            bisect(t.edge[3 * static_cast<size_t>(m) + k]);
    while (!work.empty()) {
        const auto ed = static_cast<size_t>(work.back());
        work.pop_back();
        for (int c : {t.side[2 * ed], t.side[2 * ed + 1]})
            if (c >= 0) {
                const auto e = static_cast<size_t>(c / 3);
                bisect(t.edge[3 * e + static_cast<size_t>(longest[e])]);
            }
    }

    // New vertices: the exact midpoint of each bisected edge, computed once.
    std::vector<int> midpoint = large(n_edges, -1);
    size_t n_children = n_elements;
    for (size_t ed = 0; ed < n_edges; ++ed)
        if (bisected[ed]) {
            midpoint[ed] = static_cast<int>(t.position.size());
            t.position.push_back(0.5 * (t.position[static_cast<size_t>(t.lo[ed])] +
                                        t.position[static_cast<size_t>(t.hi[ed])]));
            n_children += t.side[2 * ed + 1] >= 0 ? 2 : 1;
        }

    RefinedMesh out;
    Mesh& r = out.mesh;
    r.degree = p;
    r.max_edge = mesh.max_edge;
    r.surface_normals = mesh.surface_normals;
    r.discontinuity = mesh.discontinuity;
    detail::reserve_large(r.elements, n_children);
    detail::reserve_large(out.parent, n_children);
    const size_t per_element = p == 0 ? 1 : static_cast<size_t>(p * p) / 2 + 1;
    detail::reserve_large(r.nodes, n_children * per_element + 3 * n_edges);

    // (5) Children and their nodes. Node tables, −1 until first used: per root corner
    // (a vertex's node), per edge and slot (slot 0 shared or the first side, 1 the
    // second side of a C−1 edge): a midpoint's node, the first of the p − 1 interior
    // nodes of a whole edge and of each half (half 0 at lo, 1 at hi).
    const bool has_vertex_nodes = p >= 1, has_edge_nodes = p >= 2;
    std::vector<int> vertex_node = large(has_vertex_nodes ? 3 * n_elements : 0, -1);
    std::vector<int> midpoint_node = large(has_vertex_nodes ? 2 * n_edges : 0, -1);
    std::vector<int> whole_base = large(has_edge_nodes ? 2 * n_edges : 0, -1);
    std::vector<int> half_base = large(has_edge_nodes ? 4 * n_edges : 0, -1);
    const auto local = lattice(p);
    auto add_node = [&](const Vec3& position, int surface) {
        r.nodes.push_back({position, surface});
        return static_cast<int>(r.nodes.size()) - 1;
    };
    // p − 1 nodes from vertex id lo to hi: lo + (s/p)(hi − lo), s = 1 … p − 1, as the
    // meshers place them.
    auto add_edge_nodes = [&](int lo, int hi, int surface) {
        const int base = static_cast<int>(r.nodes.size());
        const Vec3 a = t.position[static_cast<size_t>(lo)];
        const Vec3 b = t.position[static_cast<size_t>(hi)];
        for (int s = 1; s < p; ++s)
            add_node(a + (static_cast<double>(s) / p) * (b - a), surface);
        return base;
    };
    // Interior edges of the element being split (at most 3): their parent-local ends
    // and first node.
    std::vector<std::tuple<int, int, int>> inner;
    inner.reserve(3);

    for (size_t e = 0; e < n_elements; ++e) {
        const Element& parent = mesh.elements[e];
        const int surface = parent.surface;
        std::array<bool, 3> split_edges{};
        std::array<int, 6> id{};  // parent-local vertex → vertex id (−1: none)
        std::array<Vec3, 6> at{};
        for (size_t k = 0; k < 3; ++k) {
            const auto ed = static_cast<size_t>(t.edge[3 * e + k]);
            split_edges[k] = bisected[ed] != 0;
            id[k] = t.vertex[3 * e + k];
            id[3 + k] = midpoint[ed];
            if (split_edges[k])
                at[3 + k] = t.position[static_cast<size_t>(midpoint[ed])];
        }
        // An unrefined element keeps its vertices; children take each vertex's one
        // position, so that children of neighbours agree bit for bit.
        const bool refined = split_edges[0] || split_edges[1] || split_edges[2];
        for (size_t k = 0; k < 3; ++k)
            at[k] = refined ? t.position[static_cast<size_t>(id[k])] : parent.vertices[k];
        // Which side of its edge j this element is, and the edge's node slot there.
        auto edge_of = [&](int j) { return static_cast<size_t>(t.edge[3 * e + j]); };
        auto slot = [&](int j) -> size_t {
            const size_t ed = edge_of(j);
            return t.c_minus_1[ed] && t.side[2 * ed + 1] == static_cast<int>(3 * e + j)
                       ? 1
                       : 0;
        };
        const Children children =
            refined ? split(split_edges, longest[e]) : Children{{{{0, 1, 2}}}, 1};
        inner.clear();

        for (int n = 0; n < children.count; ++n) {
            const std::array<int, 3>& child = children.child[static_cast<size_t>(n)];
            Element c;
            c.surface = surface;
            for (size_t k = 0; k < 3; ++k)
                c.vertices[k] = at[static_cast<size_t>(child[k])];
            c.area = 0.5 * glm::length(glm::cross(c.vertices[1] - c.vertices[0],
                                                  c.vertices[2] - c.vertices[0]));
            if (p == 0) {
                // One node at the centroid [TM93, §4.1], as the uniform mesher.
                c.nodes[0] = add_node(
                    (c.vertices[0] + c.vertices[1] + c.vertices[2]) / 3.0, surface);
            }
            for (size_t l = 0; p > 0 && l < local.size(); ++l) {
                const auto& m = local[l];  // local node m / p [TM93, §2.2]
                int zeros = 0, at_p = -1;
                for (int k = 0; k < 3; ++k) {
                    zeros += m[static_cast<size_t>(k)] == 0;
                    if (m[static_cast<size_t>(k)] == p)
                        at_p = k;
                }
                int node;
                if (at_p >= 0) {
                    // A vertex node.
                    const int u = child[static_cast<size_t>(at_p)];
                    int& slot_node =
                        u < 3 ? vertex_node[static_cast<size_t>(
                                    corners.find(static_cast<int>(3 * e) + u))]
                              : midpoint_node[2 * edge_of(u - 3) + slot(u - 3)];
                    if (slot_node < 0)
                        slot_node = add_node(at[static_cast<size_t>(u)], surface);
                    node = slot_node;
                } else if (zeros == 1) {
                    // On the child's edge between its corners i and j.
                    int i = -1, j = -1;
                    for (int k = 0; k < 3; ++k)
                        if (m[static_cast<size_t>(k)] != 0)
                            (i < 0 ? i : j) = k;
                    int ui = child[static_cast<size_t>(i)],
                        uj = child[static_cast<size_t>(j)];
                    const int vi = id[static_cast<size_t>(ui)],
                              vj = id[static_cast<size_t>(uj)];
                    const int lo = std::min(vi, vj), hi = std::max(vi, vj);
                    // Steps from lo along the edge.
                    const int s_lo =
                        lo == vi ? m[static_cast<size_t>(j)] : m[static_cast<size_t>(i)];
                    if (ui > uj)
                        std::swap(ui, uj);
                    int* base = nullptr;
                    if (uj < 3) {
                        // A whole input edge (ui, uj) = (j, j + 1) or (0, 2).
                        const int edge_j = (uj == ui + 1) ? ui : 2;
                        base = &whole_base[2 * edge_of(edge_j) + slot(edge_j)];
                    } else if (ui < 3 && (uj - 3 == ui || (uj - 3 + 1) % 3 == ui)) {
                        // Half of input edge uj − 3: the half at its lo end or at hi.
                        const int edge_j = uj - 3;
                        const size_t ed = edge_of(edge_j);
                        const size_t half =
                            id[static_cast<size_t>(ui)] == t.lo[ed] ? 0 : 1;
                        base = &half_base[4 * ed + 2 * half + slot(edge_j)];
                    } else {
                        // Inside the parent: shared by the two children on it.
                        for (auto& [a, b, first] : inner)
                            if (a == ui && b == uj)
                                base = &first;
                        if (!base) {
                            inner.emplace_back(ui, uj, -1);
                            base = &std::get<2>(inner.back());
                        }
                    }
                    if (*base < 0)
                        *base = add_edge_nodes(lo, hi, surface);
                    node = *base + s_lo - 1;
                } else {
                    // Interior: Σ (m_k / p) v_k.
                    Vec3 q(0.0);
                    for (size_t k = 0; k < 3; ++k)
                        q += (static_cast<double>(m[k]) / p) * c.vertices[k];
                    node = add_node(q, surface);
                }
                c.nodes[l] = node;
            }
            r.elements.push_back(c);
            out.parent.push_back(static_cast<int>(e));
        }
    }
    build_adjacency(r);
    return out;
}

}  // namespace femrad
