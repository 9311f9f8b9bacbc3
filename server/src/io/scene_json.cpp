// femrad::io — scene JSON ⇄ femrad::Scene, and scene files on disk. The accepted
// document is exactly schema/scene.schema.json; docs/scenes.md gives the defaults.
#include "femrad/io/scene_json.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <memory>
#include <string_view>

#include "femrad/error.hpp"
#include "femrad/io/obj_import.hpp"

#include "json_util.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
using Pointer = json::json_pointer;

const detail::JsonReader kReader("scene");

[[noreturn]] void fail(const Pointer& p, const std::string& reason) {
    kReader.fail(p, reason);
}

std::string what(const json& j) {
    return detail::json_kind(j);
}

void require_object(const json& j, const Pointer& p) {
    kReader.require_object(j, p);
}

// Rejects any key of `obj` not in `allowed` and checks that `required` keys exist.
void check_fields(const json& obj, const Pointer& p,
                  std::initializer_list<std::string_view> allowed,
                  std::initializer_list<std::string_view> required) {
    for (const auto& [key, value] : obj.items())
        if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
            fail(p / key, "unknown field \"" + key + "\"");
    for (std::string_view key : required)
        if (!obj.contains(key))
            fail(p, "missing required field \"" + std::string(key) + "\"");
}

double read_number(const json& j, const Pointer& p) {
    return kReader.read_number(j, p);
}

std::string read_string(const json& j, const Pointer& p) {
    return kReader.read_string(j, p);
}

std::array<double, 3> read_triple(const json& j, const Pointer& p) {
    if (!j.is_array() || j.size() != 3)
        fail(p, "expected an array of 3 numbers, got " + what(j));
    std::array<double, 3> out{};
    for (std::size_t c = 0; c < 3; ++c)
        out[c] = read_number(j[c], p / c);
    return out;
}

Vec3 read_vec3(const json& j, const Pointer& p) {
    const auto t = read_triple(j, p);
    return {t[0], t[1], t[2]};
}

// An integer as JSON Schema counts one: any number with no fractional part.
int read_int(const json& j, const Pointer& p) {
    if (j.is_number_integer()) {
        if (j.is_number_unsigned()) {
            const auto u = j.get<std::uint64_t>();
            if (u > static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
                fail(p, std::to_string(u) + " is out of range");
            return static_cast<int>(u);
        }
        const auto i = j.get<std::int64_t>();
        if (i < std::numeric_limits<int>::min() || i > std::numeric_limits<int>::max())
            fail(p, std::to_string(i) + " is out of range");
        return static_cast<int>(i);
    }
    if (j.is_number_float()) {
        const double x = j.get<double>();
        if (std::floor(x) != x)
            fail(p, "expected an integer, got " + j.dump());
        if (std::abs(x) > std::numeric_limits<int>::max())
            fail(p, j.dump() + " is out of range");
        return static_cast<int>(x);
    }
    fail(p, "expected an integer, got " + what(j));
}

Surface read_surface(const json& j, const Pointer& p) {
    require_object(j, p);
    check_fields(j, p, {"name", "vertices", "emission", "reflectance"}, {"vertices"});
    Surface s;
    if (j.contains("name"))
        s.name = read_string(j.at("name"), p / "name");
    const json& vs = j.at("vertices");
    const Pointer vp = p / "vertices";
    if (!vs.is_array())
        fail(vp, "expected an array of [x, y, z] vertices, got " + what(vs));
    for (std::size_t k = 0; k < vs.size(); ++k)
        s.vertices.push_back(read_vec3(vs[k], vp / k));
    if (j.contains("emission"))
        s.emission = read_triple(j.at("emission"), p / "emission");
    if (j.contains("reflectance"))
        s.reflectance = read_triple(j.at("reflectance"), p / "reflectance");
    return s;
}

Camera read_camera(const json& j, const Pointer& p) {
    require_object(j, p);
    check_fields(j, p, {"position", "look_at", "up", "fov_y", "width", "height"},
                 {"position", "look_at"});
    Camera c;
    c.position = read_vec3(j.at("position"), p / "position");
    c.look_at = read_vec3(j.at("look_at"), p / "look_at");
    if (j.contains("up"))
        c.up = read_vec3(j.at("up"), p / "up");
    if (j.contains("fov_y"))
        c.fov_y_degrees = read_number(j.at("fov_y"), p / "fov_y");
    if (j.contains("width"))
        c.width = read_int(j.at("width"), p / "width");
    if (j.contains("height"))
        c.height = read_int(j.at("height"), p / "height");
    return c;
}

json triple_to_json(double a, double b, double c) {
    return json::array({a, b, c});
}

std::string read_text_file(const std::string& path) {
    return detail::read_text_file(path, "scene");
}

json parse_json_text(const std::string& text, const std::string& path) {
    try {
        json j = json::parse(text);
        // A key given twice has no defined meaning (nlohmann keeps the last): refused,
        // as in job bodies and job files.
        if (const auto pointer = detail::duplicate_key(text))
            throw InputError("scene", *pointer,
                             path +
                                 ": the key appears twice in one object; which one is "
                                 "meant is not defined (RFC 8259 §4)");
        return j;
    } catch (const json::parse_error& e) {
        // e.byte counts the characters read, the offending one included; line and
        // column are 1-based.
        const std::size_t at =
            std::min<std::size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
        const auto begin = text.begin();
        const std::size_t line = 1 + static_cast<std::size_t>(std::count(
                                         begin, begin + static_cast<long>(at), '\n'));
        const std::size_t newline =
            at == 0 ? std::string::npos : text.rfind('\n', at - 1);
        const std::size_t column =
            at - (newline == std::string::npos ? 0 : newline + 1) + 1;
        // Keep nlohmann's description, dropping its "[json.exception…] … column N: ".
        std::string detail = e.what();
        const std::size_t col = detail.find("column ");
        const std::size_t colon = col == std::string::npos ? col : detail.find(": ", col);
        if (colon != std::string::npos)
            detail = detail.substr(colon + 2);
        throw InputError("scene", "",
                         path + ": invalid JSON at line " + std::to_string(line) +
                             ", column " + std::to_string(column) + ": " + detail);
    }
}

std::string lower(std::string s) {
    for (char& ch : s)
        ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return s;
}

}  // namespace

