// Tests of the solution images (image.hpp): the camera and orthographic views must show
// B̃ [TM93, EQ 1] at the exact point seen. Nodal values are set to polynomials of
// position, which degree-p Lagrange elements reproduce exactly, so every pixel must
// equal the polynomial at the analytic ray–plane hit to float rounding; a Gouraud blend
// of nodal values, or barycentrics interpolated in screen space, would miss by far more.
#include <femrad/error.hpp>
#include <femrad/image.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>

#include <gtest/gtest.h>
#include <png.h>
#include <glm/geometric.hpp>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

namespace femrad {
namespace {

using Field = std::function<Rgb(const Vec3&)>;

Surface quad(std::string name, std::vector<Vec3> v) {
    return Surface{std::move(name), std::move(v), {1, 1, 1}, {0.5, 0.5, 0.5}};
}

// The square [x0, x1] × [y0, y1] in the plane z, facing +z (or −z).
Surface square(std::string name, double x0, double x1, double y0, double y1, double z,
               bool facing_up = true) {
    std::vector<Vec3> v = {{x0, y0, z}, {x1, y0, z}, {x1, y1, z}, {x0, y1, z}};
    if (!facing_up)
        std::swap(v[1], v[3]);
    return quad(std::move(name), std::move(v));
}

Mesh mesh_of(const Scene& s, int p, double h) {
    UniformMeshOptions o;
    o.degree = p;
    o.max_edge = h;
    return uniform_mesh(s, o);
}

// Nodal radiosity = field(node position); `per_surface` overrides a surface's field.
std::vector<NodeResult> nodes_of(
    const Mesh& m, const Field& field,
    const std::vector<std::optional<Field>>& per_surface = {}) {
    std::vector<NodeResult> out;
    for (const Node& n : m.nodes) {
        const bool own = n.surface < static_cast<int>(per_surface.size()) &&
                         per_surface[n.surface].has_value();
        out.push_back({n.position, n.surface,
                       own ? (*per_surface[n.surface])(n.position) : field(n.position)});
    }
    return out;
}

// A polynomial of total degree p in position, different per channel.
Field polynomial(int p) {
    return [p](const Vec3& q) -> Rgb {
        const double x = q.x, y = q.y, z = q.z;
        Rgb B{1.0 + 0.5 * x - 0.25 * y + 0.1 * z, 2.0 - x + 0.1 * y, 0.3 + y};
        if (p >= 2) {
            B[0] += 0.8 * x * x - 0.6 * x * y + 0.3 * y * y;
            B[1] += -x * x + 0.7 * y * z;
            B[2] += x * y;
        }
        if (p >= 3) {
            B[0] += x * x * x - 0.5 * x * x * y + 0.25 * y * y * y;
            B[1] += 0.4 * x * y * y;
            B[2] += -0.3 * y * y * y + x * x * z;
        }
        return B;
    };
}

// The test's own pinhole camera (docs/images.md): direction of the point (fx, fy) of
// the image, in pixels from the top-left corner.
struct Pinhole {
    Vec3 eye, right, up, forward;
    double tan_half, aspect;
    int width, height;

