// Scene geometry (polygon_frame) and every validation rule of docs/scenes.md: each
// error test checks the exact JSON pointer and the reason's wording.
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "femrad/error.hpp"
#include "femrad/scene.hpp"

namespace femrad {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Surface square(double z, bool facing_up, Rgb emission = {0, 0, 0}) {
    Surface s;
    s.vertices = {{0, 0, z}, {1, 0, z}, {1, 1, z}, {0, 1, z}};
    if (!facing_up)
        s.vertices = {{0, 0, z}, {0, 1, z}, {1, 1, z}, {1, 0, z}};
    s.emission = emission;
    s.reflectance = {0.5, 0.5, 0.5};
    return s;
}

// A unit floor lit by a unit ceiling lamp facing it, 1 above.
Scene two_squares() {
    Scene scene;
    scene.name = "two squares";
    scene.surfaces = {square(0, true), square(1, false, {1, 1, 1})};
    scene.surfaces[0].name = "floor";
    scene.surfaces[1].name = "lamp";
    return scene;
}

Scene with_polygon(std::vector<Vec3> vertices) {
    Scene scene = two_squares();
    scene.surfaces[0].vertices = std::move(vertices);
    return scene;
}

// Expects validate to throw InputError("scene", pointer, …) whose reason contains
// `reason_part`.
void expect_rejected(const Scene& scene, const std::string& pointer,
                     const std::string& reason_part) {
    try {
        validate(scene);
        ADD_FAILURE() << "accepted; expected an error at " << pointer;
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "scene");
        EXPECT_EQ(e.pointer(), pointer) << "reason: " << e.reason();
        EXPECT_NE(e.reason().find(reason_part), std::string::npos)
            << "reason: \"" << e.reason() << "\"\nexpected to contain: \"" << reason_part
            << "\"";
    }
}

TEST(Scene, FrameOfUnitSquare) {
    const PolygonFrame f = polygon_frame(square(0, true).vertices);
    EXPECT_NEAR(f.normal.x, 0.0, 1e-15);
    EXPECT_NEAR(f.normal.y, 0.0, 1e-15);
    EXPECT_NEAR(f.normal.z, 1.0, 1e-15);
    EXPECT_NEAR(f.area, 1.0, 1e-15);
    EXPECT_NEAR(f.centroid.x, 0.5, 1e-15);
    EXPECT_NEAR(f.centroid.y, 0.5, 1e-15);
    EXPECT_NEAR(f.centroid.z, 0.0, 1e-15);
    EXPECT_NEAR(f.diameter, std::sqrt(2.0), 1e-15);
    EXPECT_EQ(f.max_plane_distance, 0.0);
}

TEST(Scene, FrameNormalFollowsRightHandRule) {
    const PolygonFrame f = polygon_frame(square(3, false).vertices);
    EXPECT_NEAR(f.normal.z, -1.0, 1e-15);
    EXPECT_NEAR(f.area, 1.0, 1e-15);
    EXPECT_NEAR(f.centroid.z, 3.0, 1e-15);
}

TEST(Scene, FrameOfConcaveLShapeUsesAreaCentroid) {
    // Three unit squares centred at (½,½), (3/2,½), (½,3/2): area 3, centroid (5/6, 5/6),
    // not the vertex mean (1, 1).
    const std::vector<Vec3> l = {{0, 0, 0}, {2, 0, 0}, {2, 1, 0},
                                 {1, 1, 0}, {1, 2, 0}, {0, 2, 0}};
    const PolygonFrame f = polygon_frame(l);
    EXPECT_NEAR(f.area, 3.0, 1e-14);
    EXPECT_NEAR(f.centroid.x, 5.0 / 6.0, 1e-14);
    EXPECT_NEAR(f.centroid.y, 5.0 / 6.0, 1e-14);
    EXPECT_NEAR(f.diameter, 2.0 * std::sqrt(2.0), 1e-14);
    EXPECT_NEAR(f.normal.z, 1.0, 1e-15);
}

