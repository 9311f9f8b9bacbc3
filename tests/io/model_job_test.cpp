// Jobs whose scene is a model: the upload form ({"obj": text, "mtl": {...}}), the file
// forms a reader with a base folder allows (femrad solve), the "import" options, and
// the real models of the shared data folder, as they are, read and solved at degree 0
// and 1: warnings for their quirks, non-negative radiosity, and the power balance
// within 2 % where they have a light.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "femrad/error.hpp"
#include "femrad/image.hpp"
#include "femrad/io/job_json.hpp"
#include "femrad/io/obj_import.hpp"
#include "femrad/job.hpp"

#include "models.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

using test::models_dir;
using test::text_of;

// The upload form of a model of the shared folder.
json upload(const std::string& obj, const std::string& mtl, json import = nullptr) {
    const fs::path dir = models_dir();
    json model = {
        {"obj", text_of(dir / obj)}, {"name", obj}, {"mtl", {{mtl, text_of(dir / mtl)}}}};
    if (!import.is_null())
        model["import"] = std::move(import);
    return model;
}

std::string refusal(const json& job, const JobReadOptions& options = {}) {
    try {
        (void)job_from_json(job, nullptr, options);
    } catch (const InputError& e) {
        return job_pointer(e) + ": " + e.reason();
    }
    return "<accepted>";
}

#define SKIP_WITHOUT_MODELS()                                    \
    if (!fs::exists(models_dir() / "CornellBox-Original.obj")) { \
        GTEST_SKIP() << "no OBJ models in " << models_dir();     \
    }

TEST(ModelJob, AnUploadIsTheModelsFile) {
    SKIP_WITHOUT_MODELS();
    std::vector<std::string> warnings;
    const JobSpec job = job_from_json(
        {{"scene", upload("CornellBox-Original.obj", "CornellBox-Original.mtl")}},
        &warnings);
    const Scene file = import_obj((models_dir() / "CornellBox-Original.obj").string());
    EXPECT_EQ(job.scene.surfaces, file.surfaces);
    EXPECT_EQ(job.scene.name, "CornellBox-Original");
    // The import's warnings, placed under /scene.
    EXPECT_TRUE(std::any_of(warnings.begin(), warnings.end(), [](const std::string& w) {
        return w.rfind("/scene/surfaces/4: CornellBox-Original.obj:62: face 0", 0) == 0;
    }));
    // The normalised job holds the imported scene inline: a stored job needs no file.
    const JobSpec again = job_from_json(job_to_json(job));
    EXPECT_EQ(again.scene.surfaces, job.scene.surfaces);
}

TEST(ModelJob, FilesOnlyWhereTheReaderMayOpenThem) {
    SKIP_WITHOUT_MODELS();
    const std::string name = "CornellBox-Original.obj";
    EXPECT_EQ(
        refusal({{"scene", name}}).rfind("/scene: \"" + name + "\" is not a built-in", 0),
        0u);
    EXPECT_EQ(refusal({{"scene", {{"file", name}}}})
                  .rfind("/scene/file: this reader opens no files", 0),
              0u);
    JobReadOptions here;
    here.base_dir = models_dir().string();
    EXPECT_EQ(job_from_json({{"scene", name}}, nullptr, here).scene.surfaces.size(), 19u);
    EXPECT_EQ(
        job_from_json({{"scene", {{"file", name}, {"import", {{"planarity", 0.01}}}}}},
                      nullptr, here)
            .scene.surfaces.size(),
        18u)
        << "the left wall flattened, not split";
    EXPECT_EQ(refusal({{"scene", "missing.obj"}}, here).rfind("/scene: cannot read ", 0),
              0u);
}