    explicit Pinhole(const Camera& c)
        : eye(c.position),
          forward(glm::normalize(c.look_at - c.position)),
          tan_half(std::tan(c.fov_y_degrees * std::numbers::pi / 360.0)),
          aspect(static_cast<double>(c.width) / c.height),
          width(c.width),
          height(c.height) {
        right = glm::normalize(glm::cross(forward, c.up));
        up = glm::cross(right, forward);
    }
    Vec3 direction(double fx, double fy) const {
        const double sx = (2.0 * fx / width - 1.0) * tan_half * aspect;
        const double sy = (1.0 - 2.0 * fy / height) * tan_half;
        return sx * right + sy * up + forward;
    }
};

// Where the ray from `eye` along `d` meets the plane z = z0 going forward, if it does.
std::optional<Vec3> hit_plane_z(const Vec3& eye, const Vec3& d, double z0) {
    if (d.z == 0.0)
        return std::nullopt;
    const double lambda = (z0 - eye.z) / d.z;
    if (!(lambda > 0.0))
        return std::nullopt;
    return eye + lambda * d;
}

enum class Where { kInside, kOutside, kNearEdge };
Where classify(const std::optional<Vec3>& hit, double x0, double x1, double y0, double y1,
               double margin = 1e-6) {
    if (!hit)
        return Where::kOutside;
    const double dx = std::min(hit->x - x0, x1 - hit->x);
    const double dy = std::min(hit->y - y0, y1 - hit->y);
    const double d = std::min(dx, dy);
    return d > margin ? Where::kInside
                      : (d < -margin ? Where::kOutside : Where::kNearEdge);
}

// Tolerance for a float pixel against a double value of size ~1..10.
double float_tolerance(double value) {
    return 1e-5 * std::max(1.0, std::abs(value));
}

// The element of surface `s` containing the in-plane point q (z = const plates).
int element_at(const Mesh& m, int s, const Vec3& q, std::array<double, 3>& L) {
    for (int e = 0; e < static_cast<int>(m.elements.size()); ++e) {
        if (m.elements[e].surface != s)
            continue;
        const auto& v = m.elements[e].vertices;
        const double det =
            (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y);
        const double L2 =
            ((q.x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (q.y - v[0].y)) /
            det;
        const double L3 =
            ((v[1].x - v[0].x) * (q.y - v[0].y) - (q.x - v[0].x) * (v[1].y - v[0].y)) /
            det;
        if (L2 >= -1e-12 && L3 >= -1e-12 && 1.0 - L2 - L3 >= -1e-12) {
            L = {1.0 - L2 - L3, L2, L3};
            return e;
        }
    }
    return -1;
}

std::string temp_path(const std::string& name) {
    return (std::filesystem::path(::testing::TempDir()) / ("femrad_image_test_" + name))
        .string();
}

TEST(Image, CameraShowsTheExactPolynomialAtTheHitPoint) {
    // Degree-p elements reproduce a degree-p polynomial exactly, so each pixel must be
    // the polynomial at its ray's hit on the plate. For p ≥ 2 the test also checks that
    // it would catch a Gouraud image: linear interpolation of the corner values misses
    // by far more than the tolerance.
    Scene scene;
    scene.surfaces.push_back(square("plate", 0, 1, 0, 1, 0));
    Camera cam;
    cam.position = {0.2, -0.6, 1.2};
    cam.look_at = {0.5, 0.5, 0.0};
    cam.up = {0, 0, 1};
    cam.fov_y_degrees = 50;
    cam.width = 80;
    cam.height = 60;
    const Pinhole pin(cam);
    for (int p = 1; p <= 3; ++p) {
        const Mesh mesh = mesh_of(scene, p, 0.3);
        const Field f = polynomial(p);
        const Image image = render_camera(mesh, nodes_of(mesh, f), cam);
        ASSERT_EQ(image.width, cam.width);
        ASSERT_EQ(image.height, cam.height);
        int inside = 0, outside = 0;
        double gouraud_error = 0.0;
        for (int y = 0; y < image.height; ++y)
            for (int x = 0; x < image.width; ++x) {
                const auto hit =
                    hit_plane_z(pin.eye, pin.direction(x + 0.5, y + 0.5), 0.0);
                const Where w = classify(hit, 0, 1, 0, 1);
                if (w == Where::kNearEdge)
                    continue;
                const Rgb expected = w == Where::kInside ? f(*hit) : Rgb{0, 0, 0};
                for (int c = 0; c < 3; ++c)
                    ASSERT_NEAR(image.at(x, y, c), expected[c],
                                float_tolerance(expected[c]))
                        << "p=" << p << " pixel (" << x << ", " << y << ") channel " << c;
                if (w == Where::kOutside) {
                    ++outside;
                    continue;
                }
                ++inside;
                std::array<double, 3> L{};
                const int e = element_at(mesh, 0, *hit, L);
                ASSERT_GE(e, 0);
                const auto& v = mesh.elements[e].vertices;
                for (int c = 0; c < 3; ++c) {
                    const double linear =
                        L[0] * f(v[0])[c] + L[1] * f(v[1])[c] + L[2] * f(v[2])[c];
                    gouraud_error =
                        std::max(gouraud_error, std::abs(linear - expected[c]));
                }
            }
        EXPECT_GT(inside, 1000) << "p=" << p;
        EXPECT_GT(outside, 100) << "p=" << p;
        if (p >= 2) {
            EXPECT_GT(gouraud_error, 1e-3) << "p=" << p;
        }
    }
}

TEST(Image, NearerFrontFacesHideFartherOnesAndBackFacesAreTransparent) {
    // A plate at z = 0 (field f), a small plate at z = 0.5 (constant 7) in front of it,
    // and a big plate at z = 0.8 (constant 9) facing away from the camera above: its
    // back is transparent. Both orders of the two front plates, so that neither "first
    // drawn wins" nor "last drawn wins" can pass for a z-buffer.
    const Field f = polynomial(2);
    const Field seven = [](const Vec3&) { return Rgb{7, 7, 7}; };
    const Field nine = [](const Vec3&) { return Rgb{9, 9, 9}; };
    for (bool small_first : {false, true}) {
        Scene scene;
        std::vector<std::optional<Field>> fields;
        auto add = [&](Surface s, std::optional<Field> field) {
            scene.surfaces.push_back(std::move(s));
            fields.push_back(std::move(field));
        };
        if (small_first)
            add(square("small", 0.3, 0.6, 0.35, 0.7, 0.5), seven);
        add(square("floor", 0, 1, 0, 1, 0), std::nullopt);
        if (!small_first)
            add(square("small", 0.3, 0.6, 0.35, 0.7, 0.5), seven);
        add(square("away", -1, 2, -1, 2, 0.8, false), nine);
        const Mesh mesh = mesh_of(scene, 2, 0.25);
        const auto nodes = nodes_of(mesh, f, fields);
        Camera cam;
        cam.position = {0.45, 0.4, 1.6};
        cam.look_at = {0.5, 0.5, 0.0};
        cam.fov_y_degrees = 45;
        cam.width = 64;
        cam.height = 64;
        const Pinhole pin(cam);
        const Image image = render_camera(mesh, nodes, cam);
        int small_seen = 0, floor_seen = 0;
        for (int y = 0; y < image.height; ++y)
            for (int x = 0; x < image.width; ++x) {
                const Vec3 d = pin.direction(x + 0.5, y + 0.5);
                const Where on_small =
                    classify(hit_plane_z(pin.eye, d, 0.5), 0.3, 0.6, 0.35, 0.7);
                const auto floor_hit = hit_plane_z(pin.eye, d, 0.0);
                const Where on_floor = classify(floor_hit, 0, 1, 0, 1);
                if (on_small == Where::kNearEdge ||
                    (on_small == Where::kOutside && on_floor == Where::kNearEdge))
                    continue;
                Rgb expected{0, 0, 0};
                if (on_small == Where::kInside) {
                    expected = {7, 7, 7};
                    ++small_seen;
                } else if (on_floor == Where::kInside) {
                    expected = f(*floor_hit);
                    ++floor_seen;
                }
                for (int c = 0; c < 3; ++c)
                    ASSERT_NEAR(image.at(x, y, c), expected[c],
                                float_tolerance(expected[c]))
                        << "small_first=" << small_first << " pixel (" << x << ", " << y
                        << ") channel " << c;
            }
        EXPECT_GT(small_seen, 100);
        EXPECT_GT(floor_seen, 1000);

        // From below, every plate shows its back except "away", which faces down: only
        // it is seen, wherever the view meets it.
        cam.position = {0.5, 0.5, -1.2};
        const Image below = render_camera(mesh, nodes, cam);
        const Pinhole under(cam);
        for (int y = 0; y < below.height; ++y)
            for (int x = 0; x < below.width; ++x) {
                const Where w = classify(
                    hit_plane_z(under.eye, under.direction(x + 0.5, y + 0.5), 0.8), -1, 2,
                    -1, 2);
                if (w == Where::kNearEdge)
                    continue;
                const float expected = w == Where::kInside ? 9.0f : 0.0f;
                ASSERT_NEAR(below.at(x, y, 1), expected, 1e-5f) << x << ", " << y;
            }

        // Without "away", nothing faces the camera below: the image is black.
        Scene two = scene;
        two.surfaces.pop_back();
        const Mesh mesh2 = mesh_of(two, 2, 0.25);
        const Image black = render_camera(mesh2, nodes_of(mesh2, f), cam);
        for (float v : black.rgb)
            ASSERT_EQ(v, 0.0f);
    }
}

TEST(Image, ClippedElementsAroundTheCameraLeaveNoCracks) {
    // A large floor reaching behind a low camera that looks at the horizon: elements
    // under the camera cross its near plane and are clipped, and every pixel below the
    // horizon must be the (linear) field at its hit, none left as background.
    Scene scene;
    scene.surfaces.push_back(square("floor", -10, 10, -10, 10, 0));
    const Mesh mesh = mesh_of(scene, 1, 0.37);
    const Field f = polynomial(1);
    Camera cam;
    cam.position = {0.05, 0.1, 0.15};
    cam.look_at = {3.0, 1.0, 0.05};
    cam.up = {0, 0, 1};
    cam.fov_y_degrees = 150;
    cam.width = 96;
    cam.height = 72;
    const Pinhole pin(cam);
    const Image image = render_camera(mesh, nodes_of(mesh, f), cam);
    int inside = 0;
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const auto hit = hit_plane_z(pin.eye, pin.direction(x + 0.5, y + 0.5), 0.0);
            const Where w = classify(hit, -10, 10, -10, 10);
            if (w == Where::kNearEdge)
                continue;
            const Rgb expected = w == Where::kInside ? f(*hit) : Rgb{0, 0, 0};
            inside += w == Where::kInside;
            for (int c = 0; c < 3; ++c)
                ASSERT_NEAR(image.at(x, y, c), expected[c], float_tolerance(expected[c]))
                    << "pixel (" << x << ", " << y << ") channel " << c;
        }
    EXPECT_GT(inside, 2000);
}

TEST(Image, SupersamplingAveragesTheSubPixelSamples) {
    Scene scene;
    scene.surfaces.push_back(square("plate", 0, 1, 0, 1, 0));
    const Mesh mesh = mesh_of(scene, 2, 0.4);
    const Field f = polynomial(2);
    Camera cam;
    cam.position = {-0.3, -0.4, 1.0};
    cam.look_at = {0.5, 0.5, 0.0};
    cam.up = {0, 0, 1};
    cam.fov_y_degrees = 60;
    cam.width = 20;
    cam.height = 16;
    const int n = 3;
    const Pinhole pin(cam);
    const Image image = render_camera(mesh, nodes_of(mesh, f), cam, n);
    int checked = 0;
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            Rgb sum{0, 0, 0};
            bool near_edge = false;
            for (int j = 0; j < n; ++j)
                for (int i = 0; i < n; ++i) {
                    const auto hit = hit_plane_z(
                        pin.eye, pin.direction(x + (i + 0.5) / n, y + (j + 0.5) / n),
                        0.0);
                    const Where w = classify(hit, 0, 1, 0, 1);
                    near_edge = near_edge || w == Where::kNearEdge;
                    if (w == Where::kInside)
                        for (int c = 0; c < 3; ++c)
                            sum[c] += f(*hit)[c];
                }
            if (near_edge)
                continue;
            ++checked;
            for (int c = 0; c < 3; ++c) {
                const double expected = sum[c] / (n * n);
                ASSERT_NEAR(image.at(x, y, c), expected, float_tolerance(expected))
                    << "pixel (" << x << ", " << y << ") channel " << c;
            }
        }
    EXPECT_GT(checked, 200);
}

TEST(Image, CameraRejectsAViewThatIsNotOne) {
    Scene scene;
    scene.surfaces.push_back(square("plate", 0, 1, 0, 1, 0));
    const Mesh mesh = mesh_of(scene, 1, 0.5);
    const auto nodes = nodes_of(mesh, polynomial(1));
    Camera good;
    good.position = {0.5, 0.5, 2};
    good.look_at = {0.5, 0.5, 0};
    good.width = 8;
    good.height = 8;
    EXPECT_NO_THROW(render_camera(mesh, nodes, good));
    auto pointer_of = [&](Camera c, int n = 1) -> std::string {
        try {
            render_camera(mesh, nodes, c, n);
        } catch (const InputError& e) {
            return e.context() + ":" + e.pointer();
        }
        return "no error";
    };
    Camera c = good;
    c.fov_y_degrees = 0;
    EXPECT_EQ(pointer_of(c), "scene:/camera/fov_y");
    c.fov_y_degrees = 180;
    EXPECT_EQ(pointer_of(c), "scene:/camera/fov_y");
    c = good;
    c.look_at = c.position;
    EXPECT_EQ(pointer_of(c), "scene:/camera/look_at");
    c = good;
    c.up = {0, 0, 3};  // along the viewing direction
    EXPECT_EQ(pointer_of(c), "scene:/camera/up");
    c = good;
    c.width = 0;
    EXPECT_EQ(pointer_of(c), "scene:/camera/width");
    c = good;
    c.height = kMaxRenderSide + 1;
    EXPECT_EQ(pointer_of(c), "scene:/camera/height");
    EXPECT_EQ(pointer_of(good, 0), "image:");
    EXPECT_EQ(pointer_of(good, kMaxSamplesPerPixelAxis + 1), "image:");
}

TEST(Image, OrthographicViewShowsTheFieldInTheSurfacePlane) {
    // A 2 × 1 rectangle in a tilted plane: u along its first edge, v = n × u along the
    // second, so pixel (x, y) is V0 + (x + ½) (2 / W) u + (1 − (y + ½) / H) v.
    const Vec3 a = glm::normalize(Vec3(1.0, 0.5, 0.2));
    const Vec3 b = glm::normalize(glm::cross(Vec3(0.1, 0.3, 1.0), a));
    const Vec3 V0(0.1, 0.2, 0.3);
    Scene scene;
    scene.surfaces.push_back(square("other", 5, 6, 5, 6, 0));
    scene.surfaces.push_back(
        quad("tilted", {V0, V0 + 2.0 * a, V0 + 2.0 * a + b, V0 + b}));
    const Field f = polynomial(2);
    const Mesh mesh = mesh_of(scene, 2, 0.3);
    const auto nodes = nodes_of(mesh, f);
    const Image image = render_surface_orthographic(scene, mesh, nodes, 1, 64);
    ASSERT_EQ(image.width, 64);
    ASSERT_EQ(image.height, 32);
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const Vec3 q = V0 + (x + 0.5) * (2.0 / 64) * a + (1.0 - (y + 0.5) / 32) * b;
            const Rgb expected = f(q);
            for (int c = 0; c < 3; ++c)
                ASSERT_NEAR(image.at(x, y, c), expected[c], float_tolerance(expected[c]))
                    << "pixel (" << x << ", " << y << ") channel " << c;
        }

