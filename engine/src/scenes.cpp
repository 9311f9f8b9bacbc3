// femrad — the built-in scenes. docs/scenes.md says what each is for.
#include <femrad/scene.hpp>

#include <femrad/error.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <functional>
#include <numbers>

namespace femrad {
namespace {

Surface polygon(std::string name, std::vector<Vec3> vertices, Rgb reflectance,
                Rgb emission = {0.0, 0.0, 0.0}) {
    return Surface{std::move(name), std::move(vertices), emission, reflectance};
}

// The rectangle origin + [0,1]·a + [0,1]·b, its vertex order chosen so that its front
// normal points along `facing`.
std::vector<Vec3> rectangle(const Vec3& origin, const Vec3& a, const Vec3& b,
                            const Vec3& facing) {
    if (glm::dot(glm::cross(a, b), facing) > 0.0)
        return {origin, origin + a, origin + a + b, origin + b};
    return {origin, origin + b, origin + a + b, origin + a};
}

// An axis-aligned horizontal rectangle [x0,x1] × [z0,z1] at height y.
std::vector<Vec3> horizontal(double x0, double x1, double z0, double z1, double y,
                             bool facing_up) {
    return rectangle({x0, y, z0}, {x1 - x0, 0, 0}, {0, 0, z1 - z0},
                     {0, facing_up ? 1.0 : -1.0, 0});
}

// A ceiling [x0,x1] × [z0,z1] at height y, facing down, with the rectangular opening
// [hx0,hx1] × [hz0,hz1] cut out of it as four rectangles. The light that fills the
// opening sits a hair below (kLightDrop) so that no two surfaces are coplanar and the
// ceiling never sees the back of the light.
void add_ceiling_with_opening(Scene& scene, const std::string& name, double x0, double x1,
                              double z0, double z1, double y, double hx0, double hx1,
                              double hz0, double hz1, Rgb rho) {
    scene.surfaces.push_back(
        polygon(name + "-front", horizontal(x0, x1, z0, hz0, y, false), rho));
    scene.surfaces.push_back(
        polygon(name + "-back", horizontal(x0, x1, hz1, z1, y, false), rho));
    scene.surfaces.push_back(
        polygon(name + "-low-x", horizontal(x0, hx0, hz0, hz1, y, false), rho));
    scene.surfaces.push_back(
        polygon(name + "-high-x", horizontal(hx1, x1, hz0, hz1, y, false), rho));
}

// An axis-aligned box [x0,x1] × [0,h] × [z0,z1] standing on the floor y = 0: four sides
// and a top, facing out, no bottom (it would be hidden, and is dropped rather than
// solved).
void add_box_on_floor(Scene& scene, const std::string& name, double x0, double x1,
                      double z0, double z1, double h, Rgb rho) {
    const double dx = x1 - x0, dz = z1 - z0;
    scene.surfaces.push_back(
        polygon(name + "-top", horizontal(x0, x1, z0, z1, h, true), rho));
    scene.surfaces.push_back(polygon(
        name + "-low-x", rectangle({x0, 0, z0}, {0, h, 0}, {0, 0, dz}, {-1, 0, 0}), rho));
    scene.surfaces.push_back(polygon(
        name + "-high-x", rectangle({x1, 0, z0}, {0, h, 0}, {0, 0, dz}, {1, 0, 0}), rho));
    scene.surfaces.push_back(polygon(
        name + "-low-z", rectangle({x0, 0, z0}, {dx, 0, 0}, {0, h, 0}, {0, 0, -1}), rho));
    scene.surfaces.push_back(polygon(
        name + "-high-z", rectangle({x0, 0, z1}, {dx, 0, 0}, {0, h, 0}, {0, 0, 1}), rho));
}

// The Cornell box, from ../shared/data/cornell-box.md (millimetres).
Scene cornell() {
    const Rgb white{0.725, 0.71, 0.68}, red{0.63, 0.065, 0.05}, green{0.14, 0.45, 0.091};
    // The data gives the light's radiance (17, 12, 4); a Lambertian emitter's radiosity
    // is π times its radiance.
    const double pi = std::numbers::pi;
    const Rgb light_emission{17.0 * pi, 12.0 * pi, 4.0 * pi};
    // The light's own reflectance is not in the data: it is taken as black.
    const Rgb light_rho{0.0, 0.0, 0.0};
    constexpr double kLightDrop = 0.5;  // mm below the ceiling plane y = 548.8

    Scene s;
    s.name = "cornell";
    s.surfaces.push_back(polygon(
        "floor", {{552.8, 0, 0}, {0, 0, 0}, {0, 0, 559.2}, {549.6, 0, 559.2}}, white));
    add_ceiling_with_opening(s, "ceiling", 0.0, 556.0, 0.0, 559.2, 548.8, 213.0, 343.0,
                             227.0, 332.0, white);
    const double yl = 548.8 - kLightDrop;
    s.surfaces.push_back(
        polygon("light", {{343, yl, 227}, {343, yl, 332}, {213, yl, 332}, {213, yl, 227}},
                light_rho, light_emission));
    s.surfaces.push_back(polygon(
        "back",
        {{549.6, 0, 559.2}, {0, 0, 559.2}, {0, 548.8, 559.2}, {556, 548.8, 559.2}},
        white));
    s.surfaces.push_back(polygon(
        "right", {{0, 0, 559.2}, {0, 0, 0}, {0, 548.8, 0}, {0, 548.8, 559.2}}, green));
    // The left wall's fourth vertex is 3.2 mm off the plane of the first three: two
    // triangles.
    s.surfaces.push_back(polygon(
        "left-lower", {{552.8, 0, 0}, {549.6, 0, 559.2}, {556, 548.8, 559.2}}, red));
    s.surfaces.push_back(polygon(
        "left-upper", {{552.8, 0, 0}, {556, 548.8, 559.2}, {556, 548.8, 0}}, red));
    const std::vector<std::vector<Vec3>> short_block = {
        {{130, 165, 65}, {82, 165, 225}, {240, 165, 272}, {290, 165, 114}},
        {{290, 0, 114}, {290, 165, 114}, {240, 165, 272}, {240, 0, 272}},
        {{130, 0, 65}, {130, 165, 65}, {290, 165, 114}, {290, 0, 114}},
        {{82, 0, 225}, {82, 165, 225}, {130, 165, 65}, {130, 0, 65}},
        {{240, 0, 272}, {240, 165, 272}, {82, 165, 225}, {82, 0, 225}}};
    const std::vector<std::vector<Vec3>> tall_block = {
        {{423, 330, 247}, {265, 330, 296}, {314, 330, 456}, {472, 330, 406}},
        {{423, 0, 247}, {423, 330, 247}, {472, 330, 406}, {472, 0, 406}},
        {{472, 0, 406}, {472, 330, 406}, {314, 330, 456}, {314, 0, 456}},
        {{314, 0, 456}, {314, 330, 456}, {265, 330, 296}, {265, 0, 296}},
        {{265, 0, 296}, {265, 330, 296}, {423, 330, 247}, {423, 0, 247}}};
    const char* faces[] = {"top", "side-1", "side-2", "side-3", "side-4"};
    for (size_t k = 0; k < short_block.size(); ++k)
        s.surfaces.push_back(
            polygon(std::string("short-block-") + faces[k], short_block[k], white));
    for (size_t k = 0; k < tall_block.size(); ++k)
        s.surfaces.push_back(
            polygon(std::string("tall-block-") + faces[k], tall_block[k], white));

    // 35 mm lens on a 25 mm film: vertical fov = 2 atan(12.5 / 35).
    Camera cam;
    cam.position = {278, 273, -800};
    cam.look_at = {278, 273, 0};
    cam.up = {0, 1, 0};
    cam.fov_y_degrees = 2.0 * std::atan(12.5 / 35.0) * 180.0 / pi;
    cam.width = 512;
    cam.height = 512;
    s.camera = cam;
    return s;
}

// The paper's convergence scene as far as its text describes it [TM93, §5.2, Fig. 1]:
// a closed room (1 m cube), one square area light in the ceiling, and a box standing on
// the floor off-centre, so that the floor carries soft shadows with umbra and penumbra
// and a contact edge around the box.
Scene fig1() {
    const Rgb floor_rho{0.6, 0.6, 0.6}, wall_rho{0.5, 0.5, 0.5},
        ceiling_rho{0.7, 0.7, 0.7}, box_rho{0.5, 0.5, 0.5};
    constexpr double kLightDrop = 1e-3;  // m below the ceiling plane
    Scene s;
    s.name = "fig1";
    s.surfaces.push_back(polygon("floor", horizontal(0, 1, 0, 1, 0, true), floor_rho));
    add_ceiling_with_opening(s, "ceiling", 0, 1, 0, 1, 1, 0.35, 0.65, 0.35, 0.65,
                             ceiling_rho);
    // 10 W/m² over 0.09 m²: the light emits 0.9 W.
    s.surfaces.push_back(
        polygon("light", horizontal(0.35, 0.65, 0.35, 0.65, 1 - kLightDrop, false),
                {0, 0, 0}, {10, 10, 10}));
    s.surfaces.push_back(polygon(
        "wall-x0", rectangle({0, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 0}), wall_rho));
    s.surfaces.push_back(polygon(
        "wall-x1", rectangle({1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}), wall_rho));
    s.surfaces.push_back(polygon(
        "wall-z0", rectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}), wall_rho));
    s.surfaces.push_back(polygon(
        "wall-z1", rectangle({0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}), wall_rho));
    add_box_on_floor(s, "box", 0.25, 0.5, 0.3, 0.55, 0.3, box_rho);

