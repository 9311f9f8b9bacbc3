// femrad — the hemicube z-buffer [Cohen & Greenberg 1985] used for the
// differential-area-to-basis form factors of [TM93, EQ 7, §4.1].
//
// Departures from the paper's hemicube, and why:
// - Cell form factors are exact by default (each cell's form factor as a polygon, by
//   the point-to-polygon formula of docs/equations.md), so a full hemicube sums to 1 to
//   rounding; the paper's midpoint values sum to 1 + 0.542/N² and can make a closed
//   scene with ρ near 1 diverge. The midpoint values stay available for comparison.
// - The point seen through a cell is the exact intersection of the cell-centre ray with
//   the element's plane, so its barycentric coordinates are perspective-correct without
//   interpolation.
// - The eye is moved a tiny, relative distance into its element, within its plane
//   (hemicube_eye), so that nodes on edges, boundaries and creases of any dihedral
//   angle do not sit on a neighbouring surface's plane.
// - Back faces are not culled outright: they add nothing to F (surfaces emit and
//   reflect from their front only) but they occlude, as the opaque panels they are.
//   A point that can only see back faces (the floor under a block standing on it, the
//   inside of any closed solid) then sees nothing, and the scene's energy balances;
//   with plain culling it would see through the block into the room and absorb light
//   that nothing sends it.
#include <femrad/hemicube.hpp>

#include <femrad/analytic.hpp>
#include <femrad/error.hpp>

#include "random.hpp"
#include "raycast.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <numbers>

namespace femrad {
namespace {

constexpr double kPi = std::numbers::pi;

// Eye offset toward the home element's centroid, as a fraction of the distance to it.
// Small enough to change a form factor by O(1e-7) relative, large enough that a
// neighbouring surface's elements are at a depth far above rounding.
constexpr double kEyeInward = 1e-7;
// Near plane, relative to the scene's bounding-box diagonal: far below the eye's
// distance to a neighbouring surface at any crease the mesh can hold, far above the
// rounding of coordinates relative to the eye (ε ≈ 1e-16 of the scene).
constexpr double kNearRelative = 1e-14;
// Two surfaces are coplanar when their normals agree to this and their planes are this
// close, relative to the scene's size.
constexpr double kCoplanarCos = 1e-12;
constexpr double kCoplanarDistance = 1e-9;

std::vector<double> exact_cells(int N, int rows, double t0, bool top) {
    const double delta = 2.0 / N;
    std::vector<double> cells(static_cast<size_t>(rows) * N);
    const Vec3 origin(0.0), up(0.0, 0.0, 1.0);
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < N; ++c) {
            const double s0 = -1.0 + c * delta, s1 = s0 + delta;
            const double a0 = t0 + r * delta, a1 = a0 + delta;
            // The cell as a polygon facing the eye at the origin.
            std::array<Vec3, 4> poly;
            if (top)
                poly = {Vec3(s0, a0, 1), Vec3(s0, a1, 1), Vec3(s1, a1, 1),
                        Vec3(s1, a0, 1)};
            else
                poly = {Vec3(s0, 1, a0), Vec3(s1, 1, a0), Vec3(s1, 1, a1),
                        Vec3(s0, 1, a1)};
            cells[static_cast<size_t>(r) * N + c] =
                point_polygon_form_factor(origin, up, poly);
        }
    return cells;
}

// The paper's midpoint delta form factor of cell (r, c) of a face whose rows start at
// height t0 (docs/equations.md, "Hemicube delta form factors"): top Δ²/(π(x²+y²+1)²),
// side zΔ²/(π(x²+z²+1)²).
// One function for the table and for its total (hemicube_total), so both are the same
// doubles.
inline double midpoint_cell(int N, int r, int c, double t0, bool top) {
    const double delta = 2.0 / N;
    const double x = -1.0 + (c + 0.5) * delta, y = t0 + (r + 0.5) * delta;
    const double q = x * x + y * y + 1.0;
    return (top ? 1.0 : y) * delta * delta / (kPi * q * q);
}

std::vector<double> midpoint_cells(int N, int rows, double t0, bool top) {
    std::vector<double> cells(static_cast<size_t>(rows) * N);
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < N; ++c)
            cells[static_cast<size_t>(r) * N + c] = midpoint_cell(N, r, c, t0, top);
    return cells;
}

