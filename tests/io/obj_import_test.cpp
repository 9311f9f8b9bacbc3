// Wavefront OBJ + MTL import: faces stay whole polygons (split only when they are not
// planar), Kd → reflectance, Ke → emission (as radiance), from files and from texts.
#include "femrad/io/obj_import.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "femrad/error.hpp"

#include "models.hpp"

namespace femrad::io {
namespace {

namespace fs = std::filesystem;

const std::string kData = FEMRAD_TEST_DATA_DIR;
constexpr double kPi = 3.14159265358979323846;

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
    const Scene s = import_obj(kData + "/quad_tri.obj", {}, &warnings);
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
    // Ke is radiance: E = π L (ObjImportOptions::Emission::kRadiance).
    expect_rgb(quad.emission, {5 * kPi, 6 * kPi, 7 * kPi}, "emission from Ke");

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
    const Scene s = import_obj(path, {}, &warnings);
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
    const Scene s = import_obj(path, {}, &warnings);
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
    // A line statement (ignored otherwise) with index 0: tinyobjloader's own refusal.
    const std::string path =
        write_temp("zero_line.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 0 1\n");
    expect_rejected(path, "", path + ": Failed parse `l' line");
    expect_rejected(path, "", "line 5");
}

TEST(ObjImport, VertexIndexOutOfRange) {
    const std::string path =
        write_temp("far_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    expect_rejected(
        path, "",
        path + ":4: face 0 of object \"default\": vertex index 9 is not in [1, 3]");
}

// Numbers tinyobjloader would read as something else (0 for what it cannot parse, the
// number up to a stray character, an index wrapped into int) are refused, naming the
// file, the line and the object.
TEST(ObjImport, RejectsNanCoordinate) {
    const std::string path =
        write_temp("nan.obj", "v 0 0 0\nv 1 0 0\ng box\nv nan 1 0\nf 1 2 3\n");
    expect_rejected(path, "",
                    path +
                        ":4: vertex 3 in object \"box\": coordinate x \"nan\" is not a "
                        "finite number");
}

TEST(ObjImport, RejectsMissingCoordinate) {
    const std::string path =
        write_temp("no_z.obj", "o panel\nv 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n");
    expect_rejected(path, "",
                    path +
                        ":3: vertex 2 in object \"panel\": it has 2 numbers; a vertex "
                        "is x y z, optionally followed by w or by an r g b colour");
}

TEST(ObjImport, RejectsIndexBeyondInt64) {
    // 2^63: atoi saturates it and wraps it to -1, the last vertex.
    const std::string path = write_temp("index_2_63.obj",
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                                        "o tri\nf 1 2 9223372036854775808\n");
    expect_rejected(path, "",
                    path +
                        ":6: face 0 of object \"tri\": vertex index "
                        "9223372036854775808 is not in [1, 4]");
}

TEST(ObjImport, RejectsInfiniteCoordinate) {
    const std::string inf =
        write_temp("inf.obj", "g wall\nv 0 0 0\nv 1 0 0\nv inf 1 0\nf 1 2 3\n");
    expect_rejected(inf, "",
                    inf +
                        ":4: vertex 3 in object \"wall\": coordinate x \"inf\" is not a "
                        "finite number");
    const std::string minus_inf =
        write_temp("minus_inf.obj", "g wall\nv 0 0 0\nv 1 0 -inf\nv 0 1 0\nf 1 2 3\n");
    expect_rejected(minus_inf, "",
                    minus_inf +
                        ":3: vertex 2 in object \"wall\": coordinate z \"-inf\" "
                        "is not a finite number");
}

TEST(ObjImport, RejectsCoordinateOverflowingDouble) {
    const std::string path =
        write_temp("huge.obj", "o slab\nv 0 0 0\nv 1 0 0\nv 0 1e400 0\nf 1 2 3\n");
    expect_rejected(path, "",
                    path +
                        ":4: vertex 3 in object \"slab\": coordinate y \"1e400\" is out "
                        "of the range of a double");
}

TEST(ObjImport, RejectsGarbageInVertex) {
    const std::string word =
        write_temp("abc.obj", "o box\nv 0 0 0\nv 1 0 0\nv 0 1 abc\nf 1 2 3\n");
    expect_rejected(word, "",
                    word +
                        ":4: vertex 3 in object \"box\": coordinate z \"abc\" is not a "
                        "number");
    // tinyobjloader would read "1x" as 1.
    const std::string suffix =
        write_temp("suffix.obj", "o box\nv 0 0 0\nv 1 0 0\nv 0 1x 0\nf 1 2 3\n");
    expect_rejected(suffix, "",
                    suffix +
                        ":4: vertex 3 in object \"box\": coordinate y \"1x\" is not a "
                        "number");
    const std::string colour =
        write_temp("bad_colour.obj",
                   "o box\nv 0 0 0 1 1 1\nv 1 0 0 1 one 1\nv 0 1 0 1 1 1\n"
                   "f 1 2 3\n");
    expect_rejected(colour, "",
                    colour +
                        ":3: vertex 2 in object \"box\": colour g \"one\" is not a "
                        "number");
    // Bytes that are not printable ASCII are shown escaped.
    const std::string binary =
        write_temp("binary.obj", "o box\nv 0 0 0\nv 1 0 0\nv 0 1 \xff\x01\nf 1 2 3\n");
    expect_rejected(binary, "",
                    binary +
                        ":4: vertex 3 in object \"box\": coordinate z "
                        "\"\\xff\\x01\" is not a number");
}

TEST(ObjImport, RejectsRelativeIndexBeforeFirstVertex) {
    const std::string path =
        write_temp("far_back.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\no tri\nf -1 -2 -4\n");
    expect_rejected(path, "",
                    path +
                        ":5: face 0 of object \"tri\": relative vertex index -4 is not "
                        "in [-3, -1], the vertices above this line");
    const std::string first = write_temp(
        "back_to_nothing.obj", "o tri\nf -1 -2 -3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n");
    expect_rejected(first, "",
                    first +
                        ":2: face 0 of object \"tri\": relative vertex index -1 has no "
                        "vertex above this line to refer to");
}

TEST(ObjImport, RejectsIndexZero) {
    const std::string path =
        write_temp("zero_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\ng floor\nf 0 1 2\n");
    expect_rejected(path, "",
                    path +
                        ":5: face 0 of object \"floor\": vertex index 0 is not valid: "
                        "indices count from 1, or back from -1");
}

TEST(ObjImport, RejectsIndexPastTheEnd) {
    const std::string path = write_temp("past_end.obj",
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                        "o tri\nf 1 2 3\nf 1 2 4\n");
    expect_rejected(
        path, "", path + ":6: face 1 of object \"tri\": vertex index 4 is not in [1, 3]");
    // 2^32 + 3: atoi would wrap it to vertex 3.
    const std::string wrapped =
        write_temp("wrapped.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\no tri\nf 1 2 4294967299\n");
    expect_rejected(wrapped, "",
                    wrapped +
                        ":5: face 0 of object \"tri\": vertex index 4294967299 is "
                        "not in [1, 3]");
    // A face of fewer than 3 vertices is dropped, but its indices are still checked.
    const std::string short_face = write_temp(
        "short_face.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\no tri\nf 1 2 3\nf 1 9\n");
    expect_rejected(short_face, "",
                    short_face +
                        ":6: face with fewer than 3 vertices in object \"tri\": "
                        "vertex index 9 is not in [1, 3]");
}

TEST(ObjImport, RejectsBadTextureAndNormalIndices) {
    const std::string zero = write_temp("zero_normal.obj",
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n"
                                        "o tri\nf 1//1 2//1 3//0\n");
    expect_rejected(zero, "",
                    zero +
                        ":6: face 0 of object \"tri\": \"3//0\": normal index 0 is not "
                        "valid");
    const std::string wrapped = write_temp("wrapped_uv.obj",
                                           "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n"
                                           "o tri\nf 1/1 2/1 3/4294967297\n");
    expect_rejected(wrapped, "",
                    wrapped +
                        ":6: face 0 of object \"tri\": \"3/4294967297\": texture "
                        "coordinate index 4294967297 is not valid");
    const std::string shape =
        write_temp("bad_ref.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\no tri\nf 1 2 3/\n");
    expect_rejected(shape, "",
                    shape +
                        ":5: face 0 of object \"tri\": \"3/\" is not a vertex "
                        "reference (v, v/vt, v//vn or v/vt/vn with integer indices)");
}

TEST(ObjImport, ErrorLinesCountEveryLineEnding) {
    // tinyobjloader ends a line at "\n", "\r\n" or a lone "\r".
    const std::string cr =
        write_temp("cr.obj", "v 0 0 0\rv 1 0 0\r\rv 0 1 nan\rf 1 2 3\r");
    expect_rejected(cr, "",
                    cr +
                        ":4: vertex 3 in object \"default\": coordinate z \"nan\" is not "
                        "a finite number");
    const std::string crlf =
        write_temp("crlf.obj", "v 0 0 0\r\nv 1 0 0\r\n\r\nv 0 1 nan\r\nf 1 2 3\r\n");
    expect_rejected(crlf, "",
                    crlf +
                        ":4: vertex 3 in object \"default\": coordinate z \"nan\" is "
                        "not a finite number");
}

TEST(ObjImport, AcceptsTheNumberAndIndexFormsOfRealFiles) {
    // CRLF, tabs, a comment after the numbers, w, an r g b colour, signs, ".5", "5.",
    // an exponent, an underflow to 0, texture and normal references, relative indices,
    // an index to a vertex further down, and a group with two names.
    const std::string path = write_temp("forms.obj",
                                        "# exported\r\n"
                                        "v\t+0.5 -0 0 # first\r\n"
                                        "v 1.5e0 .5 0 1.0\r\n"
                                        "v 5. 1 0 0.2 0.4 0.6\r\n"
                                        "v 1E-3 1e-400 2\r\n"
                                        "vt 0 0\r\nvt 1 0\r\nvt 1 1\r\nvn 0 0 1\r\n"
                                        "g left side\r\n"
                                        "f 1/1/1 2/2/1 3/3/1\r\n"
                                        "f -3//-1 -2//1 -1//1\r\n"
                                        "o after\r\n"
                                        "f 1/1 3/3 6/2\r\n"
                                        "v 0 -1 0\r\n"
                                        "v 1 -1 0\r\n");
    ObjImportOptions as_written;  // faces 0 and 2 share an edge in one plane
    as_written.merge_coplanar = false;
    const Scene s = import_obj(path, as_written);
    ASSERT_EQ(s.surfaces.size(), 3u);
    EXPECT_EQ(s.surfaces[0].name, "left side/default/0");
    EXPECT_EQ(s.surfaces[1].name, "left side/default/1");
    EXPECT_EQ(s.surfaces[2].name, "after/default/0");
    const std::vector<Vec3>& a = s.surfaces[0].vertices;
    ASSERT_EQ(a.size(), 3u);
    EXPECT_NEAR(a[0].x, 0.5, kObjPrecision);
    EXPECT_EQ(a[0].y, 0.0);
    EXPECT_NEAR(a[1].x, 1.5, kObjPrecision);
    EXPECT_NEAR(a[1].y, 0.5, kObjPrecision);
    EXPECT_NEAR(a[2].x, 5.0, kObjPrecision);
    const std::vector<Vec3>& b = s.surfaces[1].vertices;
    ASSERT_EQ(b.size(), 3u);
    EXPECT_NEAR(b[0].x, 1.5, kObjPrecision) << "relative index -3 is vertex 2";
    EXPECT_NEAR(b[2].x, 1e-3, kObjPrecision);
    EXPECT_EQ(b[2].y, 0.0) << "1e-400 underflows to 0";
    EXPECT_NEAR(b[2].z, 2.0, kObjPrecision);
    const std::vector<Vec3>& c = s.surfaces[2].vertices;
    ASSERT_EQ(c.size(), 3u);
    EXPECT_EQ(c[2], Vec3(1, -1, 0)) << "vertex 6 is defined below the face";
}

using test::models_dir;
using test::text_of;

bool any_warning(const std::vector<SceneWarning>& w, const std::string& pointer,
                 const std::string& part) {
    return std::any_of(w.begin(), w.end(), [&](const SceneWarning& x) {
        return (pointer == "*" || x.pointer == pointer) &&
               x.message.find(part) != std::string::npos;
    });
}

// The models in FEMRAD_OBJ_MODELS (default: the shared data folder beside the checkout,
// FEMRAD_OBJ_MODELS_DIR): real exports, read as they are, with their quirks (the
// folder's README) turned into warnings rather than refusals.
TEST(ObjImport, RealModelsAreReadWithTheirQuirksAsWarnings) {
    const fs::path dir = models_dir();
    if (!fs::exists(dir / "CornellBox-Sphere.obj"))
        GTEST_SKIP() << "no OBJ models in " << dir;

    std::vector<SceneWarning> w;
    const Scene sphere = import_obj((dir / "CornellBox-Sphere.obj").string(), {}, &w);
    EXPECT_EQ(sphere.surfaces.size(), 1284u) << "1,280 triangles and 4 quads";
    EXPECT_TRUE(any_warning(w, "/surfaces", "no surface emits light"));

    // McGuire's box: the mtllib path does not exist, the MTL beside the OBJ is read; the
    // left wall, 0.0067 off its plane, is split in two; Ke 17 12 4 is radiance, so the
    // light emits π × (17, 12, 4), as the built-in Cornell box's does.
    const std::string original = (dir / "CornellBox-Original.obj").string();
    w.clear();
    const Scene box = import_obj(original, {}, &w);
    EXPECT_TRUE(
        any_warning(w, "", "mtllib \"obj/CornellBox-Original.mtl\" does not exist"));
    EXPECT_TRUE(any_warning(
        w, "/surfaces/4",
        original +
            ":62: face 0 of object \"leftWall\" with material \"leftWall\": a vertex "
            "lies 0.00666"));
    EXPECT_TRUE(any_warning(w, "/surfaces/4", "split into 2 triangles"));
    EXPECT_EQ(box.surfaces.size(), 19u) << "18 faces, one split in two";
    EXPECT_EQ(box.surfaces[4].name, "leftWall/leftWall/0.0");
    EXPECT_EQ(box.surfaces[5].name, "leftWall/leftWall/0.1");
    int lights = 0;
    for (const Surface& s : box.surfaces)
        if (s.emission[0] > 0.0) {
            ++lights;
            expect_rgb(s.emission, {17 * kPi, 12 * kPi, 4 * kPi}, "Ke as radiance");
        }
    EXPECT_EQ(lights, 1);

    // Embree's box: Kd 1 1 1 is clamped with a warning at the first surface of the
    // material; its light is Ka 20 20 20 without Ke: a warning, and with
    // ambient_as_emission the light.
    const std::string embree = (dir / "cornell_box.obj").string();
    w.clear();
    const Scene dark = import_obj(embree, {}, &w);
    EXPECT_TRUE(any_warning(w, "/surfaces/0", "material \"white\": Kd 1 1 1"));
    EXPECT_TRUE(any_warning(w, "*", "material \"light\": Ka 20 20 20 and no Ke"));
    EXPECT_TRUE(any_warning(w, "/surfaces", "no surface emits light"));
    EXPECT_EQ(dark.surfaces[0].reflectance[0], kMaxImportedReflectance);
    ObjImportOptions ambient;
    ambient.ambient_as_emission = true;
    w.clear();
    const Scene lit = import_obj(embree, ambient, &w);
    EXPECT_TRUE(any_warning(w, "*", "Ka is taken as its emission"));
    EXPECT_FALSE(any_warning(w, "/surfaces", "no surface emits light"));
    double emitted = 0.0;
    for (const Surface& s : lit.surfaces)
        emitted = std::max(emitted, s.emission[0]);
    EXPECT_NEAR(emitted, 20 * kPi, 1e-9);
    ambient.emission = ObjImportOptions::Emission::kRadiosity;
    emitted = 0.0;
    for (const Surface& s : import_obj(embree, ambient).surfaces)
        emitted = std::max(emitted, s.emission[0]);
    EXPECT_NEAR(emitted, 20.0, 1e-12);
}

// An upload (the texts, no files) gives the scene a file on disk gives, for every model.
TEST(ObjImport, TextsGiveTheSameSceneAsFiles) {
    const fs::path dir = models_dir();
    if (!fs::exists(dir / "CornellBox-Sphere.obj"))
        GTEST_SKIP() << "no OBJ models in " << dir;
    for (const auto& [obj, mtl] :
         {std::pair<std::string, std::string>{"CornellBox-Original.obj",
                                              "CornellBox-Original.mtl"},
          {"cornell_box.obj", "cornell_box.mtl"},
          {"CornellBox-Sphere.obj", "CornellBox-Sphere.mtl"}}) {
        const std::string path = (dir / obj).string();
        const std::map<std::string, std::string> mtls = {{mtl, text_of(dir / mtl)}};
        std::vector<SceneWarning> from_file, from_text;
        const Scene a = import_obj(path, {}, &from_file);
        const Scene b = import_obj_text(path, text_of(path), mtls, {}, &from_text);
        EXPECT_TRUE(a == b) << obj;
        EXPECT_EQ(from_file.size(), from_text.size()) << obj;
        std::vector<SceneWarning> none;
        const Scene grey = import_obj_text(path, text_of(path), {}, {}, &none);
        EXPECT_TRUE(any_warning(none, "", "was not found among the uploaded MTL files"))
            << obj;
        EXPECT_EQ(grey.surfaces[0].reflectance[0], 0.5) << obj;
    }
}

TEST(ObjImport, MaterialOutOfRangeNamesFaceAndMaterial) {
    write_temp("bright.mtl", "newmtl white\nKd -0.25 1 1\n");
    const std::string path = write_temp("bright.obj",
                                        "mtllib bright.mtl\n"
                                        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                        "o wall\nf 1 2 3\nusemtl white\nf 1 3 4\n");
    expect_rejected(path, "/surfaces/1/reflectance/0",
                    path +
                        ":9: face 1 of object \"wall\" with material \"white\" (MTL Kd): "
                        "-0.25 is not in [0, 1)");
}

// A face off its plane is split into triangles with a warning by default, flattened
// within import.planarity, and refused (as validation refuses it) when asked.
TEST(ObjImport, NonPlanarFacesAreSplitFlattenedOrRefused) {
    const std::string path = write_temp("bent.obj",
                                        "v 0 0 0\nv 1 0 0\nv 1 1 0.2\nv 0 1 0\n"
                                        "g bent\nf 1 2 3 4\n");
    std::vector<SceneWarning> w;
    const Scene split = import_obj(path, {}, &w);
    ASSERT_EQ(split.surfaces.size(), 2u);
    EXPECT_TRUE(any_warning(w, "/surfaces/0",
                            path + ":6: face 0 of object \"bent\": a vertex lies "));
    for (const Surface& s : split.surfaces)
        EXPECT_EQ(s.vertices.size(), 3u);

    ObjImportOptions loose;
    loose.planarity = 0.1;  // 0.05 off, diameter √2 + …: within
    const Scene flat = import_obj(path, loose);
    ASSERT_EQ(flat.surfaces.size(), 1u);
    const PolygonFrame f = polygon_frame(flat.surfaces[0].vertices);
    EXPECT_LT(f.max_plane_distance, 1e-12 * f.diameter);

    ObjImportOptions refuse;
    refuse.refuse_non_planar = true;
    try {
        import_obj(path, refuse);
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

// Seeded random members of the class: a convex n-gon (n = 4..40) in a random plane with
// its vertices moved off the plane by up to 5 % of its size. Each is split into n − 2
// triangles that validate, use only the face's own vertices, and cover the polygon:
// their areas projected on its fitted plane sum to the polygon's projected area.
TEST(ObjImport, SplitNonPlanarPolygonsCoverThePolygon) {
    std::mt19937_64 rng(1512);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int trial = 0; trial < 60; ++trial) {
        const int n = 4 + trial % 37;
        Vec3 normal = glm::normalize(Vec3(u(rng), u(rng), u(rng)) + Vec3(0, 0, 1e-3));
        const Vec3 a = glm::normalize(
            glm::cross(normal, std::abs(normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
        const Vec3 b = glm::cross(normal, a);
        const Vec3 centre(u(rng) * 10, u(rng) * 10, u(rng) * 10);
        std::ostringstream obj;
        std::vector<Vec3> vertices;
        for (int k = 0; k < n; ++k) {
            const double t = 2 * kPi * (k + 0.3 * (u(rng) + 1) / 2) / n;
            const Vec3 x =
                centre + std::cos(t) * a + std::sin(t) * b + 0.05 * u(rng) * normal;
            vertices.push_back(x);
            obj.precision(17);
            obj << "v " << x.x << " " << x.y << " " << x.z << "\n";
        }
        obj << "o piece\nf";
        for (int k = 1; k <= n; ++k)
            obj << " " << k;
        obj << "\n";
        std::vector<SceneWarning> w;
        const Scene s = import_obj_text("random.obj", obj.str(), {}, {}, &w);
        const PolygonFrame whole = polygon_frame(vertices);
        if (whole.max_plane_distance <= 1e-5 * whole.diameter) {
            EXPECT_EQ(s.surfaces.size(), 1u);
            continue;
        }
        ASSERT_EQ(s.surfaces.size(), static_cast<std::size_t>(n - 2)) << "n=" << n;
        EXPECT_NO_THROW(validate(s));
        double covered = 0.0;
        for (const Surface& t : s.surfaces) {
            ASSERT_EQ(t.vertices.size(), 3u);
            // The face's own vertices, as the reader reads them (an ulp or so off).
            for (const Vec3& x : t.vertices) {
                double nearest = 1e300;
                for (const Vec3& v : vertices)
                    nearest = std::min(nearest, glm::length(x - v));
                EXPECT_LT(nearest, 1e-12 * (glm::length(centre) + 1.0));
            }
            covered += 0.5 * glm::dot(glm::cross(t.vertices[1] - t.vertices[0],
                                                 t.vertices[2] - t.vertices[0]),
                                      whole.normal);
        }
        EXPECT_NEAR(covered, whole.area, 1e-9 * whole.area) << "n=" << n;
    }
}

// Seeded random members of the class: a k × m grid of quads (random spacings) in a
// random plane, each quad exported as two triangles along a random diagonal, with one
// material: one surface, the grid's rectangle (4 vertices, its area); with two
// materials split along a column, two surfaces; with merging off, 2km faces. An
// L-shaped region merges into its 6 corners; a ring (a hole) stays as its faces.
TEST(ObjImport, CoplanarFacesMergeIntoOneSurface) {
    std::mt19937_64 rng(77);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int trial = 0; trial < 30; ++trial) {
        const int k = 1 + trial % 5, m = 1 + (trial / 5) % 6;
        const Vec3 normal =
            glm::normalize(Vec3(u(rng), u(rng), u(rng)) + Vec3(0, 0, 1e-3));
        const Vec3 a = glm::normalize(
            glm::cross(normal, std::abs(normal.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
        const Vec3 b = glm::cross(normal, a);
        std::vector<double> xs{0.0}, ys{0.0};
        for (int i = 0; i < k; ++i)
            xs.push_back(xs.back() + 0.5 + (u(rng) + 1.0));
        for (int j = 0; j < m; ++j)
            ys.push_back(ys.back() + 0.5 + (u(rng) + 1.0));
        std::ostringstream obj;
        obj.precision(17);
        obj << "mtllib grid.mtl\n";
        for (double y : ys)
            for (double x : xs) {
                const Vec3 p = x * a + y * b;
                obj << "v " << p.x << " " << p.y << " " << p.z << "\n";
            }
        const bool two = trial % 3 == 2 && k >= 2;
        auto at = [&](int i, int j) { return 1 + j * (k + 1) + i; };
        obj << "o grid\n";
        for (int j = 0; j < m; ++j)
            for (int i = 0; i < k; ++i) {
                obj << "usemtl " << (two && i >= k / 2 ? "right" : "left") << "\n";
                const int v00 = at(i, j), v10 = at(i + 1, j), v11 = at(i + 1, j + 1),
                          v01 = at(i, j + 1);
                if (u(rng) > 0)
                    obj << "f " << v00 << " " << v10 << " " << v11 << "\nf " << v00 << " "
                        << v11 << " " << v01 << "\n";
                else
                    obj << "f " << v00 << " " << v10 << " " << v01 << "\nf " << v10 << " "
                        << v11 << " " << v01 << "\n";
            }
        const std::map<std::string, std::string> mtl = {
            {"grid.mtl", "newmtl left\nKd 0.5 0.5 0.5\nnewmtl right\nKd 0.25 0.5 0.5\n"}};
        const std::string what = "k=" + std::to_string(k) + " m=" + std::to_string(m);
        const Scene s = import_obj_text("grid.obj", obj.str(), mtl);
        const double area = xs.back() * ys.back();
        ASSERT_EQ(s.surfaces.size(), two ? 2u : 1u) << what;
        double total = 0.0;
        for (const Surface& surface : s.surfaces) {
            EXPECT_EQ(surface.vertices.size(), 4u) << what;
            const PolygonFrame f = polygon_frame(surface.vertices);
            EXPECT_GT(glm::dot(f.normal, normal), 1.0 - 1e-9) << what;
            total += f.area;
        }
        EXPECT_NEAR(total, area, 1e-9 * area) << what;
        ObjImportOptions faces;
        faces.merge_coplanar = false;
        EXPECT_EQ(import_obj_text("grid.obj", obj.str(), mtl, faces).surfaces.size(),
                  static_cast<std::size_t>(2 * k * m))
            << what;
    }
    // An L of three unit squares: one hexagon.
    const std::string l_shape =
        "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nv 1 1 0\nv 2 1 0\nv 0 2 0\nv 1 2 0\n"
        "f 1 2 5 4\nf 2 3 6 5\nf 4 5 8 7\n";
    const Scene l = import_obj_text("l.obj", l_shape, {});
    ASSERT_EQ(l.surfaces.size(), 1u);
    EXPECT_EQ(l.surfaces[0].vertices.size(), 6u);
    EXPECT_EQ(l.surfaces[0].name, "default/default/0+2");
    EXPECT_NEAR(polygon_frame(l.surfaces[0].vertices).area, 3.0, 1e-12);
    // A ring of eight unit squares round a hole: its boundary is two loops.
    std::ostringstream ring;
    for (int j = 0; j <= 3; ++j)
        for (int i = 0; i <= 3; ++i)
            ring << "v " << i << " " << j << " 0\n";
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i)
            if (i != 1 || j != 1)
                ring << "f " << 1 + j * 4 + i << " " << 2 + j * 4 + i << " "
                     << 6 + j * 4 + i << " " << 5 + j * 4 + i << "\n";
    EXPECT_EQ(import_obj_text("ring.obj", ring.str(), {}).surfaces.size(), 8u);
}

// The file's length unit: coordinates multiplied by it, and reported.
TEST(ObjImport, UnitScalesTheCoordinatesAndIsReported) {
    const std::string quad =
        "v 0 0 0\nv 1000 0 0\nv 1000 2000 0\nv 0 2000 0\nf 1 2 3 4\n";
    ObjImportOptions mm;
    mm.unit = 0.001;
    std::vector<SceneWarning> w;
    const Scene s = import_obj_text("mm.obj", quad, {}, mm, &w);
    ASSERT_EQ(s.surfaces.size(), 1u);
    EXPECT_EQ(s.surfaces[0].vertices[2], Vec3(1.0, 2.0, 0.0));
    EXPECT_TRUE(any_warning(w, "", "coordinates multiplied by 0.001 (import.unit)"));
    std::vector<SceneWarning> none;
    (void)import_obj_text("mm.obj", quad, {}, {}, &none);
    EXPECT_FALSE(any_warning(none, "", "import.unit"));
    mm.unit = -1.0;
    EXPECT_THROW(import_obj_text("mm.obj", quad, {}, mm), InputError);
}

TEST(ObjImport, RejectsFileWithoutFaces) {
    const std::string path = write_temp("points.obj", "v 0 0 0\nv 1 0 0\nl 1 2\n");
    expect_rejected(path, "", path + ": the file has no polygonal faces");
}

}  // namespace
}  // namespace femrad::io