    Camera cam;
    cam.position = {0.5, 0.5, -1.4};
    cam.look_at = {0.5, 0.45, 0.5};
    cam.up = {0, 1, 0};
    cam.fov_y_degrees = 40.0;
    s.camera = cam;
    return s;
}

// A closed unit cube, every face E = 1 and ρ = 0.5: the exact radiosity is
// B = E / (1 − ρ) = 2 everywhere (docs/equations.md, "Closed scenes").
Scene furnace() {
    const Rgb rho{0.5, 0.5, 0.5}, E{1, 1, 1};
    Scene s;
    s.name = "furnace";
    s.surfaces.push_back(polygon("bottom", horizontal(0, 1, 0, 1, 0, true), rho, E));
    s.surfaces.push_back(polygon("top", horizontal(0, 1, 0, 1, 1, false), rho, E));
    s.surfaces.push_back(
        polygon("x0", rectangle({0, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 0}), rho, E));
    s.surfaces.push_back(
        polygon("x1", rectangle({1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}), rho, E));
    s.surfaces.push_back(
        polygon("z0", rectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}), rho, E));
    s.surfaces.push_back(
        polygon("z1", rectangle({0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}), rho, E));
    Camera cam;
    cam.position = {0.5, 0.5, 0.05};
    cam.look_at = {0.5, 0.5, 1.0};
    cam.up = {0, 1, 0};
    cam.fov_y_degrees = 90.0;
    s.camera = cam;
    return s;
}

