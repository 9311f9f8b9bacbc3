// femrad::io — Wavefront OBJ + MTL scenes (docs/scenes.md, "OBJ import").
#pragma once

#include <map>
#include <string>
#include <vector>

#include "femrad/scene.hpp"

namespace femrad::io {

// How a model is taken in (docs/scenes.md, "OBJ import"); a job gives them as
// "import" beside its model (docs/jobs.md).
struct ObjImportOptions {
    // A face whose vertices lie off its fitted plane by more than the engine accepts
    // (1e-5 × its diameter, ValidationTolerances) is flattened onto the plane when it is
    // within `planarity` × its diameter, and otherwise split into triangles with a
    // warning; with `refuse_non_planar` it is refused as validate() refuses it.
    double planarity = 1e-5;
    bool refuse_non_planar = false;
    // MTL Ke: the emitted radiance L, as renderers read it (E = πL, the convention of
    // the built-in Cornell box), or the emitted radiosity E itself.
    enum class Emission { kRadiance, kRadiosity };
    Emission emission = Emission::kRadiance;
    // A material with no Ke whose Ka exceeds 1 (no reflectance does) was meant as a
    // light: with this set its Ka is taken as its emission; either way it is a warning.
    bool ambient_as_emission = false;
    // Adjacent coplanar faces with the same material (a wall exported as two
    // triangles, a floor of 200 quads) are merged into one surface, so that the mesh
    // follows the model rather than its export.
    bool merge_coplanar = true;
    // The file's length unit in the scene's units: every coordinate is multiplied by it
    // (0.001 reads a file in millimetres as metres). Other than 1 it is reported, as a
    // warning at "", with the scene's resulting extent.
    double unit = 1.0;
};
// Kd at or above 1 reflects all light: such a component is clamped to this, with a
// warning.
constexpr double kMaxImportedReflectance = 0.99;

// Imports every polygonal face of an OBJ file as one surface, untriangulated, named
// "<object>/<material>/<face index within the object>" (a face split for its
// planarity: "<...>.<triangle>"). MTL Kd gives the reflectance and Ke the emission
// (under `options`); a face without a material (no usemtl, or an MTL that cannot be
// found, a warning) gets reflectance 0.5 grey and no emission. A mtllib path that does
// not exist is looked for by its file name beside the OBJ. The scene is named after the
// file stem and goes through femrad::validate; reader and validation warnings are
// appended to `*warnings` when it is not null. Errors throw InputError("scene", pointer,
// reason) whose reason names the file, and for a face its line, object and material.
// Every vertex and face statement is checked first: a coordinate that is missing or not a
// finite number, or a vertex index that is 0, out of range or not an integer, is an
// error naming the line and the object.
Scene import_obj(const std::string& path, const ObjImportOptions& options = {},
                 std::vector<SceneWarning>* warnings = nullptr);

// The same for a model given as text (an upload): `name` stands for its path in
// messages, and `mtl` holds the MTL files' texts by the name a mtllib gives (or by
// their file name). Nothing is read from disk.
Scene import_obj_text(const std::string& name, const std::string& text,
                      const std::map<std::string, std::string>& mtl,
                      const ObjImportOptions& options = {},
                      std::vector<SceneWarning>* warnings = nullptr);

}  // namespace femrad::io
