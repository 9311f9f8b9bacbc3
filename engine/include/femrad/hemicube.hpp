// femrad — the hemicube: a software z-buffer over five faces around a point
// [Cohen & Greenberg 1985; TM93, §4.1].
//
// Geometry (docs/equations.md, "Hemicube geometry"): half-width 1 along the normal;
// the top face is N × N cells at height 1, each of the four side faces N × N/2 cells
// between heights 0 and 1; cell side Δ = 2/N, 3N² cells in all.
#pragma once

#include <femrad/mesh.hpp>

#include <glm/geometric.hpp>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace femrad {

constexpr int kMinHemicubeResolution = 2;
constexpr int kMaxHemicubeResolution = 2048;

enum class CellFormFactors {
    kExact,  // the form factor of each cell as a polygon: a full hemicube sums to 1
    kMidpoint,  // the paper's midpoint values ΔF = Δ²/(π(x²+y²+1)²), sum 1 + 0.542/N²
};

// Delta form factors of one resolution, computed once and shared.
struct HemicubeCells {
    int resolution = 0;
    CellFormFactors mode = CellFormFactors::kExact;
    std::vector<double> top;  // N × N, row-major (row = y index, column = x index)
    std::vector<double>
        side;  // N/2 rows (height index) × N columns; all four sides alike
    double top_total = 0.0;
    double side_total = 0.0;  // one side face
    double total() const { return top_total + 4.0 * side_total; }
};

// Thread-safe cache keyed by (N, mode), bounded by bytes: once the tables kept exceed
// kHemicubeCacheBytes the least recently used ones are dropped (a solve keeps its own
// table alive). A table is (N² + N²/2) doubles: 50 MB at N = 2048, built in about 2 s
// for exact cells. N is even and in [kMinHemicubeResolution, kMaxHemicubeResolution]
// (InternalError otherwise: a job's N is refused by check_parameters).
std::shared_ptr<const HemicubeCells> hemicube_cells(int resolution, CellFormFactors mode);
constexpr std::size_t kHemicubeCacheBytes = std::size_t{128} << 20;  // 2 tables at 2048
// Bytes of the tables the cache holds now.
std::size_t hemicube_cells_cached_bytes();

// An upper bound on a table's total T = HemicubeCells::total() without building the
// table (no allocation; for admission). Midpoint cells: the table's own sum, in its
// order (the same double), computed once per N in O(N²) time; it is about
// 1 + 0.542/N² (docs/formfactors.md). Exact cells tile the hemicube, whose form factor
// is 1, and their computed sum is within 1e-12 of it (the bound hemicube_test checks):
// kExactHemicubeTotalBound. N as for hemicube_cells().
constexpr double kExactHemicubeTotalBound = 1.0 + 1e-12;
double hemicube_total(int resolution, CellFormFactors mode);

// How a hemicube finds the element seen through each cell (docs/formfactors.md,
// "Kernels"). Both give the same element and point for every cell centre, up to ties
// decided by rounding.
enum class HemicubeKernel {
    kRaster,   // z-buffer: every element drawn on every hemicube (cost ∝ elements)
    kRaycast,  // one ray per cell centre through an Embree BVH (cost ∝ cells · log)
    kAuto,     // the faster for the mesh and N (choose_hemicube_kernel)
};

// The kernel kAuto stands for, from the measured crossover (docs/performance.md,
// "Kernels"): the rasterizer's time per hemicube grows with the elements, the ray
// caster's with the cells, so the ray caster is chosen above an element count that
// grows with N (about 2,500 at N = 32, 80,000 at N = 100, 250,000 at N = 200). A
// kernel other than kAuto is returned as it is.
HemicubeKernel choose_hemicube_kernel(HemicubeKernel kernel, std::size_t elements,
                                      int resolution);

namespace detail {
class RayScene;
// Depths within this relative difference are the same depth, where a front face wins
// over a back face (Hemicube::rasterize and the ray caster alike).
inline constexpr double kDepthTie = 1e-9;
}  // namespace detail

// Per-element data the kernels need, derived from a mesh once and shared by every
// hemicube (and every thread): for the ray caster also its BVH.
struct HemicubeScene {
    struct Item {
        std::array<Vec3, 3> v;  // corners
        Vec3 normal;            // unit front normal
        Vec3 dual1, dual2;      // L2 = dual1·(y − v0), L3 = dual2·(y − v0)
        int plane_group;        // surfaces in one plane (either side) share a group
    };
    std::vector<Item> items;  // one per mesh element, same index
    std::vector<int> surface_plane_group;
    double scale = 1.0;                      // the scene's bounding-box diagonal
    std::unique_ptr<detail::RayScene> rays;  // set for HemicubeKernel::kRaycast

    // `kernel` is kRaster or kRaycast (kAuto resolved by choose_hemicube_kernel).
    explicit HemicubeScene(const Mesh& mesh,
                           HemicubeKernel kernel = HemicubeKernel::kRaster);
    ~HemicubeScene();
    HemicubeScene(const HemicubeScene&) = delete;  // the BVH refers to `items`
    HemicubeScene& operator=(const HemicubeScene&) = delete;
};

