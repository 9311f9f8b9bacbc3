// femrad — the Monte Carlo ground truth (femrad/montecarlo.hpp): a path tracer for the
// radiosity scene model, on Embree, and EQ 10 against it.
#include <femrad/montecarlo.hpp>

#include <femrad/error.hpp>
#include <femrad/mesher.hpp>

#include "random.hpp"
#include "raycast.hpp"

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <glm/geometric.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace femrad {
namespace {

using detail::SplitMix64;

// Surfaces whose planes agree to these (the hemicube's rule, hemicube.cpp: either
// orientation) share a plane group; a ray leaving a plane meets its group only at t = 0,
// so it never tests it.
constexpr double kCoplanarCos = 1e-12;
constexpr double kCoplanarDistance = 1e-9;
// A probe point may lie this far (in units of the scene's size) off its surface's plane.
constexpr double kLocateDistance = 1e-6;
// ... and its normal this far from the surface's (cos 25°).
constexpr double kLocateCos = 0.906;
// A shadow ray stops this fraction short of the emitter point it tests, so that a
// surface touching the emitter's edge is not counted where the float intersection
// cannot tell it from the emitter (1e-5 of the segment, far above Embree's rounding).
constexpr double kShadowShorten = 1e-5;
// A back face is replaced by a front face this much further along the ray (relative,
// and absolute in units of the scene's size): far above Embree's float rounding of t,
// far below any gap a scene means (docs/scenes.md's coincidence tolerance is 1e-9 of a
// polygon, its planarity 1e-5).
constexpr double kFrontTie = 1e-6;
// A bound on path length that Russian roulette makes unreachable in practice (ρ < 1).
constexpr int kMaxPathVertices = 100000;

struct Triangle {
    Vec3 v0, e1, e2;  // tracing frame
    int surface = -1;
    double area = 0.0;       // tracing frame
    double light_pdf = 0.0;  // the probability of choosing it for next-event estimation
                             // over its area (0 for a non-emitter)
};

struct SurfaceInfo {
    Vec3 normal{0.0};
    Rgb emission{}, reflectance{};
    int group = -1;
    double offset = 0.0;  // n · x on the plane, tracing frame
};

// Embree passes this back to the filter: the plane groups a ray must not see, and, for
// a ray that only looks for front faces, its direction and every triangle's normal.
struct Query {
    RTCIntersectContext base;
    const int* prim_group;
    int exclude_a, exclude_b;
    const Vec3* front_only_normals = nullptr;  // null: any face
    Vec3 dir{0.0};
};

void reject_excluded(const RTCFilterFunctionNArguments* args) {
    const Query& q = *reinterpret_cast<const Query*>(args->context);
    for (unsigned i = 0; i < args->N; ++i) {
        if (args->valid[i] == 0)
            continue;
        const unsigned prim = RTCHitN_primID(args->hit, args->N, i);
        const int g = q.prim_group[prim];
        if (g == q.exclude_a || g == q.exclude_b ||
            (q.front_only_normals && glm::dot(q.front_only_normals[prim], q.dir) >= 0.0))
            args->valid[i] = 0;
    }
}

// Embree's ray o + t·d, 0 ≤ t < tfar, in its floats.
RTCRay embree_ray(const Vec3& o, const Vec3& d, double tfar) {
    RTCRay r;
    r.org_x = static_cast<float>(o.x);
    r.org_y = static_cast<float>(o.y);
    r.org_z = static_cast<float>(o.z);
    r.dir_x = static_cast<float>(d.x);
    r.dir_y = static_cast<float>(d.y);
    r.dir_z = static_cast<float>(d.z);
    r.tnear = 0.0f;
    r.tfar = static_cast<float>(tfar);
    r.time = 0.0f;
    r.mask = ~0u;
    r.id = 0;
    r.flags = 0;
    return r;
}

// An orthonormal frame about a unit normal [Duf17].
void basis_about(const Vec3& n, Vec3& t, Vec3& b) {
    const double sign = std::copysign(1.0, n.z);
    const double a = -1.0 / (sign + n.z);
    const double c = n.x * n.y * a;
    t = Vec3(1.0 + sign * n.x * n.x * a, sign * c, -sign * n.x);
    b = Vec3(c, sign + n.y * n.y * a, -n.y);
}

// The weight of a sample drawn by the strategy of density a, against one of density b
// [VG95, the power heuristic with β = 2].
double power_heuristic(double a, double b) {
    const double a2 = a * a, b2 = b * b;
    return a2 / (a2 + b2);
}

}  // namespace

struct MonteCarloScene::Impl {
    Scene scene;  // world frame
    SceneFrame frame;
    double inverse_size = 1.0;  // local → tracing: × inverse_size
    std::vector<SurfaceInfo> surfaces;
    std::vector<Triangle> triangles;
    std::vector<int> prim_group;
    std::vector<Vec3> prim_normal;  // each triangle's surface's front normal
    std::vector<double> light_cdf;  // over `lights`
    std::vector<int> lights;        // emitting triangles
    std::vector<double> area_cdf;   // over every triangle
    RTCScene bvh = nullptr;

    Vec3 to_tracing(const Vec3& world) const {
        return frame.point_to_local(world) * inverse_size;
    }
    Vec3 to_world(const Vec3& tracing) const {
        return frame.point_to_world(tracing / inverse_size);
    }

    struct Hit {
        int triangle = -1;
        Vec3 position{0.0};
        bool front = false;
        double t = 0.0;
    };

    // The first face along o + t·d, t < tfar, outside plane group `exclude`. A front
    // face beats a back face at the same distance, as in the hemicube (hemicube.cpp,
    // kDepthTie): a two-sided wall modelled as two coincident surfaces back to back
    // sends light from the side a ray arrives at, whichever of the two Embree reports
    // first. So a back-face hit is looked at again for a front face up to just beyond
    // it.
    Hit intersect(const Vec3& o, const Vec3& d, int exclude, double tfar,
                  bool front_only = false) const {
        const Hit h = nearest(o, d, exclude, tfar, front_only);
        if (h.triangle < 0 || h.front || front_only)
            return h;
        const Hit front =
            nearest(o, d, exclude, h.t * (1.0 + kFrontTie) + kFrontTie, true);
        return front.triangle >= 0 ? front : h;
    }

    Hit nearest(const Vec3& o, const Vec3& d, int exclude, double tfar,
                bool front_only) const {
        Query q;
        rtcInitIntersectContext(&q.base);
        q.prim_group = prim_group.data();
        q.exclude_a = q.exclude_b = exclude;
        if (front_only) {
            q.front_only_normals = prim_normal.data();
            q.dir = d;
        }
        RTCRayHit rh;
        rh.ray = embree_ray(o, d, tfar);
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(bvh, &q.base, &rh);
        Hit h;
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID)
            return h;
        h.triangle = static_cast<int>(rh.hit.primID);
        const Triangle& t = triangles[h.triangle];
        // The point from its barycentrics, in double: it lies on its surface's plane to
        // rounding, so the next segment starts on it.
        const double u = std::clamp(static_cast<double>(rh.hit.u), 0.0, 1.0);
        const double v = std::clamp(static_cast<double>(rh.hit.v), 0.0, 1.0 - u);
        h.position = t.v0 + u * t.e1 + v * t.e2;
        h.front = glm::dot(surfaces[t.surface].normal, d) < 0.0;
        h.t = static_cast<double>(rh.ray.tfar);
        return h;
    }

    bool occluded(const Vec3& o, const Vec3& to, int exclude_a, int exclude_b) const {
        Query q;
        rtcInitIntersectContext(&q.base);
        q.prim_group = prim_group.data();
        q.exclude_a = exclude_a;
        q.exclude_b = exclude_b;
        RTCRay r = embree_ray(o, to - o, 1.0 - kShadowShorten);
        rtcOccluded1(bvh, &q.base, &r);
        return r.tfar < 0.0f;  // Embree's mark of a blocked ray
    }

    // One sample of Γ(x) = ∫ B cos θ / π dω at x (tracing frame) on surface s.
    Rgb gather(const Vec3& x, int s, SplitMix64& rng, std::int64_t& rays,
               std::int64_t& vertices) const {
        Rgb sum{0.0, 0.0, 0.0};
        Rgb weight{1.0, 1.0, 1.0};
        Vec3 p = x;
        int surface = s;
        for (int depth = 0; depth < kMaxPathVertices; ++depth) {
            ++vertices;
            const SurfaceInfo& here = surfaces[surface];
            const Vec3& n = here.normal;
            // Next-event estimation: a point y on an emitter, chosen by power.
            if (!lights.empty()) {
                const double u = rng.uniform();
                const auto it = std::upper_bound(light_cdf.begin(), light_cdf.end(),
                                                 u * light_cdf.back());
                const int k = lights[std::min<std::size_t>(it - light_cdf.begin(),
                                                           lights.size() - 1)];
                const Triangle& t = triangles[k];
                double a = rng.uniform(), b = rng.uniform();
                if (a + b > 1.0) {
                    a = 1.0 - a;
                    b = 1.0 - b;
                }
                const Vec3 y = t.v0 + a * t.e1 + b * t.e2;
                const Vec3 d = y - p;
                const double r2 = glm::dot(d, d);
                const SurfaceInfo& light = surfaces[t.surface];
                if (r2 > 0.0) {
                    const double r = std::sqrt(r2);
                    const double cos_x = glm::dot(n, d) / r;
                    const double cos_y = -glm::dot(light.normal, d) / r;
                    if (cos_x > 0.0 && cos_y > 0.0) {
                        ++rays;
                        if (!occluded(p, y, here.group, light.group)) {
                            // Solid-angle densities of the two strategies at y.
                            const double p_light = t.light_pdf * r2 / cos_y;
                            const double p_bsdf = cos_x / std::numbers::pi;
                            const double w = power_heuristic(p_light, p_bsdf);
                            const double f = w * p_bsdf / p_light;  // (cos_x/π)/p_light
                            for (int c = 0; c < 3; ++c)
                                sum[c] += weight[c] * light.emission[c] * f;
                        }
                    }
                }
            }
            // A cosine-distributed direction: its weight B(y) cos/π / (cos/π) = B(y).
            const double u1 = rng.uniform(), u2 = rng.uniform();
            const double radius = std::sqrt(u1), phi = 2.0 * std::numbers::pi * u2;
            Vec3 tx, ty;
            basis_about(n, tx, ty);
            const Vec3 dir = radius * std::cos(phi) * tx + radius * std::sin(phi) * ty +
                             std::sqrt(std::max(0.0, 1.0 - u1)) * n;
            ++rays;
            const Hit h =
                intersect(p, dir, here.group, std::numeric_limits<float>::max());
            if (h.triangle < 0 || !h.front)
                break;  // escaped, or met a surface's back (one-sided: it sends nothing)
            const Triangle& t = triangles[h.triangle];
            const SurfaceInfo& there = surfaces[t.surface];
            if (t.light_pdf > 0.0) {
                const Vec3 d = h.position - p;
                const double r2 = glm::dot(d, d);
                const double cos_y = -glm::dot(there.normal, dir) / glm::length(dir);
                const double cos_x = glm::dot(n, dir) / glm::length(dir);
                double w = 1.0;
                if (cos_y > 0.0 && r2 > 0.0)
                    w = power_heuristic(cos_x / std::numbers::pi,
                                        t.light_pdf * r2 / cos_y);
                for (int c = 0; c < 3; ++c)
                    sum[c] += weight[c] * there.emission[c] * w;
            }
            // Γ(x) continues as ρ(y) Γ(y); Russian roulette keeps it unbiased.
            double survive = 0.0;
            for (int c = 0; c < 3; ++c) {
                weight[c] *= there.reflectance[c];
                survive = std::max(survive, weight[c]);
            }
            survive = std::min(survive, 1.0);
            if (survive <= 0.0 || rng.uniform() >= survive)
                break;
            for (double& wc : weight)
                wc /= survive;
            p = h.position;
            surface = t.surface;
        }
        return sum;
    }
};

