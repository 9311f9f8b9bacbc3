// femrad — point location in a surface's plane, and B̃(x) at any point of a surface
// [TM93, EQ 1].
#include <femrad/locate.hpp>

#include <femrad/error.hpp>

#include "barycentric.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

namespace femrad {
namespace {

// A point with every barycentric coordinate ≥ −this is in the element (points on
// shared edges and on the boundary within rounding).
constexpr double kInsideTolerance = 1e-9;
// Grid cells per element (about one element per cell), and a cap on the grid's side so
// that a huge mesh cannot ask for an enormous grid.
constexpr double kCellsPerElement = 1.0;
constexpr double kMaxGridSide = 4096.0;

using detail::clamp_barycentric;

}  // namespace

SurfaceLocator::SurfaceLocator(const Mesh& mesh, int surface, const Vec3& u_axis)
    : m_surface(surface) {
    std::vector<int> elements;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e)
        if (mesh.elements[e].surface == surface)
            elements.push_back(e);
    if (elements.empty() || surface < 0 ||
        surface >= static_cast<int>(mesh.surface_normals.size()))
        throw InputError("mesh", "",
                         "surface " + std::to_string(surface) + " has no elements");

    m_n = glm::normalize(mesh.surface_normals[surface]);
    const auto& first = mesh.elements[elements.front()].vertices;
    Vec3 u = u_axis - glm::dot(u_axis, m_n) * m_n;
    if (!(glm::length(u) > 0.0))
        u = (first[1] - first[0]) - glm::dot(first[1] - first[0], m_n) * m_n;
    FEMRAD_CHECK(glm::length(u) > 0.0);
    m_u = glm::normalize(u);
    m_v = glm::cross(m_n, m_u);
    m_origin = first[0];

    // The elements in plane coordinates, with their bounding boxes.
    m_flat.reserve(elements.size());
    m_u_min = std::numeric_limits<double>::infinity();
    m_u_max = -m_u_min;
    m_v_min = m_u_min;
    m_v_max = -m_u_min;
    for (int e : elements) {
        double q[3][2];
        for (int k = 0; k < 3; ++k) {
            const Vec3 d = mesh.elements[e].vertices[k] - m_origin;
            q[k][0] = glm::dot(d, m_u);
            q[k][1] = glm::dot(d, m_v);
        }
        Flat f;
        f.element = e;
        f.ax = q[0][0];
        f.ay = q[0][1];
        const double a = q[1][0] - q[0][0], b = q[2][0] - q[0][0];
        const double c = q[1][1] - q[0][1], d = q[2][1] - q[0][1];
        const double det = a * d - b * c;  // > 0: counter-clockwise about n
        for (int k = 0; k < 2; ++k) {
            f.lo[k] = std::min({q[0][k], q[1][k], q[2][k]});
            f.hi[k] = std::max({q[0][k], q[1][k], q[2][k]});
        }
        m_u_min = std::min(m_u_min, f.lo[0]);
        m_u_max = std::max(m_u_max, f.hi[0]);
        m_v_min = std::min(m_v_min, f.lo[1]);
        m_v_max = std::max(m_v_max, f.hi[1]);
        if (!(det > 0.0))
            continue;  // degenerate: covered by its neighbours
        f.inv[0] = d / det;
        f.inv[1] = -b / det;
        f.inv[2] = -c / det;
        f.inv[3] = a / det;
        m_flat.push_back(f);
    }
    const double ext_u = m_u_max - m_u_min, ext_v = m_v_max - m_v_min;
    FEMRAD_CHECK(ext_u > 0.0 && ext_v > 0.0);
    const double aspect = ext_v / ext_u;

