// femrad — mesh and mesh statistics as JSON (the `femrad mesh --out` format).
#pragma once

#include <femrad/discontinuity.hpp>
#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <nlohmann/json.hpp>

namespace femrad::io {

// {"degree", "max_edge", "surfaces": [{"name", "normal"}],
//  "nodes": {"position": [[x,y,z]...], "surface": [...]},
//  "elements": {"surface": [...], "nodes": [[...]...]}, "stats": {...}}
nlohmann::json mesh_to_json(const Mesh& mesh, const Scene& scene);

nlohmann::json mesh_stats_to_json(const MeshStats& stats);

// What a discontinuity mesher found, kept and dropped (result.schema.json,
// "discontinuity"): {"D0": {"found", "hidden", ...}, "D1", "D2",
// "emitter_receiver_pairs", "negligible_pairs", "regions_dropped", "area_dropped",
// "duplicated_nodes", "segments_s", "triangulation_s", "min_angle_degrees"}.
nlohmann::json discontinuity_to_json(const DiscontinuityInfo& info);

}  // namespace femrad::io