TEST(ModelJob, ImportOptionsAreCheckedAtTheirPointers) {
    SKIP_WITHOUT_MODELS();
    auto with = [](json import) {
        return json{{"scene", upload("CornellBox-Original.obj", "CornellBox-Original.mtl",
                                     std::move(import))}};
    };
    EXPECT_EQ(
        refusal(with({{"planarity", "refuse"}})).rfind("/scene/surfaces/4/vertices/", 0),
        0u);
    EXPECT_EQ(refusal(with({{"planarity", -1}})),
              "/scene/import/planarity: -1 is not a number ≥ 0");
    EXPECT_EQ(
        refusal(with({{"emission", "watts"}})),
        "/scene/import/emission: \"watts\" is not one of \"radiance\", \"radiosity\"");
    EXPECT_EQ(refusal(with({{"unit", 0}})),
              "/scene/import/unit: 0 is not a positive number");
    EXPECT_EQ(refusal(with({{"units", 1}})),
              "/scene/import/units: unknown field \"units\"");
    EXPECT_EQ(refusal(with({{"ambient_as_emission", 1}})),
              "/scene/import/ambient_as_emission: expected true or false, got number");
    json both = with(nullptr);
    both["scene"]["file"] = "x.obj";
    EXPECT_EQ(refusal(both).rfind("/scene: a model gives exactly one of", 0), 0u);
    json stray = with(nullptr);
    stray["scene"]["surfaces"] = json::array();
    EXPECT_EQ(refusal(stray), "/scene/surfaces: unknown field \"surfaces\" of a model");
}

// Each real model, as it is, solved at degree 0 and 1: warnings name its quirks; the
// radiosity is never negative; with a light, the power balance closes within 2 % (the
// power emitted is absorbed or escapes through the open front, energy.cpp).
TEST(ModelJob, RealModelsSolve) {
    SKIP_WITHOUT_MODELS();
    struct Model {
        const char* obj;
        const char* mtl;
        json import;
        const char* quirk;  // a warning it must give
        bool lit;
    };
    const Model models[] = {
        {"CornellBox-Original.obj", "CornellBox-Original.mtl", nullptr,
         "split into 2 triangles", true},
        {"cornell_box.obj",
         "cornell_box.mtl",
         {{"ambient_as_emission", true}},
         "Ka is taken as its emission",
         true},
        {"CornellBox-Sphere.obj", "CornellBox-Sphere.mtl", nullptr,
         "no surface emits light", false},
    };
    for (const Model& m : models)
        for (int degree : {0, 1}) {
            std::vector<std::string> warnings;
            // Degree 1 on a finer mesh: degree-1 collocation is biased low by the
            // trapezoidal rule (docs/metrics.md, "Bias"): on Embree's box 4.6 % at the
            // default h = 95 mm, 1.5 % at 40 mm; that is the method's error, not the
            // import's. (Galerkin removes the bias but overshoots below zero at the
            // light's edge.)
            json document = {{"scene", upload(m.obj, m.mtl, m.import)},
                             {"basis", {{"degree", degree}}},
                             {"hemicube", {{"resolution", 60}}}};
            if (degree == 1)
                document["mesh"] = {{"target_elements", 6000}};
            const JobSpec job = job_from_json(document, &warnings);
            const std::string what = std::string(m.obj) + " p=" + std::to_string(degree);
            EXPECT_TRUE(std::any_of(warnings.begin(), warnings.end(),
                                    [&](const std::string& w) {
                                        return w.find(m.quirk) != std::string::npos;
                                    }))
                << what;
            ProgressSink sink;
            CancelToken cancel;
            const Result r = solve(job, sink, cancel);
            EXPECT_TRUE(r.solver.converged) << what;
            double lowest = 0.0, highest = 0.0;
            for (const NodeResult& n : r.nodes)
                for (double b : n.radiosity) {
                    lowest = std::min(lowest, b);
                    highest = std::max(highest, b);
                }
            EXPECT_GE(lowest, 0.0) << what;
            if (m.lit) {
                EXPECT_GT(highest, 0.0) << what;
                for (int c = 0; c < 3; ++c)
                    EXPECT_LT(r.energy.imbalance[c], 0.02) << what << " channel " << c;
                // The floor's image (as the service's floor.exr) is not blank.
                const int floor = find_surface(job.scene, "floor");
                ASSERT_GE(floor, 0) << what;
                const Image image =
                    render_surface_orthographic(job.scene, r.mesh, r.nodes, floor, 64);
                int lit = 0;
                for (float v : image.rgb) {
                    ASSERT_TRUE(std::isfinite(v) && v >= 0.0f) << what;
                    lit += v > 0.0f;
                }
                EXPECT_GT(lit, static_cast<int>(image.rgb.size() / 2)) << what;
            } else {
                EXPECT_EQ(highest, 0.0) << what;
            }
        }
}

}  // namespace
}  // namespace femrad::io
