// femrad — the discontinuity segments of a scene: contact lines (D0) and the shadow
// boundaries of area emitters (D1, D2) on every receiver [TM93, §3.2;
// docs/equations.md, "Convergence to expect": without them the error falls only as
// h^1.5 (D1) or h^0.5 (D0)].
//
// Shadow boundaries. A vertex–edge event of emitter e and occluder o is the critical
// surface swept by the rays from a point X(t) through a point Y(t), continued beyond Y:
//   VE: X an emitter vertex, Y(t) on an occluder edge;
//   EV: Y an occluder vertex, X(t) on an emitter edge.
// With d(·) the signed distance from the receiver's plane, the ray meets the plane at
//   P(t) = (d(X) Y − d(Y) X) / (d(X) − d(Y)),
// beyond Y when d(X) > d(Y) > 0. Because one of X, Y is fixed, the numerator H(t) and
// the denominator w(t) are both linear in t, so P(t) is a projective image of the edge:
// a straight segment, and "P(t) lies left of a receiver edge" is a linear inequality in
// t (w > 0). The segment is clipped to the receiver polygon in t exactly, with no point
// at infinity ever formed. It is then kept only where the occluder really casts it: the
// ray X(t) → P(t) must reach P untouched except where it grazes the occluder's edge at
// Y(t) (a non-silhouette edge fails this, as its ray runs through the solid). The
// event is D1 when an emitter edge at X (VE) or an occluder edge at Y (EV) lies in the
// critical plane (an edge–edge event: the value's first derivative jumps), D2 otherwise.
//
// Contact lines. Where a surface s touches or pierces the receiver's plane from its
// front, the intersection of s with the plane, clipped to the receiver, is a D0 line.
// Lines on the receiver's own boundary (a wall meeting the floor at its edge) are not
// kept: the receiver's boundary is already a C−1 edge of the mesh.
#include "discontinuity_internal.hpp"

#include <femrad/analytic.hpp>
#include <femrad/error.hpp>
#include <femrad/names.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

namespace femrad {

namespace detail {
namespace {

// Plane tolerance relative to the scene's diagonal: well above rounding, below the
// scene's planarity tolerance's effect on any contact (docs/scenes.md).
constexpr double kPlaneTolerance = 1e-7;
// Relative (to the receiver's diameter) distance under which two lines are one, two
// points are one, and a point lies on a segment.
constexpr double kSnapTolerance = 1e-6;
// A shadow segment that runs within this fraction of the receiver's diameter of a
// longer segment, end to end, is merged into it: the two lines would only force a strip
// of slivers between them, far finer than any element edge.
constexpr double kNearTolerance = 1e-3;
// Segments shorter than this fraction of the receiver's diameter are not kept.
constexpr double kTinySegment = 1e-5;
// Samples of the occlusion test along a segment, and bisection steps at a change.
constexpr int kVisibilitySamples = 17;
constexpr int kBisections = 40;

double cross(const Vec2& a, const Vec2& b) {
    return a.x * b.y - a.y * b.x;
}

double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
    const Vec2 ab = b - a;
    const double len2 = glm::dot(ab, ab);
    const double t = len2 > 0.0 ? std::clamp(glm::dot(p - a, ab) / len2, 0.0, 1.0) : 0.0;
    return glm::length(p - (a + t * ab));
}

}  // namespace

Vec2 PlaneFrame::to2(const Vec3& x) const {
    const Vec3 r = x - o;
    return {glm::dot(r, u), glm::dot(r, v)};
}

double PlaneFrame::distance(const Vec3& x) const {
    return glm::dot(n, x) - d;
}

PlaneFrame plane_frame(const Surface& surface) {
    const PolygonFrame pf = polygon_frame(surface.vertices);
    PlaneFrame f;
    f.n = pf.normal;
    f.centroid = pf.centroid;
    f.diameter = pf.diameter;
    f.o = surface.vertices[0] - glm::dot(surface.vertices[0] - pf.centroid, f.n) * f.n;
    // u along the polygon's first non-degenerate edge, projected into the plane.
    Vec3 u(0.0);
    for (size_t k = 1; k < surface.vertices.size() && glm::length(u) == 0.0; ++k) {
        const Vec3 e = surface.vertices[k] - surface.vertices[0];
        u = e - glm::dot(e, f.n) * f.n;
    }
    f.u = glm::normalize(u);
    f.v = glm::cross(f.n, f.u);
    f.d = glm::dot(f.n, pf.centroid);
    f.polygon.reserve(surface.vertices.size());
    for (const Vec3& x : surface.vertices)
        f.polygon.push_back(f.to2(x));
    return f;
}

int classify(const std::vector<Vec2>& polygon, const Vec2& p, double tol) {
    const size_t n = polygon.size();
    bool inside = false;
    for (size_t i = 0, j = n - 1; i < n; j = i++) {
        const Vec2 &a = polygon[j], &b = polygon[i];
        if (point_segment_distance(p, a, b) <= tol)
            return 0;
        if ((a.y > p.y) != (b.y > p.y) &&
            p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x))
            inside = !inside;
    }
    return inside ? 1 : -1;
}

