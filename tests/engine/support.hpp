// Helpers the engine tests share: a solve without progress or cancellation, and the
// closed furnace with a chosen reflectance.
#pragma once

#include <femrad/discontinuity.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/scene.hpp>

#include <algorithm>
#include <cstdlib>

namespace femrad::test {

// The number of members of a property test's family: `base`, times
// FEMRAD_PROPERTY_SCALE when it is set (the `slow` variant runs 8×).
inline int members(int base) {
    const char* s = std::getenv("FEMRAD_PROPERTY_SCALE");
    const int scale = s ? std::max(1, std::atoi(s)) : 1;
    return base * scale;
}

inline ProgressSink& no_progress() {
    static ProgressSink sink;
    return sink;
}

inline Result run(const JobSpec& job) {
    CancelToken cancel;
    return solve(job, no_progress(), cancel);
}

// The scene meshed at edge length `relative` × its bounding-box diagonal, by the uniform
// mesher or the discontinuity mesher, at degree p.
inline Mesh mesh_at(const Scene& scene, bool discontinuity, int p, double relative) {
    const double h = relative * scene_diagonal(scene);
    if (!discontinuity) {
        UniformMeshOptions o;
        o.degree = p;
        o.max_edge = h;
        return uniform_mesh(scene, o);
    }
    DiscontinuityOptions o;
    o.degree = p;
    o.max_edge = h;
    return discontinuity_mesh(scene, o);
}

// The built-in furnace (a closed unit cube, E = 1 on every face) with reflectance ρ on
// every face and channel: exact B = 1/(1 − ρ).
inline Scene furnace(double rho) {
    Scene s = builtin_scene("furnace");
    for (Surface& surface : s.surfaces)
        surface.reflectance = {rho, rho, rho};
    return s;
}

}  // namespace femrad::test
