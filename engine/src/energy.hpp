// femrad — the power balance of a solved system (private header).
#pragma once

#include <femrad/assembly.hpp>
#include <femrad/job.hpp>

#include <array>
#include <vector>

namespace femrad::detail {

// Emitted, absorbed and escaped power per channel and their imbalance (job.hpp's
// Energy), from the assembled system, the nodal radiosity B per channel and the result's
// nodes (for B̃ at the system's energy points). Collocation or Galerkin is told by the
// system (A_is_identity). A system that is one process's part (its first_row, its
// energy points) is summed over `cluster`, which every process of it calls.
Energy power_balance(const Scene& scene, const Mesh& mesh, const RadiositySystem& sys,
                     const std::array<std::vector<double>, 3>& B,
                     const std::vector<NodeResult>& nodes,
                     const Cluster* cluster = nullptr);

}  // namespace femrad::detail
