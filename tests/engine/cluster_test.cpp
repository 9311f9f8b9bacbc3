// One job solved by several processes (cluster.hpp, docs/cluster.md), here simulated by
// threads that share memory through the Cluster interface: the rows a part assembles
// are the whole system's rows bit for bit, and the distributed solve agrees with the
// single-process one to the solver's tolerance, for every degree and method, several
// group sizes, both solvers, an adaptive job and a closed furnace. The same program
// under mpirun is tested by tests/cluster/ (MPI).
#include <femrad/adaptive.hpp>
#include <femrad/assembly.hpp>
#include <femrad/cluster.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/names.hpp>

#include "support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <barrier>
#include <cmath>
#include <exception>
#include <numeric>
#include <random>
#include <thread>
#include <vector>

namespace femrad {
namespace {

using test::run;

// A group of `size` threads. Every collective writes each member's values to its slot,
// waits for all, combines the slots in rank order (the same answer on every member), and
// waits again before the slots are reused.
class ThreadGroup {
  public:
    explicit ThreadGroup(int size) : m_size(size), m_slots(size), m_barrier(size) {}

    class Member : public Cluster {
      public:
        Member(ThreadGroup& group, int rank) : m_group(group), m_rank(rank) {}
        int rank() const override { return m_rank; }
        int size() const override { return m_group.m_size; }
        void sum(std::span<double> values) const override {
            combine(values, [](double a, double b) { return a + b; });
        }
        void max(std::span<double> values) const override {
            combine(values, [](double a, double b) { return std::max(a, b); });
        }
        void gather(std::span<const double> mine, std::span<double> all,
                    std::span<const int> counts) const override {
            EXPECT_EQ(static_cast<int>(counts.size()), size());
            EXPECT_EQ(static_cast<int>(mine.size()), counts[m_rank]);
            m_group.m_slots[m_rank].assign(mine.begin(), mine.end());
            m_group.m_barrier.arrive_and_wait();
            std::size_t at = 0;
            for (int q = 0; q < size(); ++q) {
                std::copy(m_group.m_slots[q].begin(), m_group.m_slots[q].end(),
                          all.begin() + static_cast<std::ptrdiff_t>(at));
                at += m_group.m_slots[q].size();
            }
            EXPECT_EQ(at, all.size());
            m_group.m_barrier.arrive_and_wait();
        }

      private:
        template <typename Op>
        void combine(std::span<double> values, Op op) const {
            m_group.m_slots[m_rank].assign(values.begin(), values.end());
            m_group.m_barrier.arrive_and_wait();
            for (std::size_t k = 0; k < values.size(); ++k) {
                double v = m_group.m_slots[0][k];
                for (int q = 1; q < size(); ++q)
                    v = op(v, m_group.m_slots[q][k]);
                values[k] = v;
            }
            m_group.m_barrier.arrive_and_wait();
        }
        ThreadGroup& m_group;
        int m_rank;
    };

    // Runs f(member) on every member, each on its own thread; the results in rank order.
    template <typename F>
    auto run(F f) {
        using R = decltype(f(std::declval<Member&>()));
        std::vector<R> out(m_size);
        std::vector<std::exception_ptr> errors(m_size);
        std::vector<std::thread> threads;
        for (int q = 0; q < m_size; ++q)
            threads.emplace_back([&, q] {
                Member m(*this, q);
                try {
                    out[q] = f(m);
                } catch (...) {
                    errors[q] = std::current_exception();
                }
            });
        for (std::thread& t : threads)
            t.join();
        for (const std::exception_ptr& e : errors)
            if (e)
                std::rethrow_exception(e);
        return out;
    }

