// femrad — mesh and mesh statistics as JSON (the `femrad mesh --out` format).
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <nlohmann/json.hpp>

namespace femrad::io {

// {"degree", "max_edge", "surfaces": [{"name", "normal"}],
//  "nodes": {"position": [[x,y,z]...], "surface": [...]},
//  "elements": {"surface": [...], "nodes": [[...]...]}, "stats": {...}}
nlohmann::json mesh_to_json(const Mesh& mesh, const Scene& scene);

nlohmann::json mesh_stats_to_json(const MeshStats& stats);

}  // namespace femrad::io
