// femrad — analytic (unoccluded) form factors.
//
// Point to polygon: Lambert's contour formula, as used for radiosity by Baum, Rushmeier
// and Winget [BRW89] and restated in docs/equations.md, "Lambert's point-to-polygon
// formula", after Sutherland–Hodgman clipping [SH74] of the polygon to the receiver's
// front half-space.
// Point to basis function: [TM93, EQ 7], F_j(x) = ∫_e G(x, y) N_j(y) dA_y with the kernel
// G of [TM93, EQ 3] and V ≡ 1, by adaptive quadrature with the rules of quadrature.hpp.
//
// Symbols: x the receiver point, n its unit normal, y a point of the emitting element e,
// n_e the element's unit front normal, r = |y − x|, R_i = v_i − x for polygon vertex v_i,
// L = (L1, L2, L3) barycentric coordinates on e.
//
// [BRW89] D. R. Baum, H. E. Rushmeier and J. M. Winget, "Improving radiosity solutions
//         through the use of analytically determined form-factors", Proc. SIGGRAPH 89,
//         325–334 (Lambert's formula for the point-to-polygon form factor).
// [SH74]  I. E. Sutherland and G. W. Hodgman, "Reentrant polygon clipping", CACM 17
//         (1974) 32–42.
#include <femrad/analytic.hpp>

#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/quadrature.hpp>

#include "barycentric.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <utility>

namespace femrad {
namespace {

using Bary = std::array<double, 3>;

// Degree of the triangle rule for each leaf of the adaptive basis form-factor quadrature:
// Dunavant's 33-point degree-12 rule [Dun85]. Its error on a triangle of diameter h at
// distance d from x falls as (h / d)^13, so one split gains a factor of about 8000.
constexpr int kLeafRuleDegree = 12;
// A triangle larger than kNearRatio × (its distance from x) is always split: below that
// ratio the integrand is smooth enough on it for the error estimate to be trusted.
constexpr double kNearRatio = 1.0;
// Depth cap of the adaptive split below each clipped sub-triangle: its diameter shrinks
// by 2^−48 ≈ 3.6e−15, about the resolution of a double position relative to the element,
// so deeper splits could resolve nothing more. With positions kept relative to x
// (SubTriangle), x may come within about 1e−15 element diameters of the element (a floor
// point at the foot of a wall) before the near-x part is under-resolved; the cap then
// accepts the last estimate instead of recursing further.
constexpr int kMaxDepth = 48;
// Budget of splits for one element. Where x lies on an edge the element shares with
// x's own surface's neighbour (a node on the joint of two perpendicular walls), the
// near-x criterion holds along the whole edge and the depth cap alone let a single
// element take minutes; past the budget the integrator accepts its current estimates.
// 20,000 splits are 2.6 million kernel evaluations, a few tens of milliseconds, and
// are reached only in that case: a separated element needs a few dozen.
constexpr int kMaxSplits = 20'000;
// Uniform subdivisions m per edge of each fan triangle in polygon_polygon_form_factor.
// For separated polygons (C-11) F(x → to) is analytic over `from` and the degree-20 rule
// is exact to rounding (≲ 3e−15) already at m = 4. For polygons sharing an edge (C-14),
// F(x) is not smooth up to that edge (on it x lies in `to`'s plane and F drops to 0), and
// the measured error falls as m⁻² (×1/4 per doubling of m, m = 4..64): about 5e−10
// (unit squares) and 2e−9 (w = 2, h = 0.5, l = 1.5) at m = 32.
constexpr int kPolygonSubdivisions = 32;

// Newell's normal [New], unnormalised: its length is twice the polygon's area.
Vec3 newell_normal(std::span<const Vec3> polygon) {
    Vec3 N(0.0);
    const Vec3& o = polygon[0];
    for (size_t i = 1; i + 1 < polygon.size(); ++i)
        N += glm::cross(polygon[i] - o, polygon[i + 1] - o);
    return N;
}

// Is x strictly on the front side of the polygon's plane (one-sided surfaces, scene.hpp)?
// The plane passes through the vertex mean with Newell's normal.
bool strictly_in_front(const Vec3& x, std::span<const Vec3> polygon) {
    Vec3 mean(0.0);
    for (const Vec3& v : polygon)
        mean += v;
    mean /= static_cast<double>(polygon.size());
    return glm::dot(x - mean, newell_normal(polygon)) > 0.0;
}

// Σ over the edges of one closed polygon of γ_i n · unit(R_{i+1} × R_i), accumulated one
// vertex at a time so that clipping needs no buffer.
class LambertSum {
  public:
    explicit LambertSum(const Vec3& n) : m_n(n) {}

