// Tests of the built-in scenes: they validate and match their source data.
#include <femrad/error.hpp>
#include <femrad/scene.hpp>

#include <gtest/gtest.h>

#include <string>

namespace femrad {
namespace {

double area_of(const Scene& s, const std::string& prefix) {
    double a = 0.0;
    for (const Surface& surface : s.surfaces)
        if (surface.name.rfind(prefix, 0) == 0)
            a += polygon_frame(surface.vertices).area;
    return a;
}

TEST(BuiltinScenes, EveryOneValidates) {
    ASSERT_EQ(builtin_scenes().size(), 5u);
    for (const auto& info : builtin_scenes()) {
        const Scene s = builtin_scene(info.name);
        EXPECT_EQ(s.name, info.name);
        EXPECT_FALSE(info.units.empty());
        EXPECT_NO_THROW(validate(s)) << info.name;
        EXPECT_TRUE(validate(s).empty()) << info.name << " has an emitter";
    }
}

TEST(BuiltinScenes, UnknownNameIsAnInputError) {
    EXPECT_THROW(builtin_scene("cornel"), InputError);
}

TEST(BuiltinScenes, CornellAreasMatchTheData) {
    const Scene s = builtin_scene("cornell");
    // cornell-box.md: light 130 × 105 mm.
    EXPECT_NEAR(area_of(s, "light"), 13650.0, 1e-9);
    // floor: a trapezoid of widths 552.8 and 549.6 mm over a depth of 559.2 mm.
    EXPECT_NEAR(area_of(s, "floor"), (552.8 + 549.6) / 2 * 559.2, 1e-6);
    // ceiling: 556 × 559.2 mm less the light's opening.
    EXPECT_NEAR(area_of(s, "ceiling"), 556.0 * 559.2 - 13650.0, 1e-6);
    EXPECT_NEAR(area_of(s, "back"), (549.6 + 556.0) / 2 * 548.8, 1e-6);
    EXPECT_NEAR(area_of(s, "right"), 559.2 * 548.8, 1e-6);
    // short block top: the quad (130,65) (82,225) (240,272) (290,114) in xz (shoelace).
    const double top = 0.5 * std::abs(130 * 225 - 82 * 65 + 82 * 272 - 240 * 225 +
                                      240 * 114 - 290 * 272 + 290 * 65 - 130 * 114);
    EXPECT_NEAR(area_of(s, "short-block-top"), top, 1e-6);
}

TEST(BuiltinScenes, CornellLightBelowCeilingFacingDown) {
    const Scene s = builtin_scene("cornell");
    for (const Surface& surface : s.surfaces)
        if (surface.name == "light") {
            const PolygonFrame f = polygon_frame(surface.vertices);
            EXPECT_NEAR(f.normal.y, -1.0, 1e-15);
            EXPECT_LT(f.centroid.y, 548.8);
            EXPECT_GT(surface.emission[0], 0.0);
        }
}

TEST(BuiltinScenes, ClosedScenesHaveTheirAreas) {
    EXPECT_NEAR(area_of(builtin_scene("furnace"), ""), 6.0, 1e-14);
    // fig1: 1 m cube room (ceiling opening filled by the light) plus a box of 0.25 ×
    // 0.25 × 0.3 m without its bottom.
    EXPECT_NEAR(area_of(builtin_scene("fig1"), ""), 6.0 + 0.25 * 0.25 + 4 * 0.25 * 0.3,
                1e-12);
}

}  // namespace
}  // namespace femrad
