// femrad — images of a solution: a z-buffer camera view, an orthographic surface view,
// and their EXR and PNG files.
//
// Every pixel sample carries B̃(x) = Σ_i N_i(x) B_i [TM93, EQ 1] at the exact point x
// seen, found by intersecting the sample's ray with the element's plane (camera) or by
// point location in the surface's plane (orthographic view; locate.hpp). Nothing is
// interpolated in screen space, so higher-order elements show their own variation
// instead of a Gouraud blend of nodal values, and the camera view is
// perspective-correct.
//
// The camera rasterizer follows the hemicube's (hemicube.cpp): one-sided elements,
// clipping against a near plane, homogeneous edge functions [OG97] with an exact
// tie rule for samples on shared edges, and a z-buffer of 1/λ, which is affine in the
// screen coordinates. Unlike the hemicube it renders the image in bands of rows, in
// parallel, each band holding only its own z-buffer.
//
// The two share the method, not the code, on purpose. The hemicube is the form-factor
// kernel: five faces per point, back faces kept as occluders with a front-wins depth
// tie (two-sided walls), a near plane fixed relative to the scene, and results that
// must stay the same to the bit for a seed (tests and cached references depend on it);
// its inner loop is specialised for that and runs millions of times per job. The
// camera draws one view of the mesh for people: it culls back faces, clips at a near
// plane relative to the mesh, bands the image over threads, and may change (anti-
// aliasing, tone) without touching a single form factor.
#include <femrad/image.hpp>

#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/locate.hpp>

#include "barycentric.hpp"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfStandardAttributes.h>
#include <ImfStringAttribute.h>
#include <ImfVecAttribute.h>
#include <png.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

namespace femrad {
namespace {

// The EXR header attributes of an image's PixelFrame (docs/images.md).
constexpr const char* kFrameOrigin = "femradOrigin";
constexpr const char* kFrameStepX = "femradStepX";
constexpr const char* kFrameStepY = "femradStepY";

// Near plane, relative to the mesh's bounding-box diagonal.
constexpr double kNearRelative = 1e-9;
// An up vector within this relative sine of the viewing direction defines no view.
constexpr double kParallelSine = 1e-12;
// Pixel rows rendered together by one task of the camera view.
constexpr int kBandRows = 4;

std::string format_double(double x) {
    std::ostringstream os;
    os.precision(17);
    os << x;
    return os.str();
}

void check_image(const Image& image) {
    FEMRAD_CHECK(image.width >= 0 && image.height >= 0);
    FEMRAD_CHECK_EQ(image.rgb.size(),
                    static_cast<size_t>(image.width) * image.height * 3);
}

using detail::clamp_barycentric;

// ---------------------------------------------------------------------------------
// Camera view

// The pinhole camera over the sample grid of W_s × H_s = W·n × H·n samples. Sample
// (X, Y) looks along sx·right + sy·up + forward in world space, with
//   sx = (2 (X + ½) / W_s − 1) · tan(fov/2) · W / H,
//   sy = (1 − 2 (Y + ½) / H_s) · tan(fov/2),
// so sample row 0 is the top of the image and pixels are square.
struct View {
    Vec3 eye{0.0}, right{0.0}, up{0.0}, forward{0.0};
    int samples_x = 0, samples_y = 0;
    double sx_scale = 0.0, sy_scale = 0.0;
    double near = 0.0;