    void add(const Vec3& R) {
        if (m_count == 0)
            m_first = R;
        else
            m_sum += edge_term(m_last, R);
        m_last = R;
        ++m_count;
    }

    // (1/2π) Σ_i γ_i n · unit(R_{i+1} × R_i) over the closed polygon [BRW89]
    // (docs/equations.md, "Lambert's point-to-polygon formula", signed so that a
    // polygon facing x gives F ≥ 0).
    double form_factor() {
        if (m_count < 3)
            return 0.0;
        const double sum = m_sum + edge_term(m_last, m_first);
        return std::max(0.0, sum / (2.0 * std::numbers::pi));
    }

  private:
    // γ n · unit(b × a) for the edge from R = a to R = b, γ the angle between a and b.
    double edge_term(const Vec3& a, const Vec3& b) const {
        const Vec3 c = glm::cross(b, a);
        const double s = glm::length(c);
        if (s == 0.0)
            return 0.0;  // a ∥ b: a degenerate edge, or one seen end-on
        const double gamma = std::atan2(s, glm::dot(a, b));
        return gamma * glm::dot(m_n, c) / s;
    }

    Vec3 m_n;
    Vec3 m_first{0.0}, m_last{0.0};
    double m_sum = 0.0;
    int m_count = 0;
};

// Sutherland–Hodgman clipping [SH74] of a closed polygon of m vertices to the half-space
// s ≥ 0, s_of(i) giving vertex i's signed distance. Vertices with s = 0 are kept, once,
// and edges are cut only where s changes sign strictly, so no point is emitted twice
// (a doubled corner would make a zero-area triangle). emit(i) outputs vertex i,
// emit_cut(i, j, u) the point at parameter u along the edge from vertex i to vertex j.
template <typename SideOf, typename Emit, typename EmitCut>
void clip_to_front(size_t m, SideOf s_of, Emit emit, EmitCut emit_cut) {
    size_t i = m - 1;
    double s_i = s_of(i);
    for (size_t j = 0; j < m; ++j) {
        const double s_j = s_of(j);
        if ((s_i > 0.0 && s_j < 0.0) || (s_i < 0.0 && s_j > 0.0))
            emit_cut(i, j, s_i / (s_i - s_j));
        if (s_j >= 0.0)
            emit(j);
        i = j;
        s_i = s_j;
    }
}

// Kernel of [TM93, EQ 3] with V ≡ 1 at d = y − x: G = cosθ_x cosθ_y / (π r²), with the
// cosines of the back sides clamped to 0 (EQ 7 integrates over x's front hemisphere).
// On the element's plane r cosθ_y = −n_e · d is one number, x's height `height` above
// that plane: taken once, not per point, since per point it is a difference of
// coordinates of the element's size, whose rounding (ε × size) is no longer small against
// it when x lies near the plane (a node's eye 1e−7 off a crease: every quadrature level
// then disagreed with the next by more than the tolerance, and each element of the
// neighbouring face ran the split budget out, 0.18 s each).
double kernel(const Vec3& n, double height, const Vec3& d) {
    const double r2 = glm::dot(d, d);
    if (r2 == 0.0)
        return 0.0;
    const double cos_x_r = std::max(0.0, glm::dot(n, d));
    return cos_x_r * std::max(0.0, height) / (std::numbers::pi * r2 * r2);
}

// A sub-triangle of the element: barycentric corners (for the shape functions) and the
// same corners as positions relative to x (for the kernel). Keeping positions relative
// to x and halving them from level to level keeps their relative precision when x is
// very close to the element; world positions rebuilt from barycentrics would carry an
// absolute error of ε × (element size), i.e. noise of relative size ε |v − x| / r in G.
// The area is carried along too (each child has a quarter of its parent's), since a
// barycentric determinant loses all its digits at depth ~ 26.
struct SubTriangle {
    std::array<Bary, 3> L;
    std::array<Vec3, 3> P;
    double area;
};

// ∫ G dA and ∫ G N_j dA over one sub-triangle of the element.
struct Estimate {
    double G = 0.0;
    std::array<double, kMaxNodesPerElement> F{};

