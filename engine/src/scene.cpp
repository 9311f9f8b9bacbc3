// femrad — polygon geometry and scene validation (docs/scenes.md, "Validation rules").
//
// A surface must be a simple planar polygon with constant E and ρ, as Troutman & Max
// 1993 §3.1 assume; everything the later stages (mesher, hemicube, assembly) rely on
// about a surface is checked here, once, with a JSON pointer to the offending value.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <glm/common.hpp>
#include <glm/geometric.hpp>
#include <glm/vec2.hpp>

#include "femrad/error.hpp"
#include "femrad/mesher.hpp"
#include "femrad/scene.hpp"
#include "format.hpp"

namespace femrad {
namespace {

// Largest accepted preview width or height, in pixels: keeps a typo (or a hostile job)
// from asking for a multi-gigabyte framebuffer.
constexpr int kMaxImageSide = 16384;

// Smallest accepted sine of the angle between the camera's up vector and its view
// direction (1e-6 rad ≈ 5.7e-5°); below it the image's roll is undefined.
constexpr double kMinUpSine = 1e-6;

// An input value as the user gave it (detail::shortest).
std::string fmt(double x) {
    return detail::shortest(x);
}

// A derived quantity (distance, area, tolerance) to 6 significant digits.
std::string approx(double x) {
    char buf[32];
    const auto res =
        std::to_chars(buf, buf + sizeof buf, x, std::chars_format::general, 6);
    return std::string(buf, res.ptr);
}

std::string index_pointer(std::size_t i) {
    return "/surfaces/" + std::to_string(i);
}

[[noreturn]] void fail(const std::string& pointer, const std::string& reason) {
    throw InputError("scene", pointer, reason);
}

void check_finite(double x, const std::string& pointer) {
    if (!std::isfinite(x))
        fail(pointer, fmt(x) + " is not a finite number");
}

void check_finite(const Vec3& v, const std::string& pointer) {
    for (int c = 0; c < 3; ++c)
        check_finite(v[c], pointer + "/" + std::to_string(c));
}

double distance_point_segment(const glm::dvec2& p, const glm::dvec2& a,
                              const glm::dvec2& b) {
    const glm::dvec2 ab = b - a;
    const double len2 = glm::dot(ab, ab);
    const double t = len2 > 0.0 ? std::clamp(glm::dot(p - a, ab) / len2, 0.0, 1.0) : 0.0;
    return glm::length(p - (a + t * ab));
}

double cross2(const glm::dvec2& a, const glm::dvec2& b) {
    return a.x * b.y - a.y * b.x;
}

// Whether the closed segments ab and cd share a point, counting as shared any endpoint
// within `eps` of the other segment.
bool segments_meet(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& c,
                   const glm::dvec2& d, double eps) {
    if (distance_point_segment(a, c, d) <= eps ||
        distance_point_segment(b, c, d) <= eps ||
        distance_point_segment(c, a, b) <= eps || distance_point_segment(d, a, b) <= eps)
        return true;
    // No endpoint lies on the other segment: only a proper crossing remains.
    const double d1 = cross2(b - a, c - a), d2 = cross2(b - a, d - a);
    const double d3 = cross2(d - c, a - c), d4 = cross2(d - c, b - c);
    return d1 * d2 < 0.0 && d3 * d4 < 0.0;
}

// Geometry rules for surface i (its numbers are already known to be finite).
void validate_polygon(const Surface& s, std::size_t i, double scene_diagonal,
                      const ValidationTolerances& tol, const SceneFrame& frame_of_scene) {
    // Lengths are printed in the scene's own units.
    const auto length = [&](double x) { return approx(frame_of_scene.to_world(x)); };
    const std::vector<Vec3>& v = s.vertices;
    const std::size_t n = v.size();
    const std::string ptr = index_pointer(i) + "/vertices";
    const PolygonFrame frame = polygon_frame(v);

    // Repeated vertices: any two closer than coincident × diameter.
    const double coincident = tol.coincident * frame.diameter;
    for (std::size_t k = 1; k < n; ++k)
        for (std::size_t j = 0; j < k; ++j) {
            const double d = glm::distance(v[j], v[k]);
            if (d <= coincident)
                fail(ptr + "/" + std::to_string(k),
                     "vertex " + std::to_string(k) + " repeats vertex " +
                         std::to_string(j) + " (distance " + length(d) + ", tolerance " +
                         fmt(tol.coincident) + " x diameter " + length(frame.diameter) +
                         ")");
        }

    // Collinear: every vertex within coincident × diameter of the line through the two
    // vertices farthest apart.
    std::size_t a = 0, b = 1;
    for (std::size_t k = 0; k < n; ++k)
        for (std::size_t j = k + 1; j < n; ++j)
            if (glm::distance(v[k], v[j]) > glm::distance(v[a], v[b]))
                a = k, b = j;
    const Vec3 axis = glm::normalize(v[b] - v[a]);
    double off_line = 0.0;
    for (const Vec3& p : v) {
        const Vec3 r = p - v[a];
        off_line = std::max(off_line, glm::length(r - glm::dot(r, axis) * axis));
    }
    if (off_line <= coincident)
        fail(ptr, "all " + std::to_string(n) +
                      " vertices are collinear: the polygon has " + "no area");

    // Area relative to the scene's size.
    const double relative_area = frame.area / (scene_diagonal * scene_diagonal);
    if (!(relative_area >= tol.min_area))
        fail(ptr, "the polygon's area " +
                      approx(frame_of_scene.area_to_world(frame.area)) +
                      " is too small: area / (scene bounding-box diagonal)^2 = " +
                      approx(relative_area) + " < " + fmt(tol.min_area));

    // Planarity: the worst vertex's distance from the plane through the centroid.
    const double flat = tol.planarity * frame.diameter;
    std::size_t worst = 0;
    double worst_distance = -1.0;
    for (std::size_t k = 0; k < n; ++k) {
        const double d = std::abs(glm::dot(v[k] - frame.centroid, frame.normal));
        if (d > worst_distance)
            worst = k, worst_distance = d;
    }
    if (worst_distance > flat)
        fail(ptr + "/" + std::to_string(worst),
             "vertex " + std::to_string(worst) + " lies " + length(worst_distance) +
                 " off the polygon's plane; the tolerance is " + fmt(tol.planarity) +
                 " x diameter " + length(frame.diameter) + " = " + length(flat));

    // Self-intersection: project onto the polygon's plane and test every pair of
    // non-adjacent edges; edge k runs from vertex k to vertex k+1 (mod n).
    const Vec3 helper = std::abs(frame.normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 u = glm::normalize(glm::cross(helper, frame.normal));
    const Vec3 w = glm::cross(frame.normal, u);
    std::vector<glm::dvec2> q(n);
    for (std::size_t k = 0; k < n; ++k)
        q[k] = {glm::dot(v[k] - frame.centroid, u), glm::dot(v[k] - frame.centroid, w)};
    for (std::size_t e = 0; e < n; ++e)
        for (std::size_t f = e + 2; f < n; ++f) {
            if (e == 0 && f == n - 1)
                continue;  // adjacent through vertex 0
            if (segments_meet(q[e], q[e + 1], q[f], q[(f + 1) % n], coincident))
                fail(ptr, "edge " + std::to_string(e) + " (vertex " + std::to_string(e) +
                              " to " + std::to_string(e + 1) + ") and edge " +
                              std::to_string(f) + " (vertex " + std::to_string(f) +
                              " to " + std::to_string((f + 1) % n) +
                              ") intersect: the polygon is not simple");
        }
}

void validate_camera(const Camera& cam, double scene_diagonal,
                     const ValidationTolerances& tol, const SceneFrame& frame_of_scene) {
    check_finite(cam.position, "/camera/position");
    check_finite(cam.look_at, "/camera/look_at");
    check_finite(cam.up, "/camera/up");
    check_finite(cam.fov_y_degrees, "/camera/fov_y");
    if (!(cam.fov_y_degrees > 0.0 && cam.fov_y_degrees < 180.0))
        fail("/camera/fov_y", fmt(cam.fov_y_degrees) + " is not in (0, 180) degrees");
    const auto check_side = [](int side, const std::string& pointer) {
        if (side <= 0)
            fail(pointer, std::to_string(side) + " is not a positive integer");
        if (side > kMaxImageSide)
            fail(pointer, std::to_string(side) + " is larger than the maximum " +
                              std::to_string(kMaxImageSide) + " pixels");
    };
    check_side(cam.width, "/camera/width");
    check_side(cam.height, "/camera/height");

    const Vec3 view = cam.look_at - cam.position;
    const double view_length = glm::length(view);
    if (view_length <= tol.coincident * scene_diagonal)
        fail("/camera/look_at", "look_at coincides with position (distance " +
                                    approx(frame_of_scene.to_world(view_length)) +
                                    "): the view direction is undefined");
    const double up_length = glm::length(cam.up);
    if (up_length == 0.0)
        fail("/camera/up", "up is the zero vector");
    const double sine = glm::length(glm::cross(view / view_length, cam.up / up_length));
    if (sine < kMinUpSine)
        fail("/camera/up", "up is parallel to the view direction (sine of the angle " +
                               approx(sine) + " < " + fmt(kMinUpSine) + ")");
}

// Pairs of surfaces that no solve can get right [docs/scenes.md, "Surfaces too close"].
constexpr double kParallelCos = 1e-9;  // 1 − |cos| of the normals: parallel planes
constexpr double kThinGap = 1e-6;      // a gap below this × the diagonal is too thin
constexpr double kMinOverlap = 1e-6;   // overlap / the smaller area that counts
// Surfaces facing each other closer than this (× the diagonal) are coincident up to the
// rounding of their coordinates: a two-sided wall as an exporter writes it.
constexpr double kCoincident = 1e-12;
// Above this many triangle pairs the overlap is not measured but assumed.
constexpr std::size_t kMaxClipPairs = 100'000;

using Poly2 = std::vector<glm::dvec2>;

double signed_area(const Poly2& p) {
    double a = 0.0;
    for (std::size_t k = 0, l = p.size() - 1; k < p.size(); l = k++)
        a += cross2(p[l], p[k]);
    return 0.5 * a;
}

// The part of convex polygon `subject` inside the counter-clockwise triangle `clip`
// (Sutherland–Hodgman).
Poly2 clip_to_triangle(Poly2 subject, const std::array<glm::dvec2, 3>& clip) {
    for (int k = 0; k < 3 && !subject.empty(); ++k) {
        const glm::dvec2 a = clip[k], b = clip[(k + 1) % 3];
        const auto side = [&](const glm::dvec2& p) { return cross2(b - a, p - a); };
        Poly2 out;
        for (std::size_t i = 0; i < subject.size(); ++i) {
            const glm::dvec2 p = subject[i], q = subject[(i + 1) % subject.size()];
            const double sp = side(p), sq = side(q);
            if (sp >= 0.0)
                out.push_back(p);
            if ((sp >= 0.0) != (sq >= 0.0))
                out.push_back(p + (sp / (sp - sq)) * (q - p));
        }
        subject = std::move(out);
    }
    return subject.size() < 3 ? Poly2{} : subject;
}

// The counter-clockwise triangles of a polygon in 2D coordinates.
std::vector<std::array<glm::dvec2, 3>> triangles_2d(const std::vector<Vec3>& v,
                                                    const Vec3& normal, const Vec3& o,
                                                    const Vec3& u, const Vec3& w) {
    std::vector<std::array<glm::dvec2, 3>> out;
    for (const auto& t : triangulate_polygon(v, normal)) {
        std::array<glm::dvec2, 3> q;
        for (int k = 0; k < 3; ++k)
            q[k] = {glm::dot(v[t[k]] - o, u), glm::dot(v[t[k]] - o, w)};
        if (cross2(q[1] - q[0], q[2] - q[0]) < 0.0)
            std::swap(q[1], q[2]);
        out.push_back(q);
    }
    return out;
}

// Area of the overlap of surfaces a and b projected on a's plane (frame fa), or
// +inf when it is too costly to measure.
double overlap_area(const Surface& a, const PolygonFrame& fa, const Surface& b,
                    const PolygonFrame& fb) {
    const Vec3 helper = std::abs(fa.normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 u = glm::normalize(glm::cross(helper, fa.normal));
    const Vec3 w = glm::cross(fa.normal, u);
    const auto ta = triangles_2d(a.vertices, fa.normal, fa.centroid, u, w);
    const auto tb = triangles_2d(b.vertices, fb.normal, fa.centroid, u, w);
    if (ta.size() * tb.size() > kMaxClipPairs)
        return std::numeric_limits<double>::infinity();
    double area = 0.0;
    for (const auto& x : ta)
        for (const auto& y : tb)
            area += std::abs(signed_area(clip_to_triangle({x[0], x[1], x[2]}, y)));
    return area;
}

// Warnings for pairs of surfaces in (nearly) one plane that overlap. Facing the same
// way, a point of the overlap is seen on either as rounding decides, and both send light
// from it. Facing each other across a gap below kThinGap of the scene, the hemicube
// cannot resolve the gap, and below 1e-9 of the scene (its kCoplanarDistance) it takes
// the two for one two-sided wall. Back to back, or coincident to rounding, is a
// two-sided wall, which is fine. Candidate pairs come from a sweep over the surfaces'
// bounding boxes, so a scene of many surfaces costs little more than its close pairs.
void close_surface_warnings(const Scene& scene, double diagonal,
                            std::vector<SceneWarning>& warnings) {
    const std::size_t n = scene.surfaces.size();
    const double eps = kThinGap * diagonal;
    std::vector<PolygonFrame> frames(n);
    std::vector<SceneBounds> boxes(n);
    std::vector<std::size_t> order(n);
    for (std::size_t i = 0; i < n; ++i) {
        frames[i] = polygon_frame(scene.surfaces[i].vertices);
        const std::vector<Vec3>& v = scene.surfaces[i].vertices;
        boxes[i].lo = boxes[i].hi = v[0];
        for (const Vec3& p : v)
            boxes[i].lo = glm::min(boxes[i].lo, p),
            boxes[i].hi = glm::max(boxes[i].hi, p);
        boxes[i].lo -= Vec3(eps);
        boxes[i].hi += Vec3(eps);
        order[i] = i;
    }
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return boxes[a].lo.x < boxes[b].lo.x;
    });
    const auto name = [&](std::size_t i) {
        const std::string& nm = scene.surfaces[i].name;
        return index_pointer(i) + (nm.empty() ? "" : " ('" + nm + "')");
    };
    std::vector<std::size_t> active;
    std::vector<std::pair<std::size_t, std::size_t>> pairs;
    for (std::size_t k : order) {
        std::erase_if(active,
                      [&](std::size_t a) { return boxes[a].hi.x < boxes[k].lo.x; });
        for (std::size_t a : active)
            if (boxes[a].lo.y <= boxes[k].hi.y && boxes[k].lo.y <= boxes[a].hi.y &&
                boxes[a].lo.z <= boxes[k].hi.z && boxes[k].lo.z <= boxes[a].hi.z)
                pairs.emplace_back(std::min(a, k), std::max(a, k));
        active.push_back(k);
    }
    std::sort(pairs.begin(), pairs.end());
    for (const auto& [i, j] : pairs) {
        const PolygonFrame &fi = frames[i], &fj = frames[j];
        const double c = glm::dot(fi.normal, fj.normal);
        if (std::abs(c) < 1.0 - kParallelCos)
            continue;
        // j's vertices above i's plane.
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (const Vec3& v : scene.surfaces[j].vertices) {
            const double d = glm::dot(v - fi.centroid, fi.normal);
            lo = std::min(lo, d);
            hi = std::max(hi, d);
        }
        if (lo > eps || hi < -eps)
            continue;
        const bool same_way = c > 0.0;
        const double gap = 0.5 * (lo + hi);
        // Back to back, or coincident to rounding: a two-sided wall.
        if (!same_way && gap <= kCoincident * diagonal)
            continue;
        const double overlap = overlap_area(scene.surfaces[i], fi, scene.surfaces[j], fj);
        const double smaller = std::min(fi.area, fj.area);
        if (!(overlap > kMinOverlap * smaller))
            continue;
        std::string message;
        if (same_way)
            message = "overlaps " + name(i) + " in one plane, facing the same way" +
                      (std::isfinite(overlap)
                           ? " (" + approx(100.0 * std::min(overlap / smaller, 1.0)) +
                                 " % of the smaller)"
                           : "") +
                      ": a point there is seen on either surface as rounding decides, "
                      "and light leaves both; remove one or cut them apart";
        else
            message = "faces " + name(i) + " across a gap of " + approx(gap / diagonal) +
                      " of the scene's diagonal, thinner than the hemicube resolves "
                      "(below 1e-6 the two see each other wrongly, below 1e-9 they are "
                      "taken for one two-sided wall); close the gap (a two-sided wall "
                      "is two surfaces in one plane) or widen it";
        warnings.push_back({index_pointer(j), message});
    }
}

}  // namespace

PolygonFrame polygon_frame(const std::vector<Vec3>& vertices) {
    PolygonFrame frame;
    const std::size_t n = vertices.size();
    if (n == 0)
        return frame;
    const Vec3& o = vertices[0];

    // Newell's vector area, summed as a fan of triangles about vertex 0 (the same sum,
    // better conditioned far from the origin): N = ½ Σ (v_k − o) × (v_{k+1} − o).
    Vec3 vector_area(0.0);
    for (std::size_t k = 1; k + 1 < n; ++k)
        vector_area += 0.5 * glm::cross(vertices[k] - o, vertices[k + 1] - o);
    frame.area = glm::length(vector_area);

    if (frame.area > 0.0) {
        frame.normal = vector_area / frame.area;
        // Area centroid: fan triangles weighted by their signed area along the normal,
        // which stays exact for concave polygons.
        Vec3 weighted(0.0);
        double total = 0.0;
        for (std::size_t k = 1; k + 1 < n; ++k) {
            const double a =
                0.5 *
                glm::dot(glm::cross(vertices[k] - o, vertices[k + 1] - o), frame.normal);
            weighted += a * (o + vertices[k] + vertices[k + 1]) / 3.0;
            total += a;
        }
        frame.centroid = weighted / total;
    } else {
        // Degenerate: no plane; the vertex mean stands in for the centroid.
        for (const Vec3& p : vertices)
            frame.centroid += p;
        frame.centroid /= static_cast<double>(n);
    }

    for (std::size_t k = 0; k < n; ++k)
        for (std::size_t j = k + 1; j < n; ++j)
            frame.diameter =
                std::max(frame.diameter, glm::distance(vertices[k], vertices[j]));

    for (const Vec3& p : vertices)
        frame.max_plane_distance =
            std::max(frame.max_plane_distance,
                     std::abs(glm::dot(p - frame.centroid, frame.normal)));
    return frame;
}

std::vector<SceneWarning> validate(const Scene& scene, const ValidationTolerances& tol) {
    if (scene.surfaces.empty())
        fail("/surfaces", "the scene has no surfaces");

    // Pass 1, numbers: finiteness, vertex count, emission and reflectance ranges.
    bool any_emitter = false;
    for (std::size_t i = 0; i < scene.surfaces.size(); ++i) {
        const Surface& s = scene.surfaces[i];
        const std::string ptr = index_pointer(i);
        for (std::size_t k = 0; k < s.vertices.size(); ++k)
            check_finite(s.vertices[k], ptr + "/vertices/" + std::to_string(k));
        if (s.vertices.size() < 3)
            fail(ptr + "/vertices", "a polygon needs at least 3 vertices, got " +
                                        std::to_string(s.vertices.size()));
        for (int c = 0; c < 3; ++c) {
            const std::string p = ptr + "/emission/" + std::to_string(c);
            check_finite(s.emission[c], p);
            if (s.emission[c] < 0.0)
                fail(p, fmt(s.emission[c]) + " is negative");
            if (s.emission[c] > 0.0)
                any_emitter = true;
        }
        for (int c = 0; c < 3; ++c) {
            const std::string p = ptr + "/reflectance/" + std::to_string(c);
            check_finite(s.reflectance[c], p);
            if (!(s.reflectance[c] >= 0.0 && s.reflectance[c] < 1.0))
                fail(p, fmt(s.reflectance[c]) + " is not in [0, 1)");
        }
    }

    // The shapes are checked in the scene's frame (SceneFrame), so that no square of a
    // length leaves the double range; a scene of ordinary size is checked as it is.
    const SceneFrame frame = scene_frame(scene);
    std::optional<Scene> moved;
    if (scene.camera) {
        check_finite(scene.camera->position, "/camera/position");
        check_finite(scene.camera->look_at, "/camera/look_at");
        check_finite(scene.camera->up, "/camera/up");
    }
    if (frame.exponent != 0)
        moved = to_local(scene, frame);
    const Scene& local = moved ? *moved : scene;
    const double diagonal = scene_diagonal(local);

    // Pass 2, shapes.
    for (std::size_t i = 0; i < local.surfaces.size(); ++i)
        validate_polygon(local.surfaces[i], i, diagonal, tol, frame);

    // Pass 3, the camera.
    if (local.camera) {
        for (const auto& [point, pointer] :
             {std::pair{local.camera->position, "/camera/position"},
              std::pair{local.camera->look_at, "/camera/look_at"}})
            if (!std::isfinite(point.x) || !std::isfinite(point.y) ||
                !std::isfinite(point.z))
                fail(pointer,
                     "is more than the double range away from the scene in "
                     "units of the scene's size");
        validate_camera(*local.camera, diagonal, tol, frame);
    }

    std::vector<SceneWarning> warnings;
    close_surface_warnings(local, diagonal, warnings);
    if (!any_emitter)
        warnings.push_back(
            {"/surfaces", "no surface emits light: every radiosity is zero"});
    return warnings;
}

SceneFrame scene_frame(const Scene& scene) {
    SceneFrame frame;
    for (const Surface& s : scene.surfaces)
        for (const Vec3& p : s.vertices)
            if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
                return frame;
    return frame_of_bounds(scene_bounds(scene));
}

SceneFrame frame_of_bounds(const SceneBounds& b) {
    SceneFrame frame;
    frame.centre = 0.5 * b.lo + 0.5 * b.hi;
    const Vec3 size = b.hi - b.lo;
    const double extent = std::max({size.x, size.y, size.z});
    if (!std::isfinite(extent))
        fail("/surfaces",
             "the scene's extent overflows the double range (its bounding "
             "box spans more than 1.8e308 units)");
    if (extent > 0.0) {
        const int e = std::ilogb(extent);
        if (e < -kFrameExponentLimit || e >= kFrameExponentLimit)
            frame.exponent = e;
    }
    return frame;
}

Scene to_local(const Scene& scene, const SceneFrame& frame) {
    Scene local = scene;
    for (Surface& s : local.surfaces)
        for (Vec3& v : s.vertices)
            v = frame.point_to_local(v);
    if (local.camera) {
        local.camera->position = frame.point_to_local(local.camera->position);
        local.camera->look_at = frame.point_to_local(local.camera->look_at);
    }
    return local;
}

SceneBounds scene_bounds(const Scene& scene) {
    SceneBounds b;
    if (scene.surfaces.empty() || scene.surfaces[0].vertices.empty())
        return b;
    b.lo = b.hi = scene.surfaces[0].vertices[0];
    for (const Surface& s : scene.surfaces)
        for (const Vec3& p : s.vertices)
            b.lo = glm::min(b.lo, p), b.hi = glm::max(b.hi, p);
    return b;
}

double scene_diagonal(const Scene& scene) {
    const SceneBounds b = scene_bounds(scene);
    return glm::distance(b.lo, b.hi);
}

}  // namespace femrad