// Kahan summation of a face's midpoint cells, in the table's order (sum() below): the
// table's total without the table.
double midpoint_sum(int N, int rows, double t0, bool top) {
    double s = 0.0, comp = 0.0;
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < N; ++c) {
            const double y = midpoint_cell(N, r, c, t0, top) - comp;
            const double t = s + y;
            comp = (t - s) - y;
            s = t;
        }
    return s;
}

// check_parameters (femrad/job.hpp) refuses a job's bad N.
void check_resolution(int N) {
    FEMRAD_CHECK(N >= kMinHemicubeResolution && N <= kMaxHemicubeResolution &&
                 N % 2 == 0);
}

std::size_t table_bytes(const HemicubeCells& cells) {
    return (cells.top.size() + cells.side.size()) * sizeof(double);
}

// The tables kept for reuse, least recently used first out once they hold more than
// kHemicubeCacheBytes. A table in use by a solve lives on in its shared_ptr.
struct CellCache {
    struct Entry {
        std::shared_ptr<const HemicubeCells> cells;
        std::uint64_t last_use = 0;
    };
    std::mutex mutex;
    std::map<std::pair<int, int>, Entry> entries;
    std::uint64_t clock = 0;
    std::size_t bytes = 0;

    static CellCache& instance() {
        static CellCache cache;
        return cache;
    }
};

double sum(const std::vector<double>& v) {
    // Pairwise-free Kahan summation: 3N² terms of very different sizes.
    double s = 0.0, comp = 0.0;
    for (double x : v) {
        const double y = x - comp;
        const double t = s + y;
        comp = (t - s) - y;
        s = t;
    }
    return s;
}

}  // namespace

std::shared_ptr<const HemicubeCells> hemicube_cells(int N, CellFormFactors mode) {
    check_resolution(N);
    CellCache& cache = CellCache::instance();
    const std::pair<int, int> key{N, static_cast<int>(mode)};
    {
        std::lock_guard lock(cache.mutex);
        if (auto it = cache.entries.find(key); it != cache.entries.end()) {
            it->second.last_use = ++cache.clock;
            return it->second.cells;
        }
    }
    auto cells = std::make_shared<HemicubeCells>();
    cells->resolution = N;
    cells->mode = mode;
    const bool exact = mode == CellFormFactors::kExact;
    cells->top = exact ? exact_cells(N, N, -1.0, true) : midpoint_cells(N, N, -1.0, true);
    cells->side =
        exact ? exact_cells(N, N / 2, 0.0, false) : midpoint_cells(N, N / 2, 0.0, false);
    cells->top_total = sum(cells->top);
    cells->side_total = sum(cells->side);
    std::lock_guard lock(cache.mutex);
    auto [it, inserted] = cache.entries.try_emplace(key);
    if (inserted) {
        it->second.cells = std::move(cells);
        cache.bytes += table_bytes(*it->second.cells);
    }
    it->second.last_use = ++cache.clock;
    std::shared_ptr<const HemicubeCells> out = it->second.cells;
    // Evict the least recently used tables (never the one just asked for) while the
    // cache holds more than its budget.
    while (cache.bytes > kHemicubeCacheBytes && cache.entries.size() > 1) {
        auto oldest = cache.entries.end();
        for (auto e = cache.entries.begin(); e != cache.entries.end(); ++e)
            if (e->first != key && (oldest == cache.entries.end() ||
                                    e->second.last_use < oldest->second.last_use))
                oldest = e;
        cache.bytes -= table_bytes(*oldest->second.cells);
        cache.entries.erase(oldest);
    }
    return out;
}

std::size_t hemicube_cells_cached_bytes() {
    CellCache& cache = CellCache::instance();
    std::lock_guard lock(cache.mutex);
    return cache.bytes;
}

