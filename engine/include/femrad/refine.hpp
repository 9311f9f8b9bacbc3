// femrad — conforming local refinement of a mesh by longest-edge bisection [Riv84].
//
// Adaptive refinement splits the elements an error estimate marks and as few others as
// keep the mesh conforming: no vertex of one element lies inside an edge of another
// element of the same surface, so the elements of a surface tile it without
// T-junctions (no cracks for the hemicube's z-buffer) and degree-p nodes can be shared
// across every edge that shared them before. Longest-edge bisection keeps the elements'
// shape: no angle falls below half the smallest angle of the input [RS75, RI96].
#pragma once

#include <femrad/mesh.hpp>

#include <span>
#include <vector>

namespace femrad {

struct RefinedMesh {
    Mesh mesh;                // same degree, same surfaces, surface_normals,
                              // discontinuity pointer, max_edge of the input
    std::vector<int> parent;  // for each element of `mesh`, the input element it lies in
};

// Refines the elements `marked` (indices into mesh.elements, any order, duplicates
// allowed) by longest-edge bisection (Rivara's 4-T algorithm [Riv87]) with conforming
// closure: every marked element's edges are bisected, its longest among them; any
// element that then has a bisected edge also bisects its own longest edge, until no
// element has a hanging vertex. Each element is then split into 2, 3 or 4 children
// according to which of its edges are bisected (the longest always among them): a
// marked element into 4, so marking every element is the uniform 4-way split.
// Degree-p nodes are rebuilt: shared across edges within a surface exactly where the
// input shared them (C0), duplicated across edges where the input mesh had distinct
// nodes on either side (the discontinuity mesher's D0 contact edges, C−1), and the
// halves of such an edge stay C−1.
//
// Neighbours: two elements of one surface are neighbours across an edge when they
// share both of its endpoints. A shared vertex is one position where femrad's meshers
// make it (they compute a point of a coarse edge from the edge alone); a mesh from
// elsewhere may give it a few ulps apart, so positions of one surface within 1e-12 of
// its largest coordinate magnitude count as one vertex.
// Elements of different surfaces are never neighbours, so refinement stops at a
// surface's boundary. It does cross C−1 edges (the geometry conforms there too; only
// the nodes are duplicated). An edge is C−1 when its two sides' nodes along it differ;
// at degree 0 no node lies on an edge and every edge counts as C0. At degree 1 an edge
// of a D0 line whose both ends are shared vertices (a one-edge line stopping inside
// the surface at both ends) carries no duplicated node and so counts as C0 as well.
//
// Output: the children of input element e take e's place in the element order, so the
// elements stay grouped as in the input. An unrefined element keeps its vertices
// exactly; children take each vertex's one position, and new vertices are exact edge
// midpoints 0.5 (a + b), computed once per edge; children keep their parent's
// orientation (counter-clockwise seen from the front). Nodes are renumbered in order
// of first use, each at its lattice point (basis.hpp), and the node → element
// adjacency is rebuilt. Time O(n log n) and memory O(n) in the element count. An
// out-of-range or negative marked index is a caller's bug (InternalError).
RefinedMesh refine(const Mesh& mesh, std::span<const int> marked);

}  // namespace femrad
