// femrad service — the files a solved job leaves (artefacts.hpp).
#include "artefacts.hpp"

#include <femrad/image.hpp>
#include <femrad/io/job_json.hpp>
#include <femrad/io/model_export.hpp>

#include <fstream>
#include <stdexcept>

#include "jobs_internal.hpp"

namespace femrad::service {
namespace {

// The floor's orthographic image, in pixels across.
constexpr int kFloorWidth = 512;

void write_bytes(const std::filesystem::path& path, const std::string& bytes) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    f.close();
    if (!f)
        throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

Artefacts write_artefacts(const JobSpec& spec, const Result& result,
                          const std::vector<std::string>& read_warnings,
                          const PutFile& put) {
    auto put_bytes = [&](const char* name, const std::string& bytes) {
        put(name, [&](const std::filesystem::path& p) { write_bytes(p, bytes); });
    };
    {
        nlohmann::json full = io::result_to_json(result, true);
        io::prepend_warnings(full, read_warnings);
        put_bytes(kResultFile, full.dump());
    }
    {
        nlohmann::json light = io::result_to_json(result, false);
        io::prepend_warnings(light, read_warnings);
        put_bytes(kResultNoMeshFile, light.dump());
    }
    put_bytes(kModelGlb, io::result_to_glb(result));
    put_bytes(kModelPly, io::result_to_ply(result));
    Artefacts made;
    if (spec.scene.camera) {
        const Image image = render_camera(result.mesh, result.nodes, *spec.scene.camera);
        put(kRenderExr,
            [&](const std::filesystem::path& p) { write_exr(p.string(), image); });
        put(kRenderPng, [&](const std::filesystem::path& p) {
            write_png(p.string(), image, auto_exposure(image));
        });
        made.render = true;
    }
    if (const int floor = find_surface(spec.scene, "floor"); floor >= 0) {
        const Image image = render_surface_orthographic(spec.scene, result.mesh,
                                                        result.nodes, floor, kFloorWidth);
        put(kFloorExr,
            [&](const std::filesystem::path& p) { write_exr(p.string(), image); });
        made.floor = true;
    }
    return made;
}

}  // namespace femrad::service