double hemicube_total(int N, CellFormFactors mode) {
    check_resolution(N);
    if (mode == CellFormFactors::kExact)
        return kExactHemicubeTotalBound;
    // The midpoint sums, computed once per N (two doubles each: at most 1024 values).
    static std::mutex mutex;
    static std::map<int, double> totals;
    {
        std::lock_guard lock(mutex);
        if (auto it = totals.find(N); it != totals.end())
            return it->second;
    }
    // HemicubeCells::total(): the top face plus four sides alike.
    const double total =
        midpoint_sum(N, N, -1.0, true) + 4.0 * midpoint_sum(N, N / 2, 0.0, false);
    std::lock_guard lock(mutex);
    return totals.try_emplace(N, total).first->second;
}

HemicubeScene::HemicubeScene(const Mesh& mesh, HemicubeKernel kernel) {
    FEMRAD_CHECK(kernel != HemicubeKernel::kAuto);
    // Scene size and coplanar surface groups.
    Vec3 lo(std::numeric_limits<double>::infinity()), hi(-lo);
    for (const Element& e : mesh.elements)
        for (const Vec3& p : e.vertices) {
            lo = glm::min(lo, p);
            hi = glm::max(hi, p);
        }
    scale = mesh.elements.empty() ? 1.0 : std::max(glm::length(hi - lo), 1e-300);

    const int n_surfaces = static_cast<int>(mesh.surface_normals.size());
    std::vector<double> offset(n_surfaces, 0.0);
    std::vector<bool> seen(n_surfaces, false);
    for (const Element& e : mesh.elements)
        if (!seen[e.surface]) {
            offset[e.surface] = glm::dot(mesh.surface_normals[e.surface], e.vertices[0]);
            seen[e.surface] = true;
        }
    surface_plane_group.assign(n_surfaces, -1);
    for (int s = 0; s < n_surfaces; ++s) {
        if (surface_plane_group[s] >= 0)
            continue;
        surface_plane_group[s] = s;
        // Either orientation: a point in a plane sees that plane edge-on, at its horizon
        // (cos θ = 0), so nothing in it has a form factor, whichever way it faces. A
        // two-sided wall modelled as two coincident surfaces back to back is the common
        // case: seen from the one, rounding would put the other's front just above the
        // eye, filling its whole hemisphere.
        for (int t = s + 1; t < n_surfaces; ++t) {
            const double cos_st =
                glm::dot(mesh.surface_normals[s], mesh.surface_normals[t]);
            if (surface_plane_group[t] < 0 && std::abs(cos_st) > 1.0 - kCoplanarCos &&
                std::abs(offset[s] - (cos_st > 0.0 ? offset[t] : -offset[t])) <
                    kCoplanarDistance * scale)
                surface_plane_group[t] = s;
        }
    }

    items.resize(mesh.elements.size());
    for (size_t i = 0; i < mesh.elements.size(); ++i) {
        const Element& e = mesh.elements[i];
        Item& it = items[i];
        it.v = e.vertices;
        const Vec3 e1 = e.vertices[1] - e.vertices[0], e2 = e.vertices[2] - e.vertices[0];
        const Vec3 c = glm::cross(e1, e2);
        const double c2 = glm::dot(c, c);
        it.normal = c / std::sqrt(c2);
        // Dual basis of (e1, e2) in the element's plane.
        it.dual1 = glm::cross(e2, c) / c2;
        it.dual2 = glm::cross(c, e1) / c2;
        it.plane_group = surface_plane_group[e.surface];
    }
    if (kernel == HemicubeKernel::kRaycast)
        rays = std::make_unique<detail::RayScene>(*this);
}

HemicubeScene::~HemicubeScene() = default;

Hemicube::Hemicube(const HemicubeScene& scene, std::shared_ptr<const HemicubeCells> cells)
    : m_scene(scene), m_cells(std::move(cells)) {
    const int N = m_cells->resolution;
    const size_t total =
        static_cast<size_t>(N) * N + 4 * static_cast<size_t>(N) * (N / 2);
    m_depth.assign(total, 0.0);
    m_item.assign(total, -1);
}

