// femrad::io — scenes as JSON (schema/scene.schema.json, docs/scenes.md) and scene
// files on disk.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "femrad/io/obj_import.hpp"
#include "femrad/scene.hpp"

namespace femrad::io {

// Reads a scene document. A wrongly typed value, a missing required field or an
// unknown field throws InputError("scene", pointer, reason) with the RFC 6901 pointer
// of the value; then the scene goes through femrad::validate. Its warnings are
// appended to `*warnings` when `warnings` is not null.
Scene scene_from_json(const nlohmann::json& j,
                      std::vector<SceneWarning>* warnings = nullptr);

// Writes every field explicitly (emission, reflectance and all camera fields), so
// scene_from_json(scene_to_json(s)) == s for any valid scene. Does not validate.
nlohmann::json scene_to_json(const Scene& scene);

// Loads a scene file by extension: ".json" (a scene document) or ".obj" (import_obj).
// An unreadable file, invalid JSON (reason names line and column) or another
// extension throws InputError("scene", "", reason).
Scene load_scene_file(const std::string& path,
                      std::vector<SceneWarning>* warnings = nullptr);
// The same, with the options of an OBJ import (ignored for a scene document).
Scene load_scene_file(const std::string& path, const ObjImportOptions& import,
                      std::vector<SceneWarning>* warnings);

// A built-in scene name (femrad::builtin_scenes) or else a scene file path. Neither
// throws InputError("scene", "", reason) listing the built-in names.
Scene resolve_scene(const std::string& name_or_path,
                    std::vector<SceneWarning>* warnings = nullptr);

}  // namespace femrad::io
