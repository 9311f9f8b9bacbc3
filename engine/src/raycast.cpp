// femrad — the ray-cast hemicube kernel's scene (raycast.hpp): Embree's BVH for the
// candidates, the rasterizer's exact tests (hemicube.cpp) for the hit.
#include "raycast.hpp"

#include <femrad/error.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <string>

namespace femrad::detail {
namespace {

// Every element's box is grown by this, in units of the scene's size: far above the
// rounding of the coordinates and of the ray in Embree's floats (≈ 1e-7), so the
// float traversal never skips an element the double test would hit.
constexpr double kBoundsMargin = 1e-5;

// Embree passes the context it was given back to the callbacks: the query's own data
// follows the base.
struct Query {
    RTCIntersectContext base;
    const HemicubeScene* scene;
    Vec3 eye;
    double near, inverse_scale;
    int exclude;
    // Per lane of the packet: the direction (as columns, for the vectorised edge
    // test) and the best hit so far.
    double dx[RayScene::kPacket], dy[RayScene::kPacket], dz[RayScene::kPacket];
    RayHit* best;
};

// Whether a candidate at t (front or back) replaces the best so far: the rasterizer's
// depth rule (Hemicube::rasterize, with depths 1/t) — nearer wins; a front face beats a
// back face within kDepthTie; at one depth the lower element (drawn first) stays.
bool beats(double t, bool front, int element, const RayHit& best) {
    if (best.element < 0)
        return true;
    if (front && !best.front)
        return t <= best.t / (1.0 - kDepthTie);
    if (!front && best.front)
        return t < best.t / (1.0 + kDepthTie);
    return t < best.t || (t == best.t && element < best.element);
}

void element_bounds(const RTCBoundsFunctionArguments* args) {
    const auto* rays = static_cast<const RayScene*>(args->geometryUserPtr);
    const HemicubeScene::Item& it = rays->scene().items[args->primID];
    Vec3 lo(std::numeric_limits<double>::infinity()), hi(-lo);
    for (const Vec3& v : it.v) {
        const Vec3 p = (v - rays->centre()) * rays->inverse_scale();
        lo = glm::min(lo, p);
        hi = glm::max(hi, p);
    }
    RTCBounds& b = *args->bounds_o;
    b.lower_x = static_cast<float>(lo.x - kBoundsMargin);
    b.lower_y = static_cast<float>(lo.y - kBoundsMargin);
    b.lower_z = static_cast<float>(lo.z - kBoundsMargin);
    b.upper_x = static_cast<float>(hi.x + kBoundsMargin);
    b.upper_y = static_cast<float>(hi.y + kBoundsMargin);
    b.upper_z = static_cast<float>(hi.z + kBoundsMargin);
}

void element_intersect(const RTCIntersectFunctionNArguments* args) {
    Query& q = *reinterpret_cast<Query*>(args->context);
    const int e = static_cast<int>(args->primID);
    const HemicubeScene::Item& it = q.scene->items[e];
    if (it.plane_group == q.exclude)
        return;
    // What depends on the eye alone, once for the packet. One-sided as in
    // Hemicube::render: the element's front or back faces the eye.
    const double facing = glm::dot(it.normal, q.eye - it.v[0]);
    if (facing == 0.0)
        return;  // seen edge-on
    const bool front = facing > 0.0;
    // Homogeneous edge functions through the eye [Olano & Greer 1997], in world
    // coordinates: a ray is inside when every m_k · dir > 0, m_k = ±P_k × P_l with
    // P = v − eye and the sign fixed by the winding seen from the eye. The element on
    // the other side of an edge computes exactly −m_k, and a direction exactly on the
    // edge goes to the one whose m_k is lexicographically positive.
    const Vec3 P[3] = {it.v[0] - q.eye, it.v[1] - q.eye, it.v[2] - q.eye};
    const double winding = glm::dot(glm::cross(P[0], P[1]), P[2]);
    if (winding == 0.0)
        return;
    const double orient = winding > 0.0 ? 1.0 : -1.0;
    Vec3 m[3];
    bool owns_zero[3];
    for (int k = 0; k < 3; ++k) {
        m[k] = orient * glm::cross(P[k], P[(k + 1) % 3]);
        owns_zero[k] =
            m[k].x > 0.0 ||
            (m[k].x == 0.0 && (m[k].y > 0.0 || (m[k].y == 0.0 && m[k].z > 0.0)));
    }
    RTCRayN* rays = RTCRayHitN_RayN(args->rayhit, args->N);
    const unsigned n = args->N;
    FEMRAD_CHECK(n <= static_cast<unsigned>(RayScene::kPacket));
    // The edge functions of every lane first, without branches: most lanes of a
    // packet miss the element.
    int inside[RayScene::kPacket];
    for (unsigned i = 0; i < n; ++i) {
        int in = args->valid[i] != 0;
        for (int k = 0; k < 3; ++k) {
            const double E = m[k].x * q.dx[i] + m[k].y * q.dy[i] + m[k].z * q.dz[i];
            in &= (E > 0.0) | ((E == 0.0) & owns_zero[k]);
        }
        inside[i] = in;
    }
    for (unsigned i = 0; i < n; ++i) {
        if (!inside[i])
            continue;
        const Vec3 dir(q.dx[i], q.dy[i], q.dz[i]);
        const double along = glm::dot(it.normal, dir);
        if (along == 0.0)
            continue;                      // parallel to the plane
        const double t = -facing / along;  // the ray's parameter at the plane
        RayHit& best = q.best[i];
        if (!(t >= q.near) || !beats(t, front, e, best))
            continue;
        best = {e, front, t};
        // Embree need visit nothing beyond what could still beat this hit.
        const double bound = t * q.inverse_scale * (1.0 + 1e-6) + 1e-6;
        float& tfar = RTCRayN_tfar(rays, args->N, i);
        tfar = std::min(tfar, std::nextafter(static_cast<float>(bound),
                                             std::numeric_limits<float>::max()));
    }
}

void element_occluded(const RTCOccludedFunctionNArguments*) {
    FEMRAD_CHECK(false);  // the kernel casts no shadow rays
}

}  // namespace

RTCDevice embree_device() {
    static RTCDevice d = [] {
        RTCDevice made = rtcNewDevice(nullptr);
        if (!made)
            throw InternalError(
                "Embree: no device (" +
                std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
        return made;
    }();
    return d;
}

// Embree reports errors per thread, to be asked for after each call that can fail.
void check_embree(const char* what) {
    const RTCError code = rtcGetDeviceError(embree_device());
    if (code == RTC_ERROR_OUT_OF_MEMORY)
        throw std::bad_alloc();
    if (code != RTC_ERROR_NONE)
        throw InternalError(std::string("Embree: ") + what + " failed (error " +
                            std::to_string(static_cast<int>(code)) + ")");
}

RayScene::RayScene(const HemicubeScene& scene) : m_scene(scene) {
    Vec3 lo(std::numeric_limits<double>::infinity()), hi(-lo);
    for (const HemicubeScene::Item& it : scene.items)
        for (const Vec3& v : it.v) {
            lo = glm::min(lo, v);
            hi = glm::max(hi, v);
        }
    if (!scene.items.empty()) {
        m_centre = (lo + hi) / 2.0;
        m_inverse_scale = 1.0 / scene.scale;
    }
    m_bvh = rtcNewScene(embree_device());
    rtcSetSceneBuildQuality(m_bvh, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry geometry = rtcNewGeometry(embree_device(), RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(geometry, static_cast<unsigned>(scene.items.size()));
    rtcSetGeometryUserData(geometry, this);
    rtcSetGeometryBoundsFunction(geometry, element_bounds, this);
    rtcSetGeometryIntersectFunction(geometry, element_intersect);
    rtcSetGeometryOccludedFunction(geometry, element_occluded);
    rtcCommitGeometry(geometry);
    rtcAttachGeometry(m_bvh, geometry);
    rtcReleaseGeometry(geometry);
    rtcCommitScene(m_bvh);
    check_embree("building the BVH");
}

RayScene::~RayScene() {
    rtcReleaseScene(m_bvh);
}

void RayScene::cast(const Vec3& eye, const Vec3* dir, int n, double near, int exclude,
                    RayHit* hits) const {
    FEMRAD_CHECK(n > 0 && n <= kPacket);
    Query q;
    rtcInitIntersectContext(&q.base);
    q.base.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    q.scene = &m_scene;
    q.eye = eye;
    q.near = near;
    q.inverse_scale = m_inverse_scale;
    q.exclude = exclude;
    q.best = hits;
    std::fill(hits, hits + n, RayHit{});
    static_assert(kPacket == 16);  // rtcIntersect16
    alignas(64) RTCRayHit16 rh;
    alignas(64) int valid[kPacket];
    const Vec3 o = (eye - m_centre) * m_inverse_scale;
    for (int i = 0; i < kPacket; ++i) {
        valid[i] = i < n ? -1 : 0;
        const Vec3& d = dir[i < n ? i : 0];
        q.dx[i] = d.x;
        q.dy[i] = d.y;
        q.dz[i] = d.z;
        rh.ray.org_x[i] = static_cast<float>(o.x);
        rh.ray.org_y[i] = static_cast<float>(o.y);
        rh.ray.org_z[i] = static_cast<float>(o.z);
        rh.ray.dir_x[i] = static_cast<float>(d.x);
        rh.ray.dir_y[i] = static_cast<float>(d.y);
        rh.ray.dir_z[i] = static_cast<float>(d.z);
        rh.ray.tnear[i] = 0.0f;
        rh.ray.tfar[i] = std::numeric_limits<float>::infinity();
        rh.ray.time[i] = 0.0f;
        rh.ray.mask[i] = ~0u;
        rh.ray.id[i] = static_cast<unsigned>(i);
        rh.ray.flags[i] = 0;
        rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    }
    rtcIntersect16(valid, m_bvh, &q.base, &rh);
}

}  // namespace femrad::detail
