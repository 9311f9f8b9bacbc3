// Tests of the uniform mesher: counts, conformity, areas, edge lengths, duplication of
// nodes across surfaces.
#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/mesher.hpp>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <map>
#include <vector>

namespace femrad {
namespace {

Scene single(std::vector<Vec3> vertices) {
    Scene s;
    s.name = "test";
    s.surfaces.push_back(Surface{"s", std::move(vertices), {1, 1, 1}, {0.5, 0.5, 0.5}});
    return s;
}

Scene unit_square() {
    return single({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}});
}

// An L of three unit squares in the z = 0 plane (area 3), concave at (1, 1).
Scene l_shape() {
    return single({{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}});
}

Mesh mesh_of(const Scene& s, int p, double h) {
    UniformMeshOptions o;
    o.degree = p;
    o.max_edge = h;
    return uniform_mesh(s, o);
}

double polygon_area_sum(const Scene& s) {
    double a = 0.0;
    for (const Surface& surface : s.surfaces)
        a += polygon_frame(surface.vertices).area;
    return a;
}

TEST(Mesher, UnitSquareTwoTrianglesNodeCounts) {
    for (int p = 0; p <= 3; ++p) {
        const Mesh m = mesh_of(unit_square(), p, 2.0);
        EXPECT_EQ(m.elements.size(), 2u) << "p=" << p;
        const size_t expected = p == 0 ? 2 : static_cast<size_t>((p + 1) * (p + 1));
        EXPECT_EQ(m.nodes.size(), expected) << "p=" << p;
    }
}

TEST(Mesher, SubdividedTriangleNodeCount) {
    // One triangle cut n × n at degree p has the (np+1)(np+2)/2 lattice nodes.
    const Scene tri = single({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}});
    for (int p = 1; p <= 3; ++p)
        for (int n : {1, 2, 5}) {
            const Mesh m = mesh_of(tri, p, std::sqrt(2.0) / n);
            EXPECT_EQ(m.elements.size(), static_cast<size_t>(n * n));
            EXPECT_EQ(m.nodes.size(), static_cast<size_t>((n * p + 1) * (n * p + 2) / 2))
                << "p=" << p << " n=" << n;
        }
}

TEST(Mesher, AreaPreservedAndEdgesBounded) {
    for (const char* name : {"cornell", "fig1", "furnace", "plates", "perpendicular"}) {
        const Scene s = builtin_scene(name);
        const double area = polygon_area_sum(s);
        const double diag = 0.2 * std::sqrt(area);
        for (int p = 0; p <= 3; ++p)
            for (double h : {diag, diag / 3.0}) {
                const Mesh m = mesh_of(s, p, h);
                const MeshStats st = mesh_stats(m);
                EXPECT_NEAR(st.total_area, area, 1e-12 * area) << name << " p=" << p;
                EXPECT_LE(st.max_edge, h * (1 + 1e-12)) << name << " p=" << p;
                EXPECT_GT(st.min_angle_degrees, 1.0) << name;
            }
    }
}

TEST(Mesher, LocalNodesSitAtTheirBarycentricPoints) {
    for (int p = 0; p <= 3; ++p) {
        const Mesh m = mesh_of(l_shape(), p, 0.4);
        for (int e = 0; e < static_cast<int>(m.elements.size()); ++e)
            for (int k = 0; k < m.nodes_per_element(); ++k) {
                const Vec3 expected = m.point(e, node_barycentric(p, k));
                const Vec3 got = m.nodes[m.elements[e].nodes[k]].position;
                ASSERT_LT(glm::length(expected - got), 1e-12) << "p=" << p << " e=" << e;
            }
    }
}

// Every element edge, keyed by its two vertex nodes: interior edges are shared by
// exactly two elements with the same edge nodes, boundary edges by one.
TEST(Mesher, InteriorEdgesSharedWithSameNodes) {
    for (int p = 1; p <= 3; ++p) {
        const Mesh m = mesh_of(l_shape(), p, 0.3);
        // local indices of the nodes along each edge (v_a → v_b), in order
        const auto local = lattice(p);
        std::array<std::vector<int>, 3> along;  // edge k runs from vertex k to k+1
        for (int k = 0; k < 3; ++k) {
            const int a = k, b = (k + 1) % 3;
            std::vector<std::pair<int, int>> on;  // (coordinate toward b, local index)
            for (int l = 0; l < static_cast<int>(local.size()); ++l) {
                const int c = 3 - a - b;
                if (local[l][c] == 0)
                    on.push_back({local[l][b], l});
            }
            std::sort(on.begin(), on.end());
            for (auto [t, l] : on)
                along[k].push_back(l);
        }
        std::map<std::pair<int, int>, std::vector<std::vector<int>>> edges;
        for (const Element& e : m.elements)
            for (int k = 0; k < 3; ++k) {
                std::vector<int> ids;
                for (int l : along[k])
                    ids.push_back(e.nodes[l]);
                if (ids.front() > ids.back())
                    std::reverse(ids.begin(), ids.end());
                edges[{ids.front(), ids.back()}].push_back(ids);
            }
        double boundary_length = 0.0;
        for (const auto& [key, uses] : edges) {
            ASSERT_LE(uses.size(), 2u);
            if (uses.size() == 2)
                EXPECT_EQ(uses[0], uses[1]) << "p=" << p;
            else
                boundary_length += glm::length(m.nodes[key.first].position -
                                               m.nodes[key.second].position);
        }
        EXPECT_NEAR(boundary_length, 8.0, 1e-12) << "p=" << p;  // the L's perimeter
    }
}