    double sx(int X) const { return (2.0 * (X + 0.5) / samples_x - 1.0) * sx_scale; }
    double sy(int Y) const { return (1.0 - 2.0 * (Y + 0.5) / samples_y) * sy_scale; }
    // Continuous sample coordinates of a screen point (inverse of sx, sy).
    double column(double s) const { return (s / sx_scale + 1.0) * samples_x / 2.0 - 0.5; }
    double row(double t) const { return (1.0 - t / sy_scale) * samples_y / 2.0 - 0.5; }
    Vec3 local(const Vec3& p) const {
        const Vec3 d = p - eye;
        return {glm::dot(d, right), glm::dot(d, up), glm::dot(d, forward)};
    }
};

View make_view(const Mesh& mesh, const Camera& camera, int n) {
    if (n < 1 || n > kMaxSamplesPerPixelAxis)
        throw InputError("image", "",
                         "samples per pixel axis " + std::to_string(n) +
                             " is not in [1, " + std::to_string(kMaxSamplesPerPixelAxis) +
                             "]");
    const auto side = [n](int pixels, const char* pointer) {
        if (pixels < 1 || static_cast<long>(pixels) * n > kMaxRenderSide)
            throw InputError(
                "scene", pointer,
                std::to_string(pixels) +
                    (n > 1 ? " × " + std::to_string(n) + " samples per pixel" : "") +
                    " is not in [1, " + std::to_string(kMaxRenderSide) + "]");
    };
    side(camera.width, "/camera/width");
    side(camera.height, "/camera/height");
    if (!(camera.fov_y_degrees > 0.0 && camera.fov_y_degrees < 180.0))
        throw InputError("scene", "/camera/fov_y",
                         format_double(camera.fov_y_degrees) + " is not in (0, 180)");
    const Vec3 forward = camera.look_at - camera.position;
    const double forward_length = glm::length(forward);
    if (!(forward_length > 0.0) || !std::isfinite(forward_length))
        throw InputError("scene", "/camera/look_at",
                         "does not define a viewing direction from the position");
    const Vec3 right = glm::cross(forward, camera.up);
    const double right_length = glm::length(right);
    if (!(right_length > kParallelSine * forward_length * glm::length(camera.up)))
        throw InputError("scene", "/camera/up",
                         "is zero or parallel to the viewing direction");

    View v;
    v.eye = camera.position;
    v.forward = forward / forward_length;
    v.right = right / right_length;
    v.up = glm::cross(v.right, v.forward);
    v.samples_x = camera.width * n;
    v.samples_y = camera.height * n;
    const double tan_half =
        std::tan(camera.fov_y_degrees * std::numbers::pi / 360.0);  // tan(fov/2)
    v.sy_scale = tan_half;
    v.sx_scale = tan_half * camera.width / camera.height;

    Vec3 lo(std::numeric_limits<double>::infinity()), hi(-lo);
    for (const Element& e : mesh.elements)
        for (const Vec3& p : e.vertices) {
            lo = glm::min(lo, p);
            hi = glm::max(hi, p);
        }
    const double scale = mesh.elements.empty() ? 1.0 : glm::length(hi - lo);
    v.near = kNearRelative * std::max(scale, 1e-300);
    return v;
}

// One element prepared for the camera's sample grid.
struct Raster {
    int n_edges = 0;
    std::array<Vec3, 4> m{};  // homogeneous edge functions, inside: m·(sx, sy, 1) > 0
    std::array<bool, 4> owns_zero{};
    Vec3 inv_depth{0.0};                   // 1/λ = inv_depth·(sx, sy, 1)
    int x0 = 0, x1 = -1, y0 = 0, y1 = -1;  // sample box, inclusive
};

bool lexicographically_less(const Vec3& a, const Vec3& b) {
    if (a.x != b.x)
        return a.x < b.x;
    if (a.y != b.y)
        return a.y < b.y;
    return a.z < b.z;
}

// The raster setup of element e, or nothing when it cannot be seen: a back face, edge
// on, behind the near plane or outside the image.
std::optional<Raster> setup(const View& view, const Element& e) {
    const auto& v = e.vertices;
    const Vec3 c = glm::cross(v[1] - v[0], v[2] - v[0]);
    const double c2 = glm::dot(c, c);
    if (!(c2 > 0.0))
        return std::nullopt;
    const Vec3 normal = c / std::sqrt(c2);
    // One-sided surfaces: only a front face that faces the eye is drawn.
    const double h = glm::dot(normal, v[0] - view.eye);
    if (!(h < 0.0))
        return std::nullopt;

    std::array<Vec3, 3> P;
    for (int k = 0; k < 3; ++k)
        P[k] = view.local(v[k]);
    if (P[0].z < view.near && P[1].z < view.near && P[2].z < view.near)
        return std::nullopt;

    // Clip against the near plane (depth ≥ near) [SH74]. A crossing point is
    // interpolated from the lexicographically smaller end, so both elements sharing an
    // edge compute the same point.
    std::array<Vec3, 4> poly;
    int n_poly = 0;
    for (int k = 0; k < 3; ++k) {
        const int l = (k + 1) % 3;
        const bool in_k = P[k].z >= view.near, in_l = P[l].z >= view.near;
        if (in_k)
            poly[n_poly++] = P[k];
        if (in_k != in_l) {
            const bool k_first = lexicographically_less(P[k], P[l]);
            const Vec3& a = k_first ? P[k] : P[l];
            const Vec3& b = k_first ? P[l] : P[k];
            const double t = (view.near - a.z) / (b.z - a.z);
            poly[n_poly++] = a + t * (b - a);
        }
    }

    // Sample box from the projections (every clipped depth is ≥ near > 0), one sample
    // wider on each side against rounding: the exact test below decides.
    double smin = std::numeric_limits<double>::infinity(), smax = -smin, tmin = smin,
           tmax = -smin;
    for (int k = 0; k < n_poly; ++k) {
        const double s = poly[k].x / poly[k].z, t = poly[k].y / poly[k].z;
        smin = std::min(smin, s);
        smax = std::max(smax, s);
        tmin = std::min(tmin, t);
        tmax = std::max(tmax, t);
    }
    const double W = view.samples_x, H = view.samples_y;
    const double cmin = std::clamp(std::floor(view.column(smin)), -1.0, W);
    const double cmax = std::clamp(std::ceil(view.column(smax)), -1.0, W);
    const double rmin = std::clamp(std::floor(view.row(tmax)), -1.0, H);
    const double rmax = std::clamp(std::ceil(view.row(tmin)), -1.0, H);
    Raster r;
    r.x0 = std::max(0, static_cast<int>(cmin));
    r.x1 = std::min(view.samples_x - 1, static_cast<int>(cmax));
    r.y0 = std::max(0, static_cast<int>(rmin));
    r.y1 = std::min(view.samples_y - 1, static_cast<int>(rmax));
    if (r.x0 > r.x1 || r.y0 > r.y1)
        return std::nullopt;

    // Homogeneous edge functions [OG97]: the plane through the eye and the edge
    // (P_k, P_l) has normal P_k × P_l; a sample direction (sx, sy, 1) is inside when
    // every m_k·(sx, sy, 1) > 0, the winding det[P0 P1 P2] fixing the sign. Exact
    // for vertices next to the eye, whose projections are huge. A sample exactly on a
    // shared edge goes to the element whose m_k is lexicographically positive: the
    // other element computes exactly −m_k.
    const double winding = glm::dot(glm::cross(P[0], P[1]), P[2]);
    if (winding == 0.0)
        return std::nullopt;  // seen edge-on
    const double orient = winding > 0.0 ? 1.0 : -1.0;
    r.n_edges = n_poly;
    for (int k = 0; k < n_poly; ++k) {
        r.m[k] = orient * glm::cross(poly[k], poly[(k + 1) % n_poly]);
        r.owns_zero[k] = r.m[k].x > 0.0 || (r.m[k].x == 0.0 && r.m[k].y > 0.0);
    }
    // 1/λ at direction d = (sx, sy, 1) in the camera frame: λ = h / (n·d).
    r.inv_depth = Vec3(glm::dot(normal, view.right), glm::dot(normal, view.up),
                       glm::dot(normal, view.forward)) /
                  h;
    return r;
}

bool inside(const Raster& r, double sx, double sy) {
    for (int k = 0; k < r.n_edges; ++k) {
        const double E = r.m[k].x * sx + r.m[k].y * sy + r.m[k].z;
        if (!(E > 0.0 || (E == 0.0 && r.owns_zero[k])))
            return false;
    }
    return true;
}

// B̃ seen along sample direction (sx, sy, 1) on element e: the ray meets the element's
// plane at eye + λ d, whose barycentric coordinates come from the dual basis of the
// element's edges.
Rgb radiosity_seen(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                   const View& view, int e, double sx, double sy) {
    const auto& v = mesh.elements[e].vertices;
    const Vec3 e1 = v[1] - v[0], e2 = v[2] - v[0];
    const Vec3 c = glm::cross(e1, e2);
    const double c2 = glm::dot(c, c);
    const Vec3 d = sx * view.right + sy * view.up + view.forward;
    const Vec3 to_eye = view.eye - v[0];
    const double lambda = -glm::dot(c, to_eye) / glm::dot(c, d);
    const Vec3 y = to_eye + lambda * d;
    // Dual basis of (e1, e2) in the plane: L2 = (e2 × c)·y/|c|², L3 = (c × e1)·y/|c|².
    const double L2 = glm::dot(glm::cross(e2, c), y) / c2;
    const double L3 = glm::dot(glm::cross(c, e1), y) / c2;
    return reconstruct(mesh, nodes, e, clamp_barycentric(L2, L3));
}

// ---------------------------------------------------------------------------------
// Orthographic surface view

// Throws unless `surface` has elements (before any other check of the view).
void check_has_elements(const Mesh& mesh, int surface) {
    for (const Element& e : mesh.elements)
        if (e.surface == surface)
            return;
    throw InputError("image", "",
                     "surface " + std::to_string(surface) + " has no elements");
}

// Pixel (x, y) shows B̃ at the plane point (u_min + (x + ½) du, v_max − (y + ½) dv) of
// the locator's bounding box, found by point location (locate.hpp).
Image orthographic(const Mesh& mesh, const std::vector<NodeResult>& nodes, int surface,
                   int width, const Vec3& u_axis) {
    check_has_elements(mesh, surface);
    if (width < 1 || width > kMaxRenderSide)
        throw InputError("image", "",
                         "width " + std::to_string(width) + " is not in [1, " +
                             std::to_string(kMaxRenderSide) + "]");
    FEMRAD_CHECK_LT(surface, static_cast<int>(mesh.surface_normals.size()));
    const SurfaceLocator locator(mesh, surface, u_axis);
    const double umin = locator.u_min(), vmax = locator.v_max();
    const double ext_u = locator.u_max() - umin, ext_v = vmax - locator.v_min();
    FEMRAD_CHECK(ext_u > 0.0 && ext_v > 0.0);
    const double aspect = ext_v / ext_u;
    const int height = static_cast<int>(
        std::clamp(std::round(width * aspect), 1.0, static_cast<double>(kMaxRenderSide)));
    const double du = ext_u / width, dv = ext_v / height;

    Image image(width, height);
    image.frame = PixelFrame{locator.origin() + umin * locator.u() + vmax * locator.v(),
                             du * locator.u(), -dv * locator.v()};
    tbb::parallel_for(tbb::blocked_range<int>(0, height), [&](const auto& rows) {
        for (int y = rows.begin(); y < rows.end(); ++y) {
            const double pv = vmax - (y + 0.5) * dv;
            for (int x = 0; x < width; ++x) {
                const double pu = umin + (x + 0.5) * du;
                const auto location = locator.locate_plane(pu, pv);
                if (!location)
                    continue;
                const Rgb B = reconstruct(mesh, nodes, location->element, location->bary);
                for (int ch = 0; ch < 3; ++ch)
                    image.at(x, y, ch) = static_cast<float>(B[ch]);
            }
        }
    });
    return image;
}

// sRGB transfer function (IEC 61966-2-1) of a linear value in [0, 1].
double srgb_encode(double x) {
    return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
}

// A mesh far from ordinary size (a scene of 1e200 units), and the points that look at
// it, in the frame of its bounding box (SceneFrame): the view's cross products and
// squared lengths stay in the double range there. Scenes of ordinary size are drawn as
// they are.
struct FramedMesh {
    Mesh mesh;
    std::vector<NodeResult> nodes;
    SceneFrame frame;
};

// An image drawn in a frame, with its pixel frame moved back to the scene's units.
Image in_world(Image image, const SceneFrame& f) {
    if (image.frame) {
        PixelFrame& p = *image.frame;
        p.origin = f.point_to_world(p.origin);
        p.step_x =
            Vec3(f.to_world(p.step_x.x), f.to_world(p.step_x.y), f.to_world(p.step_x.z));
        p.step_y =
            Vec3(f.to_world(p.step_y.x), f.to_world(p.step_y.y), f.to_world(p.step_y.z));
    }
    return image;
}

std::optional<FramedMesh> framed(const Mesh& mesh, const std::vector<NodeResult>& nodes) {
    const SceneFrame frame = mesh_frame(mesh);
    if (frame.exponent == 0)
        return std::nullopt;
    FramedMesh f{mesh, nodes, frame};
    to_local(f.mesh, frame);
    for (NodeResult& node : f.nodes)
        node.position = frame.point_to_local(node.position);
    return f;
}

Image render_camera_as_given(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                             const Camera& camera, int samples_per_pixel_axis) {
    const int n = samples_per_pixel_axis;
    const View view = make_view(mesh, camera, n);
    FEMRAD_CHECK_EQ(nodes.size(), mesh.nodes.size());
    Image image(camera.width, camera.height);

    // Bin the visible elements by band of kBandRows pixel rows, in element order (the
    // z-test keeps the first of equal depths: the result does not depend on threads).
    const int band_samples = kBandRows * n;
    const int n_bands = (view.samples_y + band_samples - 1) / band_samples;
    const int n_elements = static_cast<int>(mesh.elements.size());
    std::vector<std::array<int, 2>> rows(mesh.elements.size(), {0, -1});
    tbb::parallel_for(tbb::blocked_range<int>(0, n_elements), [&](const auto& range) {
        for (int e = range.begin(); e < range.end(); ++e)
            if (const auto r = setup(view, mesh.elements[e]))
                rows[e] = {r->y0, r->y1};
    });
    std::vector<int> offsets(static_cast<size_t>(n_bands) + 1, 0), binned;
    for (const auto& [y0, y1] : rows)
        if (y0 <= y1)
            for (int b = y0 / band_samples; b <= y1 / band_samples; ++b)
                ++offsets[b + 1];
    for (int b = 0; b < n_bands; ++b)
        offsets[b + 1] += offsets[b];
    binned.resize(static_cast<size_t>(offsets.back()));
    std::vector<int> fill(offsets.begin(), offsets.end() - 1);
    for (int e = 0; e < n_elements; ++e)
        if (rows[e][0] <= rows[e][1])
            for (int b = rows[e][0] / band_samples; b <= rows[e][1] / band_samples; ++b)
                binned[static_cast<size_t>(fill[b]++)] = e;

    tbb::parallel_for(tbb::blocked_range<int>(0, n_bands, 1), [&](const auto& bands) {
        std::vector<double> depth;  // 1/λ per sample, larger = nearer, 0 = empty
        std::vector<int> item;      // element per sample, −1 = empty
        std::vector<double> sum;    // per pixel of the band
        for (int b = bands.begin(); b < bands.end(); ++b) {
            const int Y0 = b * band_samples;
            const int Y1 = std::min(view.samples_y, Y0 + band_samples);  // exclusive
            const size_t count = static_cast<size_t>(Y1 - Y0) * view.samples_x;
            depth.assign(count, 0.0);
            item.assign(count, -1);
            // Rasterize the band's elements into its z-buffer.
            for (int k = offsets[b]; k < offsets[b + 1]; ++k) {
                const int e = binned[k];
                const auto r = setup(view, mesh.elements[e]);
                FEMRAD_CHECK(r.has_value());
                for (int Y = std::max(r->y0, Y0); Y <= std::min(r->y1, Y1 - 1); ++Y) {
                    const double sy = view.sy(Y);
                    const size_t row = static_cast<size_t>(Y - Y0) * view.samples_x;
                    for (int X = r->x0; X <= r->x1; ++X) {
                        const double sx = view.sx(X);
                        if (!inside(*r, sx, sy))
                            continue;
                        const double inv =
                            r->inv_depth.x * sx + r->inv_depth.y * sy + r->inv_depth.z;
                        if (inv > depth[row + X]) {
                            depth[row + X] = inv;
                            item[row + X] = e;
                        }
                    }
                }
            }
            // Resolve: B̃ at each covered sample, averaged over the pixel's n × n.
            const int y_first = Y0 / n, y_end = (Y1 + n - 1) / n;
            sum.assign(static_cast<size_t>(y_end - y_first) * camera.width * 3, 0.0);
            for (int Y = Y0; Y < Y1; ++Y) {
                const double sy = view.sy(Y);
                const size_t row = static_cast<size_t>(Y - Y0) * view.samples_x;
                for (int X = 0; X < view.samples_x; ++X) {
                    const int e = item[row + X];
                    if (e < 0)
                        continue;
                    const Rgb B = radiosity_seen(mesh, nodes, view, e, view.sx(X), sy);
                    const size_t p =
                        (static_cast<size_t>(Y / n - y_first) * camera.width + X / n) * 3;
                    for (int c = 0; c < 3; ++c)
                        sum[p + c] += B[c];
                }
            }
            const double weight = 1.0 / (static_cast<double>(n) * n);
            for (int y = y_first; y < y_end; ++y)
                for (int x = 0; x < camera.width; ++x) {
                    const double* s =
                        &sum[(static_cast<size_t>(y - y_first) * camera.width + x) * 3];
                    for (int c = 0; c < 3; ++c)
                        image.at(x, y, c) = static_cast<float>(weight * s[c]);
                }
        }
    });
    return image;
}

}  // namespace

Image render_camera(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                    const Camera& camera, int samples_per_pixel_axis) {
    if (const auto f = framed(mesh, nodes)) {
        Camera local = camera;
        local.position = f->frame.point_to_local(camera.position);
        local.look_at = f->frame.point_to_local(camera.look_at);
        return render_camera_as_given(f->mesh, f->nodes, local, samples_per_pixel_axis);
    }
    return render_camera_as_given(mesh, nodes, camera, samples_per_pixel_axis);
}

Image render_surface_orthographic(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                                  int surface, int width) {
    FEMRAD_CHECK_EQ(nodes.size(), mesh.nodes.size());
    if (const auto f = framed(mesh, nodes))
        return in_world(orthographic(f->mesh, f->nodes, surface, width, Vec3(0.0)),
                        f->frame);
    // u along the first edge of the surface's first element: the locator's default.
    return orthographic(mesh, nodes, surface, width, Vec3(0.0));
}

Image render_surface_orthographic(const Scene& scene, const Mesh& mesh,
                                  const std::vector<NodeResult>& nodes, int surface,
                                  int width) {
    FEMRAD_CHECK_EQ(nodes.size(), mesh.nodes.size());
    if (surface < 0 || surface >= static_cast<int>(scene.surfaces.size()))
        throw InputError("image", "", "no surface " + std::to_string(surface));
    const auto& v = scene.surfaces[surface].vertices;
    // Only the direction of the first edge matters: scaled by the frame, it stays one.
    if (const auto f = framed(mesh, nodes))
        return in_world(
            orthographic(f->mesh, f->nodes, surface, width,
                         f->frame.point_to_local(v[1]) - f->frame.point_to_local(v[0])),
            f->frame);
    return orthographic(mesh, nodes, surface, width, v[1] - v[0]);
}

int find_surface(const Scene& scene, const std::string& name) {
    if (name.empty())
        return -1;
    for (int s = 0; s < static_cast<int>(scene.surfaces.size()); ++s)
        if (scene.surfaces[s].name.starts_with(name))
            return s;
    return -1;
}

void write_exr(const std::string& path, const Image& image) {
    check_image(image);
    if (image.width == 0 || image.height == 0)
        throw InputError("image", "", "cannot write " + path + ": the image is empty");
    try {
        Imf::Header header(image.width, image.height);  // data window from (0, 0)
        header.compression() = Imf::ZIP_COMPRESSION;
        if (image.frame) {
            const auto v3 = [](const Vec3& x) {
                return Imf::V3dAttribute({x.x, x.y, x.z});
            };
            header.insert(kFrameOrigin, v3(image.frame->origin));
            header.insert(kFrameStepX, v3(image.frame->step_x));
            header.insert(kFrameStepY, v3(image.frame->step_y));
            header.insert(
                "femradPixelFrame",
                Imf::StringAttribute(
                    "the centre of pixel (x, y) is the scene point femradOrigin + "
                    "(x + 0.5) femradStepX + (y + 0.5) femradStepY; values are "
                    "radiosity in the scene's units"));
        }
        Imf::FrameBuffer frame;
        // OpenEXR's slices take a non-const base even for writing; it only reads.
        char* base = reinterpret_cast<char*>(const_cast<float*>(image.rgb.data()));
        const size_t x_stride = 3 * sizeof(float);
        const size_t y_stride = x_stride * static_cast<size_t>(image.width);
        const char* names[3] = {"R", "G", "B"};
        for (int c = 0; c < 3; ++c) {
            header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
            frame.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float),
                                              x_stride, y_stride));
        }
        Imf::OutputFile file(path.c_str(), header);
        file.setFrameBuffer(frame);
        file.writePixels(image.height);
    } catch (const std::exception& e) {
        throw InputError("image", "", "cannot write " + path + ": " + e.what());
    } catch (...) {
        throw InputError("image", "", "cannot write " + path + ": unknown error");
    }
}