MonteCarloScene::MonteCarloScene(const Scene& scene) : m_impl(std::make_unique<Impl>()) {
    validate(scene);
    Impl& m = *m_impl;
    m.scene = scene;
    m.frame = scene_frame(scene);
    const Scene local = to_local(scene, m.frame);
    const double size = scene_diagonal(local);
    m.inverse_size = size > 0.0 ? 1.0 / size : 1.0;

    const int n_surfaces = static_cast<int>(scene.surfaces.size());
    m.surfaces.resize(n_surfaces);
    for (int s = 0; s < n_surfaces; ++s) {
        const Surface& sf = local.surfaces[s];
        SurfaceInfo& info = m.surfaces[s];
        std::vector<Vec3> v;
        v.reserve(sf.vertices.size());
        for (const Vec3& x : sf.vertices)
            v.push_back(x * m.inverse_size);
        const PolygonFrame pf = polygon_frame(v);
        info.normal = pf.normal;
        info.offset = glm::dot(pf.normal, pf.centroid);
        info.emission = sf.emission;
        info.reflectance = sf.reflectance;
        for (const auto& tri : triangulate_polygon(v, pf.normal)) {
            Triangle t;
            t.v0 = v[tri[0]];
            t.e1 = v[tri[1]] - t.v0;
            t.e2 = v[tri[2]] - t.v0;
            t.surface = s;
            t.area = 0.5 * glm::length(glm::cross(t.e1, t.e2));
            if (t.area > 0.0)
                m.triangles.push_back(t);
        }
    }
    // Plane groups: surfaces sorted by |offset| (the same for either orientation), each
    // compared with the ones whose |offset| is within the coplanar distance.
    std::vector<int> order(n_surfaces);
    for (int s = 0; s < n_surfaces; ++s)
        order[s] = s;
    std::sort(order.begin(), order.end(), [&](int a, int b) {
        return std::abs(m.surfaces[a].offset) < std::abs(m.surfaces[b].offset);
    });
    for (int i = 0; i < n_surfaces; ++i) {
        SurfaceInfo& a = m.surfaces[order[i]];
        if (a.group < 0)
            a.group = order[i];
        for (int j = i + 1; j < n_surfaces; ++j) {
            SurfaceInfo& b = m.surfaces[order[j]];
            if (std::abs(b.offset) - std::abs(a.offset) >= kCoplanarDistance)
                break;
            const double c = glm::dot(a.normal, b.normal);
            if (b.group < 0 && std::abs(c) > 1.0 - kCoplanarCos &&
                std::abs(a.offset - (c > 0.0 ? b.offset : -b.offset)) < kCoplanarDistance)
                b.group = a.group;
        }
    }
    // Next-event estimation picks an emitting triangle in proportion to its power
    // (area × the sum of E's channels), then a point uniformly on it.
    double power = 0.0, area = 0.0;
    for (int k = 0; k < static_cast<int>(m.triangles.size()); ++k) {
        const Triangle& t = m.triangles[k];
        m.prim_group.push_back(m.surfaces[t.surface].group);
        m.prim_normal.push_back(m.surfaces[t.surface].normal);
        area += t.area;
        m.area_cdf.push_back(area);
        const Rgb& e = m.surfaces[t.surface].emission;
        const double pw = t.area * (e[0] + e[1] + e[2]);
        if (pw > 0.0) {
            power += pw;
            m.lights.push_back(k);
            m.light_cdf.push_back(power);
        }
    }
    for (int k : m.lights) {
        Triangle& t = m.triangles[k];
        const Rgb& e = m.surfaces[t.surface].emission;
        t.light_pdf = (e[0] + e[1] + e[2]) / power;  // (t.area·ΣE / power) / t.area
    }

    m.bvh = rtcNewScene(detail::embree_device());
    rtcSetSceneFlags(m.bvh, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(m.bvh, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry g = rtcNewGeometry(detail::embree_device(), RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vb = static_cast<float*>(
        rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                3 * sizeof(float), 3 * m.triangles.size()));
    auto* ib = static_cast<unsigned*>(
        rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                3 * sizeof(unsigned), m.triangles.size()));
    detail::check_embree("allocating the path tracer's triangles");
    for (std::size_t k = 0; k < m.triangles.size(); ++k) {
        const Triangle& t = m.triangles[k];
        const Vec3 p[3] = {t.v0, t.v0 + t.e1, t.v0 + t.e2};
        for (int j = 0; j < 3; ++j) {
            vb[9 * k + 3 * j + 0] = static_cast<float>(p[j].x);
            vb[9 * k + 3 * j + 1] = static_cast<float>(p[j].y);
            vb[9 * k + 3 * j + 2] = static_cast<float>(p[j].z);
            ib[3 * k + j] = static_cast<unsigned>(3 * k + j);
        }
    }
    rtcSetGeometryIntersectFilterFunction(g, reject_excluded);
    rtcSetGeometryOccludedFilterFunction(g, reject_excluded);
    rtcCommitGeometry(g);
    rtcAttachGeometry(m.bvh, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(m.bvh);
    detail::check_embree("building the path tracer's BVH");
}

MonteCarloScene::~MonteCarloScene() {
    if (m_impl && m_impl->bvh)
        rtcReleaseScene(m_impl->bvh);
}

const Scene& MonteCarloScene::scene() const {
    return m_impl->scene;
}

SurfaceSample MonteCarloScene::locate(const ProbePoint& point, int index) const {
    const Impl& m = *m_impl;
    const std::string at = "/points/" + std::to_string(index);
    const auto finite = [](const Vec3& v) {
        return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
    };
    if (!finite(point.position))
        throw InputError("points", at + "/position", "is not a finite point");
    const double len = glm::length(point.normal);
    if (!finite(point.normal) || !(len > 0.0))
        throw InputError("points", at + "/normal", "is not a non-zero finite vector");
    const Vec3 n = point.normal / len;
    const Vec3 x = m.to_tracing(point.position);
    if (!finite(x))
        throw InputError("points", at + "/position", "lies far outside the scene");
    // Down the normal from just above the point: the first front face met.
    const Impl::Hit h =
        m.intersect(x + kLocateDistance * n, -n, -1, 2.0 * kLocateDistance, true);
    if (h.triangle >= 0 && h.front) {
        const int s = m.triangles[h.triangle].surface;
        const SurfaceInfo& info = m.surfaces[s];
        if (glm::dot(info.normal, n) >= kLocateCos) {
            // Onto the plane exactly, in world coordinates.
            const Vec3 on = x - (glm::dot(info.normal, x) - info.offset) * info.normal;
            return {s, m.to_world(on)};
        }
    }
    throw InputError("points", at,
                     "lies on no surface's front: no surface within 1e-6 of the scene's "
                     "size along the normal, facing within 25° of it");
}

std::vector<SurfaceSample> MonteCarloScene::locate(
    const std::vector<ProbePoint>& points) const {
    std::vector<SurfaceSample> out;
    out.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        out.push_back(locate(points[i], static_cast<int>(i)));
    return out;
}

std::vector<SurfaceSample> MonteCarloScene::area_samples(int n,
                                                         std::uint64_t seed) const {
    const Impl& m = *m_impl;
    std::vector<SurfaceSample> out;
    if (m.triangles.empty() || n <= 0)
        return out;
    out.reserve(n);
    SplitMix64 rng(SplitMix64::hash(seed ^ 0x6d6f6e74652d6361ULL));
    for (int i = 0; i < n; ++i) {
        const double u = rng.uniform() * m.area_cdf.back();
        const auto it = std::upper_bound(m.area_cdf.begin(), m.area_cdf.end(), u);
        const Triangle& t = m.triangles[std::min<std::size_t>(it - m.area_cdf.begin(),
                                                              m.triangles.size() - 1)];
        double a = rng.uniform(), b = rng.uniform();
        if (a + b > 1.0) {
            a = 1.0 - a;
            b = 1.0 - b;
        }
        out.push_back({t.surface, m.to_world(t.v0 + a * t.e1 + b * t.e2)});
    }
    return out;
}

std::vector<PointEstimate> MonteCarloScene::estimate(
    const std::vector<SurfaceSample>& points, const MonteCarloOptions& options,
    const CancelToken& cancel, MonteCarloStats* stats) const {
    const auto start = std::chrono::steady_clock::now();
    const Impl& m = *m_impl;
    const int n_surfaces = static_cast<int>(m.surfaces.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        FEMRAD_CHECK(points[i].surface >= 0 && points[i].surface < n_surfaces);
    const bool fixed = options.samples > 0 || !(options.target_stderr > 0.0);
    const std::int64_t budget =
        options.samples > 0 ? options.samples
                            : (fixed ? kDefaultMonteCarloSamples : options.max_samples);
    const std::uint64_t key = SplitMix64::hash(options.seed ^ 0x70617468732d6d63ULL);

    std::vector<PointEstimate> out(points.size());
    std::atomic<std::int64_t> total_paths{0}, total_rays{0}, total_vertices{0};
    std::atomic<bool> stop{false};
    const auto one = [&](std::size_t i) {
        const SurfaceSample& sp = points[i];
        const SurfaceInfo& info = m.surfaces[sp.surface];
        Vec3 x = m.to_tracing(sp.position);
        x -= (glm::dot(info.normal, x) - info.offset) * info.normal;  // onto the plane
        const std::uint64_t point_key = SplitMix64::hash(key ^ SplitMix64::hash(i + 1));
        double sum[4] = {0, 0, 0, 0}, sum2[4] = {0, 0, 0, 0};
        std::int64_t n = 0, rays = 0, vertices = 0;
        while (n < budget) {
            const std::int64_t round = std::min(kMonteCarloRound, budget - n);
            for (std::int64_t k = 0; k < round; ++k, ++n) {
                SplitMix64 rng(SplitMix64::hash(point_key ^ SplitMix64::hash(n)));
                const Rgb g = m.gather(x, sp.surface, rng, rays, vertices);
                Rgb b;
                for (int c = 0; c < 3; ++c)
                    b[c] = info.reflectance[c] * g[c];
                const double values[4] = {b[0], b[1], b[2], luminance(b)};
                for (int c = 0; c < 4; ++c) {
                    sum[c] += values[c];
                    sum2[c] += values[c] * values[c];
                }
            }
            if (cancel.cancelled()) {
                stop.store(true);
                return;
            }
            if (fixed || n < 2 * kMonteCarloRound)
                continue;
            const double nn = static_cast<double>(n);
            const double mean = sum[3] / nn;
            const double var = std::max(0.0, (sum2[3] - nn * mean * mean) / (nn - 1.0));
            const double b_lum = luminance(info.emission) + mean;
            if (std::sqrt(var / nn) <= options.target_stderr * b_lum)
                break;
        }
        PointEstimate& e = out[i];
        e.samples = n;
        const double nn = static_cast<double>(n);
        for (int c = 0; c < 4; ++c) {
            const double mean = sum[c] / nn;
            const double var =
                n > 1 ? std::max(0.0, (sum2[c] - nn * mean * mean) / (nn - 1.0)) : 0.0;
            if (c < 3) {
                e.radiosity[c] = info.emission[c] + mean;
                e.standard_error[c] = std::sqrt(var / nn);
            } else {
                e.luminance_standard_error = std::sqrt(var / nn);
            }
        }
        total_paths += n;
        total_rays += rays;
        total_vertices += vertices;
    };
    const int threads =
        options.threads > 0 ? options.threads : tbb::this_task_arena::max_concurrency();
    tbb::task_arena arena(threads);
    arena.execute([&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 1),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t i = r.begin(); i != r.end(); ++i)
                                  if (!stop.load(std::memory_order_relaxed))
                                      one(i);
                          });
    });
    if (stop.load() || cancel.cancelled())
        throw Cancelled();
    if (stats) {
        stats->paths = total_paths.load();
        stats->rays = total_rays.load();
        stats->mean_path_vertices = stats->paths > 0
                                        ? static_cast<double>(total_vertices.load()) /
                                              static_cast<double>(stats->paths)
                                        : 0.0;
        stats->seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                .count();
    }
    return out;
}

