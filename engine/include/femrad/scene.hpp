// femrad — the scene model: planar one-sided polygons with constant emission and
// reflectance, as in Troutman & Max 1993 §3.1 ("E and ρ constant across each surface").
#pragma once

#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace femrad {

using Vec3 = glm::dvec3;
using Rgb = std::array<double, 3>;

// Rec. 709 luminance Y = 0.2126 R + 0.7152 G + 0.0722 B: the one number per colour the
// metrics, the warnings and the discontinuity mesher's emitter test use.
inline double luminance(const Rgb& c) {
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
}

// One input surface s: a simple planar polygon (convex or concave, no holes). Its front
// side, the only side that emits, reflects and receives, is given by the right-hand rule
// on the vertex order.
struct Surface {
    std::string name;                // optional; "" when not given
    std::vector<Vec3> vertices;      // ≥ 3, coplanar, not self-intersecting
    Rgb emission{0.0, 0.0, 0.0};     // E_s, radiosity units (W/m² or the scene's), ≥ 0
    Rgb reflectance{0.0, 0.0, 0.0};  // ρ_s in [0, 1)

    friend bool operator==(const Surface&, const Surface&) = default;
};

// An optional pinhole camera for previews.
struct Camera {
    Vec3 position{0.0, 0.0, 0.0};
    Vec3 look_at{0.0, 0.0, -1.0};
    Vec3 up{0.0, 1.0, 0.0};
    double fov_y_degrees = 40.0;  // vertical field of view, in (0, 180)
    int width = 512;
    int height = 512;

    friend bool operator==(const Camera&, const Camera&) = default;
};

struct Scene {
    std::string name;
    std::vector<Surface> surfaces;
    std::optional<Camera> camera;

    friend bool operator==(const Scene&, const Scene&) = default;
};

// Geometric facts about one polygon, computed by `polygon_frame`.
struct PolygonFrame {
    Vec3 normal{0.0};    // unit front normal (Newell's method, right-hand rule)
    Vec3 centroid{0.0};  // area centroid
    double area = 0.0;
    double diameter = 0.0;            // largest vertex-to-vertex distance
    double max_plane_distance = 0.0;  // largest vertex distance from the fitted plane
};

// Newell normal, area, centroid and planarity of a polygon (any vertex count ≥ 3).
PolygonFrame polygon_frame(const std::vector<Vec3>& vertices);

// The scene's axis-aligned bounding box over all vertices (both corners 0 for a scene
// without vertices).
struct SceneBounds {
    Vec3 lo{0.0}, hi{0.0};
};
SceneBounds scene_bounds(const Scene& scene);

// The length of the diagonal of the scene's bounding box (0 for an empty scene): the
// scale that relative tolerances and default lengths refer to.
double scene_diagonal(const Scene& scene);

// The coordinates the engine works in: x' = (x − centre) · 2^−exponent. Every length
// the engine compares is relative to the scene's size, but squares and fourth powers of
// lengths (areas, squared distances, the cross products of the ear test) leave the double
// range for scenes beyond about 1e±75 units, and a scene far from the origin keeps only a
// few digits of its own size in each coordinate. So a scene is centred on its bounding
// box, and one whose extent lies outside [2^−64, 2^64] is also scaled by a power of two,
// which is exact: nothing about it changes but its units. Ordinary scenes keep their
// units (exponent 0), so the lengths in messages are the user's own. docs/scenes.md.
struct SceneFrame {
    Vec3 centre{0.0};
    int exponent = 0;

    double to_local(double length) const { return std::ldexp(length, -exponent); }
    double to_world(double length) const { return std::ldexp(length, exponent); }
    double area_to_world(double area) const { return std::ldexp(area, 2 * exponent); }
    Vec3 point_to_local(const Vec3& x) const {
        const Vec3 d = x - centre;
        return {to_local(d.x), to_local(d.y), to_local(d.z)};
    }
    Vec3 point_to_world(const Vec3& x) const {
        return Vec3{to_world(x.x), to_world(x.y), to_world(x.z)} + centre;
    }
};
constexpr int kFrameExponentLimit = 64;

// The frame of a scene. An identity-scaled frame about the origin for a scene with a
// non-finite coordinate (validate() names it); throws InputError at /surfaces when the
// scene's extent itself overflows the double range.
SceneFrame scene_frame(const Scene& scene);

// The frame of a bounding box with finite corners (the rule of scene_frame). Throws
// InputError at /surfaces when its extent overflows.
SceneFrame frame_of_bounds(const SceneBounds& bounds);

// The scene in a frame's coordinates (vertices, camera position and target).
Scene to_local(const Scene& scene, const SceneFrame& frame);

// Relative tolerances used by validation; documented in docs/scenes.md.
struct ValidationTolerances {
    double planarity = 1e-5;   // max plane distance / polygon diameter
    double min_area = 1e-10;   // polygon area / (scene bounding-box diagonal)²
    double coincident = 1e-9;  // vertex distance / polygon diameter
};

// Problems that do not stop a scene from being solved (e.g. no emitter: every
// radiosity is then exactly zero, which is a valid if dull answer).
struct SceneWarning {
    std::string pointer;
    std::string message;
};

// Checks every rule of docs/scenes.md and throws InputError("scene", pointer, reason)
// at the first violation. Returns the warnings.
std::vector<SceneWarning> validate(const Scene& scene,
                                   const ValidationTolerances& tol = {});

// Built-in scenes (engine/src/scenes.cpp): cornell, fig1, furnace, plates,
// perpendicular. Each is documented in docs/scenes.md.
struct BuiltinSceneInfo {
    std::string name;
    std::string units;
    std::string description;
};
const std::vector<BuiltinSceneInfo>& builtin_scenes();
// Throws InputError("scene", "", ...) for an unknown name.
Scene builtin_scene(const std::string& name);

}  // namespace femrad