Scene scene_from_json(const json& j, std::vector<SceneWarning>* warnings) {
    const Pointer root;
    require_object(j, root);
    check_fields(j, root, {"name", "surfaces", "camera"}, {"surfaces"});
    Scene scene;
    if (j.contains("name"))
        scene.name = read_string(j.at("name"), root / "name");
    const json& ss = j.at("surfaces");
    const Pointer sp = root / "surfaces";
    if (!ss.is_array())
        fail(sp, "expected an array of surfaces, got " + what(ss));
    for (std::size_t i = 0; i < ss.size(); ++i)
        scene.surfaces.push_back(read_surface(ss[i], sp / i));
    if (j.contains("camera"))
        scene.camera = read_camera(j.at("camera"), root / "camera");

    std::vector<SceneWarning> found = validate(scene);
    if (warnings)
        warnings->insert(warnings->end(), found.begin(), found.end());
    return scene;
}

json scene_to_json(const Scene& scene) {
    json surfaces = json::array();
    for (const Surface& s : scene.surfaces) {
        json vertices = json::array();
        for (const Vec3& v : s.vertices)
            vertices.push_back(triple_to_json(v.x, v.y, v.z));
        json js = json::object();
        if (!s.name.empty())
            js["name"] = s.name;
        js["vertices"] = std::move(vertices);
        js["emission"] = triple_to_json(s.emission[0], s.emission[1], s.emission[2]);
        js["reflectance"] =
            triple_to_json(s.reflectance[0], s.reflectance[1], s.reflectance[2]);
        surfaces.push_back(std::move(js));
    }
    json j = json::object();
    if (!scene.name.empty())
        j["name"] = scene.name;
    j["surfaces"] = std::move(surfaces);
    if (scene.camera) {
        const Camera& c = *scene.camera;
        j["camera"] = {
            {"position", triple_to_json(c.position.x, c.position.y, c.position.z)},
            {"look_at", triple_to_json(c.look_at.x, c.look_at.y, c.look_at.z)},
            {"up", triple_to_json(c.up.x, c.up.y, c.up.z)},
            {"fov_y", c.fov_y_degrees},
            {"width", c.width},
            {"height", c.height},
        };
    }
    return j;
}

Scene load_scene_file(const std::string& path, std::vector<SceneWarning>* warnings) {
    return load_scene_file(path, ObjImportOptions{}, warnings);
}

Scene load_scene_file(const std::string& path, const ObjImportOptions& import,
                      std::vector<SceneWarning>* warnings) {
    const std::string ext = lower(std::filesystem::path(path).extension().string());
    if (ext == ".obj")
        return import_obj(path, import, warnings);
    if (ext != ".json")
        throw InputError("scene", "",
                         "cannot load " + path + ": unknown scene file extension \"" +
                             ext + "\" (expected .json or .obj)");
    return scene_from_json(parse_json_text(read_text_file(path), path), warnings);
}

Scene resolve_scene(const std::string& name_or_path,
                    std::vector<SceneWarning>* warnings) {
    std::string names;
    for (const BuiltinSceneInfo& info : builtin_scenes()) {
        if (info.name == name_or_path) {
            Scene scene = builtin_scene(name_or_path);
            std::vector<SceneWarning> found = validate(scene);
            if (warnings)
                warnings->insert(warnings->end(), found.begin(), found.end());
            return scene;
        }
        names += (names.empty() ? "" : ", ") + info.name;
    }
    std::error_code ec;
    if (std::filesystem::exists(name_or_path, ec))
        return load_scene_file(name_or_path, warnings);
    throw InputError("scene", "",
                     "\"" + name_or_path +
                         "\" is neither a built-in scene nor an existing file; built-in "
                         "scenes: " +
                         names);
}

}  // namespace femrad::io