// The element count above which the ray caster renders a hemicube faster than the
// rasterizer, measured at resolutions N on the Cornell box (docs/performance.md,
// "Kernels"): the rasterizer's time grows with the elements (about (35 + 0.65 N) ns
// each), the ray caster's with the cells (about 60–500 ns a ray, growing slowly with
// the elements). Between the measured N the crossover is interpolated log–log; below
// the smallest it is kept at that one's value, above the largest it is extrapolated
// along the last segment (the rasterizer's cost per element keeps growing with N).
constexpr std::array<std::pair<double, double>, 5> kKernelCrossover = {
    {{16, 400}, {32, 2'500}, {64, 25'000}, {100, 80'000}, {200, 250'000}}};

HemicubeKernel choose_hemicube_kernel(HemicubeKernel kernel, std::size_t elements,
                                      int resolution) {
    if (kernel != HemicubeKernel::kAuto)
        return kernel;
    const double n = std::log(std::max<double>(resolution, kKernelCrossover[0].first));
    size_t k = 0;
    while (k + 2 < kKernelCrossover.size() && n > std::log(kKernelCrossover[k + 1].first))
        ++k;
    const auto [n0, e0] = kKernelCrossover[k];
    const auto [n1, e1] = kKernelCrossover[k + 1];
    const double t = (n - std::log(n0)) / (std::log(n1) - std::log(n0));
    const double crossover = std::exp(std::log(e0) + t * (std::log(e1) - std::log(e0)));
    return static_cast<double>(elements) > crossover ? HemicubeKernel::kRaycast
                                                     : HemicubeKernel::kRaster;
}

double hemicube_rotation(std::uint64_t seed, std::uint64_t index) {
    const std::uint64_t bits =
        detail::SplitMix64::hash(detail::SplitMix64::hash(seed) ^ index);
    // 53 random bits → [0, 1).
    return 2.0 * kPi * static_cast<double>(bits >> 11) * 0x1.0p-53;
}

Vec3 hemicube_eye(const Mesh& mesh, int home, const Vec3& x) {
    // Into the element, never off its plane. A neighbour meeting the home surface at an
    // edge through x with dihedral angle θ is then in front of the eye by
    // kEyeInward·d·sin θ (d the distance from x to the centroid across that edge):
    // positive for every θ in (0, π). A lift along the normal, however small, puts the
    // eye behind the neighbour's plane once tan θ < lift / (inward move), and the node
    // then sees only the neighbour's back.
    const Element& e = mesh.elements[home];
    const Vec3 centroid = (e.vertices[0] + e.vertices[1] + e.vertices[2]) / 3.0;
    return x + kEyeInward * (centroid - x);
}

void Hemicube::render(const Vec3& eye, const Vec3& normal, double rotation,
                      int exclude_plane_group) {
    std::fill(m_depth.begin(), m_depth.end(), 0.0);
    std::fill(m_item.begin(), m_item.end(), -1);

    // Local frame (u, v, n), turned by `rotation` about n.
    m_n = glm::normalize(normal);
    const Vec3 helper = std::abs(m_n.x) < 0.6 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    const Vec3 u0 = glm::normalize(glm::cross(helper, m_n));
    const Vec3 v0 = glm::cross(m_n, u0);
    m_u = std::cos(rotation) * u0 + std::sin(rotation) * v0;
    m_v = glm::cross(m_n, m_u);
    m_eye = eye;
    m_near = kNearRelative * m_scene.scale;
    if (m_scene.rays) {
        cast_rays(exclude_plane_group);
        return;
    }

    std::array<Vec3, 3> local;
    for (int i = 0; i < static_cast<int>(m_scene.items.size()); ++i) {
        const HemicubeScene::Item& it = m_scene.items[i];
        if (it.plane_group == exclude_plane_group)
            continue;
        // One-sided surfaces: an element whose back faces the eye contributes nothing,
        // but it still blocks what lies behind it (see the file comment).
        const double facing = glm::dot(it.normal, eye - it.v[0]);
        if (facing == 0.0)
            continue;  // seen edge-on
        const int item = facing > 0.0 ? i : kOccluder;
        bool above = false;
        for (int k = 0; k < 3; ++k) {
            const Vec3 d = it.v[k] - eye;
            local[k] = {glm::dot(d, m_u), glm::dot(d, m_v), glm::dot(d, m_n)};
            above = above || local[k].z > 0.0;
        }
        if (!above)
            continue;  // wholly below the tangent plane
        for (int f = 0; f < 5; ++f)
            rasterize(f, i, item, local);
    }
}