  private:
    int m_size;
    std::vector<std::vector<double>> m_slots;
    std::barrier<> m_barrier;
};

std::vector<Result> run_on(int processes, const JobSpec& job) {
    ThreadGroup group(processes);
    return group.run([&](ThreadGroup::Member& m) {
        CancelToken cancel;
        ComputeReferences references;
        return solve(job, test::no_progress(), cancel, references, m);
    });
}

// The largest nodal difference over the largest |B|, any channel.
double largest_difference(const Result& a, const Result& b) {
    EXPECT_EQ(a.nodes.size(), b.nodes.size());
    double largest = 0.0, worst = 0.0;
    for (std::size_t i = 0; i < a.nodes.size(); ++i)
        for (int c = 0; c < 3; ++c) {
            largest = std::max(largest, std::abs(a.nodes[i].radiosity[c]));
            worst = std::max(worst,
                             std::abs(a.nodes[i].radiosity[c] - b.nodes[i].radiosity[c]));
        }
    return worst / largest;
}

TEST(PartitionRows, BlocksBalancedAndComplete) {
    std::mt19937_64 rng(7);
    for (int trial = 0; trial < test::members(300); ++trial) {
        const int n = std::uniform_int_distribution<int>(0, 600)(rng);
        const int parts = std::uniform_int_distribution<int>(1, 9)(rng);
        const int blocks = std::uniform_int_distribution<int>(1, 16)(rng);
        std::vector<double> cost(n);
        // Costs that drift along the rows, as a surface's do: the interleaving must
        // spread them.
        std::uniform_real_distribution<double> u(0.0, 1.0);
        for (int i = 0; i < n; ++i)
            cost[i] = (trial % 3 == 0 ? 1.0 : u(rng)) * (1.0 + 3.0 * i / std::max(n, 1));
        const std::vector<int> owner = partition_rows(cost, parts, blocks);
        ASSERT_EQ(static_cast<int>(owner.size()), n);
        const std::vector<std::vector<int>> rows = rows_of_each(owner, parts);
        ASSERT_EQ(static_cast<int>(rows.size()), parts);
        // Every row once, ascending within a process.
        std::vector<int> seen(n, 0);
        for (const std::vector<int>& r : rows) {
            EXPECT_TRUE(std::is_sorted(r.begin(), r.end()));
            for (int i : r)
                ++seen[i];
        }
        EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int k) { return k == 1; }));
        // Blocks of consecutive rows, each one process's; no process above the mean
        // by more than the costliest block.
        const double total = std::accumulate(cost.begin(), cost.end(), 0.0);
        double biggest_block = 0.0, block_cost = 0.0;
        int blocks_seen = 0;
        for (int i = 0; i < n; ++i) {
            if (i > 0 && owner[i] != owner[i - 1]) {
                biggest_block = std::max(biggest_block, block_cost);
                block_cost = 0.0;
                ++blocks_seen;
            }
            block_cost += cost[i];
        }
        biggest_block = std::max(biggest_block, block_cost);
        EXPECT_LE(blocks_seen + 1, parts * blocks) << "trial " << trial;
        const double biggest_row = n ? *std::max_element(cost.begin(), cost.end()) : 0.0;
        if (parts > 1) {  // (one process: a single run of every block)
            EXPECT_LE(biggest_block,
                      total / (parts * blocks) * 2 + 2 * biggest_row + 1e-9)
                << "blocks of nearly equal cost, trial " << trial;
        }
        for (const std::vector<int>& r : rows) {
            double load = 0.0;
            for (int i : r)
                load += cost[i];
            EXPECT_LE(load, total / parts + biggest_block + 1e-9 * total)
                << "trial " << trial;
        }
    }
    // One block a process, equal costs: contiguous ranges in rank order.
    const std::vector<double> equal(10, 1.0);
    EXPECT_EQ(partition_rows(equal, 3, 1),
              (std::vector<int>{0, 0, 0, 1, 1, 1, 1, 2, 2, 2}));
}

