// Wavefront OBJ + MTL import: faces stay whole polygons, Kd → reflectance, Ke → emission.
#include "femrad/io/obj_import.hpp"

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "femrad/error.hpp"

namespace femrad::io {
namespace {

namespace fs = std::filesystem;

const std::string kData = FEMRAD_TEST_DATA_DIR;

// tinyobjloader parses numbers itself: a float build (real_t = float) rounds to 24 bits,
// a double build may be an ulp off.
constexpr double kObjPrecision = 1e-7;

void expect_rgb(const Rgb& got, const Rgb& want, const std::string& what) {
    for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(got[c], want[c], kObjPrecision) << what << " channel " << c;
}

// Writes `text` to `name` in the test's temporary directory and returns its path.
std::string write_temp(const std::string& name, const std::string& text) {
    const fs::path dir = fs::path(testing::TempDir()) / "femrad_obj_import_test";
    fs::create_directories(dir);
    const fs::path path = dir / name;
    std::ofstream(path) << text;
    return path.string();
}

// Runs import_obj(path) and expects InputError("scene", pointer, …) whose reason
// contains `reason_part`.
void expect_rejected(const std::string& path, const std::string& pointer,
                     const std::string& reason_part) {
    try {
        import_obj(path);
        ADD_FAILURE() << "accepted " << path;
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "scene");
        EXPECT_EQ(e.pointer(), pointer) << "reason: " << e.reason();
        EXPECT_NE(e.reason().find(reason_part), std::string::npos)
            << "reason: \"" << e.reason() << "\"\nexpected to contain: \"" << reason_part
            << "\"";
    }
}

TEST(ObjImport, QuadAndTriangleWithMaterials) {
    std::vector<SceneWarning> warnings;
    const Scene s = import_obj(kData + "/quad_tri.obj", &warnings);
    EXPECT_EQ(s.name, "quad_tri");
    EXPECT_FALSE(s.camera.has_value());
    ASSERT_EQ(s.surfaces.size(), 2u);

    const Surface& quad = s.surfaces[0];
    EXPECT_EQ(quad.name, "lamp/lamp/0");
    ASSERT_EQ(quad.vertices.size(), 4u) << "a quad must not be triangulated";
    EXPECT_EQ(quad.vertices[0], Vec3(0, 0, 0));
    EXPECT_EQ(quad.vertices[1], Vec3(1, 0, 0));
    EXPECT_EQ(quad.vertices[2], Vec3(1, 1, 0));
    EXPECT_EQ(quad.vertices[3], Vec3(0, 1, 0));
    expect_rgb(quad.reflectance, {0.2, 0.3, 0.4}, "reflectance from Kd");
    expect_rgb(quad.emission, {5, 6, 7}, "emission from Ke");

    const Surface& tri = s.surfaces[1];
    EXPECT_EQ(tri.name, "wall/wall/0");
    ASSERT_EQ(tri.vertices.size(), 3u);
    EXPECT_EQ(tri.vertices[0], Vec3(2, 0, 0)) << "relative index -3";
    EXPECT_EQ(tri.vertices[1], Vec3(2, 1, 0));
    EXPECT_EQ(tri.vertices[2], Vec3(2, 0, 1));
    expect_rgb(tri.reflectance, {0.5, 0.6, 0.7}, "reflectance from Kd");
    EXPECT_EQ(tri.emission, (Rgb{0, 0, 0})) << "no Ke: no emission";

    EXPECT_TRUE(warnings.empty())
        << warnings.size()
        << " warnings, first: " << (warnings.empty() ? "" : warnings[0].message);
}

TEST(ObjImport, FacesWithoutMaterialAreGrey) {
    const std::string path = write_temp("plain.obj",
                                        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                        "f 1 2 3 4\n");
    std::vector<SceneWarning> warnings;
    const Scene s = import_obj(path, &warnings);
    ASSERT_EQ(s.surfaces.size(), 1u);
    EXPECT_EQ(s.surfaces[0].name, "default/default/0");
    EXPECT_EQ(s.surfaces[0].reflectance, (Rgb{0.5, 0.5, 0.5}));
    EXPECT_EQ(s.surfaces[0].emission, (Rgb{0, 0, 0}));
    // Nothing emits: the only warning is the engine's.
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0].message, "no surface emits light: every radiosity is zero");
}

TEST(ObjImport, MissingMtlFileIsAWarning) {
    const std::string path = write_temp("lost_mtl.obj",
                                        "mtllib nowhere.mtl\n"
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                        "usemtl white\nf 1 2 3\n");
    std::vector<SceneWarning> warnings;
    const Scene s = import_obj(path, &warnings);
    ASSERT_EQ(s.surfaces.size(), 1u);
    EXPECT_EQ(s.surfaces[0].reflectance, (Rgb{0.5, 0.5, 0.5}));
    bool mentions_mtl = false;
    for (const SceneWarning& w : warnings)
        if (w.message.find(path + ": ") == 0 &&
            w.message.find("nowhere.mtl") != std::string::npos)
            mentions_mtl = true;
    EXPECT_TRUE(mentions_mtl) << warnings.size() << " warnings";
}