    // Without the scene, u runs along the first edge of the surface's first element;
    // the image spans the same rectangle in that frame.
    int first = 0;
    while (mesh.elements[first].surface != 1)
        ++first;
    const auto& v = mesh.elements[first].vertices;
    const Vec3 n = glm::cross(a, b);
    const Vec3 u = glm::normalize(v[1] - v[0]), w = glm::cross(n, u);
    const Image own = render_surface_orthographic(mesh, nodes, 1, 40);
    // The rectangle's corners in (u, w): its bounding box there.
    double umin = 1e300, umax = -1e300, wmin = 1e300, wmax = -1e300;
    for (const Vec3& corner : scene.surfaces[1].vertices) {
        umin = std::min(umin, glm::dot(corner - V0, u));
        umax = std::max(umax, glm::dot(corner - V0, u));
        wmin = std::min(wmin, glm::dot(corner - V0, w));
        wmax = std::max(wmax, glm::dot(corner - V0, w));
    }
    ASSERT_EQ(own.width, 40);
    ASSERT_EQ(own.height,
              static_cast<int>(std::round(40 * (wmax - wmin) / (umax - umin))));
    for (int y = 0; y < own.height; ++y)
        for (int x = 0; x < own.width; ++x) {
            const double pu = umin + (x + 0.5) * (umax - umin) / own.width;
            const double pw = wmax - (y + 0.5) * (wmax - wmin) / own.height;
            const Vec3 q = V0 + pu * u + pw * w;
            const Rgb expected = f(q);
            for (int c = 0; c < 3; ++c)
                ASSERT_NEAR(own.at(x, y, c), expected[c], float_tolerance(expected[c]))
                    << "pixel (" << x << ", " << y << ") channel " << c;
        }
}