MonteCarloReference compute_monte_carlo_reference(const Scene& scene,
                                                  const MonteCarloSpec& spec,
                                                  const CancelToken& cancel,
                                                  int threads) {
    MonteCarloReference ref;
    ref.spec = spec;
    const MonteCarloScene mc(scene);
    ref.points = mc.area_samples(spec.points, spec.options.seed);
    MonteCarloOptions options = spec.options;
    options.threads = threads;
    ref.estimates = mc.estimate(ref.points, options, cancel, &ref.stats);
    return ref;
}

std::shared_ptr<const MonteCarloReference> ReferenceSource::get_monte_carlo(
    const Scene& scene, const MonteCarloSpec& spec, const CancelToken& cancel,
    std::string& origin, int threads) {
    origin = "computed";
    return std::make_shared<MonteCarloReference>(
        compute_monte_carlo_reference(scene, spec, cancel, threads));
}

namespace {

// e and its 95 % half-width from Σ D, Σ D², Σ (B̂² − σ²) over n points
// (compare_monte_carlo).
struct Debiased {
    double squared = 0.0, stderr_squared = 0.0, rms = 0.0, rms_ref = 0.0;
    double rel = 0.0, half_width_rel = 0.0;
};
Debiased debiased(double sum, double sum2, double sum_ref, std::int64_t n) {
    Debiased d;
    if (n == 0)
        return d;
    const double nn = static_cast<double>(n);
    d.squared = sum / nn;
    const double var =
        n > 1 ? std::max(0.0, (sum2 - nn * d.squared * d.squared) / (nn - 1.0)) : 0.0;
    d.stderr_squared = std::sqrt(var / nn);
    d.rms = std::sqrt(std::max(0.0, d.squared));
    d.rms_ref = std::sqrt(std::max(0.0, sum_ref / nn));
    if (d.rms_ref > 0.0) {
        d.rel = d.rms / d.rms_ref;
        const double hi = std::sqrt(std::max(0.0, d.squared + 1.96 * d.stderr_squared));
        const double lo = std::sqrt(std::max(0.0, d.squared - 1.96 * d.stderr_squared));
        d.half_width_rel = 0.5 * (hi - lo) / d.rms_ref;
    }
    return d;
}

}  // namespace

