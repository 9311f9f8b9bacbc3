// femrad::io — a solved model for other tools: glTF 2.0 binary and PLY, with the
// radiosity at the vertices (docs/jobs.md, "Exported models").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "femrad/job.hpp"

namespace femrad::io {

// The triangles a result is drawn with, as the viewer draws them (basis.js,
// subdivisionFor): an element of degree p ≥ 2 is cut into k² triangles, k = 2p, whose
// corners (i, j)/k carry the reconstruction B̃ = Σ N_l B_l there [TM93, EQ 1], so a
// renderer's linear interpolation follows the basis at twice its node spacing; these
// vertices are the element's own. Degree 1 is linear already: its triangles are the
// elements and its vertices the mesh's nodes, shared. Degree 0: one triangle per
// element, its corners coloured by its one node.
struct ExportMesh {
    std::vector<float> positions;        // x y z per vertex
    std::vector<float> radiosity;        // r g b per vertex, linear, the scene's units
    std::vector<std::uint32_t> indices;  // three per triangle, counter-clockwise
};
ExportMesh export_mesh(const Result& result);
// k of a degree's subdivision: 1 for degrees 0 and 1, 2p above.
int export_subdivision(int degree);

// glTF 2.0 binary (.glb): one mesh, one primitive of triangles, POSITION (float VEC3,
// with its bounds), _RADIOSITY (float VEC3: the linear radiosity), COLOR_0 (the same
// divided by its largest component, as glTF keeps colours in [0, 1], and 0 where the
// reconstruction of degree ≥ 2 overshoots below zero; the divisor is the asset's
// extras.radiosity_scale) and uint32 indices.
std::string result_to_glb(const Result& result);

// PLY, binary little-endian: float x y z and float red green blue (the linear
// radiosity) per vertex, and the triangles as uint8 counts of uint32 indices.
std::string result_to_ply(const Result& result);

}  // namespace femrad::io