// The image says where its pixels are: the frame's pixel centres are the points the
// pixels show, for a tilted rectangle and for the same scaled by 2^600 (drawn in the
// scene's frame, its pixel frame moved back to the scene's units); the EXR file keeps
// the frame, and the camera's image has none.
TEST(Image, OrthographicViewCarriesWherePixelsAre) {
    const Vec3 a = glm::normalize(Vec3(1.0, 0.5, 0.2));
    const Vec3 b = glm::normalize(glm::cross(Vec3(0.1, 0.3, 1.0), a));
    for (const double k : {1.0, std::ldexp(1.0, 600)}) {
        const Vec3 V0 = k * Vec3(0.1, 0.2, 0.3);
        Scene scene;
        scene.surfaces.push_back(
            quad("tilted", {V0, V0 + 2.0 * k * a, V0 + 2.0 * k * a + k * b, V0 + k * b}));
        JobSpec job;  // mesh_for meshes in the scene's frame, as a solve does
        job.scene = scene;
        job.max_edge = 0.3 * k;
        const Mesh mesh = mesh_for(job);
        std::vector<NodeResult> nodes;
        for (const Node& n : mesh.nodes) {
            const Vec3 d = (n.position - V0) / k;
            nodes.push_back(
                {n.position, n.surface, {glm::dot(d, a), glm::dot(d, b), 1.0}});
        }
        const Image image = render_surface_orthographic(scene, mesh, nodes, 0, 32);
        ASSERT_TRUE(image.frame.has_value());
        const PixelFrame& f = *image.frame;
        // Compared in units of k (a length of 2^600 units squares out of range).
        EXPECT_NEAR(glm::length(f.origin / k - (V0 / k + b)), 0.0, 1e-12);  // top left
        EXPECT_NEAR(glm::length(f.step_x / k - (2.0 / 32) * a), 0.0, 1e-12);
        EXPECT_NEAR(glm::length(f.step_y / k + (1.0 / 16) * b), 0.0, 1e-12);
        for (int y = 0; y < image.height; ++y)
            for (int x = 0; x < image.width; ++x) {
                const Vec3 q =
                    f.origin / k + (x + 0.5) * f.step_x / k + (y + 0.5) * f.step_y / k;
                const Vec3 d = q - V0 / k;
                ASSERT_NEAR(image.at(x, y, 0), glm::dot(d, a), 1e-5) << x << " " << y;
                ASSERT_NEAR(image.at(x, y, 1), glm::dot(d, b), 1e-5) << x << " " << y;
            }
        const std::string path = temp_path("framed.exr");
        write_exr(path, image);
        const Image back = read_exr(path);
        ASSERT_TRUE(back.frame.has_value());
        EXPECT_EQ(back.frame->origin, f.origin);
        EXPECT_EQ(back.frame->step_x, f.step_x);
        EXPECT_EQ(back.frame->step_y, f.step_y);
    }
    Image plain(2, 2);
    const std::string path = temp_path("unframed.exr");
    write_exr(path, plain);
    EXPECT_FALSE(read_exr(path).frame.has_value());
}