// A part's rows are the whole system's rows, bit for bit: each hemicube keeps its index
// (and so its rotation) whichever part computes it.
TEST(Cluster, APartsRowsAreTheWholeSystemsRows) {
    for (int p = 0; p <= 3; ++p)
        for (Method method : {Method::kCollocation, Method::kGalerkin}) {
            const Scene scene = builtin_scene("cornell");
            UniformMeshOptions mo;
            mo.degree = p;
            mo.target_elements = 120;
            const Mesh mesh = uniform_mesh(scene, mo);
            FormFactorOptions ff;
            ff.resolution = 24;
            ff.seed = 5;
            const int precision = 2 * p + 1;
            auto assemble = [&](const RowSet& part) {
                return method == Method::kGalerkin
                           ? assemble_galerkin(scene, mesh, precision, ff, {},
                                               KValues::kDouble, kSingleKBytes, part)
                           : assemble_collocation(scene, mesh, ff, {}, KValues::kDouble,
                                                  kSingleKBytes, part);
            };
            const RadiositySystem whole = assemble({});
            const int n = static_cast<int>(mesh.nodes.size());
            // Three parts of interleaved blocks.
            std::vector<double> cost(n, 1.0);
            const std::vector<std::vector<int>> parts =
                rows_of_each(partition_rows(cost, 3, 5), 3);
            std::size_t energy_points = 0;
            for (const std::vector<int>& rows : parts) {
                RowSet set;
                set.all = false;
                set.rows = rows;
                const RadiositySystem part = assemble(set);
                ASSERT_EQ(part.rows, rows);
                ASSERT_EQ(part.F.n, static_cast<int>(rows.size()));
                energy_points += part.energy_points.size();
                for (int r = 0; r < part.F.n; ++r) {
                    const int i = rows[r];
                    const auto w0 = whole.F.row_start[i], w1 = whole.F.row_start[i + 1];
                    const auto p0 = part.F.row_start[r], p1 = part.F.row_start[r + 1];
                    ASSERT_EQ(w1 - w0, p1 - p0) << "p " << p << " row " << i;
                    for (std::int64_t k = 0; k < w1 - w0; ++k) {
                        ASSERT_EQ(whole.F.col[w0 + k], part.F.col[p0 + k]);
                        ASSERT_EQ(whole.F.value(w0 + k), part.F.value(p0 + k))
                            << "p " << p << " row " << i;
                    }
                    for (int c = 0; c < 3; ++c) {
                        EXPECT_EQ(whole.E[c][i], part.E[c][r]);
                        EXPECT_EQ(whole.rho[c][i], part.rho[c][r]);
                    }
                    if (method == Method::kGalerkin) {
                        const auto a0 = whole.A.row_start[i],
                                   a1 = whole.A.row_start[i + 1];
                        const auto b0 = part.A.row_start[r];
                        ASSERT_EQ(a1 - a0, part.A.row_start[r + 1] - b0);
                        for (std::int64_t k = 0; k < a1 - a0; ++k)
                            EXPECT_EQ(whole.A.value(a0 + k), part.A.value(b0 + k));
                    }
                }
            }
            // Every energy point is held by exactly one part.
            EXPECT_EQ(energy_points, whole.energy_points.size());
        }
}

// The distributed solve against the single-process one: every degree and method, 2 and
// 3 processes. The rows are the same, so the answers differ only by where each stopped
// iterating: within a few tolerances of the largest radiosity.
TEST(Cluster, AgreesWithOneProcessToTheSolverTolerance) {
    for (const char* name : {"cornell", "fig1"})
        for (int p = 0; p <= 3; ++p)
            for (Method method : {Method::kCollocation, Method::kGalerkin}) {
                JobSpec job;
                job.scene = builtin_scene(name);
                job.target_elements = 100;
                job.degree = p;
                job.method = method;
                job.form_factors.resolution = 24;
                job.solver.tolerance = 1e-9;
                const Result one = run(job);
                for (int processes : {2, 3}) {
                    const std::vector<Result> parts = run_on(processes, job);
                    const std::string what = std::string(name) + " p " +
                                             std::to_string(p) + " " + to_string(method) +
                                             " on " + std::to_string(processes);
                    for (const Result& r : parts) {
                        ASSERT_TRUE(r.solver.converged) << what;
                        EXPECT_LT(largest_difference(one, r), 1e-7) << what;
                        // Every process ends with the same values.
                        EXPECT_EQ(largest_difference(parts[0], r), 0.0) << what;
                        ASSERT_TRUE(r.cluster) << what;
                        EXPECT_EQ(r.cluster->processes, processes);
                        EXPECT_EQ(r.counts.k_nonzeros, one.counts.k_nonzeros) << what;
                        for (int c = 0; c < 3; ++c)
                            EXPECT_NEAR(r.energy.absorbed[c], one.energy.absorbed[c],
                                        1e-7 * one.energy.emitted[c])
                                << what;
                    }
                    const ClusterReport& cr = *parts[0].cluster;
                    EXPECT_EQ(std::accumulate(cr.rows.begin(), cr.rows.end(), 0),
                              static_cast<int>(one.nodes.size()));
                    // Collocation computes each node's hemicube once in the group;
                    // Galerkin computes boundary elements twice.
                    if (method == Method::kCollocation)
                        EXPECT_EQ(parts[0].counts.hemicubes, one.counts.hemicubes);
                    else
                        EXPECT_GE(parts[0].counts.hemicubes, one.counts.hemicubes);
                }
            }
}