    Estimate& operator+=(const Estimate& o) {
        G += o.G;
        for (size_t j = 0; j < F.size(); ++j)
            F[j] += o.F[j];
        return *this;
    }
};

// The adaptive quadrature of [TM93, EQ 7] over one element.
class BasisIntegrator {
  public:
    // `subtract`: N_j at the point of the element nearest x, taken out of every
    // integrand (F[j] integrates G (N_j − subtract[j])).
    BasisIntegrator(const Vec3& n, double height, int degree, double rel_tol,
                    double tol_per_area,
                    const std::array<double, kMaxNodesPerElement>& subtract)
        : m_n(n),
          m_height(height),
          m_degree(degree),
          m_nodes(nodes_per_element(degree)),
          m_rule(triangle_rule(kLeafRuleDegree)),
          m_rel_tol(rel_tol),
          m_tol_per_area(tol_per_area),
          m_subtract(subtract) {}

    // Adds the integrals over `t` to `sum`.
    void integrate(const SubTriangle& t, Estimate& sum) const {
        refine(t, rule_estimate(t), 0, sum);
    }

  private:
    // ∫_t G dA ≈ area(t) Σ_g w_g G(x, y_g) and likewise with N_j (quadrature.hpp).
    Estimate rule_estimate(const SubTriangle& t) const {
        Estimate e;
        std::array<double, kMaxNodesPerElement> N{};
        const std::span<double> Nspan(N.data(), static_cast<size_t>(m_nodes));
        for (const QuadraturePoint& q : m_rule.points) {
            const Vec3 d = q.bary[0] * t.P[0] + q.bary[1] * t.P[1] + q.bary[2] * t.P[2];
            const double wG = q.weight * kernel(m_n, m_height, d);
            if (wG == 0.0)
                continue;
            Bary L;
            for (int k = 0; k < 3; ++k)
                L[k] =
                    q.bary[0] * t.L[0][k] + q.bary[1] * t.L[1][k] + q.bary[2] * t.L[2][k];
            shape_functions(m_degree, L, Nspan);
            e.G += wG;
            for (int j = 0; j < m_nodes; ++j)
                e.F[j] += wG * (N[j] - m_subtract[j]);
        }
        e.G *= t.area;
        for (int j = 0; j < m_nodes; ++j)
            e.F[j] *= t.area;
        return e;
    }