SceneRays::SceneRays(const Scene& scene)
    : m_tol(kPlaneTolerance * scene_diagonal(scene)) {
    m_frames.reserve(scene.surfaces.size());
    for (const Surface& s : scene.surfaces)
        m_frames.push_back(plane_frame(s));
}

bool SceneRays::blocked(const Vec3& x, const Vec3& y, const Vec3& graze,
                        double skip) const {
    for (const PlaneFrame& f : m_frames) {
        const double dx = f.distance(x), dy = f.distance(y);
        if (!((dx > m_tol && dy < -m_tol) || (dx < -m_tol && dy > m_tol)))
            continue;  // does not cross this plane (or only touches it at an end)
        const Vec3 h = x + (dx / (dx - dy)) * (y - x);
        if (glm::distance(h, x) <= skip || glm::distance(h, y) <= skip ||
            glm::distance(h, graze) <= skip)
            continue;
        if (classify(f.polygon, f.to2(h), m_tol) > 0)
            return true;
    }
    return false;
}

int SceneRays::first_front(const Vec3& x, const Vec3& dir, double t_min) const {
    double best = std::numeric_limits<double>::infinity();
    int hit = -1;
    bool front = false;
    for (size_t s = 0; s < m_frames.size(); ++s) {
        const PlaneFrame& f = m_frames[s];
        const double denom = glm::dot(f.n, dir);
        if (std::abs(denom) < 1e-12)
            continue;
        const double t = -f.distance(x) / denom;
        if (!(t > t_min) || t >= best)
            continue;
        if (classify(f.polygon, f.to2(x + t * dir), 0.0) < 0)
            continue;
        best = t;
        hit = static_cast<int>(s);
        front = denom < 0.0;  // the ray arrives against the normal: the front side
    }
    return front ? hit : -1;
}

namespace {

// A linear function c0 + c1 t.
struct Linear {
    double c0 = 0.0, c1 = 0.0;
    double operator()(double t) const { return c0 + c1 * t; }
};
Linear linear_through(double at0, double at1) {
    return {at0, at1 - at0};
}

// Shrinks [lo, hi] to where f(t) ≥ 0.
void restrict_to(const Linear& f, double& lo, double& hi) {
    if (f.c1 == 0.0) {
        if (f.c0 < 0.0)
            hi = lo - 1.0;
        return;
    }
    const double root = -f.c0 / f.c1;
    if (f.c1 > 0.0)
        lo = std::max(lo, root);
    else
        hi = std::min(hi, root);
}

// Cuts [lo, hi] at every t where a point of the line through 2D homogeneous points
// (h(t), w(t)) crosses a polygon edge's line, and returns the pieces whose midpoint is
// inside (+1) or on the boundary (0) of the polygon, with that class.
struct Piece {
    double t0, t1;
    int where;
};
template <class PointAt>
std::vector<Piece> clip_to_polygon(const std::vector<Vec2>& poly, double lo, double hi,
                                   const std::vector<double>& cuts_in, PointAt point_at,
                                   double tol) {
    std::vector<double> cuts{lo, hi};
    for (double t : cuts_in)
        if (t > lo && t < hi)
            cuts.push_back(t);
    std::sort(cuts.begin(), cuts.end());
    std::vector<Piece> out;
    for (size_t k = 0; k + 1 < cuts.size(); ++k) {
        const double a = cuts[k], b = cuts[k + 1];
        if (b - a <= 1e-14 * (hi - lo))
            continue;
        const int where = classify(poly, point_at(0.5 * (a + b)), tol);
        if (where < 0)
            continue;
        if (!out.empty() && out.back().where == where && out.back().t1 == a)
            out.back().t1 = b;
        else
            out.push_back({a, b, where});
    }
    return out;
}

// The finder for one scene.
class Finder {
  public:
    Finder(const Scene& scene, const SceneRays& rays, const DiscontinuityOptions& options,
           DiscontinuityStats& stats)
        : m_scene(scene),
          m_rays(rays),
          m_options(options),
          m_stats(stats),
          m_tol(rays.tolerance()) {}