// Each solver on its own, and a job that asks for what one process does alone (the
// error against a reference): process 0 measures it, the others do not.
TEST(Cluster, EverySolverAndOnlyProcessZeroMeasures) {
    JobSpec job;
    job.scene = builtin_scene("cornell");
    job.target_elements = 80;
    job.degree = 2;
    job.method = Method::kGalerkin;
    job.form_factors.resolution = 20;
    job.solver.tolerance = 1e-10;
    for (SolverKind kind : {SolverKind::kGaussSeidel, SolverKind::kBiCGStab}) {
        job.solver.kind = kind;
        const Result one = run(job);
        for (const Result& r : run_on(2, job)) {
            EXPECT_EQ(r.solver.name, to_string(kind));
            EXPECT_LT(largest_difference(one, r), 1e-8) << to_string(kind);
        }
    }
    job.solver.kind = SolverKind::kMassIteration;
    EXPECT_THROW(run_on(2, job), InputError);

    job.solver.kind = SolverKind::kAuto;
    job.error.reference = ErrorSpec::Reference::kRecipe;
    job.error.recipe.mesh_type = MeshType::kUniform;
    job.error.recipe.target_elements = 150;
    job.error.recipe.resolution = 24;
    job.error.recipe.solves = 1;
    const std::vector<Result> parts = run_on(2, job);
    EXPECT_TRUE(parts[0].metrics && parts[0].metrics->error);
    EXPECT_FALSE(parts[1].metrics);
    const Result one = run(job);
    ASSERT_TRUE(one.metrics && one.metrics->error);
}

// The closed furnace, B = E/(1 − ρ) exactly wherever the rows sum to 1: the group keeps
// it for every degree.
TEST(Cluster, FurnaceStaysExact) {
    for (int p = 0; p <= 3; ++p) {
        JobSpec job;
        job.scene = test::furnace(0.7);
        job.target_elements = 60;
        job.degree = p;
        job.form_factors.resolution = 16;
        job.solver.tolerance = 1e-12;
        for (const Result& r : run_on(3, job))
            for (const NodeResult& n : r.nodes)
                EXPECT_NEAR(n.radiosity[0], 1.0 / 0.3, 1e-9 / 0.3) << "p " << p;
    }
}

// The residual indicator split over the group: each element's η² is one process's,
// bit for bit what one process computes; the counts and the undershoot the same.
TEST(Cluster, IndicatorIsTheOneProcessIndicator) {
    for (int p : {1, 2}) {
        JobSpec job;
        job.scene = builtin_scene("cornell");
        job.target_elements = 90;
        job.degree = p;
        job.form_factors.resolution = 20;
        const Result solved = run(job);
        FormFactorOptions ff = job.form_factors;
        ff.seed = 3;
        for (int points : {1, 3}) {
            const ElementIndicator one =
                residual_indicator(job.scene, solved.mesh, solved.nodes, ff, points, 1);
            ThreadGroup group(3);
            const std::vector<ElementIndicator> parts =
                group.run([&](ThreadGroup::Member& m) {
                    return residual_indicator(job.scene, solved.mesh, solved.nodes, ff,
                                              points, 1, {}, &m);
                });
            for (const ElementIndicator& ind : parts) {
                ASSERT_EQ(ind.eta2.size(), one.eta2.size());
                for (std::size_t e = 0; e < one.eta2.size(); ++e)
                    ASSERT_EQ(ind.eta2[e], one.eta2[e]) << "p " << p << " element " << e;
                EXPECT_EQ(ind.hemicubes, one.hemicubes);
                EXPECT_NEAR(ind.reconstructed2, one.reconstructed2,
                            1e-12 * one.reconstructed2);
                EXPECT_EQ(ind.largest, one.largest);
                EXPECT_EQ(ind.undershoot.points, one.undershoot.points);
                EXPECT_EQ(ind.undershoot.negative, one.undershoot.negative);
                EXPECT_EQ(ind.undershoot.lowest, one.undershoot.lowest);
                EXPECT_EQ(ind.undershoot.surface, one.undershoot.surface);
            }
        }
    }
}

// An adaptive job: the rounds' decisions are process 0's, and the meshes and the
// answer the same as on one process.
TEST(Cluster, AdaptiveRoundsAgree) {
    JobSpec job;
    job.scene = builtin_scene("fig1");
    job.mesh_type = MeshType::kAdaptive;
    job.adaptive.start = MeshType::kUniform;
    job.adaptive.max_rounds = 3;
    job.target_elements = 60;
    job.degree = 1;
    job.form_factors.resolution = 20;
    job.solver.tolerance = 1e-10;
    const Result one = run(job);
    for (const Result& r : run_on(2, job)) {
        ASSERT_TRUE(r.adaptive);
        ASSERT_EQ(r.adaptive->rounds.size(), one.adaptive->rounds.size());
        for (std::size_t k = 0; k < r.adaptive->rounds.size(); ++k)
            EXPECT_EQ(r.adaptive->rounds[k].nodes, one.adaptive->rounds[k].nodes);
        EXPECT_EQ(r.adaptive->stop, one.adaptive->stop);
        EXPECT_LT(largest_difference(one, r), 1e-8);
    }
}

}  // namespace
}  // namespace femrad
