// femrad — differential-area-to-basis form factors [TM93, EQ 7, §4.1]:
//   F_j(x) = ∫_S G(x, y) N_j(y) dA_y,
// by the hemicube (F_j(x) = Σ_p ΔF_p N_j(y_p) over the cells p) or, for scenes without
// occlusion, by the analytic kernel (analytic.hpp).
#pragma once

#include <femrad/error.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/mesh.hpp>

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <vector>

namespace femrad {

enum class FormFactorKernel {
    kHemicube,  // z-buffer with occlusion [TM93, §4.1]
    kAnalytic,  // exact point-to-element integrals, NO occlusion (oracle, convergence)
};

enum class HemicubeRotation { kRandom, kNone };

struct FormFactorOptions {
    FormFactorKernel kernel = FormFactorKernel::kHemicube;
    int resolution = 100;  // N: top face N × N, sides N × N/2
    HemicubeKernel hemicube_kernel = HemicubeKernel::kAuto;  // z-buffer or rays
    HemicubeRotation rotation = HemicubeRotation::kRandom;
    CellFormFactors cells = CellFormFactors::kExact;
    std::uint64_t seed = 1;  // rotation of point i drawn from (seed, i) (FormFactorPoint)
    int threads = 0;         // 0: every hardware thread
};

// A sparse row, indices ascending.
struct SparseRow {
    std::vector<int> index;
    std::vector<double> value;
    double sum() const;
};

// A point at which a row is wanted, and the element that contains it (its "home":
// the eye is placed relative to it, and its plane is never seen).
struct FormFactorPoint {
    Vec3 position;
    int element;
    // The index its hemicube's rotation is drawn from (FormFactorOptions::seed); −1:
    // its place in the list of points.
    std::int64_t index = -1;
};

struct FormFactorRows {
    std::vector<SparseRow> basis;    // F_j(x_i) over global nodes j
    std::vector<SparseRow> element;  // F_e(x_i) over elements e (when asked for)
};

// A point's hemicube as the rounds of an adaptive solve carry it from mesh to mesh: where
// it sits, how it is turned, and the view of the previous round that it replays.
struct ViewFrame {
    Vec3 eye{0.0};
    std::uint64_t rotation = 0;  // the index its rotation is drawn from (with the seed)
    std::int64_t view = -1;      // into FormFactorViews::previous; −1: render afresh
};

// Hemicube views kept from one call of form_factor_rows for the next on a refinement of
// the mesh (adaptive rounds, docs/jobs.md "Reuse of hemicubes between rounds"). A point
// whose frame names a kept view replays it (Hemicube::replay) instead of rendering: the
// same row, to rounding, as rendering that frame on the new mesh, at the cost of the
// cells instead of the elements. A point's canonical index is FormFactorPoint::index, or
// its place in the list when that is −1.
struct FormFactorViews {
    // Per canonical index: the point's frame. Empty: every point as without views.
    std::span<const ViewFrame> frames;
    // The previous call's views, and where its mesh's element E went in this mesh:
    // elements [first_child[E], first_child[E + 1]) (refine.hpp's order).
    const std::vector<HemicubeView>* previous = nullptr;
    std::span<const int> first_child;
    // Out: each point's view at its canonical index (the caller sizes it to `frames`),
    // as long as the views kept stay within `budget` bytes; a point past it keeps an
    // empty view and renders next time.
    std::vector<HemicubeView>* kept = nullptr;
    std::size_t budget = 0;
    std::atomic<std::int64_t> replayed{0};  // points that replayed a view
    std::atomic<std::size_t> kept_bytes{0};
};

struct FormFactorHooks {
    // Called with the number of points finished so far (from any thread).
    std::function<void(std::size_t)> progress;
    const std::atomic<bool>* cancel = nullptr;
    FormFactorViews* views = nullptr;  // hemicube kernel only
};

// Called with each point's rows in the order of the points, from one thread at a time:
// the basis row F_j(x_i) and (when asked for) the element row. The rows are the
// caller's to read, or to swap with rows of its own, until it returns.
using FormFactorSink =
    std::function<void(std::size_t point, SparseRow& basis, SparseRow& element)>;

// Rows for every point, in parallel over points, handed to `sink` in the points'
// order as they are done: at most kFormFactorRowsInFlight rows per thread exist at
// once (and their memory is reused), so a caller that packs them as they come holds
// no second copy.
constexpr int kFormFactorRowsInFlight = 4;
void form_factor_rows(const Mesh& mesh, std::span<const FormFactorPoint> points,
                      const FormFactorOptions& options, bool element_rows,
                      const FormFactorSink& sink, const FormFactorHooks& hooks = {});

// Rows for every point, in parallel over points. The result does not depend on the
// thread count: each row depends only on the mesh, the options and its point's index.
FormFactorRows form_factor_rows(const Mesh& mesh, std::span<const FormFactorPoint> points,
                                const FormFactorOptions& options,
                                bool element_rows = false,
                                const FormFactorHooks& hooks = {});

// The points of collocation [TM93, EQ 7]: every node, with one element containing it.
std::vector<FormFactorPoint> node_points(const Mesh& mesh);

}  // namespace femrad