    std::vector<Segment2> receiver(int r) {
        m_out.clear();
        const Surface& R = m_scene.surfaces[static_cast<size_t>(r)];
        if (std::max({R.reflectance[0], R.reflectance[1], R.reflectance[2]}) <= 0.0)
            return {};  // B = E on a black surface: nothing to resolve
        m_r = r;
        m_frame = &m_rays.frame(r);
        m_snap = kSnapTolerance * m_frame->diameter;
        contacts();
        shadows();
        return std::move(m_out);
    }

  private:
    void add(SegmentKind kind, const Vec2& a, const Vec2& b, int emitter, int occluder) {
        m_out.push_back({kind, a, b, emitter, occluder});
    }
    DiscontinuityStats::Kind& kind_stats(SegmentKind k) {
        return m_stats.kinds[static_cast<size_t>(k)];
    }

    // D0: the surfaces touching or piercing the receiver from its front.
    void contacts() {
        const PlaneFrame& F = *m_frame;
        for (size_t s = 0; s < m_scene.surfaces.size(); ++s) {
            if (static_cast<int>(s) == m_r)
                continue;
            const std::vector<Vec3>& V = m_scene.surfaces[s].vertices;
            std::vector<double> d(V.size());
            double dmin = std::numeric_limits<double>::infinity(), dmax = -dmin;
            for (size_t i = 0; i < V.size(); ++i) {
                d[i] = F.distance(V[i]);
                dmin = std::min(dmin, d[i]);
                dmax = std::max(dmax, d[i]);
            }
            if (dmax <= m_tol || dmin > m_tol)
                continue;  // behind, coplanar, or clear of the plane
            // Points of s on the plane: vertices on it and edge crossings.
            std::vector<Vec3> pts;
            for (size_t i = 0; i < V.size(); ++i) {
                const size_t j = (i + 1) % V.size();
                if (std::abs(d[i]) <= m_tol)
                    pts.push_back(V[i] - d[i] * F.n);
                if ((d[i] > m_tol && d[j] < -m_tol) || (d[i] < -m_tol && d[j] > m_tol))
                    pts.push_back(V[i] + (d[i] / (d[i] - d[j])) * (V[j] - V[i]));
            }
            if (pts.size() < 2)
                continue;
            const PlaneFrame& S = m_rays.frame(static_cast<int>(s));
            Vec3 dir = glm::cross(S.n, F.n);
            if (glm::length(dir) < 1e-12)
                continue;
            dir = glm::normalize(dir);
            std::sort(pts.begin(), pts.end(), [&](const Vec3& a, const Vec3& b) {
                return glm::dot(a, dir) < glm::dot(b, dir);
            });
            for (size_t k = 0; k + 1 < pts.size(); ++k) {
                const Vec3 a = pts[k], b = pts[k + 1];
                if (glm::distance(a, b) <= m_snap)
                    continue;
                if (classify(S.polygon, S.to2(0.5 * (a + b)), m_tol) < 0)
                    continue;  // a gap of a concave s
                clip_contact(F.to2(a), F.to2(b), static_cast<int>(s));
            }
        }
    }

    void clip_contact(const Vec2& a, const Vec2& b, int s) {
        const PlaneFrame& F = *m_frame;
        const auto& poly = F.polygon;
        std::vector<double> cuts;
        const Vec2 ab = b - a;
        // cross(e, a + t ab − q) = 0 ⇔ t = cross(e, q − a) / cross(e, ab).
        for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
            const Vec2 e = poly[i] - poly[j];
            const double den = cross(e, ab);
            if (den != 0.0)
                cuts.push_back(cross(e, poly[j] - a) / den);
        }
        const auto pieces = clip_to_polygon(
            poly, 0.0, 1.0, cuts, [&](double t) { return a + t * ab; }, m_snap);
        if (pieces.empty())
            return;
        auto& ks = kind_stats(SegmentKind::kD0);
        ++ks.found;
        bool any = false;
        for (const Piece& p : pieces)
            if (p.where > 0) {
                add(SegmentKind::kD0, a + p.t0 * ab, a + p.t1 * ab, -1, s);
                any = true;
            }
        if (!any)
            ++ks.boundary;
    }