    // Compares `coarse` (the rule on t) with the sum of the rule on t's four children;
    // accepts the children's sum when t is far enough from x and the two agree, else
    // recurses into the children.
    void refine(const SubTriangle& t, const Estimate& coarse, int depth,
                Estimate& sum) const {
        // Split t into four similar triangles at its edge midpoints.
        auto mid = [&](int a, int b) {
            return std::pair{
                Bary{0.5 * (t.L[a][0] + t.L[b][0]), 0.5 * (t.L[a][1] + t.L[b][1]),
                     0.5 * (t.L[a][2] + t.L[b][2])},
                0.5 * (t.P[a] + t.P[b])};
        };
        const auto [L01, P01] = mid(0, 1);
        const auto [L12, P12] = mid(1, 2);
        const auto [L20, P20] = mid(2, 0);
        const double a4 = 0.25 * t.area;
        const std::array<SubTriangle, 4> child = {
            SubTriangle{{t.L[0], L01, L20}, {t.P[0], P01, P20}, a4},
            SubTriangle{{L01, t.L[1], L12}, {P01, t.P[1], P12}, a4},
            SubTriangle{{L20, L12, t.L[2]}, {P20, P12, t.P[2]}, a4},
            SubTriangle{{L01, L12, L20}, {P01, P12, P20}, a4}};
        std::array<Estimate, 4> est;
        Estimate fine;
        for (int c = 0; c < 4; ++c) {
            est[c] = rule_estimate(child[c]);
            fine += est[c];
        }

        // Size against distance: diameter h of t, and a lower bound on the distance from
        // x (the origin of P) to t: distance to the vertex mean less the largest vertex
        // distance from it.
        const auto& P = t.P;
        const double h = std::max({glm::distance(P[0], P[1]), glm::distance(P[1], P[2]),
                                   glm::distance(P[2], P[0])});
        const Vec3 c = (P[0] + P[1] + P[2]) / 3.0;
        const double radius = std::max(
            {glm::distance(c, P[0]), glm::distance(c, P[1]), glm::distance(c, P[2])});
        const double dist = glm::length(c) - radius;
        const bool near = h > kNearRatio * dist;

        // Error estimate against a tolerance relative to t's own integral or to its share
        // (by area) of the element's: either way, since G ≥ 0 the accepted errors sum to
        // at most 2 rel_tol ∫_e G dA.
        double err = std::abs(fine.G - coarse.G);
        for (int j = 0; j < m_nodes; ++j)
            err = std::max(err, std::abs(fine.F[j] - coarse.F[j]));
        const double tol = std::max(m_rel_tol * fine.G, m_tol_per_area * t.area);
        if (depth >= kMaxDepth || m_splits_left <= 0 || (!near && err <= tol)) {
            sum += fine;
            return;
        }
        --m_splits_left;
        for (int c4 = 0; c4 < 4; ++c4)
            refine(child[c4], est[c4], depth + 1, sum);
    }

    Vec3 m_n;
    double m_height;  // x above the element's plane
    mutable int m_splits_left = kMaxSplits;
    int m_degree, m_nodes;
    const TriangleRule& m_rule;
    double m_rel_tol, m_tol_per_area;
    std::array<double, kMaxNodesPerElement> m_subtract;
};

// Barycentric coordinates of the point of triangle v nearest x's projection onto its
// plane (the projection itself when it falls inside).
Bary nearest_bary(const std::array<Vec3, 3>& v, const Vec3& x) {
    const auto l = detail::projected_barycentric(v, x);
    if (!l)
        return {1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0};
    const auto [l2, l3] = *l;
    if (l2 >= 0.0 && l3 >= 0.0 && l2 + l3 <= 1.0)
        return {1.0 - l2 - l3, l2, l3};
    // Outside: the nearest point of the three edges.
    Bary best{1.0, 0.0, 0.0};
    double best_d2 = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
        const int a = k, b = (k + 1) % 3;
        const Vec3 ab = v[b] - v[a];
        const double len2 = glm::dot(ab, ab);
        const double t =
            len2 > 0.0 ? std::clamp(glm::dot(x - v[a], ab) / len2, 0.0, 1.0) : 0.0;
        const Vec3 q = v[a] + t * ab;
        const double d2 = glm::dot(x - q, x - q);
        if (d2 < best_d2) {
            best_d2 = d2;
            best = {0.0, 0.0, 0.0};
            best[static_cast<size_t>(a)] = 1.0 - t;
            best[static_cast<size_t>(b)] = t;
        }
    }
    return best;
}

}  // namespace