Image read_exr(const std::string& path) {
    try {
        Imf::InputFile file(path.c_str());
        const Imath::Box2i window = file.header().dataWindow();
        const long w = static_cast<long>(window.max.x) - window.min.x + 1;
        const long h = static_cast<long>(window.max.y) - window.min.y + 1;
        if (w < 1 || h < 1 || w > kMaxRenderSide || h > kMaxRenderSide)
            throw InputError("image", "",
                             "cannot read " + path + ": " + std::to_string(w) + " × " +
                                 std::to_string(h) + " pixels is not supported");
        const char* names[3] = {"R", "G", "B"};
        for (const char* name : names)
            if (file.header().channels().findChannel(name) == nullptr)
                throw InputError("image", "",
                                 "cannot read " + path + ": no channel " + name);
        Image image(static_cast<int>(w), static_cast<int>(h));
        Imf::FrameBuffer frame;
        const size_t x_stride = 3 * sizeof(float);
        const size_t y_stride = x_stride * static_cast<size_t>(w);
        for (int c = 0; c < 3; ++c)
            frame.insert(names[c], Imf::Slice::Make(Imf::FLOAT, image.rgb.data() + c,
                                                    window, x_stride, y_stride));
        file.setFrameBuffer(frame);
        file.readPixels(window.min.y, window.max.y);
        const auto* o = file.header().findTypedAttribute<Imf::V3dAttribute>(kFrameOrigin);
        const auto* sx = file.header().findTypedAttribute<Imf::V3dAttribute>(kFrameStepX);
        const auto* sy = file.header().findTypedAttribute<Imf::V3dAttribute>(kFrameStepY);
        if (o && sx && sy) {
            const auto v3 = [](const Imath::V3d& x) { return Vec3(x.x, x.y, x.z); };
            image.frame = PixelFrame{v3(o->value()), v3(sx->value()), v3(sy->value())};
        }
        return image;
    } catch (const InputError&) {
        throw;
    } catch (const std::exception& e) {
        throw InputError("image", "", "cannot read " + path + ": " + e.what());
    } catch (...) {
        throw InputError("image", "", "cannot read " + path + ": unknown error");
    }
}