    // The emitters whose light on this receiver is not negligible.
    std::vector<int> emitters() {
        const Surface& R = m_scene.surfaces[static_cast<size_t>(m_r)];
        const PlaneFrame& F = *m_frame;
        std::vector<Vec3> probes{F.centroid};
        const size_t n = R.vertices.size();
        for (size_t i = 0; i < n; ++i) {
            const Vec3& a = R.vertices[i];
            const Vec3& b = R.vertices[(i + 1) % n];
            // Nudged inwards so that a probe is never in an emitter's plane by accident.
            probes.push_back(a + 1e-6 * (F.centroid - a));
            probes.push_back(0.5 * (a + b) + 1e-6 * (F.centroid - 0.5 * (a + b)));
        }
        std::vector<std::pair<int, double>> found;
        double strongest = 0.0;
        for (size_t e = 0; e < m_scene.surfaces.size(); ++e) {
            const Surface& E = m_scene.surfaces[e];
            const double y = luminance(E.emission);
            if (static_cast<int>(e) == m_r || !(y > 0.0))
                continue;
            ++m_stats.emitter_receiver_pairs;
            double f = 0.0;
            for (const Vec3& x : probes)
                f = std::max(f, point_polygon_form_factor(x, F.n, E.vertices));
            found.emplace_back(static_cast<int>(e), y * f);
            strongest = std::max(strongest, y * f);
        }
        std::vector<int> out;
        for (const auto& [e, c] : found) {
            if (c > 0.0 && c >= m_options.negligible_emitter * strongest)
                out.push_back(e);
            else
                ++m_stats.negligible_pairs;
        }
        return out;
    }

    void shadows() {
        for (int e : emitters()) {
            const std::vector<Vec3>& EV =
                m_scene.surfaces[static_cast<size_t>(e)].vertices;
            const PlaneFrame& Ef = m_rays.frame(e);
            for (size_t o = 0; o < m_scene.surfaces.size(); ++o) {
                if (static_cast<int>(o) == e || static_cast<int>(o) == m_r)
                    continue;
                const std::vector<Vec3>& OV = m_scene.surfaces[o].vertices;
                // The occluder must reach in front of both the receiver and the emitter.
                bool front_r = false, front_e = false;
                for (const Vec3& y : OV) {
                    front_r |= m_frame->distance(y) > m_tol;
                    front_e |= Ef.distance(y) > m_tol;
                }
                if (!front_r || !front_e)
                    continue;
                const size_t ne = EV.size(), no = OV.size();
                // VE: emitter vertex i, occluder edge (j, j + 1).
                for (size_t i = 0; i < ne; ++i)
                    for (size_t j = 0; j < no; ++j) {
                        const Vec3 &X = EV[i], &A = OV[j], &B = OV[(j + 1) % no];
                        const Vec3 m = glm::cross(A - X, B - X);
                        const bool d1 = coplanar(m, EV[(i + 1) % ne] - X) ||
                                        coplanar(m, EV[(i + ne - 1) % ne] - X);
                        event(X, X, A, B, d1, e, static_cast<int>(o), Ef,
                              incident_normals(A, B));
                    }
                // EV: occluder vertex j, emitter edge (i, i + 1).
                for (size_t j = 0; j < no; ++j)
                    for (size_t i = 0; i < ne; ++i) {
                        const Vec3 &Y = OV[j], &C = EV[i], &D = EV[(i + 1) % ne];
                        const Vec3 m = glm::cross(C - Y, D - Y);
                        const bool d1 = coplanar(m, OV[(j + 1) % no] - Y) ||
                                        coplanar(m, OV[(j + no - 1) % no] - Y);
                        event(C, D, Y, Y, d1, e, static_cast<int>(o), Ef,
                              incident_normals(Y, Y));
                    }
            }
        }
    }

