// Scene JSON reading and writing, scene files and name resolution, and the
// schema/examples/ documents.
#include "femrad/io/scene_json.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "femrad/error.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

const std::string kData = FEMRAD_TEST_DATA_DIR;
const std::string kSchema = FEMRAD_SCHEMA_DIR;

// A valid two-surface document; tests break one field of it at a time.
json lit_floor() {
    return json::parse(R"({
      "name": "lit floor",
      "surfaces": [
        {"name": "floor", "vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
         "reflectance": [0.5, 0.5, 0.5]},
        {"name": "lamp", "vertices": [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]],
         "emission": [1, 1, 1]}
      ]
    })");
}

// Runs `f` and expects InputError("scene", pointer, …) whose reason contains
// `reason_part`.
template <typename F>
void expect_error(F&& f, const std::string& pointer, const std::string& reason_part) {
    try {
        f();
        ADD_FAILURE() << "accepted; expected an error at \"" << pointer << "\"";
    } catch (const InputError& e) {
        EXPECT_EQ(e.context(), "scene");
        EXPECT_EQ(e.pointer(), pointer) << "reason: " << e.reason();
        EXPECT_NE(e.reason().find(reason_part), std::string::npos)
            << "reason: \"" << e.reason() << "\"\nexpected to contain: \"" << reason_part
            << "\"";
    }
}

void expect_rejected(const json& j, const std::string& pointer,
                     const std::string& reason_part) {
    expect_error([&] { scene_from_json(j); }, pointer, reason_part);
}

// Writes `text` to a fresh file in the test's temporary directory.
std::string write_temp(const std::string& name, const std::string& text) {
    const fs::path dir = fs::path(testing::TempDir()) / "femrad_scene_json_test";
    fs::create_directories(dir);
    const fs::path path = dir / name;
    std::ofstream(path) << text;
    return path.string();
}

TEST(SceneJson, ReadsFieldsAndDefaults) {
    const Scene s = scene_from_json(lit_floor());
    EXPECT_EQ(s.name, "lit floor");
    ASSERT_EQ(s.surfaces.size(), 2u);
    EXPECT_EQ(s.surfaces[0].name, "floor");
    ASSERT_EQ(s.surfaces[0].vertices.size(), 4u);
    EXPECT_EQ(s.surfaces[0].vertices[2], Vec3(1, 1, 0));
    EXPECT_EQ(s.surfaces[0].emission, (Rgb{0, 0, 0})) << "emission defaults to 0";
    EXPECT_EQ(s.surfaces[0].reflectance, (Rgb{0.5, 0.5, 0.5}));
    EXPECT_EQ(s.surfaces[1].emission, (Rgb{1, 1, 1}));
    EXPECT_EQ(s.surfaces[1].reflectance, (Rgb{0, 0, 0})) << "reflectance defaults to 0";
    EXPECT_FALSE(s.camera.has_value());

    json unnamed = lit_floor();
    unnamed.erase("name");
    unnamed["surfaces"][0].erase("name");
    const Scene u = scene_from_json(unnamed);
    EXPECT_EQ(u.name, "");
    EXPECT_EQ(u.surfaces[0].name, "");
}

TEST(SceneJson, ReadsCameraAndItsDefaults) {
    json j = lit_floor();
    j["camera"] = {{"position", {0.5, 0.5, 3}},
                   {"look_at", {0.5, 0.5, 0}},
                   {"up", {0, 1, 0}},
                   {"fov_y", 39.3},
                   {"width", 640},
                   {"height", 480}};
    const Scene s = scene_from_json(j);
    ASSERT_TRUE(s.camera.has_value());
    EXPECT_EQ(s.camera->position, Vec3(0.5, 0.5, 3));
    EXPECT_EQ(s.camera->look_at, Vec3(0.5, 0.5, 0));
    EXPECT_EQ(s.camera->fov_y_degrees, 39.3);
    EXPECT_EQ(s.camera->width, 640);
    EXPECT_EQ(s.camera->height, 480);

    j["camera"] = {{"position", {0.5, 0.5, 3}}, {"look_at", {0.5, 0.5, 0}}};
    const Scene d = scene_from_json(j);
    ASSERT_TRUE(d.camera.has_value());
    EXPECT_EQ(d.camera->up, Vec3(0, 1, 0));
    EXPECT_EQ(d.camera->fov_y_degrees, 40.0);
    EXPECT_EQ(d.camera->width, 512);
    EXPECT_EQ(d.camera->height, 512);
}

