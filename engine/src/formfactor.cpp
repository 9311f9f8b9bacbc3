// femrad — rows of differential-area-to-basis form factors [TM93, EQ 7, §4.1].
//
// The paper's loop, per point x:
//   for each hemicube cell p:  q = element seen through p;  y = point of q seen at p
//       for each node j of q:  F_j(x) += ΔF_p · N_j(y)
// The element-level row F_e(x) = Σ_{p sees e} ΔF_p is the same loop without the basis.
#include <femrad/formfactor.hpp>

#include <femrad/analytic.hpp>
#include <femrad/basis.hpp>
#include <femrad/error.hpp>

#include "sparse_accumulator.hpp"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>

namespace femrad {
namespace {

struct Worker {
    std::unique_ptr<Hemicube> cube;
    detail::SparseAccumulator nodes, elements;
    std::vector<double> local_F;
    // Per element, Σ_p ΔF_p ξ^a η^b over the cells that see it (basis.hpp monomials).
    std::vector<double> moments;
    std::vector<unsigned char> seen;
    std::vector<int> seen_list;
};

// Adds ΔF_p ξ^a η^b (basis.hpp's monomial order) of every covered cell to its element's
// moments; the degree is a template parameter so that the loops unroll and a run's sums
// stay in registers.
template <int P>
void accumulate_moments(const Hemicube& cube, Worker& w) {
    constexpr int per = nodes_per_element(P);
    cube.for_each_run([&](const HemicubeRun& run) {
        std::array<double, per> sum{};
        for (int k = 0; k < run.n; ++k) {
            const double xi = run.b2[k], eta = run.b3[k];
            double xa = run.delta_form_factor[k];
            int m = 0;
#pragma GCC unroll 4
            for (int a = 0; a <= P; ++a) {
                double term = xa;
#pragma GCC unroll 4
                for (int b = 0; b <= P - a; ++b) {
                    sum[m++] += term;
                    term *= eta;
                }
                xa *= xi;
            }
        }
        const int e = run.element;
        if (!w.seen[e]) {
            w.seen[e] = 1;
            w.seen_list.push_back(e);
        }
        double* acc = &w.moments[static_cast<size_t>(e) * per];
        for (int m = 0; m < per; ++m)
            acc[m] += sum[m];
    });
}

}  // namespace

double SparseRow::sum() const {
    double s = 0.0;
    for (double v : value)
        s += v;
    return s;
}

std::vector<FormFactorPoint> node_points(const Mesh& mesh) {
    std::vector<FormFactorPoint> points(mesh.nodes.size());
    for (size_t i = 0; i < mesh.nodes.size(); ++i) {
        const auto adjacent = mesh.elements_of(static_cast<int>(i));
        FEMRAD_CHECK(!adjacent.empty());
        points[i] = {mesh.nodes[i].position, adjacent.front()};
    }
    return points;
}

void form_factor_rows(const Mesh& mesh, std::span<const FormFactorPoint> points,
                      const FormFactorOptions& options, bool element_rows,
                      const FormFactorSink& sink, const FormFactorHooks& hooks) {
    std::shared_ptr<const HemicubeCells> cells;
    if (options.kernel == FormFactorKernel::kHemicube)
        cells = hemicube_cells(options.resolution, options.cells);
    const HemicubeScene scene(
        mesh, options.kernel == FormFactorKernel::kHemicube
                  ? choose_hemicube_kernel(options.hemicube_kernel, mesh.elements.size(),
                                           options.resolution)
                  : HemicubeKernel::kRaster);
    const int per = mesh.nodes_per_element();
    const std::span<const double> C = shape_monomial_coefficients(mesh.degree);

    tbb::enumerable_thread_specific<Worker> workers([&] {
        Worker w;
        if (cells)
            w.cube = std::make_unique<Hemicube>(scene, cells);
        w.nodes.resize(mesh.nodes.size());
        if (element_rows)
            w.elements.resize(mesh.elements.size());
        w.local_F.resize(per);
        if (cells) {
            w.moments.assign(mesh.elements.size() * per, 0.0);
            w.seen.assign(mesh.elements.size(), 0);
        }
        return w;
    });
    std::atomic<std::size_t> done{0};

    auto one_point = [&](Worker& w, size_t i, SparseRow& basis_row,
                         SparseRow& element_row) {
        const FormFactorPoint& pt = points[i];
        const int home = pt.element;
        FEMRAD_CHECK(home >= 0 && home < static_cast<int>(mesh.elements.size()));
        const Element& he = mesh.elements[home];
        const Vec3 n = mesh.surface_normals[he.surface];
        const std::uint64_t canonical =
            pt.index >= 0 ? static_cast<std::uint64_t>(pt.index) : i;
        FormFactorViews* views = hooks.views;
        const ViewFrame* frame = nullptr;
        if (views && !views->frames.empty()) {
            FEMRAD_CHECK(canonical < views->frames.size());
            frame = &views->frames[canonical];
        }
        const Vec3 eye = frame ? frame->eye : hemicube_eye(mesh, home, pt.position);
        const int own_group = scene.items[home].plane_group;
        if (options.kernel == FormFactorKernel::kHemicube) {
            const HemicubeView* old = nullptr;
            if (frame && frame->view >= 0 && views->previous) {
                FEMRAD_CHECK(static_cast<std::size_t>(frame->view) <
                             views->previous->size());
                old = &(*views->previous)[static_cast<std::size_t>(frame->view)];
                if (old->empty())
                    old = nullptr;  // not kept: render
            }
            if (old) {
                w.cube->replay(*old, views->first_child);
                views->replayed.fetch_add(1, std::memory_order_relaxed);
            } else {
                const std::uint64_t turn = frame ? frame->rotation : canonical;
                const double angle = options.rotation == HemicubeRotation::kRandom
                                         ? hemicube_rotation(options.seed, turn)
                                         : 0.0;
                w.cube->render(eye, n, angle, own_group);
            }
            if (views && views->kept) {
                FEMRAD_CHECK(canonical < views->kept->size());
                HemicubeView& keep = (*views->kept)[canonical];
                w.cube->record(keep);
                const std::size_t bytes = keep.bytes();
                if (views->kept_bytes.fetch_add(bytes, std::memory_order_relaxed) +
                        bytes >
                    views->budget) {
                    views->kept_bytes.fetch_sub(bytes, std::memory_order_relaxed);
                    keep = HemicubeView{};
                }
            }
            // Σ_p ΔF_p N_j(y_p) = Σ_m C_jm Σ_p ΔF_p ξ_p^a η_p^b: sum the monomials per
            // element over its cells, then apply the coefficients once per element.
            switch (mesh.degree) {
                case 0:
                    accumulate_moments<0>(*w.cube, w);
                    break;
                case 1:
                    accumulate_moments<1>(*w.cube, w);
                    break;
                case 2:
                    accumulate_moments<2>(*w.cube, w);
                    break;
                default:
                    accumulate_moments<3>(*w.cube, w);
            }
            for (int e : w.seen_list) {
                double* acc = &w.moments[static_cast<size_t>(e) * per];
                const auto nodes = mesh.element_nodes(e);
                // [TM93, EQ 7] F_j(x) += Σ_p ΔF_p N_j(y_p) for the nodes j of e.
                for (int k = 0; k < per; ++k) {
                    double F = 0.0;
                    for (int m = 0; m < per; ++m)
                        F += C[static_cast<size_t>(k) * per + m] * acc[m];
                    w.nodes.add(nodes[k], F);
                }
                if (element_rows)
                    w.elements.add(e, acc[0]);  // ξ⁰η⁰: Σ ΔF_p
                std::fill(acc, acc + per, 0.0);
                w.seen[e] = 0;
            }
            w.seen_list.clear();
        } else {
            for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
                if (scene.items[e].plane_group == own_group)
                    continue;
                point_element_basis_form_factors(eye, n, mesh, e, w.local_F);
                const auto nodes = mesh.element_nodes(e);
                double total = 0.0;
                for (int k = 0; k < per; ++k) {
                    if (w.local_F[k] != 0.0)
                        w.nodes.add(nodes[k], w.local_F[k]);
                    total += w.local_F[k];
                }
                if (element_rows && total != 0.0)
                    w.elements.add(e, total);
            }
        }
        w.nodes.take(basis_row);
        if (element_rows)
            w.elements.take(element_row);
    };