    // The front normals of the surfaces whose boundary runs through both a and b (an
    // occluder edge, or a vertex when a = b).
    std::vector<Vec3> incident_normals(const Vec3& a, const Vec3& b) const {
        std::vector<Vec3> out;
        for (size_t s = 0; s < m_scene.surfaces.size(); ++s) {
            const PlaneFrame& f = m_rays.frame(static_cast<int>(s));
            if (std::abs(f.distance(a)) > m_tol || std::abs(f.distance(b)) > m_tol)
                continue;
            if (classify(f.polygon, f.to2(a), m_tol) == 0 &&
                classify(f.polygon, f.to2(b), m_tol) == 0 &&
                classify(f.polygon, f.to2(0.5 * (a + b)), m_tol) == 0)
                out.push_back(f.n);
        }
        return out;
    }

    static bool coplanar(const Vec3& plane_normal, const Vec3& edge) {
        const double scale = glm::length(plane_normal) * glm::length(edge);
        return scale > 0.0 && std::abs(glm::dot(plane_normal, edge)) <= 1e-9 * scale;
    }

    // The critical surface of rays from X(t) = X0 + t (X1 − X0) through Y(t) = Y0 +
    // t (Y1 − Y0), t ∈ [0, 1], one of the two fixed.
    void event(const Vec3& X0, const Vec3& X1, const Vec3& Y0, const Vec3& Y1, bool d1,
               int e, int o, const PlaneFrame& Ef, const std::vector<Vec3>& incident) {
        const PlaneFrame& F = *m_frame;
        const Linear dX = linear_through(F.distance(X0), F.distance(X1));
        const Linear dY = linear_through(F.distance(Y0), F.distance(Y1));
        const Linear eY = linear_through(Ef.distance(Y0), Ef.distance(Y1));
        // The natural ends (Y reaching the receiver's plane, where the shadow line
        // meets the occluder's contact; Y or X in a plane) carry no margin, so that a
        // shadow line ends exactly on the contact line it starts from. P beyond Y needs
        // d(X) − d(Y) > 0 strictly: at 0 the ray runs parallel to the plane.
        double lo = 0.0, hi = 1.0;
        restrict_to(dX, lo, hi);                                      // X in front
        restrict_to(dY, lo, hi);                                      // Y in front
        restrict_to(eY, lo, hi);                                      // of the emitter
        restrict_to({dX.c0 - dY.c0 - m_tol, dX.c1 - dY.c1}, lo, hi);  // P beyond Y
        if (!(hi > lo) || std::max(dY(lo), dY(hi)) <= m_tol ||
            std::max(eY(lo), eY(hi)) <= m_tol)
            return;  // Y runs in the receiver's or the emitter's plane
        auto X = [&](double t) { return X0 + t * (X1 - X0); };
        auto Y = [&](double t) { return Y0 + t * (Y1 - Y0); };
        // Homogeneous plane point: h(t) = to2-linear part of H(t) − w(t) o, w = dX − dY.
        auto H = [&](double t) { return dX(t) * Y(t) - dY(t) * X(t); };
        const Linear w = {dX.c0 - dY.c0, dX.c1 - dY.c1};
        const Vec3 H0 = H(0.0), H1 = H(1.0);
        auto h2 = [&](double t) {
            const Vec3 h = H0 + t * (H1 - H0) - w(t) * F.o;
            return Vec2(glm::dot(h, F.u), glm::dot(h, F.v));
        };
        auto P2 = [&](double t) { return h2(t) / w(t); };
        // Edge-line crossings: cross(e, h(t) − w(t) q) = 0 is linear in t.
        std::vector<double> cuts;
        const auto& poly = F.polygon;
        for (size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
            const Vec2 ed = poly[i] - poly[j];
            const double s0 = cross(ed, h2(0.0) - w(0.0) * poly[j]);
            const double s1 = cross(ed, h2(1.0) - w(1.0) * poly[j]);
            if (s1 != s0)
                cuts.push_back(s0 / (s0 - s1));
        }
        const auto pieces = clip_to_polygon(poly, lo, hi, cuts, P2, m_snap);
        if (pieces.empty())
            return;
        const SegmentKind kind = d1 ? SegmentKind::kD1 : SegmentKind::kD2;
        auto& ks = kind_stats(kind);
        ++ks.found;
        bool inside = false, kept = false;
        for (const Piece& p : pieces) {
            if (p.where <= 0)
                continue;
            inside = true;
            // Occlusion test along the piece.
            // Where two or more surfaces meet at the grazing point (a solid's edge or
            // corner), the ray only grazes the solid if it runs in front of one of
            // them and behind another: in front of all, it goes on into the solid
            // after Y; behind all, it came out of it. (This takes the solid's edge as
            // convex, as a box's is; the ray test below catches what it misses when
            // the solid is closed.) An edge that fails is no silhouette from X.
            auto silhouette = [&](const Vec3& d) {
                if (incident.size() < 2)
                    return true;
                bool front = false, back = false;
                const double eps = 1e-9 * glm::length(d);
                for (const Vec3& n : incident) {
                    const double c = glm::dot(n, d);
                    front |= c < -eps;  // the ray arrives against n: n faces X
                    back |= c > eps;
                }
                return front && back;
            };
            auto visible = [&](double t) {
                const Vec3 x = X(t), y = Y(t), pt = F.to3(P2(t));
                return silhouette(y - x) && !m_rays.blocked(x, pt, y, m_snap);
            };
            std::vector<double> ts(kVisibilitySamples);
            std::vector<bool> vis(kVisibilitySamples);
            for (int k = 0; k < kVisibilitySamples; ++k) {
                const double f = (k + 0.5) / kVisibilitySamples;
                ts[static_cast<size_t>(k)] = p.t0 + f * (p.t1 - p.t0);
                vis[static_cast<size_t>(k)] = visible(ts[static_cast<size_t>(k)]);
            }
            // Runs of visible samples, their ends found by bisection.
            auto edge_between = [&](double a, double b, bool a_visible) {
                for (int it = 0; it < kBisections; ++it) {
                    const double m = 0.5 * (a + b);
                    (visible(m) == a_visible ? a : b) = m;
                }
                return 0.5 * (a + b);
            };
            for (int k = 0; k < kVisibilitySamples;) {
                if (!vis[static_cast<size_t>(k)]) {
                    ++k;
                    continue;
                }
                int l = k;
                while (l + 1 < kVisibilitySamples && vis[static_cast<size_t>(l + 1)])
                    ++l;
                const double t0 = k == 0
                                      ? p.t0
                                      : edge_between(ts[static_cast<size_t>(k - 1)],
                                                     ts[static_cast<size_t>(k)], false);
                const double t1 =
                    l == kVisibilitySamples - 1
                        ? p.t1
                        : edge_between(ts[static_cast<size_t>(l)],
                                       ts[static_cast<size_t>(l + 1)], true);
                add(kind, P2(t0), P2(t1), e, o);
                kept = true;
                k = l + 1;
            }
        }
        if (!inside)
            ++ks.boundary;
        else if (!kept)
            ++ks.hidden;
    }