// One visible cell after rendering: the element seen through it, the barycentric
// coordinates of the point seen (exact ray–plane intersection at the cell centre, so
// perspective-correct), and the cell's delta form factor.
struct HemicubeSample {
    int element;
    std::array<double, 3> bary;
    double delta_form_factor;
};

// A run of covered cells along one row of one face that all saw one element, for callers
// that sum over cells: cell k of the run has delta form factor delta_form_factor[k]
// and barycentric coordinates (1 − b2[k] − b3[k], b2[k], b3[k]) (as HemicubeSample).
// The arrays are the renderer's, valid until the visit returns.
struct HemicubeRun {
    int element;
    int n;
    const double* delta_form_factor;
    const double* b2;
    const double* b3;
};

namespace detail {
// Face f: depth axis d, screen axes s, t, as indices and signs into the local frame
// (u, v, n). Face 0 is the top; faces 1..4 the sides (t is the height above the
// tangent plane).
struct FaceAxes {
    int d, s, t;
    double d_sign;
};
inline constexpr FaceAxes kHemicubeFaces[5] = {
    {2, 0, 1, 1.0}, {0, 1, 2, 1.0}, {0, 1, 2, -1.0}, {1, 0, 2, 1.0}, {1, 0, 2, -1.0}};
}  // namespace detail

// A rendered hemicube kept so that it can be replayed on a refinement of its mesh
// (Hemicube::replay; adaptive rounds, FormFactorViews): the frame, and the item buffer
// as runs of cells that saw one element, in the cells' order (face, row, column).
struct HemicubeView {
    Vec3 eye{0.0}, u{0.0}, v{0.0}, n{0.0};
    std::vector<std::int32_t> element;  // per run: the element; −1 empty, −2 a back face
    std::vector<std::uint16_t> length;  // per run: its cells, 1 to 65,535
    bool empty() const { return element.empty(); }
    std::size_t bytes() const {
        return sizeof(HemicubeView) + element.capacity() * sizeof(std::int32_t) +
               length.capacity() * sizeof(std::uint16_t);
    }
};

// A hemicube renderer with its own buffers: one per thread.
class Hemicube {
  public:
    Hemicube(const HemicubeScene& scene, std::shared_ptr<const HemicubeCells> cells);

    // Renders the scene from `eye` with unit normal `normal`, the hemicube turned by
    // `rotation` radians about the normal. Elements in `exclude_plane_group` (the
    // eye's own plane) are never drawn; back faces occlude but yield no samples. The
    // scene's kernel does the work: the z-buffer, or a ray per cell centre when the
    // scene has a BVH.
    void render(const Vec3& eye, const Vec3& normal, double rotation,
                int exclude_plane_group);

    // The last render (or replay) as a view, into `view` (its memory reused).
    void record(HemicubeView& view) const;

    // Fills the buffers as render() from the view's frame would on this scene's mesh,
    // without drawing: `view` was recorded on a mesh that this one refines, so that each
    // of its elements E is tiled, in E's plane, by this mesh's elements
    // [first_child[E], first_child[E + 1]) (refine.hpp: children take their parent's
    // place); empty first_child: the same mesh. What a cell saw is then unchanged but
    // for which child holds the point: the one whose barycentric coordinates are
    // largest in their minimum, so a point on a shared edge goes to one of its two
    // elements, as rasterizing would. The depth is the exact ray–plane intersection at
    // the cell centre, as the ray caster stores it. A cell whose ray meets the child's
    // plane at no positive distance (possible only by rounding, at grazing incidence) is
    // left empty. Cost: the cells, not the elements.
    void replay(const HemicubeView& view, std::span<const int> first_child);

    // Calls visit(const HemicubeSample&) for every covered cell of the last render, in
    // a fixed order (face, row, column). Samples are made on the fly, never stored: at
    // N = 314 a stored list would be 12 MB per hemicube.
    template <typename Visit>
    void for_each_sample(Visit&& visit) const;

    // The same cells as for_each_sample, in the same order, a run at a time:
    // visit(const HemicubeRun&) for every run of consecutive cells of a row that saw one
    // element.
    template <typename Visit>
    void for_each_run(Visit&& visit) const;

    int resolution() const { return m_cells->resolution; }

  private:
    struct Face;
    // The item buffer's mark for a cell covered by an element's back: blocked, no
    // contribution.
    static constexpr int kOccluder = -2;
    void rasterize(int face, int element, int item, const std::array<Vec3, 3>& local);
    void cast_rays(int exclude_plane_group);
    // The world direction through the centre of cell (r, c) of face `ax`, whose rows
    // start at height t0, with depth component 1; delta = 2/N, the cell side.
    Vec3 cell_ray(const detail::FaceAxes& ax, double delta, double t0, int r,
                  int c) const {
        Vec3 local(0.0);
        local[ax.d] = ax.d_sign;
        local[ax.s] = -1.0 + (c + 0.5) * delta;
        local[ax.t] = t0 + (r + 0.5) * delta;
        return local.x * m_u + local.y * m_v + local.z * m_n;
    }

