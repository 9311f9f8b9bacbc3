// femrad — the uniform mesher: triangulate each surface, then subdivide uniformly.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <cstdint>
#include <string>

namespace femrad {

// The most elements any mesh may have (a memory guard; the service's own limits are
// lower).
constexpr std::int64_t kMaxMeshElements = 50'000'000;

struct UniformMeshOptions {
    int degree = 1;  // basis degree p in [0, 3]
    // Maximum element edge length in scene units. 0 = not given.
    double max_edge = 0.0;
    // Target total element count; the mesher picks the h whose count is closest.
    // 0 = not given. At most one of max_edge and target_elements may be given; with
    // neither, max_edge defaults to kDefaultRelativeEdge × the scene's bounding-box
    // diagonal.
    std::int64_t target_elements = 0;
    // Refuse meshes larger than this many elements (memory guard).
    std::int64_t max_elements = kMaxMeshElements;
};

constexpr double kDefaultRelativeEdge = 0.1;

// Element, node and byte counts saturate here instead of wrapping: 2⁶², so that a sum or
// a small multiple of saturated counts still fits in int64. A count at this value means
// "more than can be counted" and is refused by every limit.
constexpr std::int64_t kSaturatedCount = std::int64_t{1} << 62;
// A non-negative real count (possibly +inf or NaN from an extreme input) as an int64,
// saturated at kSaturatedCount.
inline std::int64_t saturated_count(double n) {
    return n >= 0.0 && n < static_cast<double>(kSaturatedCount)
               ? static_cast<std::int64_t>(n)
               : kSaturatedCount;
}

// Checks the options every mesher shares. Their ranges are preconditions (InternalError;
// check_parameters refuses a job's): a degree in [0, kMaxDegree], max_edge and
// target_elements not negative and not both given. What depends on the caller throws
// InputError: a target above `max_elements` (JobField::kTargetElements), an empty
// scene ("scene", "/surfaces").
void check_mesh_options(const Scene& scene, int degree, double max_edge,
                        std::int64_t target_elements, std::int64_t max_elements);

// Meshes every surface of a validated scene, with options as check_mesh_options takes
// them. Throws InputError(JobField::kMaxEdge or kTargetElements, reason) for a mesh
// over options.max_elements.
Mesh uniform_mesh(const Scene& scene, const UniformMeshOptions& options);

// A count for a message ("more than 4611686018427387904" when saturated), and a length
// with 6 significant digits (1e-08, not std::to_string's 0.000000).
std::string format_count(std::int64_t n);
std::string format_length(double length);

// The element count uniform_mesh would produce for an edge length h, without meshing
// (saturated at kSaturatedCount).
std::int64_t uniform_element_count(const Scene& scene, double h);

// The edge length and element count uniform_mesh would produce for `options`, without
// meshing (the options are not checked: call it for options uniform_mesh accepts).
struct UniformMeshSize {
    double max_edge = 0.0;
    std::int64_t elements = 0;
};
UniformMeshSize uniform_mesh_size(const Scene& scene, const UniformMeshOptions& options);

// Triangulation of one simple polygon (concave allowed) by ear clipping, choosing at
// each step the ear with the largest minimum angle. Returns vertex index triples,
// counter-clockwise about `normal`. Vertices collinear with both neighbours are skipped.
// About O(n log n) (a priority queue of ears, a grid for the ear test; triangulate.cpp):
// a 2,000-vertex polygon takes milliseconds.
std::vector<std::array<int, 3>> triangulate_polygon(const std::vector<Vec3>& vertices,
                                                    const Vec3& normal);

}  // namespace femrad