    const Scene& m_scene;
    const SceneRays& m_rays;
    const DiscontinuityOptions& m_options;
    DiscontinuityStats& m_stats;
    double m_tol;
    int m_r = -1;
    const PlaneFrame* m_frame = nullptr;
    double m_snap = 0.0;
    std::vector<Segment2> m_out;
};

// Merges collinear overlapping segments (shadow lines with shadow lines, contact lines
// with contact lines), drops tiny ones, and caps the count.
std::vector<Segment2> tidy(std::vector<Segment2> in, double diameter,
                           const DiscontinuityOptions& options,
                           DiscontinuityStats& stats) {
    const double snap = kSnapTolerance * diameter;
    struct Line {
        bool contact;
        SegmentKind kind;
        Vec2 origin, dir;
        std::vector<std::array<double, 2>> spans;
        int emitter, occluder;
    };
    std::vector<Line> lines;
    auto ks = [&](SegmentKind k) -> DiscontinuityStats::Kind& {
        return stats.kinds[static_cast<size_t>(k)];
    };
    // Longest first, so a line's direction comes from its longest segment.
    std::sort(in.begin(), in.end(), [](const Segment2& a, const Segment2& b) {
        return glm::length(a.b - a.a) > glm::length(b.b - b.a);
    });
    for (const Segment2& s : in) {
        const double len = glm::length(s.b - s.a);
        if (len < kTinySegment * diameter) {
            ++ks(s.kind).tiny;
            continue;
        }
        const bool contact = s.kind == SegmentKind::kD0;
        Line* line = nullptr;
        for (Line& l : lines) {
            if (l.contact != contact)
                continue;
            const Vec2 nrm(-l.dir.y, l.dir.x);
            if (std::abs(glm::dot(s.a - l.origin, nrm)) <= snap &&
                std::abs(glm::dot(s.b - l.origin, nrm)) <= snap) {
                line = &l;
                break;
            }
        }
        if (!line) {
            lines.push_back(
                {contact, s.kind, s.a, (s.b - s.a) / len, {}, s.emitter, s.occluder});
            line = &lines.back();
        }
        line->kind = std::min(line->kind, s.kind);
        double t0 = glm::dot(s.a - line->origin, line->dir);
        double t1 = glm::dot(s.b - line->origin, line->dir);
        if (t0 > t1)
            std::swap(t0, t1);
        line->spans.push_back({t0, t1});
    }
    std::vector<Segment2> out;
    for (Line& l : lines) {
        std::sort(l.spans.begin(), l.spans.end());
        std::vector<std::array<double, 2>> merged;
        for (const auto& sp : l.spans) {
            if (!merged.empty() && sp[0] <= merged.back()[1] + snap) {
                merged.back()[1] = std::max(merged.back()[1], sp[1]);
                ++ks(l.kind).merged;
            } else {
                merged.push_back(sp);
            }
        }
        for (const auto& sp : merged)
            out.push_back({l.kind, l.origin + sp[0] * l.dir, l.origin + sp[1] * l.dir,
                           l.emitter, l.occluder});
    }
    // Nearly coincident: a shadow segment lying along a longer segment.
    {
        const double near = kNearTolerance * diameter;
        std::sort(out.begin(), out.end(), [](const Segment2& a, const Segment2& b) {
            return glm::length(a.b - a.a) > glm::length(b.b - b.a);
        });
        std::vector<Segment2> kept;
        for (const Segment2& s : out) {
            bool along = false;
            if (s.kind != SegmentKind::kD0)
                for (const Segment2& k : kept)
                    if (point_segment_distance(s.a, k.a, k.b) <= near &&
                        point_segment_distance(s.b, k.a, k.b) <= near) {
                        along = true;
                        break;
                    }
            if (along)
                ++ks(s.kind).merged;
            else
                kept.push_back(s);
        }
        out = std::move(kept);
    }
    // Cap: contact lines first, then the longest shadow lines.
    if (static_cast<int>(out.size()) > options.max_segments_per_receiver) {
        std::stable_sort(out.begin(), out.end(),
                         [](const Segment2& a, const Segment2& b) {
                             const bool ca = a.kind == SegmentKind::kD0,
                                        cb = b.kind == SegmentKind::kD0;
                             if (ca != cb)
                                 return ca;
                             return glm::length(a.b - a.a) > glm::length(b.b - b.a);
                         });
        for (size_t k = static_cast<size_t>(options.max_segments_per_receiver);
             k < out.size(); ++k)
            ++ks(out[k].kind).capped;
        out.resize(static_cast<size_t>(options.max_segments_per_receiver));
    }
    return out;
}

}  // namespace

