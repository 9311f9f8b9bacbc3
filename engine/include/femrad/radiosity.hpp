// femrad — a solution's nodal radiosity and its reconstruction B̃ [TM93, EQ 1].
//
// What the solver produces (job.hpp's Result holds these) and what every consumer of a
// solution reads: point location, the error metrics, the images.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <array>
#include <vector>

namespace femrad {

// The radiosity B_i of node i, with where it is (world coordinates) and its surface.
struct NodeResult {
    Vec3 position;
    int surface;
    Rgb radiosity;
};

// B̃(x) = Σ_i N_i(x) B_i at barycentric L of element e [TM93, EQ 1].
Rgb reconstruct(const Mesh& mesh, const std::vector<NodeResult>& nodes, int element,
                const std::array<double, 3>& L);

}  // namespace femrad
