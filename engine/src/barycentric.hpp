// femrad — barycentric coordinates on a triangle element, shared by point location,
// the images, the analytic kernel and the carrying of a solution to a refined mesh.
#pragma once

#include <femrad/mesh.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <optional>

namespace femrad::detail {

// Barycentric coordinates (1 − b2 − b3, b2, b3) with rounding at element edges clamped
// into the element.
inline std::array<double, 3> clamp_barycentric(double L2, double L3) {
    const double b2 = std::clamp(L2, 0.0, 1.0);
    const double b3 = std::clamp(L3, 0.0, 1.0 - b2);
    return {1.0 - b2 - b3, b2, b3};
}

// (L2, L3) of x's orthogonal projection onto the plane of triangle v (least squares on
// its two edges from v[0]), not clamped; none for a degenerate triangle.
inline std::optional<std::array<double, 2>> projected_barycentric(
    const std::array<Vec3, 3>& v, const Vec3& x) {
    const Vec3 e1 = v[1] - v[0], e2 = v[2] - v[0], d = x - v[0];
    const double a11 = glm::dot(e1, e1), a12 = glm::dot(e1, e2), a22 = glm::dot(e2, e2);
    const double det = a11 * a22 - a12 * a12;
    if (!(det > 0.0))
        return std::nullopt;
    const double b1 = glm::dot(e1, d), b2 = glm::dot(e2, d);
    return std::array<double, 2>{(a22 * b1 - a12 * b2) / det,
                                 (a11 * b2 - a12 * b1) / det};
}

}  // namespace femrad::detail