TEST(SceneJson, AcceptsIntegralFloatAsImageSize) {
    json j = lit_floor();
    j["camera"] = {
        {"position", {0.5, 0.5, 3}}, {"look_at", {0.5, 0.5, 0}}, {"width", 64.0}};
    EXPECT_EQ(scene_from_json(j).camera->width, 64);
}

TEST(SceneJson, RejectsUnknownFields) {
    json j = lit_floor();
    j["colour"] = "red";
    expect_rejected(j, "/colour", "unknown field \"colour\"");

    j = lit_floor();
    j["surfaces"][1]["colour"] = {1, 0, 0};
    expect_rejected(j, "/surfaces/1/colour", "unknown field \"colour\"");

    j = lit_floor();
    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"fov", 40}};
    expect_rejected(j, "/camera/fov", "unknown field \"fov\"");
}

TEST(SceneJson, EscapesPointerTokens) {
    json j = lit_floor();
    j["surfaces"][0]["a/b~c"] = 1;
    expect_rejected(j, "/surfaces/0/a~1b~0c", "unknown field \"a/b~c\"");
}

TEST(SceneJson, RejectsMissingRequiredFields) {
    expect_rejected(json::object(), "", "missing required field \"surfaces\"");

    json j = lit_floor();
    j["surfaces"][1].erase("vertices");
    expect_rejected(j, "/surfaces/1", "missing required field \"vertices\"");

    j = lit_floor();
    j["camera"] = {{"position", {0, 0, 3}}};
    expect_rejected(j, "/camera", "missing required field \"look_at\"");
}

TEST(SceneJson, RejectsWrongTypes) {
    expect_rejected(json::array(), "", "expected an object, got array of 0");

    json j = lit_floor();
    j["name"] = 5;
    expect_rejected(j, "/name", "expected a string, got number");

    j = lit_floor();
    j["surfaces"] = json::object();
    expect_rejected(j, "/surfaces", "expected an array of surfaces, got object");

    j = lit_floor();
    j["surfaces"][0] = nullptr;
    expect_rejected(j, "/surfaces/0", "expected an object, got null");

    j = lit_floor();
    j["surfaces"][1]["emission"] = "white";
    expect_rejected(j, "/surfaces/1/emission",
                    "expected an array of 3 numbers, got string");

    j = lit_floor();
    j["surfaces"][0]["reflectance"] = {0.5, 0.5};
    expect_rejected(j, "/surfaces/0/reflectance",
                    "expected an array of 3 numbers, got array of 2");

    j = lit_floor();
    j["surfaces"][0]["vertices"][1][2] = "0";
    expect_rejected(j, "/surfaces/0/vertices/1/2", "expected a number, got string");

    j = lit_floor();
    j["surfaces"][0]["vertices"][3] = {0, 1};
    expect_rejected(j, "/surfaces/0/vertices/3",
                    "expected an array of 3 numbers, got array of 2");

    j = lit_floor();
    j["surfaces"][0]["vertices"] = "square";
    expect_rejected(j, "/surfaces/0/vertices",
                    "expected an array of [x, y, z] vertices, got string");

    j = lit_floor();
    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"fov_y", true}};
    expect_rejected(j, "/camera/fov_y", "expected a number, got boolean");

    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"width", 512.5}};
    expect_rejected(j, "/camera/width", "expected an integer, got 512.5");

    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"height", "512"}};
    expect_rejected(j, "/camera/height", "expected an integer, got string");

    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"height", 1e12}};
    expect_rejected(j, "/camera/height", "is out of range");

    j["camera"] = "front";
    expect_rejected(j, "/camera", "expected an object, got string");
}

TEST(SceneJson, ValidationPointersIndexTheDocument) {
    json j = lit_floor();
    j["surfaces"].push_back(j["surfaces"][0]);
    j["surfaces"].push_back(j["surfaces"][0]);
    j["surfaces"][3]["reflectance"][1] = 1.2;
    expect_rejected(j, "/surfaces/3/reflectance/1", "1.2 is not in [0, 1)");

    j = lit_floor();
    j["surfaces"][0]["vertices"] = {
        {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0.5, 1.5, 0.1}, {0, 1, 0}};
    expect_rejected(j, "/surfaces/0/vertices/3", "vertex 3 lies 0.0");

    j = lit_floor();
    j["surfaces"] = json::array();
    expect_rejected(j, "/surfaces", "the scene has no surfaces");

    j = lit_floor();
    j["camera"] = {{"position", {0, 0, 3}}, {"look_at", {0, 0, 0}}, {"width", -1}};
    expect_rejected(j, "/camera/width", "-1 is not a positive integer");
}

