// femrad — what the discontinuity segment finder hands the receiver triangulator.
#pragma once

#include <femrad/discontinuity.hpp>
#include <femrad/scene.hpp>

#include <glm/vec2.hpp>

#include <vector>

namespace femrad::detail {

using Vec2 = glm::dvec2;

// A surface's plane frame: x = o + s u + t v, (u, v, n) right-handed, so the polygon
// is counter-clockwise in (s, t) when seen from its front.
struct PlaneFrame {
    Vec3 o{0.0}, u{0.0}, v{0.0}, n{0.0};
    double d = 0.0;  // n · x on the plane
    std::vector<Vec2> polygon;
    double diameter = 0.0;
    Vec3 centroid{0.0};

    Vec2 to2(const Vec3& x) const;
    Vec3 to3(const Vec2& p) const { return o + p.x * u + p.y * v; }
    double distance(const Vec3& x) const;  // signed, positive in front
};
PlaneFrame plane_frame(const Surface& surface);

// +1 strictly inside the polygon, 0 within tol of its boundary, −1 outside.
int classify(const std::vector<Vec2>& polygon, const Vec2& p, double tol);

struct Segment2 {
    SegmentKind kind = SegmentKind::kD2;
    Vec2 a{0.0}, b{0.0};
    int emitter = -1, occluder = -1;
};

// Ray queries against every surface of a scene (both sides occlude).
class SceneRays {
  public:
    explicit SceneRays(const Scene& scene);
    // Does the open segment x → y cross a surface, other than within `skip` of x, of y
    // or of `graze` (the point where a shadow ray touches its occluder's edge)?
    bool blocked(const Vec3& x, const Vec3& y, const Vec3& graze, double skip) const;
    // The surface whose front the ray x + t dir (t > t_min) hits first, or −1 (nothing
    // or a back face first).
    int first_front(const Vec3& x, const Vec3& dir, double t_min) const;
    const PlaneFrame& frame(int s) const { return m_frames[static_cast<size_t>(s)]; }
    double tolerance() const { return m_tol; }

  private:
    std::vector<PlaneFrame> m_frames;
    double m_tol = 0.0;  // plane tolerance, a fraction of the scene's diagonal
};

// The kept segments of every receiver, in its plane frame (rays.frame(r)).
std::vector<std::vector<Segment2>> receiver_segments(const Scene& scene,
                                                     const SceneRays& rays,
                                                     const DiscontinuityOptions& options,
                                                     DiscontinuityStats& stats);

}  // namespace femrad::detail
