// femrad — discontinuity meshing: mesh edges along the lines where the radiosity or its
// derivatives jump [TM93, §3.2 and §5.2; docs/equations.md, "Convergence to expect"].
//
// On each receiver surface three kinds of line are found:
//   D0  where another surface touches or pierces the receiver (a block standing on the
//       floor): the radiosity itself may jump there, so nodes are duplicated across it;
//   D1  shadow boundaries of a degenerate (edge–edge) event, where an emitter edge and
//       an occluder edge lie in one critical plane: the first derivative jumps;
//   D2  shadow boundaries of a generic vertex–edge event (an emitter vertex with an
//       occluder edge, or an occluder vertex with an emitter edge): the second
//       derivative jumps.
// Each receiver polygon is then triangulated with the kept lines as constraints (a
// constrained Delaunay triangulation refined to the edge length h and a minimum angle)
// and given degree-p nodes: shared across D1 and D2 edges (C0), duplicated across D0
// edges (C−1). A region of a receiver that D0 lines close off from every light path is
// dropped from the mesh. A receiver with no segment at all is meshed as the uniform
// mesher would: only what the light requires is modelled.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/mesher.hpp>
#include <femrad/scene.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace femrad {

enum class SegmentKind { kD0 = 0, kD1 = 1, kD2 = 2 };
// Its name ("D0", "D1", "D2"): to_string (femrad/names.hpp).

// A kept discontinuity segment on one receiver surface.
struct DiscontinuitySegment {
    int receiver = -1;
    SegmentKind kind = SegmentKind::kD2;
    Vec3 a{0.0}, b{0.0};
    int emitter = -1;   // D1/D2: the emitter surface; −1 for D0
    int occluder = -1;  // D1/D2: the occluding surface; D0: the touching surface
};

struct DiscontinuityOptions {
    int degree = 1;
    // Maximum element edge length; 0 = not given. With neither this nor
    // target_elements, kDefaultRelativeEdge × the scene's bounding-box diagonal (as the
    // uniform mesher).
    double max_edge = 0.0;
    std::int64_t target_elements = 0;
    std::int64_t max_elements = kMaxMeshElements;
    // The refinement's minimum angle: CGAL's shape bound B = sin²(angle); 0.125 is
    // 20.7°, the largest bound for which Delaunay refinement is known to terminate.
    double min_angle_degrees = 20.7;
    // Segments per receiver beyond which the shortest shadow segments are dropped.
    int max_segments_per_receiver = 2000;
    // An emitter is ignored for a receiver when its largest unoccluded contribution to
    // any point of the receiver, luminance(E) × F(x → emitter) at the receiver's
    // vertices and centroid, is below this fraction of the largest emitter's.
    double negligible_emitter = 1e-3;
};

// What the discontinuity mesher found, kept and dropped, over all receivers.
struct DiscontinuityStats {
    struct Kind {
        std::int64_t found = 0;     // candidate segments on a receiver, before any test
        std::int64_t hidden = 0;    // dropped entirely: the occluder does not really
                                    // stand between emitter and receiver there
        std::int64_t boundary = 0;  // dropped: on the receiver's boundary already
        std::int64_t merged = 0;    // merged into a collinear overlapping segment
        std::int64_t capped = 0;    // dropped by max_segments_per_receiver
        std::int64_t tiny = 0;      // dropped: shorter than the snapping tolerance
        std::int64_t kept = 0;      // constraints of the triangulation
    };
    std::array<Kind, 3> kinds{};  // by SegmentKind
    std::int64_t emitter_receiver_pairs = 0;
    std::int64_t negligible_pairs = 0;  // emitter ignored for that receiver
    std::int64_t regions_dropped = 0;   // regions closed off by D0 lines
    double area_dropped = 0.0;
    std::int64_t duplicated_nodes = 0;  // extra nodes made by D0 edges
    double segments_s = 0.0, triangulation_s = 0.0;
};

// What a discontinuity mesh carries besides its elements (Mesh::discontinuity).
struct DiscontinuityInfo {
    DiscontinuityStats stats;
    std::vector<DiscontinuitySegment> segments;  // the triangulation's constraints
    struct Dropped {
        int surface = -1;
        std::array<Vec3, 3> vertices{};
    };
    std::vector<Dropped> dropped;  // triangles of the closed-off regions
    double min_angle_degrees = 0.0;
};

// The discontinuity segments of a validated scene, after the occlusion test, merging
// and capping, with the statistics of that stage.
std::vector<DiscontinuitySegment> discontinuity_segments(
    const Scene& scene, const DiscontinuityOptions& options, DiscontinuityStats* stats);

// The discontinuity mesh of a validated scene. Options and refusals as uniform_mesh's.
// mesh.discontinuity holds the segments and statistics.
Mesh discontinuity_mesh(const Scene& scene, const DiscontinuityOptions& options);

// An SVG drawing of one receiver of a discontinuity mesh in its plane: the elements in
// grey, dropped regions hatched, D0 segments red, D1 blue, D2 green, nodes as dots.
std::string receiver_svg(const Scene& scene, const Mesh& mesh, int surface);

}  // namespace femrad