TEST(Image, OrthographicViewIsZeroOutsideAConcaveSurface) {
    // An L-shaped floor: the 1 × 1 notch at the top right of the 2 × 2 box is empty.
    Scene scene;
    scene.surfaces.push_back(quad(
        "floor-L", {{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}}));
    const Field f = polynomial(3);
    const Mesh mesh = mesh_of(scene, 3, 0.35);
    const Image image = render_surface_orthographic(scene, mesh, nodes_of(mesh, f),
                                                    find_surface(scene, "floor"), 40);
    ASSERT_EQ(image.width, 40);
    ASSERT_EQ(image.height, 40);
    int notch = 0;
    for (int y = 0; y < image.height; ++y)
        for (int x = 0; x < image.width; ++x) {
            const Vec3 q((x + 0.5) / 20, 2.0 - (y + 0.5) / 20, 0.0);
            const bool in_notch = q.x > 1.0 && q.y > 1.0;
            notch += in_notch;
            const Rgb expected = in_notch ? Rgb{0, 0, 0} : f(q);
            for (int c = 0; c < 3; ++c)
                ASSERT_NEAR(image.at(x, y, c), expected[c], float_tolerance(expected[c]))
                    << "pixel (" << x << ", " << y << ") channel " << c;
        }
    EXPECT_EQ(notch, 400);
    EXPECT_THROW(render_surface_orthographic(scene, mesh, nodes_of(mesh, f), 1, 40),
                 InputError);
    EXPECT_THROW(render_surface_orthographic(scene, mesh, nodes_of(mesh, f), 0, 0),
                 InputError);
}

