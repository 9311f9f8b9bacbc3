// Whole jobs: `fig1` at degree 2 with about 2,300 nodes and a 100 × 100 × 50 hemicube
// (the paper's Figure 1 configuration [TM93, §5.2]), by collocation and by Galerkin at
// precision 4. Target for collocation: under 2 s wall on the 2-core build machine.
#include <femrad/job.hpp>

#include <benchmark/benchmark.h>

#include <sys/resource.h>

namespace {

// Runs `job` once per benchmark iteration and reports the last result's size, memory
// and phase times as counters.
femrad::Result run_job(benchmark::State& state, const femrad::JobSpec& job) {
    femrad::ProgressSink sink;
    femrad::Result last;
    for (auto _ : state) {
        femrad::CancelToken cancel;
        last = femrad::solve(job, sink, cancel);
        benchmark::DoNotOptimize(last.nodes.data());
    }
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    state.counters["nodes"] = static_cast<double>(last.counts.nodes);
    state.counters["hemicubes"] = static_cast<double>(last.counts.hemicubes);
    state.counters["k_MB"] = static_cast<double>(last.counts.k_bytes) / 1e6;
    state.counters["peak_rss_MB"] = static_cast<double>(usage.ru_maxrss) / 1e3;
    state.counters["form_factors_s"] = last.timings.form_factors_s;
    state.counters["solve_s"] = last.timings.solve_s;
    state.counters["iterations"] = last.solver.iterations;
    return last;
}

void BM_Fig1Degree2(benchmark::State& state, femrad::Method method) {
    femrad::JobSpec job;
    job.scene = femrad::builtin_scene("fig1");
    job.degree = 2;
    job.max_edge = 0.18;  // 918 elements, 2,151 nodes
    job.method = method;
    job.precision = method == femrad::Method::kGalerkin ? 4 : 0;
    job.form_factors.resolution = 100;
    run_job(state, job);
}

BENCHMARK_CAPTURE(BM_Fig1Degree2, collocation, femrad::Method::kCollocation)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(3);
BENCHMARK_CAPTURE(BM_Fig1Degree2, galerkin_p4, femrad::Method::kGalerkin)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(2);

// A 10,000-node collocation job must fit in 2 GB: cornell at degree 2, h = 45 mm
// (10,072 nodes), N = 100. Prints K's bytes and the process's peak resident memory.
void BM_Cornell10kNodes(benchmark::State& state) {
    femrad::JobSpec job;
    job.scene = femrad::builtin_scene("cornell");
    job.degree = 2;
    job.max_edge = 45.0;
    job.form_factors.resolution = 100;
    run_job(state, job);
}
BENCHMARK(BM_Cornell10kNodes)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

// Solver comparison as ρ → 1: every surface of fig1 but the light at reflectance ρ,
// degree 1 (596 nodes), N = 50, tolerance 1e-9. Args: ρ in thousandths, solver kind.
void BM_SolverNearRhoOne(benchmark::State& state) {
    femrad::JobSpec job;
    job.scene = femrad::builtin_scene("fig1");
    const double rho = static_cast<double>(state.range(0)) / 1000.0;
    for (femrad::Surface& s : job.scene.surfaces)
        if (s.name != "light")
            s.reflectance = {rho, rho, rho};
    job.degree = 1;
    job.max_edge = 0.2;
    job.form_factors.resolution = 50;
    job.solver.kind = static_cast<femrad::SolverKind>(state.range(1));
    job.solver.tolerance = 1e-9;
    job.solver.max_iterations = 100000;
    const femrad::Result last = run_job(state, job);
    state.SetLabel(last.solver.name + (last.solver.converged ? "" : " (not converged)"));
}
BENCHMARK(BM_SolverNearRhoOne)
    ->ArgsProduct({{900, 990, 999},
                   {static_cast<int>(femrad::SolverKind::kGaussSeidel),
                    static_cast<int>(femrad::SolverKind::kMassIteration),
                    static_cast<int>(femrad::SolverKind::kBiCGStab)}})
    ->ArgNames({"rho_milli", "kind"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