    // The local frame's axis i (u, v, n).
    const Vec3& axis(int i) const { return i == 0 ? m_u : (i == 1 ? m_v : m_n); }

    const HemicubeScene& m_scene;
    std::shared_ptr<const HemicubeCells> m_cells;
    std::vector<double>
        m_depth;              // 1/λ per cell of all faces (larger = nearer), 0 = empty
    std::vector<int> m_item;  // element per cell, −1 = empty
    Vec3 m_eye{0.0}, m_u{0.0}, m_v{0.0}, m_n{0.0};
    double m_near = 0.0;
    // A run's barycentric coordinates (for_each_run), N cells at most.
    mutable std::vector<double> m_run_b2, m_run_b3;
};

template <typename Visit>
void Hemicube::for_each_run(Visit&& visit) const {
    const int N = m_cells->resolution;
    const double delta = 2.0 / N;
    m_run_b2.resize(static_cast<size_t>(N));
    m_run_b3.resize(static_cast<size_t>(N));
    size_t base = 0;
    for (int f = 0; f < 5; ++f) {
        const int rows = f == 0 ? N : N / 2;
        const double t0 = f == 0 ? -1.0 : 0.0;
        const std::vector<double>& dF = f == 0 ? m_cells->top : m_cells->side;
        const detail::FaceAxes& ax = detail::kHemicubeFaces[f];
        // The centre ray of cell (r, c), as cell_ray makes it: D + s_c S + t_r T, with
        // unit depth.
        const Vec3 D = ax.d_sign * axis(ax.d), S = axis(ax.s), T = axis(ax.t);
        for (int r = 0; r < rows; ++r) {
            const double t = t0 + (r + 0.5) * delta;
            const Vec3 DT = D + t * T;
            const size_t row = base + static_cast<size_t>(r) * N;
            for (int c = 0; c < N;) {
                const int e = m_item[row + c];
                if (e < 0) {
                    ++c;
                    continue;
                }
                // The point seen is y = eye + dir / depth, so L = dual·(y − v0) is
                // dual·(eye − v0) + (dual·DT + s dual·S) / depth: three dot products a
                // run, two multiply–adds a cell.
                const HemicubeScene::Item& it = m_scene.items[e];
                const Vec3 w = m_eye - it.v[0];
                const double k2 = glm::dot(it.dual1, w), p2 = glm::dot(it.dual1, DT),
                             q2 = glm::dot(it.dual1, S);
                const double k3 = glm::dot(it.dual2, w), p3 = glm::dot(it.dual2, DT),
                             q3 = glm::dot(it.dual2, S);
                const int first = c;
                for (; c < N && m_item[row + c] == e; ++c) {
                    const double s = -1.0 + (c + 0.5) * delta;
                    const double inv = 1.0 / m_depth[row + c];
                    const double L2 = k2 + (p2 + s * q2) * inv,
                                 L3 = k3 + (p3 + s * q3) * inv;
                    // Clamp rounding at element edges into the element.
                    const double b2 = L2 < 0.0 ? 0.0 : (L2 > 1.0 ? 1.0 : L2);
                    const double b3 = L3 < 0.0 ? 0.0 : (L3 > 1.0 - b2 ? 1.0 - b2 : L3);
                    m_run_b2[static_cast<size_t>(c - first)] = b2;
                    m_run_b3[static_cast<size_t>(c - first)] = b3;
                }
                visit(HemicubeRun{e, c - first,
                                  dF.data() + static_cast<size_t>(r) * N + first,
                                  m_run_b2.data(), m_run_b3.data()});
            }
        }
        base += static_cast<size_t>(rows) * N;
    }
}

template <typename Visit>
void Hemicube::for_each_sample(Visit&& visit) const {
    for_each_run([&](const HemicubeRun& run) {
        for (int k = 0; k < run.n; ++k)
            visit(HemicubeSample{run.element,
                                 {1.0 - run.b2[k] - run.b3[k], run.b2[k], run.b3[k]},
                                 run.delta_form_factor[k]});
    });
}

// A rotation angle in [0, 2π) drawn from (seed, index) by a fixed generator
// (SplitMix64), the same on every platform and thread count.
double hemicube_rotation(std::uint64_t seed, std::uint64_t index);

// Where the eye sits for a point x of element `home`: moved a tiny relative distance
// toward the element's centroid, within the element's plane, so that points on element
// edges, surface boundaries and creases of any dihedral angle in (0°, 180°) see every
// neighbouring surface from its front (see hemicube.cpp).
Vec3 hemicube_eye(const Mesh& mesh, int home, const Vec3& x);

}  // namespace femrad
