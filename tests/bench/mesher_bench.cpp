// Mesher throughput: elements per second at degree 3 (target ≥ 10⁶ elements/s), for
// meshes of about 10⁴ and 10⁶ elements, adjacency included.
#include <femrad/discontinuity.hpp>
#include <femrad/mesher.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace {

void BM_UniformMeshDegree3(benchmark::State& state, const char* scene_name) {
    const femrad::Scene scene = femrad::builtin_scene(scene_name);
    femrad::UniformMeshOptions options;
    options.degree = 3;
    options.target_elements = state.range(0);
    std::int64_t elements = 0;
    for (auto _ : state) {
        const femrad::Mesh mesh = femrad::uniform_mesh(scene, options);
        elements += static_cast<std::int64_t>(mesh.elements.size());
        benchmark::DoNotOptimize(mesh.nodes.data());
    }
    state.counters["elements"] = static_cast<double>(elements) / state.iterations();
    state.counters["elements_per_s"] =
        benchmark::Counter(static_cast<double>(elements), benchmark::Counter::kIsRate);
}

BENCHMARK_CAPTURE(BM_UniformMeshDegree3, plates, "plates")
    ->Arg(10'000)
    ->Arg(1'000'000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_UniformMeshDegree3, cornell, "cornell")
    ->Arg(10'000)
    ->Arg(1'000'000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Ear clipping of one star-shaped polygon of n vertices (radii uniform in [0.5, 1] at
// evenly spaced angles): the time a request spends on a scene's largest polygon.
void BM_TriangulateStar(benchmark::State& state) {
    const int n = static_cast<int>(state.range(0));
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> radius(0.5, 1.0);
    std::vector<femrad::Vec3> v;
    for (int i = 0; i < n; ++i) {
        const double a = 2.0 * std::numbers::pi * i / n, r = radius(rng);
        v.push_back({r * std::cos(a), r * std::sin(a), 0.0});
    }
    for (auto _ : state)
        benchmark::DoNotOptimize(femrad::triangulate_polygon(v, {0.0, 0.0, 1.0}).data());
    state.counters["vertices"] = n;
}

BENCHMARK(BM_TriangulateStar)->Arg(2'000)->Arg(8'000)->Unit(benchmark::kMillisecond);

// The discontinuity mesher at the default edge length (0.1 × the scene's diagonal):
// segments, triangulation and nodes (target < 2 s per scene).
void BM_DiscontinuityMesh(benchmark::State& state, const char* scene_name) {
    const femrad::Scene scene = femrad::builtin_scene(scene_name);
    femrad::DiscontinuityOptions options;
    options.degree = static_cast<int>(state.range(0));
    std::int64_t elements = 0, nodes = 0, segments = 0;
    for (auto _ : state) {
        const femrad::Mesh mesh = femrad::discontinuity_mesh(scene, options);
        elements = static_cast<std::int64_t>(mesh.elements.size());
        nodes = static_cast<std::int64_t>(mesh.nodes.size());
        segments = static_cast<std::int64_t>(mesh.discontinuity->segments.size());
        benchmark::DoNotOptimize(mesh.nodes.data());
    }
    state.counters["elements"] = static_cast<double>(elements);
    state.counters["nodes"] = static_cast<double>(nodes);
    state.counters["segments"] = static_cast<double>(segments);
}

BENCHMARK_CAPTURE(BM_DiscontinuityMesh, fig1, "fig1")
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_DiscontinuityMesh, cornell, "cornell")
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