TEST(Image, FindSurfaceMatchesTheFirstNameWithThePrefix) {
    const Scene cornell = builtin_scene("cornell");
    const int floor = find_surface(cornell, "floor");
    ASSERT_GE(floor, 0);
    EXPECT_EQ(cornell.surfaces[floor].name, "floor");
    const int ceiling = find_surface(cornell, "ceiling");
    ASSERT_GE(ceiling, 0);
    for (int s = 0; s < ceiling; ++s)
        EXPECT_FALSE(cornell.surfaces[s].name.starts_with("ceiling"));
    EXPECT_EQ(find_surface(cornell, "no-such-surface"), -1);
    EXPECT_EQ(find_surface(cornell, ""), -1);
}

TEST(Image, ExrRoundTripIsBitExact) {
    Image image(7, 5);
    // Ordinary values, negatives (higher-order B̃ may dip below 0), a subnormal, the
    // largest float, and values that are not exact in half precision.
    const float special[] = {0.0f,     -0.0f,         1.0f, -2.5f,
                             1.0e-40f, 3.4028235e38f, 0.1f, 1234.5678f};
    for (size_t i = 0; i < image.rgb.size(); ++i)
        image.rgb[i] = i < 8 ? special[i] : std::sin(static_cast<float>(i)) * 100.0f;
    const std::string path = temp_path("roundtrip.exr");
    write_exr(path, image);
    const Image back = read_exr(path);
    ASSERT_EQ(back.width, image.width);
    ASSERT_EQ(back.height, image.height);
    ASSERT_EQ(back.rgb.size(), image.rgb.size());
    for (size_t i = 0; i < image.rgb.size(); ++i)
        EXPECT_EQ(std::bit_cast<std::uint32_t>(back.rgb[i]),
                  std::bit_cast<std::uint32_t>(image.rgb[i]))
            << "i=" << i << ": " << back.rgb[i] << " vs " << image.rgb[i];

    // A rendered image survives too.
    Scene scene;
    scene.surfaces.push_back(square("plate", 0, 1, 0, 1, 0));
    const Mesh mesh = mesh_of(scene, 2, 0.5);
    Camera cam;
    cam.position = {0.5, 0.2, 1.5};
    cam.look_at = {0.5, 0.5, 0};
    cam.width = 33;
    cam.height = 17;
    const Image rendered = render_camera(mesh, nodes_of(mesh, polynomial(2)), cam);
    write_exr(path, rendered);
    const Image rendered_back = read_exr(path);
    ASSERT_EQ(rendered_back.width, 33);
    ASSERT_EQ(rendered_back.height, 17);
    EXPECT_EQ(std::memcmp(rendered_back.rgb.data(), rendered.rgb.data(),
                          rendered.rgb.size() * sizeof(float)),
              0);
    std::filesystem::remove(path);
}

