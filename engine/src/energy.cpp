// femrad — the power balance of a solution: emitted = absorbed + escaped.
#include "energy.hpp"

#include <cmath>

namespace femrad::detail {

// Power balance: emitted = absorbed + escaped.
//   emitted  = Σ_s E_s A_s (exact);
//   absorbed = Σ_s (1 − ρ_s) ∫_s H dA, H the irradiance;
//   escaped  = ∫ B̃ (1 − Σ_j F_j) dA, what leaves without reaching a surface.
// ∫_s H dA is Σ_{i ∈ s} (F B)_i for Galerkin (Σ_i N_i = 1 [TM93, EQ 9]) and the node
// quadrature Σ a_e V_k (F B)_k for collocation.
Energy power_balance(const Scene& scene, const Mesh& mesh, const RadiositySystem& sys,
                     const std::array<std::vector<double>, 3>& B,
                     const std::vector<NodeResult>& nodes, const Cluster* cluster) {
    const bool galerkin = !sys.A_is_identity;
    const size_t n = static_cast<size_t>(sys.F.n);  // the rows held
    // local[i]: node i's row here (a part holds some rows, RadiositySystem::rows).
    std::vector<int> local;
    if (!sys.rows.empty()) {
        local.assign(mesh.nodes.size(), -1);
        for (size_t r = 0; r < n; ++r)
            local[static_cast<size_t>(sys.rows[r])] = static_cast<int>(r);
    }
    auto local_row = [&](int i) {
        return local.empty() ? i : local[static_cast<size_t>(i)];
    };
    Energy energy;
    std::vector<double> surface_area(scene.surfaces.size());
    for (size_t s = 0; s < surface_area.size(); ++s)
        surface_area[s] = polygon_frame(scene.surfaces[s].vertices).area;
    std::vector<Rgb> B_at_points(sys.energy_points.size());
    for (size_t k = 0; k < B_at_points.size(); ++k)
        B_at_points[k] = reconstruct(mesh, nodes, sys.energy_points[k].element,
                                     sys.energy_points[k].bary);
    for (int c = 0; c < 3; ++c) {
        std::vector<double> FB(n, 0.0);
        for (size_t i = 0; i < n; ++i)
            for (std::int64_t k = sys.F.row_start[i]; k < sys.F.row_start[i + 1]; ++k)
                FB[i] += sys.F.value(k) * B[c][sys.F.col[k]];
        double emitted = 0.0, absorbed = 0.0, escaped = 0.0;
        for (size_t s = 0; s < scene.surfaces.size(); ++s)
            emitted += scene.surfaces[s].emission[c] * surface_area[s];
        if (galerkin) {
            for (size_t i = 0; i < n; ++i)
                absorbed +=
                    (1.0 - scene
                               .surfaces[mesh.nodes[sys.global_row(static_cast<int>(i))]
                                             .surface]
                               .reflectance[c]) *
                    FB[i];
        } else {
            for (size_t k = 0; k < sys.energy_points.size(); ++k) {
                const EnergyPoint& p = sys.energy_points[k];
                const double rho =
                    scene.surfaces[mesh.elements[p.element].surface].reflectance[c];
                absorbed += p.weight * (1.0 - rho) *
                            FB[static_cast<size_t>(local_row(sys.energy_node[k]))];
            }
        }
        for (size_t k = 0; k < sys.energy_points.size(); ++k)
            escaped += sys.energy_points[k].weight * B_at_points[k][c] *
                       (1.0 - sys.energy_points[k].row_sum);
        if (cluster) {
            // Each process holds its own rows and energy points (RadiositySystem).
            std::array<double, 2> parts{absorbed, escaped};
            cluster->sum(parts);
            absorbed = parts[0];
            escaped = parts[1];
        }
        energy.emitted[c] = emitted;
        energy.absorbed[c] = absorbed;
        energy.escaped[c] = escaped;
        energy.imbalance[c] =
            emitted > 0.0 ? std::abs(emitted - absorbed - escaped) / emitted : 0.0;
    }
    return energy;
}

}  // namespace femrad::detail
