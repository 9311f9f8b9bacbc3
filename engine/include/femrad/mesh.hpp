// femrad — a mesh of triangle Lagrange elements of one degree p [TM93, §2.2].
//
// Nodes are shared between the elements of one surface (C0 continuity) and never
// between surfaces (each surface's boundary is a C−1 edge: the radiosity may jump
// there). The node → element adjacency stands in for the paper's winged-edge structure:
// it lets assembly visit, for each node, the elements that contain it [TM93, §4.2].
#pragma once

#include <femrad/basis.hpp>
#include <femrad/scene.hpp>

#include <array>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace femrad {

struct DiscontinuityInfo;  // femrad/discontinuity.hpp

struct Element {
    int surface = -1;                // index into Scene::surfaces
    std::array<Vec3, 3> vertices{};  // v1 v2 v3, counter-clockwise seen from the front
    std::array<int, kMaxNodesPerElement> nodes{};  // first nodes_per_element(p) are used,
                                                   // in basis.hpp's local order
    double area = 0.0;
};

struct Node {
    Vec3 position{0.0};
    int surface = -1;
};

struct Mesh {
    int degree = 1;
    double max_edge = 0.0;  // the edge length h the mesher refined to
    std::vector<Element> elements;
    std::vector<Node> nodes;
    std::vector<Vec3> surface_normals;  // front normal of each scene surface
    // Node → elements, compressed: the elements containing node i are
    // node_elements[node_element_offsets[i] .. node_element_offsets[i + 1]).
    std::vector<int> node_element_offsets;
    std::vector<int> node_elements;
    // Segments and statistics of a discontinuity mesh; null for a uniform mesh.
    std::shared_ptr<const DiscontinuityInfo> discontinuity;

    int nodes_per_element() const { return femrad::nodes_per_element(degree); }
    std::span<const int> element_nodes(int e) const {
        return {elements[e].nodes.data(), static_cast<size_t>(nodes_per_element())};
    }
    std::span<const int> elements_of(int node) const {
        return {node_elements.data() + node_element_offsets[node],
                static_cast<size_t>(node_element_offsets[node + 1] -
                                    node_element_offsets[node])};
    }
    // Point of element e at barycentric coordinates L.
    Vec3 point(int e, const std::array<double, 3>& L) const {
        const auto& v = elements[e].vertices;
        return L[0] * v[0] + L[1] * v[1] + L[2] * v[2];
    }
};

// Rebuilds node_element_offsets / node_elements from the elements.
void build_adjacency(Mesh& mesh);

// A mesh moved into or out of a scene's frame (SceneFrame, scene.hpp): element and node
// points, element areas, and the discontinuity mesher's segments, dropped triangles and
// dropped area.
void to_local(Mesh& mesh, const SceneFrame& frame);
void to_world(Mesh& mesh, const SceneFrame& frame);

// The frame of the mesh's bounding box, by the rule of scene_frame (identity for an
// empty mesh or one with a non-finite point).
SceneFrame mesh_frame(const Mesh& mesh);

// Statistics of a mesh, as printed by `femrad mesh`.
struct MeshStats {
    int degree = 0;
    int surfaces = 0;
    int elements = 0;
    int nodes = 0;
    double total_area = 0.0;
    double min_edge = 0.0;
    double max_edge = 0.0;
    double min_angle_degrees = 0.0;
    double max_edge_requested = 0.0;  // the h the mesher refined to
};
MeshStats mesh_stats(const Mesh& mesh);

}  // namespace femrad