struct Png {
    int width = 0, height = 0;
    std::vector<unsigned char> rgb;
};

std::optional<Png> read_png(const std::string& path) {
    png_image png;
    std::memset(&png, 0, sizeof png);
    png.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_file(&png, path.c_str()))
        return std::nullopt;
    png.format = PNG_FORMAT_RGB;
    Png out;
    out.width = static_cast<int>(png.width);
    out.height = static_cast<int>(png.height);
    out.rgb.resize(PNG_IMAGE_SIZE(png));
    if (!png_image_finish_read(&png, nullptr, out.rgb.data(), 0, nullptr)) {
        png_image_free(&png);
        return std::nullopt;
    }
    return out;
}

// The tone curve of docs/images.md, written out independently.
int tone(double v, double exposure) {
    double x = v * std::pow(2.0, exposure);
    x = std::isnan(x) ? 0.0 : std::min(1.0, std::max(0.0, x));
    const double s = x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
    return static_cast<int>(std::lround(255.0 * s));
}

TEST(Image, PngIsToneMappedSrgbAndDecodable) {
    Image image(4, 3);
    const float values[] = {0.0f, 0.001f, 0.1f,  0.25f,
                            0.5f, 2.0f,   -1.0f, std::numeric_limits<float>::quiet_NaN(),
                            0.7f};
    for (size_t i = 0; i < image.rgb.size(); ++i)
        image.rgb[i] = values[i % 9];
    const std::string path = temp_path("tone.png");
    for (double exposure : {0.0, 1.0, -1.5}) {
        write_png(path, image, exposure);
        const auto png = read_png(path);
        ASSERT_TRUE(png.has_value());
        ASSERT_EQ(png->width, 4);
        ASSERT_EQ(png->height, 3);
        for (size_t i = 0; i < image.rgb.size(); ++i)
            EXPECT_EQ(static_cast<int>(png->rgb[i]),
                      tone(static_cast<double>(image.rgb[i]), exposure))
                << "i=" << i << " value " << image.rgb[i] << " exposure " << exposure;
    }
    // Spot values: 0.5 at exposure +1 is white; 0.1 at exposure 0 is sRGB 0.3492 → 89.
    write_png(path, image, 0.0);
    EXPECT_EQ(read_png(path)->rgb[2], 89);
    write_png(path, image, 1.0);
    EXPECT_EQ(read_png(path)->rgb[4], 255);
    EXPECT_THROW(write_png(path, image, std::numeric_limits<double>::infinity()),
                 InputError);
    std::filesystem::remove(path);
}