TEST(Scene, FrameOfTiltedTriangle) {
    // The triangle (1,0,0), (0,1,0), (0,0,1): area √3/2, normal (1,1,1)/√3, centroid ⅓.
    const PolygonFrame f = polygon_frame({{1, 0, 0}, {0, 1, 0}, {0, 0, 1}});
    const double s = 1.0 / std::sqrt(3.0);
    EXPECT_NEAR(f.area, std::sqrt(3.0) / 2.0, 1e-15);
    EXPECT_NEAR(f.normal.x, s, 1e-15);
    EXPECT_NEAR(f.normal.y, s, 1e-15);
    EXPECT_NEAR(f.normal.z, s, 1e-15);
    EXPECT_NEAR(f.centroid.x, 1.0 / 3.0, 1e-15);
    EXPECT_NEAR(f.diameter, std::sqrt(2.0), 1e-15);
}

TEST(Scene, FrameMeasuresNonPlanarity) {
    // A unit square with corner 2 lifted by h: Newell vector area (-h/2, -h/2, 1), area
    // centroid (1/2, 1/2, h/3); corners 1 and 3 lie (h/3) / sqrt(1 + h²/2) off that
    // plane, corners 0 and 2 half as far.
    const double h = 1e-3;
    const PolygonFrame f = polygon_frame({{0, 0, 0}, {1, 0, 0}, {1, 1, h}, {0, 1, 0}});
    EXPECT_NEAR(f.max_plane_distance, h / 3.0 / std::sqrt(1.0 + h * h / 2.0), 1e-15)
        << "h=" << h;
    EXPECT_NEAR(f.centroid.z, h / 3.0, 1e-15);
}

TEST(Scene, AcceptsValidScene) {
    const std::vector<SceneWarning> warnings = validate(two_squares());
    EXPECT_TRUE(warnings.empty())
        << warnings.size()
        << " warnings, first: " << (warnings.empty() ? "" : warnings[0].message);
}

TEST(Scene, AcceptsConcaveLShape) {
    const Scene scene =
        with_polygon({{0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {1, 1, 0}, {1, 2, 0}, {0, 2, 0}});
    EXPECT_NO_THROW(validate(scene));
}

TEST(Scene, AcceptsNearlyPlanarPolygonWithinTolerance) {
    // 1e-7 off the plane is below 1e-5 × diameter √2.
    EXPECT_NO_THROW(
        validate(with_polygon({{0, 0, 0}, {1, 0, 0}, {1, 1, 1e-7}, {0, 1, 0}})));
}

TEST(Scene, TolerancesAreRelativeToScale) {
    Scene scene = two_squares();
    for (Surface& s : scene.surfaces)
        for (Vec3& v : s.vertices)
            v *= 1e-6;
    EXPECT_NO_THROW(validate(scene));
    for (Surface& s : scene.surfaces)
        for (Vec3& v : s.vertices)
            v *= 1e12;
    EXPECT_NO_THROW(validate(scene));
}

TEST(Scene, NoEmitterIsAWarning) {
    Scene scene = two_squares();
    scene.surfaces[1].emission = {0, 0, 0};
    const std::vector<SceneWarning> warnings = validate(scene);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0].pointer, "/surfaces");
    EXPECT_EQ(warnings[0].message, "no surface emits light: every radiosity is zero");
}

TEST(Scene, RejectsEmptyScene) {
    expect_rejected(Scene{}, "/surfaces", "the scene has no surfaces");
}

TEST(Scene, RejectsFewerThanThreeVertices) {
    Scene scene = two_squares();
    scene.surfaces[1].vertices.resize(2);
    expect_rejected(scene, "/surfaces/1/vertices",
                    "a polygon needs at least 3 vertices, got 2");
}

TEST(Scene, RejectsRepeatedVertex) {
    // Vertex 2 lands 1e-12 from vertex 1, far inside 1e-9 × diameter.
    expect_rejected(with_polygon({{0, 0, 0}, {1, 0, 0}, {1, 1e-12, 0}, {0, 1, 0}}),
                    "/surfaces/0/vertices/2", "vertex 2 repeats vertex 1");
}