MonteCarloError compare_monte_carlo(const MonteCarloReference& reference,
                                    const Field& test, const Scene& scene) {
    MonteCarloError out;
    out.points = static_cast<int>(reference.points.size());
    out.paths = reference.stats.paths;
    out.seconds = reference.stats.seconds;
    // Per channel and for the luminance (index 3): Σ D, Σ D² with D = d² − σ², and
    // Σ (B̂² − σ²), Σ σ².
    double sd[4] = {}, sd2[4] = {}, sref[4] = {}, snoise[4] = {};
    std::int64_t n = 0, samples = 0;
    struct PerSurface {
        double sd = 0, sd2 = 0, sref = 0;
        std::int64_t n = 0;
    };
    std::vector<PerSurface> per(scene.surfaces.size());
    double worst = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < reference.points.size(); ++i) {
        const SurfaceSample& p = reference.points[i];
        const PointEstimate& e = reference.estimates[i];
        const std::optional<Rgb> b = test(p.surface, p.position);
        if (!b) {
            ++out.skipped;
            continue;
        }
        ++n;
        samples += e.samples;
        Rgb d;
        for (int c = 0; c < 3; ++c)
            d[c] = (*b)[c] - e.radiosity[c];
        const double dv[4] = {d[0], d[1], d[2], luminance(d)};
        const double bv[4] = {e.radiosity[0], e.radiosity[1], e.radiosity[2],
                              luminance(e.radiosity)};
        const double sv[4] = {e.standard_error[0], e.standard_error[1],
                              e.standard_error[2], e.luminance_standard_error};
        for (int c = 0; c < 4; ++c) {
            const double s2 = sv[c] * sv[c];
            const double D = dv[c] * dv[c] - s2;
            sd[c] += D;
            sd2[c] += D * D;
            sref[c] += bv[c] * bv[c] - s2;
            snoise[c] += s2;
        }
        if (p.surface >= 0 && p.surface < static_cast<int>(per.size())) {
            PerSurface& ps = per[p.surface];
            const double D = dv[3] * dv[3] - sv[3] * sv[3];
            ps.sd += D;
            ps.sd2 += D * D;
            ps.sref += bv[3] * bv[3] - sv[3] * sv[3];
            ++ps.n;
        }
        const double excess = std::abs(dv[3]) - 2.0 * sv[3];
        if (excess > worst) {
            worst = excess;
            out.max_abs_luminance = std::abs(dv[3]);
            out.max_surface = p.surface;
            out.max_position = p.position;
        }
    }
    if (n == 0)
        return out;
    const double nn = static_cast<double>(n);
    out.mean_samples = static_cast<double>(samples) / nn;
    for (int c = 0; c < 4; ++c) {
        MonteCarloChannelError& ch = c < 3 ? out.channel[c] : out.luminance;
        const Debiased d = debiased(sd[c], sd2[c], sref[c], n);
        ch.rms_abs_squared = d.squared;
        ch.stderr_squared = d.stderr_squared;
        ch.rms_abs = d.rms;
        ch.rms_ref = d.rms_ref;
        ch.noise = std::sqrt(snoise[c] / nn);
        if (c == 3) {
            out.rms_rel_luminance = d.rel;
            out.uncertainty_rel_luminance = d.half_width_rel;
        }
    }
    for (std::size_t s = 0; s < per.size(); ++s) {
        if (per[s].n == 0)
            continue;
        const Debiased d = debiased(per[s].sd, per[s].sd2, per[s].sref, per[s].n);
        out.surfaces.push_back({static_cast<int>(s), scene.surfaces[s].name,
                                static_cast<int>(per[s].n), d.rms, d.rms_ref, d.rel,
                                d.half_width_rel});
    }
    return out;
}

}  // namespace femrad