std::vector<std::vector<Segment2>> receiver_segments(const Scene& scene,
                                                     const SceneRays& rays,
                                                     const DiscontinuityOptions& options,
                                                     DiscontinuityStats& stats) {
    Finder finder(scene, rays, options, stats);
    std::vector<std::vector<Segment2>> out(scene.surfaces.size());
    for (size_t r = 0; r < scene.surfaces.size(); ++r)
        out[r] = tidy(finder.receiver(static_cast<int>(r)),
                      rays.frame(static_cast<int>(r)).diameter, options, stats);
    return out;
}

}  // namespace detail

std::vector<DiscontinuitySegment> discontinuity_segments(
    const Scene& scene, const DiscontinuityOptions& options, DiscontinuityStats* stats) {
    DiscontinuityStats local;
    DiscontinuityStats& st = stats ? *stats : local;
    const auto t = std::chrono::steady_clock::now();
    const detail::SceneRays rays(scene);
    const auto per = detail::receiver_segments(scene, rays, options, st);
    std::vector<DiscontinuitySegment> out;
    for (size_t r = 0; r < per.size(); ++r)
        for (const detail::Segment2& s : per[r]) {
            const detail::PlaneFrame& f = rays.frame(static_cast<int>(r));
            out.push_back({static_cast<int>(r), s.kind, f.to3(s.a), f.to3(s.b), s.emitter,
                           s.occluder});
            ++st.kinds[static_cast<size_t>(s.kind)].kept;
        }
    st.segments_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    return out;
}

}  // namespace femrad

