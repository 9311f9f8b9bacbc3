// femrad — mesh JSON.
#include <femrad/io/mesh_json.hpp>

namespace femrad::io {

nlohmann::json mesh_stats_to_json(const MeshStats& s) {
    return {{"degree", s.degree},
            {"surfaces", s.surfaces},
            {"elements", s.elements},
            {"nodes", s.nodes},
            {"total_area", s.total_area},
            {"min_edge", s.min_edge},
            {"max_edge", s.max_edge},
            {"min_angle_degrees", s.min_angle_degrees},
            {"max_edge_requested", s.max_edge_requested}};
}

nlohmann::json mesh_to_json(const Mesh& mesh, const Scene& scene) {
    nlohmann::json surfaces = nlohmann::json::array();
    for (size_t s = 0; s < mesh.surface_normals.size(); ++s) {
        const Vec3& n = mesh.surface_normals[s];
        surfaces.push_back(
            {{"name", s < scene.surfaces.size() ? scene.surfaces[s].name : ""},
             {"normal", {n.x, n.y, n.z}}});
    }
    nlohmann::json positions = nlohmann::json::array(),
                   node_surface = nlohmann::json::array();
    for (const Node& node : mesh.nodes) {
        positions.push_back({node.position.x, node.position.y, node.position.z});
        node_surface.push_back(node.surface);
    }
    nlohmann::json element_surface = nlohmann::json::array(),
                   element_nodes = nlohmann::json::array();
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        element_surface.push_back(mesh.elements[e].surface);
        const auto ids = mesh.element_nodes(e);
        element_nodes.push_back(std::vector<int>(ids.begin(), ids.end()));
    }
    return {
        {"degree", mesh.degree},
        {"max_edge", mesh.max_edge},
        {"surfaces", std::move(surfaces)},
        {"nodes",
         {{"position", std::move(positions)}, {"surface", std::move(node_surface)}}},
        {"elements",
         {{"surface", std::move(element_surface)}, {"nodes", std::move(element_nodes)}}},
        {"stats", mesh_stats_to_json(mesh_stats(mesh))}};
}

}  // namespace femrad::io
