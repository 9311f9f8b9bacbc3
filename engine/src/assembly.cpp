// femrad — assembly of (A − K) B = E for point collocation [TM93, EQ 7, §4.1] and
// Galerkin [TM93, EQ 8–9, §4.2].
//
// Symbols as in the paper: A (mass matrix, identity for collocation), E (emission
// vector), K = diag(ρ) F (F: form-factor matrix, unscaled; the solver applies ρ per
// channel).
#include <femrad/assembly.hpp>

#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/quadrature.hpp>

#include "sparse_accumulator.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <numeric>

namespace femrad {
namespace {

// Appends a row's values to a CSR matrix, in its precision.
void append_values(CsrMatrix& m, bool single, const SparseRow& row) {
    if (!single) {
        m.val.append(row.value.data(), row.value.size());
        return;
    }
    float* out = m.val_single.extend(row.value.size());
    for (std::size_t k = 0; k < row.value.size(); ++k)
        out[k] = static_cast<float>(row.value[k]);
}

// Whether F of `entries` non-zeros over n rows is stored in single precision.
bool store_single(KValues k_values, std::size_t entries, std::size_t n,
                  std::size_t single_above) {
    const std::size_t double_bytes =
        entries * (sizeof(int) + sizeof(double)) + (n + 1) * sizeof(std::int64_t);
    return k_values == KValues::kFloat ||
           (k_values == KValues::kAuto && double_bytes > single_above);
}

// Moves a double-precision matrix's values to single precision.
void make_single(CsrMatrix& m) {
    m.val_single.reserve(m.val.size());
    float* out = m.val_single.extend(m.val.size());
    for (std::size_t k = 0; k < m.val.size(); ++k)
        out[k] = static_cast<float>(m.val[k]);
    m.val = PodArray<double>{};
}

// Stacks sparse rows into one CSR matrix, freeing each row once it is copied.
CsrMatrix to_csr(std::vector<SparseRow>& rows, KValues k_values = KValues::kDouble,
                 std::size_t single_above = kSingleKBytes) {
    CsrMatrix m;
    m.n = static_cast<int>(rows.size());
    m.row_start.resize(rows.size() + 1, 0);
    for (size_t i = 0; i < rows.size(); ++i)
        m.row_start[i + 1] =
            m.row_start[i] + static_cast<std::int64_t>(rows[i].index.size());
    const auto entries = static_cast<size_t>(m.row_start.back());
    const bool single = store_single(k_values, entries, rows.size(), single_above);
    m.col.reserve(entries);
    if (single)
        m.val_single.reserve(entries);
    else
        m.val.reserve(entries);
    for (SparseRow& row : rows) {
        m.col.append(row.index.data(), row.index.size());
        append_values(m, single, row);
        row = SparseRow{};
    }
    return m;
}

// E and ρ per row from the row's node's surface [TM93, §3.1: constant per surface].
void fill_surface_data(const Scene& scene, const Mesh& mesh, RadiositySystem& sys,
                       bool collocation, int rows) {
    const size_t n = static_cast<size_t>(rows);
    for (int c = 0; c < 3; ++c) {
        sys.E[c].assign(n, 0.0);
        sys.rho[c].resize(n);
        for (size_t i = 0; i < n; ++i) {
            const Surface& s =
                scene.surfaces[mesh.nodes[sys.global_row(static_cast<int>(i))].surface];
            sys.rho[c][i] = s.reflectance[c];
            if (collocation)
                sys.E[c][i] = s.emission[c];  // [TM93, EQ 7] E_i = E(x_i)
        }
    }
}

int hardware_threads(const FormFactorOptions& o) {
    return o.threads > 0 ? o.threads : tbb::this_task_arena::max_concurrency();
}

}  // namespace

std::int64_t collocation_points(const Mesh& mesh) {
    return static_cast<std::int64_t>(mesh.nodes.size());
}

std::int64_t galerkin_points(const Mesh& mesh, int precision) {
    return static_cast<std::int64_t>(mesh.elements.size()) *
           triangle_rule_size(precision);
}

RadiositySystem assemble_collocation(const Scene& scene, const Mesh& mesh,
                                     const FormFactorOptions& options,
                                     const FormFactorHooks& hooks, KValues k_values,
                                     std::size_t single_above, const RowSet& part) {
    RadiositySystem sys;
    sys.A_is_identity = true;
    const int n_nodes = static_cast<int>(mesh.nodes.size());
    const int n_rows = part.size(n_nodes);
    // local[i]: node i's row here, or −1 (another part's).
    std::vector<int> local(static_cast<size_t>(n_nodes), -1);
    std::vector<FormFactorPoint> points = node_points(mesh);
    if (part.all) {
        std::iota(local.begin(), local.end(), 0);
    } else {
        // This part's nodes, each hemicube rotated as its node's index says.
        sys.rows = part.rows;
        std::vector<FormFactorPoint> mine;
        mine.reserve(part.rows.size());
        for (int r = 0; r < n_rows; ++r) {
            const int i = part.rows[static_cast<size_t>(r)];
            FEMRAD_CHECK(i >= 0 && i < n_nodes && (r == 0 || part.rows[r - 1] < i));
            local[static_cast<size_t>(i)] = r;
            mine.push_back(points[static_cast<size_t>(i)]);
            mine.back().index = i;
        }
        points = std::move(mine);
    }
    // [TM93, EQ 7] K_ij = ρ_{s(i)} F_j(x_i): each node's row appended to F as it comes,
    // so that F is the only copy of the rows (PodArray grows without copying).
    std::vector<double> row_sum(points.size(), 0.0);
    sys.F.n = static_cast<int>(points.size());
    sys.F.row_start.assign(1, 0);
    sys.F.row_start.reserve(points.size() + 1);
    double appending = 0.0;
    bool single = false;
    form_factor_rows(
        mesh, points, options, false,
        [&](std::size_t i, SparseRow& row, SparseRow&) {
            const auto a0 = std::chrono::steady_clock::now();
            row_sum[i] = row.sum();
            sys.F.col.append(row.index.data(), row.index.size());
            // kAuto: double until F would pass kSingleKBytes, then single precision
            // for all of it (the same values as single from the start).
            if (!single &&
                store_single(k_values, sys.F.col.size(), points.size(), single_above)) {
                make_single(sys.F);
                single = true;
            }
            append_values(sys.F, single, row);
            sys.F.row_start.push_back(static_cast<std::int64_t>(sys.F.col.size()));
            appending +=
                std::chrono::duration<double>(std::chrono::steady_clock::now() - a0)
                    .count();
        },
        hooks);
    sys.F.col.shrink_to_fit();
    sys.F.val.shrink_to_fit();
    sys.F.val_single.shrink_to_fit();
    sys.hemicubes = static_cast<std::int64_t>(points.size());
    const auto t0 = std::chrono::steady_clock::now();

    // Energy points: ∫ f dA ≈ Σ_e a_e Σ_k V_k f(x_k) over the nodes of each element.
    const auto V = reference_V(mesh.degree);
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        const auto ids = mesh.element_nodes(e);
        for (size_t k = 0; k < ids.size(); ++k) {
            if (V[k] == 0.0)
                continue;  // quadratic vertices carry no weight
            if (local[static_cast<size_t>(ids[k])] < 0)
                continue;  // another part's row
            const double row_sum_k = row_sum[static_cast<size_t>(local[ids[k]])];
            sys.energy_points.push_back(
                {e, node_barycentric(mesh.degree, static_cast<int>(k)),
                 mesh.elements[e].area * V[k], row_sum_k});
            sys.energy_node.push_back(ids[k]);
        }
    }
    fill_surface_data(scene, mesh, sys, true, n_rows);
    // The appending, done while the rows were computed, counts as assembly.
    sys.assembly_seconds =
        appending +
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return sys;
}