// A unit square emitter (E = 1, black) one unit above a parallel unit square receiver
// (ρ = 0.5), nothing else. The receiver's exact radiosity is ρ E F(x → emitter) with the
// point-to-rectangle form factor, and its area-averaged form factor is Howell's C-11
// value 0.1998248957.
Scene plates() {
    Scene s;
    s.name = "plates";
    s.surfaces.push_back(
        polygon("emitter", horizontal(0, 1, 0, 1, 1, false), {0, 0, 0}, {1, 1, 1}));
    s.surfaces.push_back(
        polygon("receiver", horizontal(0, 1, 0, 1, 0, true), {0.5, 0.5, 0.5}));
    Camera cam;
    cam.position = {0.5, 0.5, -2.5};
    cam.look_at = {0.5, 0.5, 0.5};
    s.camera = cam;
    return s;
}

// A unit square emitter and a unit square receiver meeting at a right angle along a
// shared edge (the x axis). Howell's C-14: F(receiver → emitter) = 0.2000437761.
Scene perpendicular() {
    Scene s;
    s.name = "perpendicular";
    s.surfaces.push_back(polygon("emitter",
                                 rectangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}),
                                 {0, 0, 0}, {1, 1, 1}));
    s.surfaces.push_back(
        polygon("receiver", horizontal(0, 1, 0, 1, 0, true), {0.5, 0.5, 0.5}));
    Camera cam;
    cam.position = {0.5, 1.5, 2.5};
    cam.look_at = {0.5, 0.3, 0.3};
    s.camera = cam;
    return s;
}

struct Builtin {
    BuiltinSceneInfo info;
    std::function<Scene()> build;
};

const std::vector<Builtin>& registry() {
    static const std::vector<Builtin> r = {
        {{"cornell", "millimetres",
          "The Cornell box (Cornell Program of Computer Graphics data): red and green "
          "walls, two white blocks, a ceiling light; the open front lets light escape."},
         cornell},
        {{"fig1", "metres",
          "The paper's convergence scene: a closed 1 m room, a square ceiling light and "
          "a "
          "box on the floor casting soft shadows (most of the error sits there)."},
         fig1},
        {{"furnace", "metres",
          "A closed unit cube with uniform E = 1 and rho = 0.5: exact B = 2 everywhere."},
         furnace},
        {{"plates", "metres",
          "A unit square emitter over a parallel unit square receiver at distance 1: "
          "closed-form direct illumination (Howell C-11)."},
         plates},
        {{"perpendicular", "metres",
          "A unit square emitter and receiver meeting at a right angle along a shared "
          "edge: closed-form direct illumination (Howell C-14)."},
         perpendicular},
    };
    return r;
}

}  // namespace

const std::vector<BuiltinSceneInfo>& builtin_scenes() {
    static const std::vector<BuiltinSceneInfo> infos = [] {
        std::vector<BuiltinSceneInfo> v;
        for (const Builtin& b : registry())
            v.push_back(b.info);
        return v;
    }();
    return infos;
}

Scene builtin_scene(const std::string& name) {
    for (const Builtin& b : registry())
        if (b.info.name == name)
            return b.build();
    std::string names;
    for (const Builtin& b : registry())
        names += (names.empty() ? "" : ", ") + b.info.name;
    throw InputError("scene", "",
                     "unknown built-in scene \"" + name + "\" (built-in: " + names + ")");
}

}  // namespace femrad