TEST(Image, AutoExposureMapsThe95thPercentileLuminanceTo0_8) {
    // 100 gray pixels 0.01 … 1.00 among zeros: rank ⌊0.95 · 99⌋ = 94 holds 0.95.
    Image image(20, 10);
    for (int k = 0; k < 100; ++k)
        for (int c = 0; c < 3; ++c)
            image.at(2 * k % 20, 2 * k / 20, c) = static_cast<float>(k + 1) / 100.0f;
    const double Y95 = static_cast<double>(95.0f / 100.0f);
    EXPECT_NEAR(auto_exposure(image), std::log2(0.8 / Y95), 1e-6);
    EXPECT_EQ(auto_exposure(Image(3, 3)), 0.0);
}

TEST(Image, UnwritableOrUnreadablePathsThrowInputError) {
    Image image(2, 2);
    const std::string bad = "/nonexistent-femrad-dir/out";
    auto message_of = [](const std::function<void()>& f) -> std::string {
        try {
            f();
        } catch (const InputError& e) {
            return e.what();
        } catch (const std::exception& e) {
            return std::string("wrong type: ") + e.what();
        }
        return "no error";
    };
    EXPECT_TRUE(message_of([&] {
                    write_exr(bad + ".exr", image);
                }).starts_with("image: /: cannot write " + bad + ".exr: "));
    EXPECT_TRUE(message_of([&] {
                    write_png(bad + ".png", image);
                }).starts_with("image: /: cannot write " + bad + ".png: "));
    EXPECT_TRUE(message_of([&] {
                    read_exr(bad + ".exr");
                }).starts_with("image: /: cannot read " + bad + ".exr: "));
    EXPECT_TRUE(message_of([&] {
                    write_exr(temp_path("empty.exr"), Image());
                }).starts_with("image: /: cannot write "));
    // A file that is not an EXR.
    const std::string text = temp_path("not-an.exr");
    std::ofstream(text) << "not an image\n";
    EXPECT_TRUE(
        message_of([&] { read_exr(text); }).starts_with("image: /: cannot read "));
    std::filesystem::remove(text);
}

}  // namespace
}  // namespace femrad
