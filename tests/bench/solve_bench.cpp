// Whole jobs: `fig1` at degree 2 with about 2,300 nodes and a 100 × 100 × 50 hemicube
// (the paper's Figure 1 configuration [TM93, §5.2]), by collocation and by Galerkin at
// precision 4. Target for collocation: under 2 s wall on the 2-core build machine.
#include <femrad/job.hpp>

#include <benchmark/benchmark.h>

#include <sys/resource.h>

namespace {

void BM_Fig1Degree2(benchmark::State& state, femrad::Method method) {
    femrad::JobSpec job;
    job.scene = femrad::builtin_scene("fig1");
    job.degree = 2;
    job.max_edge = 0.18;  // 918 elements, 2,151 nodes
    job.method = method;
    job.precision = method == femrad::Method::kGalerkin ? 4 : 0;
    job.form_factors.resolution = 100;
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
}

BENCHMARK_CAPTURE(BM_Fig1Degree2, collocation, femrad::Method::kCollocation)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(3);
BENCHMARK_CAPTURE(BM_Fig1Degree2, galerkin_p4, femrad::Method::kGalerkin)
    ->Unit(benchmark::kSecond)
    ->UseRealTime()
    ->Iterations(2);

}  // namespace
