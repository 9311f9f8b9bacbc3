// femrad — the ray-cast hemicube kernel's scene: an Embree BVH over a mesh's elements
// whose hits are decided in double precision by the rasterizer's own tests.
#pragma once

#include <femrad/hemicube.hpp>

#include <embree3/rtcore.h>

namespace femrad::detail {

// The process's one Embree device (made on first use; InternalError if Embree has none).
RTCDevice embree_device();
// Embree reports errors per thread, to be asked for after each call that can fail:
// std::bad_alloc for its out-of-memory, InternalError naming `what` for any other.
void check_embree(const char* what);

// The nearest element along a ray, as Hemicube::render_raster would find it through a
// cell centre: `element` is −1 when nothing is hit, and `front` says whether the ray
// meets the element's front (a sample) or its back (an occluder).
struct RayHit {
    int element = -1;
    bool front = false;
    double t = 0.0;  // eye + t·dir is the point hit
};

// Embree [Wald et al. 2014] finds the candidates; it sees only float bounding boxes,
// inflated so that they hold every element in double precision. Which candidate is hit,
// and where, is decided by an exact test in double precision, the rasterizer's:
// homogeneous edge functions through the eye (a shared edge goes to exactly one of its
// two elements, so no ray leaks between them), the near distance, the eye's own plane
// group never seen, and a front face beating a back face at the same depth. So the
// kernel keeps the rasterizer's behaviour at creases and at any scale (coordinates are
// moved to the scene's centre and divided by its size before they reach Embree's
// floats).
class RayScene {
  public:
    explicit RayScene(const HemicubeScene& scene);
    ~RayScene();
    RayScene(const RayScene&) = delete;
    RayScene& operator=(const RayScene&) = delete;

    // Rays are cast in packets of this many, from one eye: Embree traverses a packet
    // of coherent rays (neighbouring hemicube cells) about 4× faster than its rays
    // one by one (measured on the Cornell box, docs/performance.md).
    static constexpr int kPacket = 16;

    // For each of the n ≤ kPacket directions, the first element along eye + t·dir[i]
    // for t ≥ near, never one in plane group `exclude`. Thread-safe.
    void cast(const Vec3& eye, const Vec3* dir, int n, double near, int exclude,
              RayHit* hits) const;

    const HemicubeScene& scene() const { return m_scene; }
    Vec3 centre() const { return m_centre; }
    double inverse_scale() const { return m_inverse_scale; }

  private:
    const HemicubeScene& m_scene;
    RTCScene m_bvh = nullptr;
    Vec3 m_centre{0.0};
    double m_inverse_scale = 1.0;
};

}  // namespace femrad::detail
