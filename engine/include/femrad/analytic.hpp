// femrad — analytic (unoccluded) form factors.
//
// The point-to-polygon form factor of Lambert, in the contour form used for radiosity by
// Baum, Rushmeier and Winget 1989 [BRW89]; the differential-area-to-basis form factor
// F_j(x) of [TM93, EQ 7] by adaptive quadrature; and the area-averaged polygon-to-polygon
// form factor. None of them tests visibility: they are exact only for scenes without
// occlusion (V ≡ 1 in [TM93, EQ 3]), where they serve as the `analytic` form-factor
// option, and everywhere as test oracles
// (docs/equations.md, "Exact oracles for tests").
// They keep no state, so they may be called from several threads at once.
//
// Polygons are one-sided, as scene surfaces are (scene.hpp): the front normal follows the
// right-hand rule on the vertex order (Newell's normal [New]). Every function here
// returns 0 for a receiver point x that is not strictly in front of the polygon's plane.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <span>

namespace femrad {

// Form factor from a differential area at x with unit normal n to a planar polygon
// (≥ 3 vertices, convex or not), no occlusion:
//   F = (1/2π) Σ_i γ_i n · unit(R_{i+1} × R_i),   R_i = v_i − x,
//   γ_i = atan2(|R_i × R_{i+1}|, R_i · R_{i+1}),
// taken over the polygon clipped to x's front half-space {y : n · (y − x) > 0}
// (Sutherland–Hodgman). This is Lambert's formula (docs/equations.md, "Lambert's
// point-to-polygon formula"), with the sign chosen so that a polygon facing x gives
// F ≥ 0; a polygon whose back faces x gives 0 (one-sided), not −F. The result is
// clamped at 0 against rounding.
double point_polygon_form_factor(const Vec3& x, const Vec3& n,
                                 std::span<const Vec3> polygon);

// The differential-area-to-basis form factors [TM93, EQ 7] of element `element` of mesh:
//   F_j(x) = ∫_e G(x, y) N_j(y) dA_y,   G = cosθ_x cosθ_y / (π r²),  V ≡ 1,
// cosθ_x = max(0, n · (y − x)) / r, cosθ_y = max(0, n_e · (x − y)) / r, for the local
// nodes j of the element in basis.hpp's local order; F has nodes_per_element(degree)
// entries and is overwritten.
//
// The element is clipped to x's front half-space in barycentric coordinates, the clipped
// polygon is fanned into triangles, and each is integrated adaptively (analytic.cpp):
// a triangle is split into four similar ones while it is larger than its distance from x
// or while its estimate and that of its four children differ by more than rel_tol
// relative, down to a fixed depth cap. Σ_j F_j = ∫_e G dA (partition of unity) then
// equals point_polygon_form_factor(x, n, element's triangle) to rel_tol relative or
// better (measured ≲ 1e−14 at the default, since the accepted estimate is one level finer
// than the one the error test bounds), also when x lies close to the element, e.g. a
// floor point within 1e−15 of the foot of a wall. If x lies in the element's plane (a
// vertex shared with a non-coplanar neighbour, say), cosθ_y = 0 and every F_j is 0.
void point_element_basis_form_factors(const Vec3& x, const Vec3& n, const Mesh& mesh,
                                      int element, std::span<double> F,
                                      double rel_tol = 1e-9);

// Area-averaged form factor from polygon `from` to polygon `to`, no occlusion:
//   F = (1/A_from) ∫_from point_polygon_form_factor(x, n_from, to) dA_x,
// by the triangle rule of degree `degree` (quadrature.hpp) on a uniform subdivision of
// the fan triangulation of `from` about its first vertex (so `from` must be convex, or
// at least star-shaped about that vertex), 32 × 32 sub-triangles per fan triangle.
// Accuracy (analytic.cpp): to rounding, ~1e−15, for separated polygons (Howell's C-11);
// for polygons sharing an edge (C-14), where F(x) is not smooth up to that edge, the
// error falls as (subdivisions)⁻² and is about 2e−9 at the default degree.
double polygon_polygon_form_factor(std::span<const Vec3> from, std::span<const Vec3> to,
                                   int degree = 20);

}  // namespace femrad