    // Uniform grid of element bounding boxes, compressed (CSR): about one element per
    // cell, cells roughly square.
    const double cells =
        std::max(1.0, kCellsPerElement * static_cast<double>(m_flat.size()));
    m_gu = static_cast<int>(
        std::clamp(std::ceil(std::sqrt(cells / aspect)), 1.0, kMaxGridSide));
    m_gv = static_cast<int>(std::clamp(std::ceil(cells / m_gu), 1.0, kMaxGridSide));
    m_cu = ext_u / m_gu;
    m_cv = ext_v / m_gv;
    m_margin = kInsideTolerance * std::max(ext_u, ext_v);
    const auto cell_range = [&](double lo, double hi, double start, double size,
                                int count) {
        const int a = static_cast<int>(std::floor((lo - m_margin - start) / size));
        const int b = static_cast<int>(std::floor((hi + m_margin - start) / size));
        return std::pair{std::clamp(a, 0, count - 1), std::clamp(b, 0, count - 1)};
    };
    m_offsets.assign(static_cast<size_t>(m_gu) * m_gv + 1, 0);
    for (int pass = 0; pass < 2; ++pass) {
        std::vector<int> fill;
        if (pass == 1) {
            for (size_t i = 1; i < m_offsets.size(); ++i)
                m_offsets[i] += m_offsets[i - 1];
            m_items.resize(static_cast<size_t>(m_offsets.back()));
            fill.assign(m_offsets.begin(), m_offsets.end() - 1);
        }
        for (int i = 0; i < static_cast<int>(m_flat.size()); ++i) {
            const Flat& f = m_flat[i];
            const auto [i0, i1] = cell_range(f.lo[0], f.hi[0], m_u_min, m_cu, m_gu);
            const auto [j0, j1] = cell_range(f.lo[1], f.hi[1], m_v_min, m_cv, m_gv);
            for (int j = j0; j <= j1; ++j)
                for (int ii = i0; ii <= i1; ++ii) {
                    const size_t cell = static_cast<size_t>(j) * m_gu + ii;
                    if (pass == 0)
                        ++m_offsets[cell + 1];
                    else
                        m_items[static_cast<size_t>(fill[cell]++)] = i;
                }
        }
    }
}

std::array<double, 2> SurfaceLocator::plane_coordinates(const Vec3& x) const {
    const Vec3 d = x - m_origin;
    return {glm::dot(d, m_u), glm::dot(d, m_v)};
}

std::optional<Location> SurfaceLocator::locate(const Vec3& x) const {
    const auto [pu, pv] = plane_coordinates(x);
    return locate_plane(pu, pv);
}

std::optional<Location> SurfaceLocator::locate_plane(double pu, double pv) const {
    // Outside the bounding box (or not a number): outside the surface.
    if (!(pu >= m_u_min - m_margin && pu <= m_u_max + m_margin &&
          pv >= m_v_min - m_margin && pv <= m_v_max + m_margin))
        return std::nullopt;
    const int i =
        std::clamp(static_cast<int>(std::floor((pu - m_u_min) / m_cu)), 0, m_gu - 1);
    const int j =
        std::clamp(static_cast<int>(std::floor((pv - m_v_min) / m_cv)), 0, m_gv - 1);
    // The candidate whose smallest barycentric coordinate is largest, if that is
    // ≥ −kInsideTolerance.
    const size_t cell = static_cast<size_t>(j) * m_gu + i;
    int best = -1;
    double best_min = -kInsideTolerance, best_L2 = 0.0, best_L3 = 0.0;
    for (int k = m_offsets[cell]; k < m_offsets[cell + 1]; ++k) {
        const Flat& f = m_flat[m_items[k]];
        const double px = pu - f.ax, py = pv - f.ay;
        const double L2 = f.inv[0] * px + f.inv[1] * py;
        const double L3 = f.inv[2] * px + f.inv[3] * py;
        const double lmin = std::min({1.0 - L2 - L3, L2, L3});
        if (lmin >= best_min) {
            best = f.element;
            best_min = lmin;
            best_L2 = L2;
            best_L3 = L3;
        }
    }
    if (best < 0)
        return std::nullopt;
    return Location{best, clamp_barycentric(best_L2, best_L3)};
}

std::optional<Rgb> reconstruct_at(const Mesh& mesh, const std::vector<NodeResult>& nodes,
                                  const SurfaceLocator& locator, const Vec3& x) {
    FEMRAD_CHECK_EQ(nodes.size(), mesh.nodes.size());
    const auto location = locator.locate(x);
    if (!location)
        return std::nullopt;
    FEMRAD_CHECK_LT(location->element, static_cast<int>(mesh.elements.size()));
    FEMRAD_CHECK_EQ(mesh.elements[location->element].surface, locator.surface());
    // [TM93, EQ 1] B̃(x) = Σ_i N_i(x) B_i
    return reconstruct(mesh, nodes, location->element, location->bary);
}

}  // namespace femrad
