// Helpers the engine tests share: a solve without progress or cancellation, and the
// closed furnace with a chosen reflectance.
#pragma once

#include <femrad/job.hpp>

namespace femrad::test {

inline ProgressSink& no_progress() {
    static ProgressSink sink;
    return sink;
}

inline Result run(const JobSpec& job) {
    CancelToken cancel;
    return solve(job, no_progress(), cancel);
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