TEST(Scene, RejectsRepeatedNonAdjacentVertex) {
    expect_rejected(with_polygon({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 0, 0}, {0, 1, 0}}),
                    "/surfaces/0/vertices/3", "vertex 3 repeats vertex 0");
}

TEST(Scene, RejectsCollinearVertices) {
    expect_rejected(with_polygon({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}}),
                    "/surfaces/0/vertices", "all 4 vertices are collinear");
}

TEST(Scene, RejectsTinyAreaRelativeToScene) {
    // A triangle of side 1e-6 in a scene of diagonal √3: area / diagonal² ≈ 1.4e-13.
    const double e = 1e-6;
    expect_rejected(
        with_polygon({{0.5, 0.5, 0.5}, {0.5 + e, 0.5, 0.5}, {0.5, 0.5 + e, 0.5}}),
        "/surfaces/0/vertices", "is too small: area / (scene bounding-box");
}

TEST(Scene, RejectsNonPlanarPolygonAtWorstVertex) {
    // A regular octagon of radius 1 with vertex 5 lifted by 0.01.
    std::vector<Vec3> octagon;
    for (int k = 0; k < 8; ++k) {
        const double a = 2.0 * std::numbers::pi * k / 8.0;
        octagon.push_back({std::cos(a), std::sin(a), k == 5 ? 0.01 : 0.0});
    }
    Scene scene = two_squares();
    scene.surfaces.push_back({"octagon", octagon, {0, 0, 0}, {0.5, 0.5, 0.5}});
    expect_rejected(scene, "/surfaces/2/vertices/5", "vertex 5 lies 0.00");
    expect_rejected(scene, "/surfaces/2/vertices/5",
                    "off the polygon's plane; the tolerance is 1e-05 x diameter 2.00002");
}

TEST(Scene, RejectsSelfIntersectingPolygon) {
    // Edge 2 ((4,3) to (1,-1)) crosses edge 0 ((0,0) to (4,0)).
    expect_rejected(
        with_polygon({{0, 0, 0}, {4, 0, 0}, {4, 3, 0}, {1, -1, 0}, {0, 3, 0}}),
        "/surfaces/0/vertices",
        "edge 0 (vertex 0 to 1) and edge 2 (vertex 2 to 3) intersect");
}

TEST(Scene, RejectsVertexTouchingAnotherEdge) {
    // A V-shaped notch from the top edge whose tip (vertex 4) touches the bottom edge.
    expect_rejected(with_polygon({{0, 0, 0},
                                  {4, 0, 0},
                                  {4, 4, 0},
                                  {3, 4, 0},
                                  {2, 0, 0},
                                  {1, 4, 0},
                                  {0, 4, 0}}),
                    "/surfaces/0/vertices",
                    "edge 0 (vertex 0 to 1) and edge 3 (vertex 3 to 4) intersect");
}

TEST(Scene, RejectsNonFiniteVertexCoordinate) {
    Scene scene = two_squares();
    scene.surfaces[1].vertices[2].y = kNaN;
    expect_rejected(scene, "/surfaces/1/vertices/2/1", "nan is not a finite number");
    scene.surfaces[1].vertices[2].y = -kInf;
    expect_rejected(scene, "/surfaces/1/vertices/2/1", "-inf is not a finite number");
}

TEST(Scene, RejectsNonFiniteEmission) {
    Scene scene = two_squares();
    scene.surfaces[1].emission[2] = kInf;
    expect_rejected(scene, "/surfaces/1/emission/2", "inf is not a finite number");
}

TEST(Scene, RejectsNonFiniteReflectance) {
    Scene scene = two_squares();
    scene.surfaces[0].reflectance[0] = kNaN;
    expect_rejected(scene, "/surfaces/0/reflectance/0", "nan is not a finite number");
}