void Hemicube::record(HemicubeView& view) const {
    view.eye = m_eye;
    view.u = m_u;
    view.v = m_v;
    view.n = m_n;
    view.element.clear();
    view.length.clear();
    constexpr std::size_t kLongest = std::numeric_limits<std::uint16_t>::max();
    for (std::size_t c = 0; c < m_item.size();) {
        const int e = m_item[c];
        std::size_t end = c + 1;
        while (end < m_item.size() && m_item[end] == e && end - c < kLongest)
            ++end;
        view.element.push_back(e);
        view.length.push_back(static_cast<std::uint16_t>(end - c));
        c = end;
    }
    view.element.shrink_to_fit();
    view.length.shrink_to_fit();
}

void Hemicube::replay(const HemicubeView& view, std::span<const int> first_child) {
    m_eye = view.eye;
    m_u = view.u;
    m_v = view.v;
    m_n = view.n;
    m_near = kNearRelative * m_scene.scale;
    // The view's elements, cell by cell, then each covered cell's child and depth.
    std::size_t c = 0;
    for (std::size_t k = 0; k < view.element.size(); ++k) {
        const std::size_t end = c + view.length[k];
        FEMRAD_CHECK(end <= m_item.size());
        std::fill(m_item.begin() + c, m_item.begin() + end, view.element[k]);
        c = end;
    }
    FEMRAD_CHECK_EQ(c, m_item.size());
    const int n_old = first_child.empty() ? static_cast<int>(m_scene.items.size())
                                          : static_cast<int>(first_child.size()) - 1;
    const int N = m_cells->resolution;
    const double delta = 2.0 / N;
    std::size_t base = 0;
    for (int f = 0; f < 5; ++f) {
        const int rows = f == 0 ? N : N / 2;
        const double t0 = f == 0 ? -1.0 : 0.0;
        const detail::FaceAxes& ax = detail::kHemicubeFaces[f];
        // Cell-centre rays as for_each_sample makes them: D + s_c S + t_r T.
        const Vec3 D = ax.d_sign * axis(ax.d), S = axis(ax.s), T = axis(ax.t);
        for (int r = 0; r < rows; ++r) {
            const double t = t0 + (r + 0.5) * delta;
            const Vec3 DT = D + t * T;
            const std::size_t row = base + static_cast<std::size_t>(r) * N;
            for (int col = 0; col < N;) {
                const int old = m_item[row + col];
                if (old < 0) {
                    m_depth[row + col] = 0.0;
                    ++col;
                    continue;
                }
                FEMRAD_CHECK(old < n_old);
                const int lo = first_child.empty() ? old : first_child[old];
                const int hi = first_child.empty() ? old + 1 : first_child[old + 1];
                FEMRAD_CHECK(lo < hi && hi <= static_cast<int>(m_scene.items.size()));
                // The children share their parent's plane: 1/λ = n·dir / n·(v0 − eye)
                // (as the rasterizer's), affine in s along the row.
                const HemicubeScene::Item& plane = m_scene.items[lo];
                const double h = glm::dot(plane.normal, plane.v[0] - m_eye);
                const double a = glm::dot(plane.normal, DT) / h,
                             b = glm::dot(plane.normal, S) / h;
                for (; col < N && m_item[row + col] == old; ++col) {
                    const std::size_t cell = row + col;
                    const double s = -1.0 + (col + 0.5) * delta;
                    const double inv_depth = a + b * s;
                    if (!(inv_depth > 0.0) || !std::isfinite(inv_depth)) {
                        m_item[cell] = -1;
                        m_depth[cell] = 0.0;
                        continue;
                    }
                    int best = lo;
                    if (hi - lo > 1) {
                        const Vec3 y = m_eye + (DT + s * S) / inv_depth;
                        double best_min = -std::numeric_limits<double>::infinity();
                        for (int e = lo; e < hi; ++e) {
                            const HemicubeScene::Item& it = m_scene.items[e];
                            const double L2 = glm::dot(it.dual1, y - it.v[0]),
                                         L3 = glm::dot(it.dual2, y - it.v[0]);
                            const double m = std::min({1.0 - L2 - L3, L2, L3});
                            if (m > best_min) {
                                best_min = m;
                                best = e;
                            }
                            if (m >= 0.0)
                                break;  // inside
                        }
                    }
                    // The next cell is still compared with `old`: its slot holds it
                    // until this loop reaches it.
                    m_item[cell] = best;
                    m_depth[cell] = inv_depth;
                }
            }
        }
        base += static_cast<std::size_t>(rows) * N;
    }
}

