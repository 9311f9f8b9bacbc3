// Closed solids for the engine's property tests: convex hulls of random points and
// prisms over polygons, every face pointing inward.
#pragma once

#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

namespace femrad::test {

using Polygon = std::vector<Vec3>;

// The unit normal of a planar polygon by Newell's method.
inline Vec3 newell(const Polygon& p) {
    Vec3 n(0.0);
    for (size_t i = 0; i < p.size(); ++i) {
        const Vec3& a = p[i];
        const Vec3& b = p[(i + 1) % p.size()];
        n += Vec3((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x),
                  (a.x - b.x) * (a.y + b.y));
    }
    return glm::normalize(n);
}

// Every face's front toward `inside` (a point strictly inside a convex solid).
inline void face_inward(std::vector<Polygon>& faces, const Vec3& inside) {
    for (Polygon& f : faces)
        if (glm::dot(newell(f), inside - f[0]) < 0.0)
            std::reverse(f.begin(), f.end());
}

// The convex hull of points in general position, as inward-facing triangles (brute
// force: a triple is a face when every other point lies on one side of its plane).
inline std::vector<Polygon> convex_hull(const std::vector<Vec3>& pts) {
    std::vector<Polygon> faces;
    Vec3 centre(0.0);
    for (const Vec3& p : pts)
        centre += p / static_cast<double>(pts.size());
    const size_t n = pts.size();
    for (size_t a = 0; a < n; ++a)
        for (size_t b = a + 1; b < n; ++b)
            for (size_t c = b + 1; c < n; ++c) {
                const Vec3 nrm = glm::cross(pts[b] - pts[a], pts[c] - pts[a]);
                int pos = 0, neg = 0;
                for (size_t d = 0; d < n; ++d) {
                    if (d == a || d == b || d == c)
                        continue;
                    const double s = glm::dot(nrm, pts[d] - pts[a]);
                    pos += s > 0.0;
                    neg += s < 0.0;
                }
                if (pos == 0 || neg == 0)
                    faces.push_back({pts[a], pts[b], pts[c]});
            }
    face_inward(faces, centre);
    return faces;
}

// A prism over a planar polygon `base` (counter-clockwise in the xy plane), extruded by
// `axis` (any direction with a positive z): sides are parallelograms.
inline std::vector<Polygon> prism(const std::vector<Vec3>& base, const Vec3& axis) {
    std::vector<Polygon> faces;
    Polygon bottom = base, top;
    for (const Vec3& v : base)
        top.push_back(v + axis);
    std::reverse(top.begin(), top.end());
    faces.push_back(bottom);  // counter-clockwise from above: normal +z, inward
    faces.push_back(top);
    for (size_t i = 0; i < base.size(); ++i) {
        const Vec3& p = base[i];
        const Vec3& q = base[(i + 1) % base.size()];
        // Inward for a counter-clockwise base: the normal (q − p) × axis points left.
        faces.push_back({p, q, q + axis, p + axis});
        if (glm::dot(newell(faces.back()), glm::cross(Vec3(0, 0, 1), q - p)) < 0.0)
            std::reverse(faces.back().begin(), faces.back().end());
    }
    return faces;
}

// A horizontal square [x0, x1] × [z0, z1] at height y, facing up or down.
inline Surface horizontal(const std::string& name, double x0, double x1, double z0,
                          double z1, double y, bool up, Rgb rho,
                          Rgb emission = {0, 0, 0}) {
    Surface s;
    s.name = name;
    if (up)
        s.vertices = {{x0, y, z0}, {x0, y, z1}, {x1, y, z1}, {x1, y, z0}};
    else
        s.vertices = {{x0, y, z0}, {x1, y, z0}, {x1, y, z1}, {x0, y, z1}};
    s.reflectance = rho;
    s.emission = emission;
    return s;
}

// A random closed solid: a convex hull, a prism with an edge of a random dihedral
// angle, or a star prism (reflex edges: faces hide faces).
inline std::vector<Polygon> random_solid(std::mt19937_64& rng, std::string& what) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    switch (std::uniform_int_distribution<int>(0, 2)(rng)) {
        case 0: {
            std::vector<Vec3> pts(std::uniform_int_distribution<int>(5, 9)(rng));
            for (Vec3& q : pts)
                q = Vec3(2 * u(rng) - 1, 2 * u(rng) - 1, 0.6 * (2 * u(rng) - 1));
            what = "convex hull of " + std::to_string(pts.size()) + " points";
            return convex_hull(pts);
        }
        case 1: {
            const double deg = 2.0 + 176.0 * u(rng), t = deg * std::numbers::pi / 180.0;
            const double a = 0.6 + 0.8 * u(rng), b = 0.6 + 0.8 * u(rng);
            what = "prism with a " + std::to_string(deg) + "° edge";
            return prism({Vec3(0, 0, 0), Vec3(a, 0, 0),
                          Vec3(a + b * std::cos(t), b * std::sin(t), 0),
                          Vec3(b * std::cos(t), b * std::sin(t), 0)},
                         Vec3(0.4 * (u(rng) - 0.5), 0.4 * (u(rng) - 0.5), 0.5 + u(rng)));
        }
        default: {
            const int n = std::uniform_int_distribution<int>(3, 6)(rng);
            std::vector<Vec3> base;
            for (int k = 0; k < 2 * n; ++k) {
                const double phi =
                    2.0 * std::numbers::pi * (k + 0.3 * (u(rng) - 0.5)) / (2 * n);
                const double r = k % 2 == 0 ? 1.0 + 0.3 * u(rng) : 0.25 + 0.2 * u(rng);
                base.push_back(Vec3(r * std::cos(phi), r * std::sin(phi), 0.0));
            }
            what = std::to_string(n) + "-point star prism";
            return prism(base, Vec3(0.1, -0.1, 0.7 + 0.5 * u(rng)));
        }
    }
}

}  // namespace femrad::test