    const int threads =
        options.threads > 0 ? options.threads : tbb::this_task_arena::max_concurrency();
    // A pipeline: points taken in order, their rows computed in parallel, handed to the
    // sink in order. Rows in flight: at most kFormFactorRowsInFlight per thread, in a
    // ring of items whose rows reuse their memory. Point p takes item p mod tokens:
    // at most `tokens` points are in flight and they leave in order, so point
    // p − tokens, its last user, has left.
    struct Item {
        std::size_t point = 0;
        SparseRow basis, element;
    };
    const std::size_t tokens =
        static_cast<std::size_t>(kFormFactorRowsInFlight) * threads;
    std::vector<Item> items(tokens);
    std::size_t next = 0;
    tbb::task_arena arena(threads);
    arena.execute([&] {
        tbb::parallel_pipeline(
            tokens,
            tbb::make_filter<void, Item*>(
                tbb::filter_mode::serial_in_order,
                [&](tbb::flow_control& fc) -> Item* {
                    if (next == points.size() ||
                        (hooks.cancel && hooks.cancel->load(std::memory_order_relaxed))) {
                        fc.stop();
                        return nullptr;
                    }
                    Item* it = &items[next % tokens];
                    it->point = next++;
                    return it;
                }) &
                tbb::make_filter<Item*, Item*>(tbb::filter_mode::parallel,
                                               [&](Item* it) {
                                                   Worker& w = workers.local();
                                                   one_point(w, it->point, it->basis,
                                                             it->element);
                                                   const std::size_t d = ++done;
                                                   if (hooks.progress)
                                                       hooks.progress(d);
                                                   return it;
                                               }) &
                tbb::make_filter<Item*, void>(
                    tbb::filter_mode::serial_in_order,
                    [&](Item* it) { sink(it->point, it->basis, it->element); }));
    });
    if (hooks.cancel && hooks.cancel->load())
        throw Cancelled();
}

FormFactorRows form_factor_rows(const Mesh& mesh, std::span<const FormFactorPoint> points,
                                const FormFactorOptions& options, bool element_rows,
                                const FormFactorHooks& hooks) {
    FormFactorRows rows;
    rows.basis.resize(points.size());
    if (element_rows)
        rows.element.resize(points.size());
    form_factor_rows(
        mesh, points, options, element_rows,
        [&](std::size_t i, SparseRow& basis, SparseRow& element) {
            rows.basis[i] = std::move(basis);
            if (element_rows)
                rows.element[i] = std::move(element);
        },
        hooks);
    return rows;
}

}  // namespace femrad
