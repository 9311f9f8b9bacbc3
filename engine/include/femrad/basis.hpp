// femrad — Lagrange shape functions on triangles, degree 0..3 [TM93, §2;
// docs/equations.md, "Lagrange triangle elements"].
//
// Local node k of a degree-p element sits at barycentric (i, j, l)/p with i + j + l = p
// (degree 0: the centroid). Local order, as in docs/equations.md, "Mass matrices": the
// three vertices, then the edge nodes, then the interior node; see `lattice`.
// Reference coordinates: x = v1 + ξ (v2 − v1) + η (v3 − v1), so L1 = 1 − ξ − η, L2 = ξ,
// L3 = η.
#pragma once

#include <array>
#include <span>

namespace femrad {

constexpr int kMaxDegree = 3;

constexpr int nodes_per_element(int p) {
    return (p + 1) * (p + 2) / 2;
}
constexpr int kMaxNodesPerElement = nodes_per_element(kMaxDegree);

// The barycentric multi-indices (i, j, l), i + j + l = p, of the local nodes in local
// order. For p = 0 the single entry is (0, 0, 0) and the node is the centroid.
std::span<const std::array<int, 3>> lattice(int p);

// Barycentric coordinates of local node k.
std::array<double, 3> node_barycentric(int p, int k);

// N_k(L) for all local nodes k; `N` has nodes_per_element(p) entries.
void shape_functions(int p, const std::array<double, 3>& L, std::span<double> N);

// ∂N_k/∂ξ and ∂N_k/∂η at L.
void shape_gradients(int p, const std::array<double, 3>& L, std::span<double> dN_dxi,
                     std::span<double> dN_deta);

// The shape functions in the monomial basis of the reference coordinates:
//   N_k(ξ, η) = Σ_m C[k·n + m] · ξ^a(m) η^b(m),   n = nodes_per_element(p),
// monomials m = (a, b), a + b ≤ p, listed with a outer, b inner: (0,0), (0,1), …,
// (0,p), (1,0), …, (p,0). Exact rationals rounded once. The hemicube sums ΔF_p times
// these monomials per element and applies C once per element instead of evaluating
// every N_k at every cell.
std::span<const double> shape_monomial_coefficients(int p);

// The monomials ξ^a η^b of that order at (ξ, η).
void monomials(int p, double xi, double eta, std::span<double> out);

// Reference constants [TM93, §4.2]: V_k = ∫_T N_k dA / A and M_kl = ∫_T N_k N_l dA / A,
// computed from the exact monomial rule ∫ L1^a L2^b L3^c dA = 2A a! b! c! / (a+b+c+2)!
// in rational arithmetic. M is row-major, nodes_per_element(p)² entries.
std::span<const double> reference_V(int p);
std::span<const double> reference_M(int p);

}  // namespace femrad
