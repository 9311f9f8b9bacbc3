// femrad::io — jobs and results as JSON (schema/job.schema.json,
// schema/result.schema.json, docs/jobs.md).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "femrad/job.hpp"

namespace femrad::io {

// Reads a job document. A wrongly typed value, an unknown field or a missing "scene"
// throws InputError("job", pointer, reason) with the RFC 6901 pointer of the value in
// the job document; a value the engine refuses (femrad::check_value, checked as it is
// read, and femrad::check_parameters, before the scene is read) throws the engine's
// InputError(field, reason), which job_pointer places. "scene" is either the name of a
// built-in scene (femrad::builtin_scenes) or an inline scene document (scene_from_json);
// errors inside an inline scene carry pointers under "/scene"
// ("/scene/surfaces/2/reflectance/0"). Without options.base_dir a job never names a
// file: a name that is not built-in is an error at "/scene", so a server never opens a
// path a client chose. Scene
// warnings are appended to `*warnings` as "<pointer>: <message>" when `warnings` is not
// null.
//
// "scene" may also be a model: {"obj": its OBJ text, "name": its file name (for
// messages; "model.obj"), "mtl": {file name: MTL text}, "import": ObjImportOptions}
// (docs/jobs.md, "Models"). Where `options.base_dir` is set (femrad solve: the job
// file's folder), a scene may name a .json or .obj file relative to it, as a string or
// as {"file": path, "import": ...}; otherwise naming a file is an error.
struct JobReadOptions {
    std::optional<std::string> base_dir;
};
JobSpec job_from_json(const nlohmann::json& j,
                      std::vector<std::string>* warnings = nullptr,
                      const JobReadOptions& options = {});

// The normalised job: every field written, defaults filled in, the scene always inline
// (scene_to_json), "precision" resolved to the degree's default for Galerkin and left
// out for collocation, "max_edge" and "target_elements" written only when set (> 0).
// job_from_json(job_to_json(job)) reproduces a valid `job` field for field, except
// that a Galerkin precision of 0 comes back resolved and a collocation precision comes
// back 0; normalising twice gives the same document. Does not validate.
nlohmann::json job_to_json(const JobSpec& job);

// A result document. With `include_mesh` false the geometry (node positions and
// surfaces, the "elements" block) is left out and only the nodal radiosity, counts,
// timings, solver report, energy balance and warnings remain. Non-finite numbers (a
// diverged solve) are written as null.
// Where a job field sits in the job document ("/hemicube/resolution" for
// JobField::kResolution), from the one table that reads and writes the document.
std::string job_pointer(JobField field);
// Where an input error is in a job document: its field's pointer, a scene error's
// pointer under "/scene", or its own pointer.
std::string job_pointer(const InputError& e);
// The error as "job: <pointer>: <reason>" for a field's error, else e.what().
std::string describe(const InputError& e);
// A warning as "<pointer>: <message>": a field's pointer in the job document, a scene
// value's under "/scene", or the result document's member ("/energy").
std::string warning_text(const Warning& w);
// Every pointer of the table, objects included, in the table's order ("" first).
std::vector<std::string> job_document_pointers();

// Puts the reader's warnings (job_from_json's) in front of a result document's, leaving
// out those it already lists (the solve validates the scene again).
void prepend_warnings(nlohmann::json& result, const std::vector<std::string>& warnings);

// A reference recipe as written in a job's "error" block, every field filled in.
nlohmann::json recipe_to_json(const ReferenceRecipe& recipe);

nlohmann::json result_to_json(const Result& result, bool include_mesh = true);

// A points document, {"points": [{"position": [x, y, z], "normal": [nx, ny, nz]}, ...]}
// (`femrad probe --points`); InputError("points", pointer, reason) for a bad one. Where
// the points lie is the engine's to check (femrad::MonteCarloScene::locate).
std::vector<ProbePoint> probe_points_from_json(const nlohmann::json& doc);

// `femrad probe`'s output: each point as given with the surface it was found on and its
// position there, and B at it: the Monte Carlo estimates with their standard errors
// ("source": "monte-carlo", when the probe has them) or the solution B̃ ("source":
// "finite-element"; null where B̃ is not defined, and no standard error).
nlohmann::json probe_to_json(const std::vector<ProbePoint>& points,
                             const ProbeResult& probe);

}  // namespace femrad::io