double point_polygon_form_factor(const Vec3& x, const Vec3& n,
                                 std::span<const Vec3> polygon) {
    if (polygon.size() < 3)
        return 0.0;
    // One-sided: only a polygon whose front faces x contributes.
    if (!strictly_in_front(x, polygon))
        return 0.0;

    // Clip to x's front half-space s(y) = n · (y − x) ≥ 0 [SH74] (open or closed makes no
    // difference to the area), feeding each output vertex, relative to x, straight into
    // Lambert's sum [BRW89].
    LambertSum lambert(n);
    clip_to_front(
        polygon.size(), [&](size_t i) { return glm::dot(n, polygon[i] - x); },
        [&](size_t i) { lambert.add(polygon[i] - x); },
        [&](size_t i, size_t j, double u) {
            const Vec3 R_i = polygon[i] - x, R_j = polygon[j] - x;
            lambert.add(R_i + u * (R_j - R_i));
        });
    return lambert.form_factor();
}

void point_element_basis_form_factors(const Vec3& x, const Vec3& n, const Mesh& mesh,
                                      int element, std::span<double> F, double rel_tol) {
    FEMRAD_CHECK_GE(element, 0);
    FEMRAD_CHECK_LT(static_cast<size_t>(element), mesh.elements.size());
    FEMRAD_CHECK_EQ(F.size(), static_cast<size_t>(mesh.nodes_per_element()));
    FEMRAD_CHECK_GT(rel_tol, 0.0);
    std::fill(F.begin(), F.end(), 0.0);

    const std::array<Vec3, 3>& v = mesh.elements[element].vertices;
    // Σ_j F_j = ∫_e G dA exactly (partition of unity, [TM93, EQ 1]): Lambert's value
    // sets the scale of the absolute tolerance, and zero means nothing to integrate
    // (e behind x, back-facing, or entirely behind x's tangent plane).
    const double F_total = point_polygon_form_factor(x, n, v);
    if (F_total <= 0.0)
        return;

    // Clip the element to x's front half-space in barycentric coordinates: s is linear
    // in L, s(L) = Σ_k L_k s_k with s_k = n · (v_k − x) [SH74]. Corners are carried both
    // as barycentrics and as positions relative to x.
    struct Corner {
        Bary L;
        Vec3 P;
        double s;
    };
    std::array<Corner, 3> corners;
    for (int k = 0; k < 3; ++k) {
        corners[k].L = {0.0, 0.0, 0.0};
        corners[k].L[k] = 1.0;
        corners[k].P = v[k] - x;
        corners[k].s = glm::dot(n, corners[k].P);
    }
    std::array<Corner, 4> clipped{};  // a triangle cut by a plane has at most 4 corners
    int count = 0;
    clip_to_front(
        corners.size(), [&](size_t i) { return corners[i].s; },
        [&](size_t i) { clipped[count++] = corners[i]; },
        [&](size_t i, size_t j, double u) {
            const Corner &a = corners[i], &b = corners[j];
            Corner& c = clipped[count++];
            for (int k = 0; k < 3; ++k)
                c.L[k] = a.L[k] + u * (b.L[k] - a.L[k]);
            c.P = a.P + u * (b.P - a.P);
            c.s = 0.0;
        });
    if (count < 3)
        return;

    // Fan the clipped polygon into triangles and integrate each adaptively.
    std::array<SubTriangle, 2> fan{};
    int triangles = 0;
    double clipped_area = 0.0;
    for (int i = 1; i + 1 < count; ++i) {
        const Corner &a = clipped[0], &b = clipped[i], &c = clipped[i + 1];
        const double area = 0.5 * glm::length(glm::cross(b.P - a.P, c.P - a.P));
        if (area <= 0.0)
            continue;  // a cut through a corner: nothing to integrate
        fan[triangles++] = SubTriangle{{a.L, b.L, c.L}, {a.P, b.P, c.P}, area};
        clipped_area += area;
    }
    if (clipped_area <= 0.0)
        return;

    // Singularity subtraction: F_j = N_j(y*) ∫_e G dA + ∫_e G (N_j − N_j(y*)) dA, y* the
    // point of e nearest x. The first term is exact (Lambert's F_total); the second's
    // integrand vanishes where G peaks, at y* when x is close to e. Without it, a point
    // just off a crease (a node's eye moved 1e−7 into its element, hemicube_eye) puts
    // all of its neighbour's G within ~1e−7 of the foot on the shared edge, the adaptive
    // split runs out of budget along that edge, and up to 95 % of the row is lost
    // (measured on a convex hull's acute creases; a cube's right angles hid it).
    std::array<double, kMaxNodesPerElement> N_near{};
    shape_functions(mesh.degree, nearest_bary(v, x),
                    std::span<double>(N_near.data(), F.size()));
    // x's height above the element's plane, from the vertex mean (Newell's plane, as
    // strictly_in_front's).
    const Vec3 n_e = glm::normalize(glm::cross(v[1] - v[0], v[2] - v[0]));
    const double height = glm::dot(n_e, x - (v[0] + v[1] + v[2]) / 3.0);
    const BasisIntegrator integrator(n, height, mesh.degree, rel_tol,
                                     rel_tol * F_total / clipped_area, N_near);
    Estimate sum;
    for (int i = 0; i < triangles; ++i)
        integrator.integrate(fan[i], sum);
    for (size_t j = 0; j < F.size(); ++j)
        F[j] = N_near[j] * F_total + sum.F[j];
}