TEST(SceneJson, ReturnsNoEmitterWarning) {
    json j = lit_floor();
    j["surfaces"][1].erase("emission");
    std::vector<SceneWarning> warnings;
    scene_from_json(j, &warnings);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0].pointer, "/surfaces");
    EXPECT_EQ(warnings[0].message, "no surface emits light: every radiosity is zero");

    warnings.clear();
    scene_from_json(lit_floor(), &warnings);
    EXPECT_TRUE(warnings.empty()) << warnings.size() << " warnings";
}

TEST(SceneJson, RoundTrips) {
    json j = lit_floor();
    // Doubles that print long: the text form must still read back bit for bit.
    j["surfaces"][0]["vertices"][1] = {1.0 / 3.0, 0.1, 0.0};
    j["surfaces"][0]["reflectance"] = {0.1, 0.2, 0.3};
    j["camera"] = {
        {"position", {0.5, 0.5, 3}}, {"look_at", {0.5, 0.5, 0}}, {"fov_y", 39.3}};
    const Scene a = scene_from_json(j);
    const json written = scene_to_json(a);
    const Scene b = scene_from_json(json::parse(written.dump()));
    EXPECT_TRUE(a == b) << written.dump(2);
    EXPECT_EQ(scene_to_json(b), written);

    // Every field is written explicitly.
    EXPECT_EQ(written["surfaces"][1]["reflectance"], json({0.0, 0.0, 0.0}));
    EXPECT_EQ(written["camera"]["width"], 512);
    EXPECT_EQ(written["camera"]["up"], json({0.0, 1.0, 0.0}));

    // An unnamed scene and surface write no name and read back unnamed.
    Scene c = a;
    c.name.clear();
    c.surfaces[0].name.clear();
    const json cw = scene_to_json(c);
    EXPECT_FALSE(cw.contains("name"));
    EXPECT_FALSE(cw["surfaces"][0].contains("name"));
    EXPECT_TRUE(scene_from_json(cw) == c) << cw.dump(2);
}

TEST(SceneJson, LoadsJsonFile) {
    const Scene s = load_scene_file(kData + "/scene_small.json");
    EXPECT_EQ(s.name, "small");
    ASSERT_EQ(s.surfaces.size(), 2u);
    EXPECT_EQ(s.surfaces[1].emission, (Rgb{1, 2, 3}));
    ASSERT_TRUE(s.camera.has_value());
    EXPECT_EQ(s.camera->up, Vec3(0, 0, 1));
}

TEST(SceneJson, ParseErrorNamesLineAndColumn) {
    const std::string path = kData + "/scene_bad_syntax.json";
    expect_error([&] { load_scene_file(path); }, "",
                 path + ": invalid JSON at line 4, column 18: syntax error");
}

TEST(SceneJson, ParseErrorAtEndOfFile) {
    const std::string path = write_temp("truncated.json", "{\n  \"surfaces\": [\n");
    expect_error([&] { load_scene_file(path); }, "", "invalid JSON at line 3, column 1");
}

TEST(SceneJson, DuplicateKeysInAFileAreRefused) {
    // nlohmann keeps the last of two equal keys: the file would be read as something its
    // author may not have meant.
    const std::string path = write_temp(
        "twice.json",
        R"({"surfaces": [{"vertices": [[0,0,0],[1,0,0],[1,1,0]], "reflectance": 0.5,
             "reflectance": 0.9}]})");
    expect_error([&] { load_scene_file(path); }, "/surfaces/0/reflectance",
                 path + ": the key appears twice in one object");
    const std::string top =
        write_temp("twice_top.json", R"({"surfaces": [], "surfaces": []})");
    expect_error([&] { load_scene_file(top); }, "/surfaces", "appears twice");
}

TEST(SceneJson, UnreadableFileIsAnInputError) {
    expect_error([] { load_scene_file("/nonexistent/dir/scene.json"); }, "",
                 "cannot read /nonexistent/dir/scene.json: No such file or directory");
    const std::string dir = fs::path(write_temp("x.json", "{}")).parent_path().string();
    const std::string as_json = dir + "/subdir.json";
    fs::create_directories(as_json);
    expect_error([&] { load_scene_file(as_json); }, "", "cannot read " + as_json + ": ");
}

