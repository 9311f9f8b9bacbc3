// femrad — adaptive refinement: where a solution's error lies, and which elements to
// refine (JobSpec::adaptive, MeshType::kAdaptive; the loop itself is solve()'s).
//
// The indicator is the residual of the radiosity equation [TM93, EQ 4],
//     r(x) = B̃(x) − E(x) − ρ(x) ∫_S G(x, y) B̃(y) dA_y,
// at points inside each element that are not nodes: collocation makes r vanish at the
// nodes, and between them r is what the interpolant misses of the light the solution
// itself gathers there. η_T² = ∫_T r² dA is estimated from the element's points, and
// the elements holding a fraction θ of Σ η_T² are refined (bulk marking [Dör96]). The
// residual needs no reference and sees what a finer finite-element solution would
// share: a node on the rim of a light hung just below a ceiling is dark, and every
// point between it and the next node gathers far more than B̃ says.
#pragma once

#include <femrad/cluster.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/job.hpp>
#include <femrad/mesh.hpp>
#include <femrad/radiosity.hpp>
#include <femrad/scene.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace femrad {

// The residual points of an element for a round: the three points of the degree-2
// Gauss rule (barycentric permutations of (2/3, 1/6, 1/6) [Dun85]), which are nodes of
// no degree 0–3 lattice; with one point per element, the rule's point
// (element + round) mod 3, so that over rounds and neighbours the rule is sampled
// evenly while each round costs one hemicube per element.
std::vector<std::array<double, 3>> indicator_points(int element, int round, int points);

struct ElementIndicator {
    // η_T² per element: area × the mean of the residual's squared luminance at its
    // points.
    std::vector<double> eta2;
    double area = 0.0;            // of the mesh
    double reconstructed2 = 0.0;  // Σ_T area × mean luminance(B̃)² at the points
    std::int64_t hemicubes = 0;   // points evaluated
    Undershoot undershoot;        // at the points (not the nodes)
    double largest = 0.0;         // the largest |B̃| of any channel at the points

    // The area RMS of the residual's luminance, and relative to B̃'s.
    double rms() const;
    double rms_rel() const;
};

// The indicator of a solution (nodes: B_i of every node of `mesh`) with form factors
// from `options` (its seed mixed with `round`), on the mesh's elements. Hooks as
// form_factor_rows's; a cancelled run returns what it has (the caller checks). On a
// cluster (cluster.hpp) each process evaluates the points of its own contiguous range
// of elements, each hemicube rotated by its index among all the points, and every
// process returns the whole indicator: η² of every element is the one process's value
// exactly, the sums are summed over the processes.
// With view frames (hooks.views, FormFactorViews) the frames' rotation indices turn the
// hemicubes and the seed is not mixed with the round: the caller keeps them unique
// across rounds. `chosen`: per element, which of the rule's points it uses with one
// point (0–2); empty: (element + round) mod 3 (indicator_points).
ElementIndicator residual_indicator(const Scene& scene, const Mesh& mesh,
                                    const std::vector<NodeResult>& nodes,
                                    const FormFactorOptions& options, int points,
                                    int round, const FormFactorHooks& hooks = {},
                                    const Cluster* cluster = nullptr,
                                    std::span<const std::uint8_t> chosen = {});

// Where the elements of `coarse` went in `fine`, a refinement of it whose element e lies
// in coarse element parent[e] (refine.hpp: children take their parent's place, so each
// coarse element's children are consecutive): coarse element E's children are fine
// elements [first[E], first[E + 1]). Size coarse_elements + 1.
std::vector<int> first_children(std::span<const int> parent, std::size_t coarse_elements);

// For each node of `fine` (as for transfer), the node of `coarse` at its place, or −1
// for a new node: a node of a fine element matches a node of the element's parent
// within 1e-9 of the parent's longest edge. Across a duplicated (C−1) edge each side's
// node matches its own side's, since each side's elements have their own parents.
std::vector<int> kept_nodes(const Mesh& coarse, const Mesh& fine,
                            std::span<const int> parent);

// Bulk marking [Dör96]: the fewest elements, largest η² first, whose η² sum to at least
// `fraction` of the total (ties broken by element index). Sorted ascending.
std::vector<int> dorfler_mark(std::span<const double> eta2, double fraction);

// The nodal values of a solution on `coarse` carried to the nodes of `fine`, a
// refinement of it whose element e lies in coarse element parent[e]: B̃ of the coarse
// solution at each fine node (the start of the next round's solve).
std::array<std::vector<double>, 3> transfer(const Mesh& coarse,
                                            const std::vector<NodeResult>& coarse_nodes,
                                            const Mesh& fine,
                                            std::span<const int> parent);

}  // namespace femrad