namespace femrad {

std::string receiver_svg(const Scene& scene, const Mesh& mesh, int surface) {
    if (surface < 0 || surface >= static_cast<int>(scene.surfaces.size()))
        throw InputError("mesh", "/surface", "no surface " + std::to_string(surface));
    const detail::PlaneFrame f =
        detail::plane_frame(scene.surfaces[static_cast<size_t>(surface)]);
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const detail::Vec2& q : f.polygon) {
        x0 = std::min(x0, q.x), y0 = std::min(y0, q.y);
        x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
    }
    const double size = 800.0, margin = 20.0;
    const double scale = (size - 2 * margin) / std::max({x1 - x0, y1 - y0, 1e-300});
    const double w = (x1 - x0) * scale + 2 * margin, h = (y1 - y0) * scale + 2 * margin;
    // Plane v points up in the picture.
    auto px = [&](const Vec3& x) {
        const detail::Vec2 q = f.to2(x);
        return std::array<double, 2>{margin + (q.x - x0) * scale,
                                     margin + (y1 - q.y) * scale};
    };
    std::ostringstream os;
    os.precision(6);
    os << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h
       << "\" viewBox=\"0 0 " << w << ' ' << h << "\">\n"
       << "<title>"
       << (scene.surfaces[static_cast<size_t>(surface)].name.empty()
               ? "surface " + std::to_string(surface)
               : scene.surfaces[static_cast<size_t>(surface)].name)
       << ": " << (mesh.discontinuity ? "discontinuity" : "uniform")
       << " mesh, p = " << mesh.degree << "</title>\n"
       << "<defs><pattern id=\"hatch\" width=\"6\" height=\"6\" "
          "patternUnits=\"userSpaceOnUse\"><path d=\"M0,6 L6,0\" stroke=\"#999\"/>"
          "</pattern></defs>\n"
       << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    auto polygon = [&](const std::array<Vec3, 3>& v, const char* style) {
        os << "<polygon points=\"";
        for (const Vec3& x : v) {
            const auto p = px(x);
            os << p[0] << ',' << p[1] << ' ';
        }
        os << "\" " << style << "/>\n";
    };
    os << "<g id=\"elements\">\n";
    for (const Element& e : mesh.elements)
        if (e.surface == surface)
            polygon(e.vertices, "fill=\"#f4f4f4\" stroke=\"#888\" stroke-width=\"0.5\"");
    os << "</g>\n<g id=\"dropped\">\n";
    if (mesh.discontinuity)
        for (const auto& d : mesh.discontinuity->dropped)
            if (d.surface == surface)
                polygon(d.vertices, "fill=\"url(#hatch)\" stroke=\"none\"");
    os << "</g>\n<g id=\"segments\" stroke-width=\"2.5\" stroke-linecap=\"round\">\n";
    if (mesh.discontinuity)
        for (const DiscontinuitySegment& s : mesh.discontinuity->segments) {
            if (s.receiver != surface)
                continue;
            const char* colour = s.kind == SegmentKind::kD0   ? "#d62728"
                                 : s.kind == SegmentKind::kD1 ? "#1f77b4"
                                                              : "#2ca02c";
            const auto a = px(s.a), b = px(s.b);
            os << "<line class=\"" << to_string(s.kind) << "\" x1=\"" << a[0]
               << "\" y1=\"" << a[1] << "\" x2=\"" << b[0] << "\" y2=\"" << b[1]
               << "\" stroke=\"" << colour << "\"/>\n";
        }
    os << "</g>\n<g id=\"nodes\" fill=\"#333\">\n";
    for (const Node& n : mesh.nodes)
        if (n.surface == surface) {
            const auto p = px(n.position);
            os << "<circle cx=\"" << p[0] << "\" cy=\"" << p[1] << "\" r=\"1.2\"/>\n";
        }
    os << "</g>\n"
       << "<text x=\"" << margin << "\" y=\"" << h - 5
       << "\" font-family=\"sans-serif\" font-size=\"11\">D0 red, D1 blue, D2 green; "
          "hatched: dropped (closed off)</text>\n</svg>\n";
    return os.str();
}

}  // namespace femrad