TEST(ObjImport, KeepsFaceOrderAcrossObjectsAndMaterials) {
    write_temp("two.mtl", "newmtl a\nKd 0.1 0.1 0.1\nnewmtl b\nKd 0.2 0.2 0.2\n");
    const std::string path = write_temp("two.obj",
                                        "mtllib two.mtl\n"
                                        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                        "o box\nusemtl a\nf 1 2 3\nusemtl b\nf 1 3 4\n"
                                        "usemtl a\nf 4 3 2 1\n");
    const Scene s = import_obj(path);
    ASSERT_EQ(s.surfaces.size(), 3u);
    EXPECT_EQ(s.surfaces[0].name, "box/a/0");
    EXPECT_EQ(s.surfaces[1].name, "box/b/1");
    EXPECT_EQ(s.surfaces[2].name, "box/a/2");
    expect_rgb(s.surfaces[1].reflectance, {0.2, 0.2, 0.2}, "reflectance of b");
    EXPECT_EQ(s.surfaces[2].vertices.size(), 4u);
}

TEST(ObjImport, ReadsCoordinatesInDoublePrecision) {
    // A unit quad 1000 units from the origin. Float keeps about 7 digits: 1001.1 would
    // read as 1001.0999756, 2.4e-5 off, more than the planarity tolerance here
    // (1e-5 x diameter = 1.4e-5).
    const std::string path = write_temp("far.obj",
                                        "v 1000.1 0.3 1000.7\nv 1001.1 0.3 1000.7\n"
                                        "v 1001.1 1.3 1000.9\nv 1000.1 1.3 1000.9\n"
                                        "f 1 2 3 4\n");
    const std::string probe =
        write_temp("probe.obj", "v 0.1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    if (import_obj(probe).surfaces[0].vertices[0].x == static_cast<double>(0.1f))
        GTEST_SKIP() << "femrad::io links the float build of tinyobjloader; "
                        "tinyobjloader::tinyobjloader_double reads doubles";
    const Scene s = import_obj(path);
    ASSERT_EQ(s.surfaces.size(), 1u);
    EXPECT_NEAR(s.surfaces[0].vertices[2].x, 1001.1, 1e-12);
    EXPECT_NEAR(s.surfaces[0].vertices[2].z, 1000.9, 1e-12);
}

TEST(ObjImport, UnreadableFile) {
    expect_rejected("/nonexistent/model.obj", "",
                    "cannot read /nonexistent/model.obj: No such file or directory");
}

TEST(ObjImport, ParseErrorNamesLine) {
    const std::string path =
        write_temp("zero_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    expect_rejected(path, "", path + ": Failed parse `f' line");
    expect_rejected(path, "", "line 4");
}

TEST(ObjImport, VertexIndexOutOfRange) {
    const std::string path =
        write_temp("far_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    expect_rejected(
        path, "",
        path + ":4: face 0 of object \"default\": vertex index 9 is not in [1, 3]");
}

TEST(ObjImport, MaterialOutOfRangeNamesFaceAndMaterial) {
    write_temp("bright.mtl", "newmtl white\nKd 1 1 1\n");
    const std::string path = write_temp("bright.obj",
                                        "mtllib bright.mtl\n"
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                        "o wall\nf 1 2 3\nusemtl white\nf 1 3 4\n");
    expect_rejected(path, "/surfaces/1/reflectance/0",
                    path +
                        ":9: face 1 of object \"wall\" with material \"white\" (MTL Kd): "
                        "1 is not in [0, 1)");
}

TEST(ObjImport, NonPlanarFaceNamesLine) {
    const std::string path = write_temp("bent.obj",
                                        "v 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\n"
                                        "g bent\nf 1 2 3 4\n");
    try {
        import_obj(path);
        ADD_FAILURE() << "accepted a non-planar quad";
    } catch (const InputError& e) {
        EXPECT_EQ(e.pointer().rfind("/surfaces/0/vertices/", 0), 0u) << e.pointer();
        EXPECT_NE(e.reason().find(path + ":6: face 0 of object \"bent\": vertex "),
                  std::string::npos)
            << e.reason();
        EXPECT_NE(e.reason().find("off the polygon's plane"), std::string::npos)
            << e.reason();
    }
}

TEST(ObjImport, RejectsFileWithoutFaces) {
    const std::string path = write_temp("points.obj", "v 0 0 0\nv 1 0 0\nl 1 2\n");
    expect_rejected(path, "", path + ": the file has no polygonal faces");
}

}  // namespace
}  // namespace femrad::io
