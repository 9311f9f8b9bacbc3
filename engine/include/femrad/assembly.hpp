// femrad — assembly of the radiosity system (A − K) B = E [TM93, EQ 5–9].
//
// K = diag(ρ_c) F per colour channel c: F is assembled once, unscaled, and each row is
// scaled by the reflectance of its weight function's surface in the solver (ρ_{s(i)},
// [TM93, EQ 6]).
#pragma once

#include <femrad/cluster.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>
#include <femrad/solver.hpp>

#include <array>
#include <cstdint>
#include <vector>

namespace femrad {

// A point where the assembly evaluated a form-factor row, kept for the energy balance:
// ∫ f dA over the scene ≈ Σ weight · f(point).
struct EnergyPoint {
    int element;
    std::array<double, 3> bary;
    double weight;   // area weight (a_e · w_g for Galerkin, a_e · V_k for collocation)
    double row_sum;  // Σ_j F_j(x): the fraction of the hemisphere that sees a surface
};

struct RadiositySystem {
    bool A_is_identity = true;  // collocation
    // The rows held: F, A, E and ρ hold every row, or (one process's part, RowSet,
    // cluster.hpp) local row r is global row rows[r]; their columns are global.
    std::vector<int> rows;  // empty: every row, in order
    int global_row(int r) const {
        return rows.empty() ? r : rows[static_cast<size_t>(r)];
    }
    CsrMatrix A;  // Galerkin: ∫ N_i N_j dA [TM93, EQ 8]
    CsrMatrix F;  // collocation F_j(x_i); Galerkin ∫ N_i F_j dA
    std::array<std::vector<double>, 3> E;    // per channel, per row [TM93, EQ 7 / 8]
    std::array<std::vector<double>, 3> rho;  // ρ_{s(i)} per channel, per row
    std::int64_t hemicubes = 0;     // computed here (a part: its own, some twice)
    double assembly_seconds = 0.0;  // time spent after the form-factor rows were done
    std::vector<EnergyPoint> energy_points;
    // Collocation: the row of node i is the row at point i, so the irradiance at a node
    // is (F B)_i and energy point k belongs to node energy_node[k] (a global index).
    // A part holds the energy points of its own rows (collocation) or of the elements
    // whose smallest node is its own (Galerkin): each point is held once in the group.
    std::vector<int> energy_node;
};

// Collocation [TM93, EQ 7]: one row per node, A = I, E_i = E_{s(i)}.
// F is stored as `k_values` says (kAuto: in double until it would pass
// `single_above` bytes, kSingleKBytes but for tests, then in single precision).
RadiositySystem assemble_collocation(const Scene& scene, const Mesh& mesh,
                                     const FormFactorOptions& options,
                                     const FormFactorHooks& hooks = {},
                                     KValues k_values = KValues::kAuto,
                                     std::size_t single_above = kSingleKBytes,
                                     const RowSet& rows = {});

// Galerkin [TM93, EQ 8–9]: one row per Gauss point of the rule of degree `precision`
// on every element, F_ij = Σ_{e ∋ i} Σ_g a_e w_g N_i(x_g) F_j(x_g); A and E from the
// reference constants times the element areas, row by row through node adjacency.
RadiositySystem assemble_galerkin(const Scene& scene, const Mesh& mesh, int precision,
                                  const FormFactorOptions& options,
                                  const FormFactorHooks& hooks = {},
                                  KValues k_values = KValues::kAuto,
                                  std::size_t single_above = kSingleKBytes,
                                  const RowSet& rows = {});

// `rows`: only those rows are assembled (one process's part of a distributed solve):
// collocation computes their nodes' hemicubes, Galerkin the Gauss points of every element
// that touches one of them (an element on the boundary between two parts is computed by
// both). Every hemicube keeps the rotation of its index in the whole system, so a row is
// the same whichever part computes it.

// Number of rows (hemicubes) each method needs, without computing them.
std::int64_t collocation_points(const Mesh& mesh);
std::int64_t galerkin_points(const Mesh& mesh, int precision);

}  // namespace femrad
