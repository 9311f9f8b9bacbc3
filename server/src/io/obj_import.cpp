// femrad::io — Wavefront OBJ + MTL import through tinyobjloader. Faces stay whole
// polygons (no triangulation on load): the mesher meshes each surface itself.
#include "femrad/io/obj_import.hpp"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <sstream>

#include <tiny_obj_loader.h>

#include "femrad/error.hpp"

#include "json_util.hpp"

namespace femrad::io {
namespace {

// Reflectance of a face without a material (no usemtl, or its MTL is missing): a
// mid grey, so an untextured model still shows interreflection.
constexpr double kDefaultReflectance = 0.5;

// 1-based line numbers of the face statements tinyobjloader keeps ("f" with at least 3
// vertex references), in file order, which is the order of its shapes' faces.
std::vector<std::size_t> face_lines(const std::string& text) {
    std::vector<std::size_t> lines;
    std::istringstream in(text);
    std::string line;
    for (std::size_t number = 1; std::getline(in, line); ++number) {
        std::istringstream words(line);
        std::string word;
        if (!(words >> word) || word != "f")
            continue;
        int count = 0;
        while (words >> word)
            ++count;
        if (count >= 3)
            lines.push_back(number);
    }
    return lines;
}

// Where surface i came from, for error messages.
struct FaceOrigin {
    std::size_t line = 0;  // 0 when unknown
    std::string object;
    std::size_t face = 0;  // index within the object
    std::string material;  // "" for the default material
};

std::string describe(const std::string& path, const FaceOrigin& o) {
    std::string s = path;
    if (o.line > 0)
        s += ":" + std::to_string(o.line);
    s += ": face " + std::to_string(o.face) + " of object \"" + o.object + "\"";
    if (!o.material.empty())
        s += " with material \"" + o.material + "\"";
    return s;
}

void add_warnings(const std::string& path, const std::string& text,
                  std::vector<SceneWarning>* warnings) {
    if (!warnings)
        return;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line))
        if (!line.empty() && line != ".")
            warnings->push_back({"", path + ": " + line});
}

}  // namespace

Scene import_obj(const std::string& path, std::vector<SceneWarning>* warnings) {
    const std::string text = detail::read_text_file(path, "scene");
    std::string mtl_dir = std::filesystem::path(path).parent_path().string();
    if (mtl_dir.empty())
        mtl_dir = ".";

    tinyobj::attrib_t attrib;
    std::vector<tinyobj::shape_t> shapes;
    std::vector<tinyobj::material_t> materials;
    std::string warn, err;
    std::istringstream in(text);
    tinyobj::MaterialFileReader mtl_reader(mtl_dir);
    const bool ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in,
                                     &mtl_reader, /*triangulate=*/false,
                                     /*default_vcols_fallback=*/false);
    if (!ok || !err.empty()) {
        while (!err.empty() && (err.back() == '\n' || err.back() == '.'))
            err.pop_back();
        throw InputError("scene", "",
                         path + ": " + (err.empty() ? "not a readable OBJ file" : err));
    }
    add_warnings(path, warn, warnings);

    // Line numbers are only trusted when every face statement is accounted for.
    std::vector<std::size_t> lines = face_lines(text);
    std::size_t face_count = 0;
    for (const tinyobj::shape_t& shape : shapes)
        face_count += shape.mesh.num_face_vertices.size();
    if (lines.size() != face_count)
        lines.clear();
    const std::size_t vertex_count = attrib.vertices.size() / 3;
    Scene scene;
    scene.name = std::filesystem::path(path).stem().string();
    std::vector<FaceOrigin> origins;
    for (const tinyobj::shape_t& shape : shapes) {
        const tinyobj::mesh_t& mesh = shape.mesh;
        const std::string object = shape.name.empty() ? "default" : shape.name;
        std::size_t first = 0;  // into mesh.indices
        for (std::size_t f = 0; f < mesh.num_face_vertices.size(); ++f) {
            const std::size_t global = origins.size();
            FaceOrigin origin;
            origin.line = global < lines.size() ? lines[global] : 0;
            origin.object = object;
            origin.face = f;
            const int material_id = mesh.material_ids[f];
            const tinyobj::material_t* material =
                material_id >= 0 &&
                        static_cast<std::size_t>(material_id) < materials.size()
                    ? &materials[static_cast<std::size_t>(material_id)]
                    : nullptr;
            if (material)
                origin.material = material->name;

            Surface s;
            s.name = object + "/" + (material ? material->name : "default") + "/" +
                     std::to_string(f);
            const std::size_t n = mesh.num_face_vertices[f];
            for (std::size_t k = first; k < first + n; ++k) {
                const int vi = mesh.indices[k].vertex_index;
                if (vi < 0 || static_cast<std::size_t>(vi) >= vertex_count)
                    throw InputError("scene", "",
                                     describe(path, origin) + ": vertex index " +
                                         std::to_string(vi + 1) + " is not in [1, " +
                                         std::to_string(vertex_count) + "]");
                const auto v = static_cast<std::size_t>(vi);
                s.vertices.push_back({static_cast<double>(attrib.vertices[3 * v]),
                                      static_cast<double>(attrib.vertices[3 * v + 1]),
                                      static_cast<double>(attrib.vertices[3 * v + 2])});
            }
            first += n;
            if (material) {
                for (int c = 0; c < 3; ++c) {
                    s.reflectance[c] = static_cast<double>(material->diffuse[c]);
                    s.emission[c] = static_cast<double>(material->emission[c]);
                }
            } else {
                s.reflectance = {kDefaultReflectance, kDefaultReflectance,
                                 kDefaultReflectance};
            }
            scene.surfaces.push_back(std::move(s));
            origins.push_back(std::move(origin));
        }
        // tinyobjloader 2.0rc10 stores a face's vertex count in an unsigned char.
        if (first != mesh.indices.size())
            throw InputError("scene", "",
                             path + ": object \"" + object +
                                 "\" has a face with more than 255 vertices");
    }
    if (scene.surfaces.empty())
        throw InputError("scene", "", path + ": the file has no polygonal faces");

    // Validate, naming the face (and for a colour, its material) a problem lies in.
    try {
        std::vector<SceneWarning> found = validate(scene);
        if (warnings)
            warnings->insert(warnings->end(), found.begin(), found.end());
    } catch (const InputError& e) {
        const std::string& p = e.pointer();
        const std::string prefix = "/surfaces/";
        if (p.rfind(prefix, 0) != 0)
            throw;
        const std::size_t i = std::stoul(p.substr(prefix.size()));
        std::string where = describe(path, origins.at(i));
        if (p.find("/reflectance/") != std::string::npos)
            where += " (MTL Kd)";
        else if (p.find("/emission/") != std::string::npos)
            where += " (MTL Ke)";
        throw InputError("scene", p, where + ": " + e.reason());
    }
    return scene;
}

}  // namespace femrad::io