// The ray-cast kernel: the cell-centre ray of every cell (the directions
// for_each_sample makes, depth component 1), its first hit by the rasterizer's rules
// (raycast.hpp), the depth stored as 1/t as the z-buffer stores it.
void Hemicube::cast_rays(int exclude_plane_group) {
    const int N = m_cells->resolution;
    const double delta = 2.0 / N;
    const detail::RayScene& rays = *m_scene.rays;
    // Packets of 4 × 4 neighbouring cells (fewer at a face's edge).
    constexpr int kTile = 4;
    static_assert(kTile * kTile == detail::RayScene::kPacket);
    std::array<Vec3, detail::RayScene::kPacket> dirs;
    std::array<std::size_t, detail::RayScene::kPacket> cells;
    std::array<detail::RayHit, detail::RayScene::kPacket> hits;
    size_t base = 0;
    for (int f = 0; f < 5; ++f) {
        const int rows = f == 0 ? N : N / 2;
        const double t0 = f == 0 ? -1.0 : 0.0;
        const detail::FaceAxes& ax = detail::kHemicubeFaces[f];
        for (int r0 = 0; r0 < rows; r0 += kTile)
            for (int c0 = 0; c0 < N; c0 += kTile) {
                int n = 0;
                for (int r = r0; r < std::min(rows, r0 + kTile); ++r)
                    for (int c = c0; c < std::min(N, c0 + kTile); ++c) {
                        dirs[n] = cell_ray(ax, delta, t0, r, c);  // as for_each_sample
                        cells[n++] = base + static_cast<size_t>(r) * N + c;
                    }
                rays.cast(m_eye, dirs.data(), n, m_near, exclude_plane_group,
                          hits.data());
                for (int i = 0; i < n; ++i) {
                    if (hits[i].element < 0)
                        continue;
                    m_item[cells[i]] = hits[i].front ? hits[i].element : kOccluder;
                    m_depth[cells[i]] = 1.0 / hits[i].t;
                }
            }
        base += static_cast<size_t>(rows) * N;
    }
}

