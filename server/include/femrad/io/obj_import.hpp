// femrad::io — Wavefront OBJ + MTL scenes (docs/scenes.md, "OBJ import").
#pragma once

#include <string>
#include <vector>

#include "femrad/scene.hpp"

namespace femrad::io {

// Imports every polygonal face of an OBJ file as one surface, untriangulated, named
// "<object>/<material>/<face index within the object>". MTL Kd gives the reflectance
// and Ke the emission; a face without a material (no usemtl, or an MTL that cannot be
// found) gets reflectance 0.5 grey and no emission. The scene is named after the file
// stem and goes through femrad::validate; reader and validation warnings are appended
// to `*warnings` when it is not null. Errors throw InputError("scene", pointer, reason)
// whose reason names the file, and for a face its line, object and material. Every
// vertex and face statement is checked first: a coordinate that is missing or not a
// finite number, or a vertex index that is 0, out of range or not an integer, is an
// error naming the line and the object.
Scene import_obj(const std::string& path, std::vector<SceneWarning>* warnings = nullptr);

}  // namespace femrad::io
