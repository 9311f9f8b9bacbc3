// femrad::io — a solved model for other tools: glTF 2.0 binary and PLY, with the
// radiosity at the vertices (docs/jobs.md, "Exported models").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "femrad/job.hpp"

namespace femrad::io {

// The triangles a result is drawn with, as the viewer draws them: for degree p ≥ 1 each
// element is cut along its node lattice into p² triangles whose corners are its nodes,
// so the vertices carry the nodal radiosity B_i and a renderer's linear interpolation
// between them is the basis' own along the lattice edges [TM93, EQ 1]; the vertices
// are the mesh's nodes, shared where the mesh shares them. For degree 0 each element is
// one triangle with its three corners coloured by its one node.
struct ExportMesh {
    std::vector<float> positions;        // x y z per vertex
    std::vector<float> radiosity;        // r g b per vertex, linear, the scene's units
    std::vector<std::uint32_t> indices;  // three per triangle, counter-clockwise
};
ExportMesh export_mesh(const Result& result);

// glTF 2.0 binary (.glb): one mesh, one primitive of triangles, POSITION (float VEC3,
// with its bounds), _RADIOSITY (float VEC3: the linear radiosity), COLOR_0 (the same
// divided by its largest component, as glTF keeps colours in [0, 1]; the divisor is the
// asset's extras.radiosity_scale) and uint32 indices.
std::string result_to_glb(const Result& result);

// PLY, binary little-endian: float x y z and float red green blue (the linear
// radiosity) per vertex, and the triangles as uint8 counts of uint32 indices.
std::string result_to_ply(const Result& result);

}  // namespace femrad::io
