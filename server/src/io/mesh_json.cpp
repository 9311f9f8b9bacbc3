// femrad — mesh JSON.
#include <femrad/io/mesh_json.hpp>

#include <femrad/discontinuity.hpp>
#include <femrad/names.hpp>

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

nlohmann::json discontinuity_to_json(const DiscontinuityInfo& info) {
    const DiscontinuityStats& d = info.stats;
    nlohmann::json j = {{"emitter_receiver_pairs", d.emitter_receiver_pairs},
                        {"negligible_pairs", d.negligible_pairs},
                        {"regions_dropped", d.regions_dropped},
                        {"area_dropped", d.area_dropped},
                        {"duplicated_nodes", d.duplicated_nodes},
                        {"segments_s", d.segments_s},
                        {"triangulation_s", d.triangulation_s},
                        {"min_angle_degrees", info.min_angle_degrees}};
    for (int k = 0; k < 3; ++k) {
        const DiscontinuityStats::Kind& c = d.kinds[static_cast<size_t>(k)];
        j[to_string(static_cast<SegmentKind>(k))] = {
            {"found", c.found},   {"hidden", c.hidden}, {"boundary", c.boundary},
            {"merged", c.merged}, {"tiny", c.tiny},     {"capped", c.capped},
            {"kept", c.kept}};
    }
    return j;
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
    nlohmann::json j = {
        {"type", mesh.discontinuity ? "discontinuity" : "uniform"},
        {"degree", mesh.degree},
        {"max_edge", mesh.max_edge},
        {"surfaces", std::move(surfaces)},
        {"nodes",
         {{"position", std::move(positions)}, {"surface", std::move(node_surface)}}},
        {"elements",
         {{"surface", std::move(element_surface)}, {"nodes", std::move(element_nodes)}}},
        {"stats", mesh_stats_to_json(mesh_stats(mesh))}};
    if (mesh.discontinuity)
        j["discontinuity"] = discontinuity_to_json(*mesh.discontinuity);
    return j;
}

}  // namespace femrad::io
