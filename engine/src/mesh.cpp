// femrad — mesh adjacency and statistics.
#include <femrad/mesh.hpp>

#include <femrad/discontinuity.hpp>

#include "memory.hpp"

#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace femrad {

void build_adjacency(Mesh& mesh) {
    const int n_nodes = static_cast<int>(mesh.nodes.size());
    const int per = mesh.nodes_per_element();
    std::vector<int> offsets;
    detail::reserve_large(offsets, n_nodes + 1);
    offsets.assign(n_nodes + 1, 0);
    for (const Element& e : mesh.elements)
        for (int k = 0; k < per; ++k)
            ++offsets[e.nodes[k] + 1];
    for (int i = 0; i < n_nodes; ++i)
        offsets[i + 1] += offsets[i];
    std::vector<int> fill(offsets.begin(), offsets.end() - 1);
    std::vector<int> adjacent;
    detail::reserve_large(adjacent, offsets.back());
    adjacent.resize(offsets.back());
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e)
        for (int k = 0; k < per; ++k)
            adjacent[fill[mesh.elements[e].nodes[k]]++] = e;
    mesh.node_element_offsets = std::move(offsets);
    mesh.node_elements = std::move(adjacent);
}

MeshStats mesh_stats(const Mesh& mesh) {
    MeshStats s;
    s.degree = mesh.degree;
    s.surfaces = static_cast<int>(mesh.surface_normals.size());
    s.elements = static_cast<int>(mesh.elements.size());
    s.nodes = static_cast<int>(mesh.nodes.size());
    s.max_edge_requested = mesh.max_edge;
    if (mesh.elements.empty())
        return s;
    s.min_edge = std::numeric_limits<double>::infinity();
    double max_cos = -1.0;  // the smallest angle has the largest cosine
    for (const Element& e : mesh.elements) {
        s.total_area += e.area;
        for (int k = 0; k < 3; ++k) {
            const Vec3 a = e.vertices[(k + 1) % 3] - e.vertices[k];
            const Vec3 b = e.vertices[(k + 2) % 3] - e.vertices[k];
            const double len = glm::length(a);
            s.min_edge = std::min(s.min_edge, len);
            s.max_edge = std::max(s.max_edge, len);
            const double c = glm::dot(a, b) / (glm::length(a) * glm::length(b));
            max_cos = std::max(max_cos, c);
        }
    }
    s.min_angle_degrees =
        std::acos(std::clamp(max_cos, -1.0, 1.0)) * 180.0 / std::numbers::pi;
    return s;
}

namespace {

// Moves a mesh by a similarity: points through `point`, areas times 2^area_exponent.
template <typename F>
void transform(Mesh& mesh, F&& point, int area_exponent) {
    const auto area = [area_exponent](double a) { return std::ldexp(a, area_exponent); };
    for (Element& e : mesh.elements) {
        for (Vec3& v : e.vertices)
            v = point(v);
        e.area = area(e.area);
    }
    for (Node& n : mesh.nodes)
        n.position = point(n.position);
    if (mesh.discontinuity) {
        auto info = std::make_shared<DiscontinuityInfo>(*mesh.discontinuity);
        info->stats.area_dropped = area(info->stats.area_dropped);
        for (DiscontinuitySegment& s : info->segments) {
            s.a = point(s.a);
            s.b = point(s.b);
        }
        for (auto& dropped : info->dropped)
            for (Vec3& v : dropped.vertices)
                v = point(v);
        mesh.discontinuity = std::move(info);
    }
}

}  // namespace

void to_world(Mesh& mesh, const SceneFrame& f) {
    transform(
        mesh, [&](const Vec3& x) { return f.point_to_world(x); }, 2 * f.exponent);
}

void to_local(Mesh& mesh, const SceneFrame& f) {
    transform(
        mesh, [&](const Vec3& x) { return f.point_to_local(x); }, -2 * f.exponent);
}

SceneFrame mesh_frame(const Mesh& mesh) {
    SceneBounds b;
    bool any = false;
    for (const Element& e : mesh.elements)
        for (const Vec3& p : e.vertices) {
            if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
                return {};
            b.lo = any ? glm::min(b.lo, p) : p;
            b.hi = any ? glm::max(b.hi, p) : p;
            any = true;
        }
    return any ? frame_of_bounds(b) : SceneFrame{};
}

}  // namespace femrad