TEST(Mesher, ConcavePolygonMeshesInsideWithFrontOrientation) {
    const Mesh m = mesh_of(l_shape(), 2, 0.25);
    EXPECT_NEAR(mesh_stats(m).total_area, 3.0, 1e-12);
    for (const Element& e : m.elements) {
        const Vec3 c = (e.vertices[0] + e.vertices[1] + e.vertices[2]) / 3.0;
        EXPECT_FALSE(c.x > 1.0 && c.y > 1.0) << "element in the L's notch";
        const Vec3 n =
            glm::cross(e.vertices[1] - e.vertices[0], e.vertices[2] - e.vertices[0]);
        EXPECT_GT(n.z, 0.0) << "element faces away from the surface's front";
    }
}

TEST(Mesher, BoundaryNodesDuplicatedBetweenSurfaces) {
    // perpendicular: emitter and receiver share the edge y = z = 0.
    for (int p = 1; p <= 3; ++p) {
        // The coarse diagonal √2 cut into n = 4: each side of the squares into 4 too.
        const Mesh m = mesh_of(builtin_scene("perpendicular"), p, std::sqrt(2.0) / 4);
        int shared_positions = 0;
        for (size_t i = 0; i < m.nodes.size(); ++i)
            for (size_t j = i + 1; j < m.nodes.size(); ++j)
                if (glm::length(m.nodes[i].position - m.nodes[j].position) < 1e-12) {
                    EXPECT_NE(m.nodes[i].surface, m.nodes[j].surface);
                    ++shared_positions;
                }
        EXPECT_EQ(shared_positions, 4 * p + 1)
            << "p=" << p;  // nodes along the shared edge
    }
}

TEST(Mesher, AdjacencyListsEveryElementOfANode) {
    const Mesh m = mesh_of(builtin_scene("fig1"), 3, 0.2);
    ASSERT_EQ(m.node_element_offsets.size(), m.nodes.size() + 1);
    size_t total = 0;
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e)
        for (int node : m.element_nodes(e)) {
            const auto adj = m.elements_of(node);
            EXPECT_NE(std::find(adj.begin(), adj.end(), e), adj.end());
            EXPECT_EQ(m.nodes[node].surface, m.elements[e].surface);
            ++total;
        }
    EXPECT_EQ(total, m.node_elements.size());
}

TEST(Mesher, DegreeZeroNodesAtCentroids) {
    const Mesh m = mesh_of(l_shape(), 0, 0.5);
    EXPECT_EQ(m.nodes.size(), m.elements.size());
    for (const Element& e : m.elements) {
        const Vec3 c = (e.vertices[0] + e.vertices[1] + e.vertices[2]) / 3.0;
        EXPECT_LT(glm::length(m.nodes[e.nodes[0]].position - c), 1e-15);
    }
}

TEST(Mesher, TargetElementCountIsApproached) {
    const Scene s = builtin_scene("cornell");
    for (std::int64_t target : {200, 5000, 40000}) {
        UniformMeshOptions o;
        o.degree = 1;
        o.target_elements = target;
        const Mesh m = uniform_mesh(s, o);
        const double ratio =
            static_cast<double>(m.elements.size()) / static_cast<double>(target);
        EXPECT_GT(ratio, 0.7) << target;
        EXPECT_LT(ratio, 1.3) << target;
        EXPECT_EQ(static_cast<std::int64_t>(m.elements.size()),
                  uniform_element_count(s, m.max_edge));
    }
}

// Options out of range are preconditions (check_parameters refuses a job's, in
// check_test.cpp); a mesh over the caller's limit is the input's fault.
TEST(Mesher, RejectsBadOptions) {
    const Scene s = unit_square();
    UniformMeshOptions o;
    o.degree = 4;
    EXPECT_THROW(uniform_mesh(s, o), InternalError);
    o = {};
    o.max_edge = -1.0;
    EXPECT_THROW(uniform_mesh(s, o), InternalError);
    o.max_edge = std::nan("");
    EXPECT_THROW(uniform_mesh(s, o), InternalError);
    o = {};
    o.max_edge = 0.1;
    o.target_elements = 100;
    EXPECT_THROW(uniform_mesh(s, o), InternalError);
    o = {};
    o.max_edge = 1e-6;  // 2e12 elements
    try {
        uniform_mesh(s, o);
        ADD_FAILURE() << "no error";
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), JobField::kMaxEdge) << e.what();
    }
    o = {};
    o.target_elements = 200;
    o.max_elements = 100;
    try {
        uniform_mesh(s, o);
        ADD_FAILURE() << "no error";
    } catch (const InputError& e) {
        EXPECT_EQ(e.field(), JobField::kTargetElements) << e.what();
    }
}

TEST(Mesher, TriangulationSkipsCollinearVertices) {
    // A square with an extra vertex in the middle of one side: still two triangles.
    const std::vector<Vec3> v = {{0, 0, 0}, {0.5, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    const auto tris = triangulate_polygon(v, {0, 0, 1});
    EXPECT_EQ(tris.size(), 2u);
}

}  // namespace
}  // namespace femrad