void write_png(const std::string& path, const Image& image, double exposure) {
    check_image(image);
    if (!std::isfinite(exposure))
        throw InputError("image", "",
                         "cannot write " + path + ": exposure " +
                             format_double(exposure) + " is not finite");
    if (image.width == 0 || image.height == 0)
        throw InputError("image", "", "cannot write " + path + ": the image is empty");
    const double scale = std::exp2(exposure);
    std::vector<unsigned char> bytes(image.rgb.size());
    for (size_t i = 0; i < bytes.size(); ++i) {
        const double x = scale * static_cast<double>(image.rgb[i]);
        // Exposure, clamp to [0, 1] (NaN → 0), sRGB encoding, 8-bit rounding.
        const double clamped = x > 0.0 ? std::min(x, 1.0) : 0.0;
        bytes[i] = static_cast<unsigned char>(std::lround(255.0 * srgb_encode(clamped)));
    }
    png_image png;
    std::memset(&png, 0, sizeof png);
    png.version = PNG_IMAGE_VERSION;
    png.width = static_cast<png_uint_32>(image.width);
    png.height = static_cast<png_uint_32>(image.height);
    png.format = PNG_FORMAT_RGB;  // 8-bit, sRGB-encoded: written with an sRGB chunk
    const int ok =
        png_image_write_to_file(&png, path.c_str(), 0, bytes.data(), 0, nullptr);
    const std::string message = png.message;
    png_image_free(&png);
    if (!ok)
        throw InputError("image", "", "cannot write " + path + ": " + message);
}

double auto_exposure(const Image& image) {
    check_image(image);
    std::vector<double> Y;
    Y.reserve(static_cast<size_t>(image.width) * image.height);
    for (size_t i = 0; i < image.rgb.size(); i += 3) {
        // Rec. 709 / sRGB luminance weights.
        const double y = 0.2126 * static_cast<double>(image.rgb[i]) +
                         0.7152 * static_cast<double>(image.rgb[i + 1]) +
                         0.0722 * static_cast<double>(image.rgb[i + 2]);
        if (y > 0.0 && std::isfinite(y))
            Y.push_back(y);
    }
    if (Y.empty())
        return 0.0;
    const auto rank = static_cast<size_t>(0.95 * static_cast<double>(Y.size() - 1));
    std::nth_element(Y.begin(), Y.begin() + static_cast<long>(rank), Y.end());
    constexpr double kTarget = 0.8;  // where the 95th percentile lands after exposure
    return std::log2(kTarget / Y[rank]);
}

}  // namespace femrad