TEST(Scene, RejectsReflectanceOutsideUnitInterval) {
    Scene scene = two_squares();
    scene.surfaces.push_back(square(0.25, true));
    scene.surfaces.push_back(square(0.5, true));
    scene.surfaces[3].reflectance[1] = 1.2;
    expect_rejected(scene, "/surfaces/3/reflectance/1", "1.2 is not in [0, 1)");
    scene.surfaces[3].reflectance[1] = 1.0;
    expect_rejected(scene, "/surfaces/3/reflectance/1", "1 is not in [0, 1)");
    scene.surfaces[3].reflectance[1] = -0.1;
    expect_rejected(scene, "/surfaces/3/reflectance/1", "-0.1 is not in [0, 1)");
}

TEST(Scene, RejectsNegativeEmission) {
    Scene scene = two_squares();
    scene.surfaces[1].emission[0] = -2.5;
    expect_rejected(scene, "/surfaces/1/emission/0", "-2.5 is negative");
}

TEST(Scene, AcceptsValidCamera) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, 0.5, 3}, {0.5, 0.5, 0}, {0, 1, 0}, 39.3, 640, 480};
    EXPECT_NO_THROW(validate(scene));
}

TEST(Scene, RejectsCameraFieldOfViewOutOfRange) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, 0.5, 3}, {0.5, 0.5, 0}, {0, 1, 0}, 180.0, 64, 64};
    expect_rejected(scene, "/camera/fov_y", "180 is not in (0, 180)");
    scene.camera->fov_y_degrees = 0.0;
    expect_rejected(scene, "/camera/fov_y", "0 is not in (0, 180)");
    scene.camera->fov_y_degrees = kNaN;
    expect_rejected(scene, "/camera/fov_y", "nan is not a finite number");
}

TEST(Scene, RejectsNonFiniteCameraVector) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, kInf, 3}, {0.5, 0.5, 0}, {0, 1, 0}, 40.0, 64, 64};
    expect_rejected(scene, "/camera/position/1", "inf is not a finite number");
    scene.camera->position = {0.5, 0.5, 3};
    scene.camera->up.z = kNaN;
    expect_rejected(scene, "/camera/up/2", "nan is not a finite number");
}

TEST(Scene, RejectsNonPositiveImageSize) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, 0.5, 3}, {0.5, 0.5, 0}, {0, 1, 0}, 40.0, 0, 64};
    expect_rejected(scene, "/camera/width", "0 is not a positive integer");
    scene.camera->width = 64;
    scene.camera->height = -3;
    expect_rejected(scene, "/camera/height", "-3 is not a positive integer");
    scene.camera->height = 100000;
    expect_rejected(scene, "/camera/height", "100000 is larger than the maximum 16384");
}

TEST(Scene, RejectsLookAtAtPosition) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, 0.5, 3}, {0.5, 0.5, 3}, {0, 1, 0}, 40.0, 64, 64};
    expect_rejected(scene, "/camera/look_at", "look_at coincides with position");
}

TEST(Scene, RejectsUpParallelToViewDirection) {
    Scene scene = two_squares();
    scene.camera = Camera{{0.5, 0.5, 3}, {0.5, 0.5, 0}, {0, 0, 2}, 40.0, 64, 64};
    expect_rejected(scene, "/camera/up", "up is parallel to the view direction");
    scene.camera->up = {0, 0, 0};
    expect_rejected(scene, "/camera/up", "up is the zero vector");
}

TEST(Scene, ChecksNumbersBeforeShapes) {
    // Surface 0 is collinear, but surface 1's negative emission is reported first.
    Scene scene = with_polygon({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}});
    scene.surfaces[1].emission[1] = -1.0;
    expect_rejected(scene, "/surfaces/1/emission/1", "-1 is negative");
}

TEST(Scene, HonoursCustomTolerances) {
    const Scene scene = with_polygon({{0, 0, 0}, {1, 0, 0}, {1, 1, 1e-3}, {0, 1, 0}});
    EXPECT_THROW(validate(scene), InputError);
    ValidationTolerances loose;
    loose.planarity = 1e-2;
    EXPECT_NO_THROW(validate(scene, loose));
}

}  // namespace
}  // namespace femrad
