// femrad — point location in the mesh: the element of a surface that contains a point,
// and the radiosity B̃(x) = Σ_i N_i(x) B_i there [TM93, EQ 1].
//
// The approximation B̃ is defined at every point of every surface by the element basis,
// not only at the nodes. Images and error metrics evaluate it at arbitrary points, so
// they first find the element containing the point and its barycentric coordinates;
// nothing is ever interpolated between nodal values (which for p ≥ 2 would not be B̃).
//
// A SurfaceLocator flattens the elements of one surface into the surface's plane and
// bins their bounding boxes in a uniform grid of about one element per cell, so one
// query tests a handful of elements. Queries are const and touch no shared mutable
// state: one locator may serve any number of threads at once.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/radiosity.hpp>
#include <femrad/scene.hpp>

#include <array>
#include <optional>
#include <vector>

namespace femrad {

// An element of the mesh and barycentric coordinates (L1, L2, L3) in it: each in
// [0, 1], summing to 1; the point is mesh.point(element, bary).
struct Location {
    int element = -1;
    std::array<double, 3> bary{};
};

// Point location on one surface of a mesh, in the surface's plane frame: origin the
// first vertex of the surface's first element, u a unit in-plane axis, v = n × u, n the
// surface's unit front normal, so (u, v, n) is right-handed and a surface seen from its
// front has u to the right and v upwards.
class SurfaceLocator {
  public:
    // The elements of `surface` of `mesh`. u is `u_axis` projected onto the plane; if
    // that is zero (u_axis zero or along n), the first edge v2 − v1 of the surface's
    // first element. Throws InputError("mesh", "", reason) when the surface is not one
    // of the mesh's or has no elements. The locator keeps no reference to the mesh.
    explicit SurfaceLocator(const Mesh& mesh, int surface,
                            const Vec3& u_axis = Vec3(0.0));

    // The element containing x projected onto the surface's plane, with barycentric
    // coordinates clamped into the element; nullopt when the projection lies outside
    // the surface. A point within a relative tolerance (1e-9 of the element, in
    // barycentric terms) of an element counts as in it, so points on shared edges and
    // on the boundary are found despite rounding; of several candidates the one whose
    // smallest barycentric coordinate is largest wins.
    std::optional<Location> locate(const Vec3& x) const;
    // The same for the plane point origin() + u·u() + v·v().
    std::optional<Location> locate_plane(double u, double v) const;

    // The plane frame.
    Vec3 origin() const { return m_origin; }
    Vec3 u() const { return m_u; }
    Vec3 v() const { return m_v; }
    Vec3 normal() const { return m_n; }
    // Plane coordinates of x: (u·(x − origin), v·(x − origin)).
    std::array<double, 2> plane_coordinates(const Vec3& x) const;
    // The bounding box of the surface's elements in plane coordinates.
    double u_min() const { return m_u_min; }
    double u_max() const { return m_u_max; }
    double v_min() const { return m_v_min; }
    double v_max() const { return m_v_max; }
    int surface() const { return m_surface; }

  private:
    // One element in plane coordinates.
    struct Flat {
        int element = -1;
        double ax = 0.0, ay = 0.0;  // vertex v1
        double inv[4] = {};         // inverse of [v2 − v1, v3 − v1], row-major
        double lo[2] = {}, hi[2] = {};
    };

    int m_surface = -1;
    Vec3 m_origin{0.0}, m_u{0.0}, m_v{0.0}, m_n{0.0};
    double m_u_min = 0.0, m_u_max = 0.0, m_v_min = 0.0, m_v_max = 0.0;
    double m_margin = 0.0;  // slack of the bounding boxes, in plane units
    std::vector<Flat> m_flat;
    // Uniform grid of gu × gv cells of size cu × cv from (u_min, v_min); the elements
    // overlapping cell c are m_flat[m_items[k]] for k in [m_offsets[c], m_offsets[c+1]).
    int m_gu = 1, m_gv = 1;
    double m_cu = 0.0, m_cv = 0.0;
    std::vector<int> m_offsets, m_items;
};

// B̃(x) [TM93, EQ 1] at the point x of the locator's surface (projected onto its
// plane): point location, then femrad::reconstruct. nullopt outside the surface.
// `nodes` are the nodal radiosities of `mesh` (Result::nodes), the mesh the locator
// was built from.
std::optional<Rgb> reconstruct_at(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                                  const SurfaceLocator& locator, const Vec3& x);

}  // namespace femrad