void Hemicube::rasterize(int f, int element, int item, const std::array<Vec3, 3>& local) {
    const detail::FaceAxes& ax = detail::kHemicubeFaces[f];
    const int N = m_cells->resolution;
    const int rows = f == 0 ? N : N / 2;
    const double t0 = f == 0 ? -1.0 : 0.0;
    const double delta = 2.0 / N;

    // Clip the triangle against the face's near plane (depth ≥ m_near).
    std::array<Vec3, 4> poly;
    int n_poly = 0;
    double depth[3];
    for (int k = 0; k < 3; ++k)
        depth[k] = ax.d_sign * local[k][ax.d];
    if (depth[0] < m_near && depth[1] < m_near && depth[2] < m_near)
        return;
    // Wholly outside one of the planes through the eye that bound the face's frustum
    // (|s| ≤ depth, t ≤ depth, t ≥ t0·depth): no intersection, whatever the depths.
    auto all = [&](auto outside) { return outside(0) && outside(1) && outside(2); };
    if (all([&](int k) { return local[k][ax.s] > depth[k]; }) ||
        all([&](int k) { return local[k][ax.s] < -depth[k]; }) ||
        all([&](int k) { return local[k][ax.t] > depth[k]; }) ||
        all([&](int k) { return local[k][ax.t] < t0 * depth[k]; }))
        return;
    for (int k = 0; k < 3; ++k) {
        const int l = (k + 1) % 3;
        const bool in_k = depth[k] >= m_near, in_l = depth[l] >= m_near;
        if (in_k)
            poly[n_poly++] = local[k];
        if (in_k != in_l) {
            // Interpolate from the lower-indexed vertex so that both elements sharing
            // this edge compute the same point.
            const int a = std::min(k, l), b = std::max(k, l);
            const double t = (m_near - depth[a]) / (depth[b] - depth[a]);
            poly[n_poly++] = local[a] + t * (local[b] - local[a]);
        }
    }

    // Points in face coordinates (s, t, depth). The projection of a point is
    // (s/depth, t/depth); the bounding box uses it, the inside test does not.
    std::array<Vec3, 4> P;
    double smin = std::numeric_limits<double>::infinity(), smax = -smin, tmin = smin,
           tmax = -smin;
    for (int k = 0; k < n_poly; ++k) {
        P[k] = {poly[k][ax.s], poly[k][ax.t], ax.d_sign * poly[k][ax.d]};
        const double ps = P[k].x / P[k].z, pt = P[k].y / P[k].z;
        smin = std::min(smin, ps);
        smax = std::max(smax, ps);
        tmin = std::min(tmin, pt);
        tmax = std::max(tmax, pt);
    }
    // Cell range whose centres may be inside.
    const double cmin = std::max(-1.0, (smin + 1.0) / delta - 0.5);
    const double cmax = std::min(static_cast<double>(N), (smax + 1.0) / delta - 0.5);
    const double rmin = std::max(-1.0, (tmin - t0) / delta - 0.5);
    const double rmax = std::min(static_cast<double>(rows), (tmax - t0) / delta - 0.5);
    const int c0 = std::max(0, static_cast<int>(std::ceil(cmin)));
    const int c1 = std::min(N - 1, static_cast<int>(std::floor(cmax)));
    const int r0 = std::max(0, static_cast<int>(std::ceil(rmin)));
    const int r1 = std::min(rows - 1, static_cast<int>(std::floor(rmax)));
    if (c0 > c1 || r0 > r1)
        return;

    // Homogeneous edge functions [Olano & Greer 1997]: the plane through the eye and
    // edge (P_k, P_l) has normal m_k = P_k × P_l, and a cell-centre direction (s, t, 1)
    // is inside when every m_k · (s, t, 1) > 0. Unlike screen-space edge functions they
    // stay exact for vertices next to the eye, whose projections are huge. The winding
    // seen from the eye, det[P0 P1 P2], fixes the sign. A cell centre exactly on an edge
    // goes to the one of the two elements sharing the edge whose m_k is
    // lexicographically positive: the other sees exactly −m_k.
    const Vec3 F0{local[0][ax.s], local[0][ax.t], ax.d_sign * local[0][ax.d]};
    const Vec3 F1{local[1][ax.s], local[1][ax.t], ax.d_sign * local[1][ax.d]};
    const Vec3 F2{local[2][ax.s], local[2][ax.t], ax.d_sign * local[2][ax.d]};
    const double winding = glm::dot(glm::cross(F0, F1), F2);
    if (winding == 0.0)
        return;  // seen edge-on
    const double orient = winding > 0.0 ? 1.0 : -1.0;
    Vec3 m[4];
    bool owns_zero[4];
    for (int k = 0; k < n_poly; ++k) {
        m[k] = orient * glm::cross(P[k], P[(k + 1) % n_poly]);
        owns_zero[k] = m[k].x > 0.0 || (m[k].x == 0.0 && m[k].y > 0.0);
    }

    // 1/λ at a cell centre is affine in (s, t) over the element's plane: with the
    // direction r = s·S + t·T + D, λ = (n_e·(v0 − eye)) / (n_e·r).
    const HemicubeScene::Item& it = m_scene.items[element];
    const Vec3 nl{glm::dot(it.normal, m_u), glm::dot(it.normal, m_v),
                  glm::dot(it.normal, m_n)};
    const double h =
        glm::dot(it.normal, it.v[0] - m_eye);  // < 0: the front faces the eye
    const double inv_s = nl[ax.s] / h, inv_t = nl[ax.t] / h,
                 inv_c = ax.d_sign * nl[ax.d] / h;

    const size_t base =
        f == 0 ? 0
               : static_cast<size_t>(N) * N + static_cast<size_t>(f - 1) * N * (N / 2);
    auto exactly_inside = [&](double s, double t) {
        for (int k = 0; k < n_poly; ++k) {
            const double E = m[k].x * s + m[k].y * t + m[k].z;
            if (!(E > 0.0 || (E == 0.0 && owns_zero[k])))
                return false;
        }
        return true;
    };
    // Nearer wins; between a front face and a back face (an occluder) at the same depth
    // to kDepthTie, the front face wins. That is a two-sided wall made of two coincident
    // surfaces back to back: its front is what a point sees, and its back, the same
    // polygon triangulated another way, must not hide it by rounding.
    auto draw = [&](size_t cell, double inv_depth) {
        const bool front = item != kOccluder, was_front = m_item[cell] >= 0;
        const double tie = detail::kDepthTie * m_depth[cell];
        const bool nearer = front && !was_front   ? inv_depth >= m_depth[cell] - tie
                            : !front && was_front ? inv_depth > m_depth[cell] + tie
                                                  : inv_depth > m_depth[cell];
        if (nearer) {
            m_depth[cell] = inv_depth;
            m_item[cell] = item;
        }
    };
    for (int r = r0; r <= r1; ++r) {
        const double t = t0 + (r + 0.5) * delta;
        // In a row every edge function is linear in s: the inside cells form one span.
        // Find it by division, then decide the two cells at each end of it by the
        // exact test, so that rounding in the division never moves a cell.
        double lo = -std::numeric_limits<double>::infinity(), hi = -lo;
        bool empty = false;
        for (int k = 0; k < n_poly; ++k) {
            const double a = m[k].x, b = m[k].y * t + m[k].z;
            if (a > 0.0)
                lo = std::max(lo, -b / a);
            else if (a < 0.0)
                hi = std::min(hi, -b / a);
            else
                empty = empty || b < 0.0 || (b == 0.0 && !owns_zero[k]);
        }
        if (empty || !(lo <= hi))
            lo = hi = (lo + hi) / 2.0;  // maybe one cell: left to the exact test
        const double cl = std::clamp((lo + 1.0) / delta - 0.5, c0 - 1.0, c1 + 1.0);
        const double ch = std::clamp((hi + 1.0) / delta - 0.5, c0 - 1.0, c1 + 1.0);
        const int first = static_cast<int>(std::ceil(cl)),
                  last = static_cast<int>(std::floor(ch));
        const size_t row = base + static_cast<size_t>(r) * N;
        const double depth_row = inv_t * t + inv_c;
        // Cells first−1, first and last, last+1 by the exact test; those between surely
        // inside.
        auto exact = [&](int c) {
            const double sc = -1.0 + (c + 0.5) * delta;
            if (c >= c0 && c <= c1 && exactly_inside(sc, t))
                draw(row + c, inv_s * sc + depth_row);
        };
        for (int c = first - 1; c <= first; ++c)
            exact(c);
        for (int c = std::max(last, first + 1); c <= last + 1; ++c)
            exact(c);
        for (int c = std::max(first + 1, c0); c <= std::min(last - 1, c1); ++c)
            draw(row + c, inv_s * (-1.0 + (c + 0.5) * delta) + depth_row);
    }
}

}  // namespace femrad