double polygon_polygon_form_factor(std::span<const Vec3> from, std::span<const Vec3> to,
                                   int degree) {
    FEMRAD_CHECK_GE(from.size(), size_t{3});
    const Vec3 N = newell_normal(from);
    const double area = 0.5 * glm::length(N);
    FEMRAD_CHECK_GT(area, 0.0);
    const Vec3 n = N / (2.0 * area);
    const TriangleRule& rule = triangle_rule(degree);

    // (1/A) ∫_from F(x → to) dA_x over the fan (v0, v_i, v_{i+1}), each fan triangle cut
    // into m² congruent ones on the lattice x = v0 + (a e1 + b e2) / m.
    constexpr int m = kPolygonSubdivisions;
    double sum = 0.0;
    for (size_t i = 1; i + 1 < from.size(); ++i) {
        const Vec3 o = from[0], e1 = from[i] - o, e2 = from[i + 1] - o;
        // Signed area about n, so a star-shaped polygon's fan still adds up.
        const double sub_area = 0.5 * glm::dot(glm::cross(e1, e2), n) / (m * m);
        auto lattice_point = [&](double a, double b) {
            return o + (a * e1 + b * e2) / double{m};
        };
        auto integrate = [&](const Vec3& p0, const Vec3& p1, const Vec3& p2) {
            double s = 0.0;
            for (const QuadraturePoint& q : rule.points) {
                const Vec3 xq = q.bary[0] * p0 + q.bary[1] * p1 + q.bary[2] * p2;
                s += q.weight * point_polygon_form_factor(xq, n, to);
            }
            return s * sub_area;
        };
        for (int a = 0; a < m; ++a) {
            for (int b = 0; a + b < m; ++b) {
                sum += integrate(lattice_point(a, b), lattice_point(a + 1, b),
                                 lattice_point(a, b + 1));
                if (a + b + 1 < m)
                    sum += integrate(lattice_point(a + 1, b), lattice_point(a + 1, b + 1),
                                     lattice_point(a, b + 1));
            }
        }
    }
    return sum / area;
}

}  // namespace femrad