TEST(SceneJson, RejectsUnknownExtension) {
    const std::string path = write_temp("scene.yaml", "surfaces: []\n");
    expect_error([&] { load_scene_file(path); }, "",
                 "unknown scene file extension \".yaml\" (expected .json or .obj)");
}

TEST(SceneJson, LoadsObjFileByExtension) {
    const Scene s = load_scene_file(kData + "/quad_tri.obj");
    EXPECT_EQ(s.name, "quad_tri");
    EXPECT_EQ(s.surfaces.size(), 2u);
}

TEST(SceneJson, ResolvesBuiltinNames) {
    if (builtin_scenes().empty())
        GTEST_SKIP() << "no built-in scenes registered";
    for (const BuiltinSceneInfo& info : builtin_scenes()) {
        std::vector<SceneWarning> warnings;
        const Scene s = resolve_scene(info.name, &warnings);
        EXPECT_TRUE(s == builtin_scene(info.name)) << info.name;
        EXPECT_FALSE(s.surfaces.empty()) << info.name;
    }
}

TEST(SceneJson, ResolvesFilePaths) {
    const Scene s = resolve_scene(kData + "/scene_small.json");
    EXPECT_EQ(s.name, "small");
}

TEST(SceneJson, UnknownNameListsBuiltins) {
    try {
        resolve_scene("no-such-scene");
        ADD_FAILURE() << "accepted an unknown scene name";
    } catch (const InputError& e) {
        EXPECT_EQ(e.pointer(), "");
        EXPECT_NE(e.reason().find("\"no-such-scene\" is neither a built-in scene nor an "
                                  "existing file; built-in scenes: "),
                  std::string::npos)
            << e.reason();
        for (const BuiltinSceneInfo& info : builtin_scenes())
            EXPECT_NE(e.reason().find(info.name), std::string::npos)
                << e.reason() << "\nmissing: " << info.name;
    }
}

// Every schema/examples/valid-*.json is accepted and every invalid-*.json is rejected
// at the pointer listed here (each invalid example must be listed).
TEST(SceneJson, SchemaExamples) {
    const std::map<std::string, std::string> expected_pointer = {
        {"invalid-camera-fov.json", "/camera/fov_y"},
        {"invalid-camera-width.json", "/camera/width"},
        {"invalid-empty-surfaces.json", "/surfaces"},
        {"invalid-geometry-non-planar.json", "/surfaces/0/vertices/3"},
        {"invalid-geometry-self-intersecting.json", "/surfaces/0/vertices"},
        {"invalid-missing-vertices.json", "/surfaces/0"},
        {"invalid-negative-emission.json", "/surfaces/0/emission/1"},
        {"invalid-reflectance-range.json", "/surfaces/1/reflectance/1"},
        {"invalid-too-few-vertices.json", "/surfaces/0/vertices"},
        {"invalid-unknown-field.json", "/surfaces/0/colour"},
        {"invalid-wrong-type.json", "/surfaces/0/emission"},
    };
    std::vector<fs::path> files;
    for (const fs::directory_entry& e : fs::directory_iterator(kSchema + "/examples"))
        files.push_back(e.path());
    std::sort(files.begin(), files.end());
    int valid = 0, invalid = 0;
    for (const fs::path& path : files) {
        const std::string name = path.filename().string();
        if (name.rfind("valid-", 0) == 0) {
            ++valid;
            EXPECT_NO_THROW(load_scene_file(path.string())) << name;
        } else if (name.rfind("invalid-", 0) == 0) {
            ++invalid;
            const auto it = expected_pointer.find(name);
            if (it == expected_pointer.end()) {
                ADD_FAILURE() << name << " has no expected pointer in this test";
                continue;
            }
            try {
                load_scene_file(path.string());
                ADD_FAILURE() << name << " was accepted";
            } catch (const InputError& e) {
                EXPECT_EQ(e.pointer(), it->second) << name << ": " << e.what();
            }
        }
    }
    EXPECT_GE(valid, 3);
    EXPECT_EQ(invalid, static_cast<int>(expected_pointer.size()));
}

}  // namespace
}  // namespace femrad::io
