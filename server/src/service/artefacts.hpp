// femrad service — the files a solved job leaves (docs/service.md, "Files"): its result
// with and without the mesh, the solved model (glTF binary, PLY) and the images its
// scene allows. Written by the job manager into the store, and by `femrad solve
// --artefacts DIR` for a job the service runs through MPI (docs/cluster.md).
#pragma once

#include <femrad/job.hpp>

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace femrad::service {

// Writes the file `name`: calls `writer` with the path to write it at, then puts it in
// place.
using PutFile =
    std::function<void(const std::string& name,
                       const std::function<void(const std::filesystem::path&)>& writer)>;

struct Artefacts {
    bool render = false;  // render.exr and render.png: the scene has a camera
    bool floor = false;   // floor.exr: the scene has a surface named "floor"
};

// Every file of a solved job, in order: result.json, result.nomesh.json (the reader's
// warnings first in both), model.glb, model.ply, then the images.
Artefacts write_artefacts(const JobSpec& spec, const Result& result,
                          const std::vector<std::string>& read_warnings,
                          const PutFile& put);

}  // namespace femrad::service