RadiositySystem assemble_galerkin(const Scene& scene, const Mesh& mesh, int precision,
                                  const FormFactorOptions& options,
                                  const FormFactorHooks& hooks, KValues k_values,
                                  std::size_t single_above, const RowSet& part) {
    RadiositySystem sys;
    sys.A_is_identity = false;
    const TriangleRule& rule = triangle_rule(precision);
    const int n_g = static_cast<int>(rule.points.size());
    const int per = mesh.nodes_per_element();
    const int n_nodes = static_cast<int>(mesh.nodes.size());
    const int n_elements = static_cast<int>(mesh.elements.size());
    const int n_rows = part.size(n_nodes);
    if (!part.all)
        sys.rows = part.rows;
    std::vector<char> mine(static_cast<size_t>(n_nodes), part.all ? 1 : 0);
    for (int r = 0; r < n_rows && !part.all; ++r) {
        const int i = part.rows[static_cast<size_t>(r)];
        FEMRAD_CHECK(i >= 0 && i < n_nodes && (r == 0 || part.rows[r - 1] < i));
        mine[static_cast<size_t>(i)] = 1;
    }
    auto own = [&](int i) { return mine[static_cast<size_t>(i)] != 0; };

    // One hemicube per Gauss point of every element [TM93, §4.2] that touches one of
    // this part's rows; slot[e] is the first of element e's points (−1: not computed).
    std::vector<int> slot(n_elements, -1);
    std::vector<FormFactorPoint> points;
    for (int e = 0; e < n_elements; ++e) {
        const auto ids = mesh.element_nodes(e);
        if (!part.all && std::none_of(ids.begin(), ids.end(), own))
            continue;
        slot[e] = static_cast<int>(points.size());
        for (int g = 0; g < n_g; ++g)
            points.push_back({mesh.point(e, rule.points[g].bary), e,
                              static_cast<std::int64_t>(e) * n_g + g});
    }
    FormFactorRows rows = form_factor_rows(mesh, points, options, false, hooks);
    sys.hemicubes = static_cast<std::int64_t>(points.size());
    const auto t0 = std::chrono::steady_clock::now();

    // N_k(x_g) for every local node k and Gauss point g.
    std::vector<double> Ng(static_cast<size_t>(n_g) * per);
    for (int g = 0; g < n_g; ++g)
        shape_functions(mesh.degree, rule.points[g].bary,
                        std::span<double>(Ng.data() + static_cast<size_t>(g) * per, per));

    for (int e = 0; e < n_elements; ++e) {
        // Each element's points are held by the part that owns its smallest node.
        if (slot[e] < 0)
            continue;
        const auto ids = mesh.element_nodes(e);
        if (!own(*std::min_element(ids.begin(), ids.end())))
            continue;
        for (int g = 0; g < n_g; ++g) {
            const size_t r = static_cast<size_t>(slot[e]) + g;
            sys.energy_points.push_back({e, rule.points[g].bary,
                                         mesh.elements[e].area * rule.points[g].weight,
                                         rows.basis[r].sum()});
        }
    }

    // [TM93, EQ 9] F_ij = Σ_{e ∋ i} Σ_g a_e w_g N_i(x_g) F_j(x_g), one row at a time
    // through the node's elements, in parallel over nodes.
    std::vector<SparseRow> F_rows(n_rows);
    tbb::enumerable_thread_specific<detail::SparseAccumulator> scratch(
        [&] { return detail::SparseAccumulator(static_cast<size_t>(n_nodes)); });
    tbb::task_arena arena(hardware_threads(options));
    arena.execute([&] {
        tbb::parallel_for(tbb::blocked_range<int>(0, n_rows, 16), [&](const auto& range) {
            detail::SparseAccumulator& s = scratch.local();
            for (int r = range.begin(); r != range.end(); ++r) {
                const int i = sys.global_row(r);
                for (int e : mesh.elements_of(i)) {
                    const auto ids = mesh.element_nodes(e);
                    const int k = static_cast<int>(std::find(ids.begin(), ids.end(), i) -
                                                   ids.begin());
                    const double a = mesh.elements[e].area;
                    for (int g = 0; g < n_g; ++g) {
                        const double scale = a * rule.points[g].weight *
                                             Ng[static_cast<size_t>(g) * per + k];
                        if (scale == 0.0)
                            continue;
                        const SparseRow& row =
                            rows.basis[static_cast<size_t>(slot[e]) + g];
                        for (size_t t = 0; t < row.index.size(); ++t)
                            s.add(row.index[t], scale * row.value[t]);
                    }
                }
                s.take(F_rows[static_cast<size_t>(r)]);
            }
        });
    });
    rows = FormFactorRows{};  // the Gauss-point rows are no longer needed
    sys.F = to_csr(F_rows, k_values, single_above);

    // [TM93, EQ 8, §4.2] A_ij = Σ_{e ∋ i, j} a_e M_kl, E_i = Σ_{e ∋ i} a_e V_k E_s.
    const auto M = reference_M(mesh.degree);
    const auto V = reference_V(mesh.degree);
    fill_surface_data(scene, mesh, sys, false, n_rows);
    std::vector<SparseRow> A_rows(n_rows);
    std::vector<std::pair<int, double>> entries;
    for (int r = 0; r < n_rows; ++r) {
        const int i = sys.global_row(r);
        entries.clear();
        double Vi = 0.0;
        for (int e : mesh.elements_of(i)) {
            const auto ids = mesh.element_nodes(e);
            const int k =
                static_cast<int>(std::find(ids.begin(), ids.end(), i) - ids.begin());
            const double a = mesh.elements[e].area;
            Vi += a * V[k];
            for (int l = 0; l < per; ++l)
                entries.push_back({ids[l], a * M[static_cast<size_t>(k) * per + l]});
        }
        std::sort(entries.begin(), entries.end(),
                  [](const auto& x, const auto& y) { return x.first < y.first; });
        SparseRow& row = A_rows[static_cast<size_t>(r)];
        for (const auto& [j, v] : entries) {
            if (!row.index.empty() && row.index.back() == j)
                row.value.back() += v;
            else {
                row.index.push_back(j);
                row.value.push_back(v);
            }
        }
        const Surface& s = scene.surfaces[mesh.nodes[i].surface];
        for (int c = 0; c < 3; ++c)
            sys.E[c][static_cast<size_t>(r)] = Vi * s.emission[c];
    }
    sys.A = to_csr(A_rows);
    sys.assembly_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return sys;
}

}  // namespace femrad
