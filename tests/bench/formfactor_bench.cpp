// Hemicube throughput: hemicubes per second for N ∈ {50, 100, 314} on `cornell` and
// `fig1` meshed to about 10³ and 10⁴ elements, degree 0 and 3, on 1 and 2 threads.
// Targets: ≥ 1,000 hemicubes/s per core at N = 100 with 10³ elements, and ≥ 1.8× from
// 1 to 2 threads.
#include <femrad/formfactor.hpp>
#include <femrad/mesher.hpp>

#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

namespace {

const femrad::Mesh& cached_mesh(const std::string& scene, int degree, int elements) {
    static std::map<std::tuple<std::string, int, int>, std::unique_ptr<femrad::Mesh>>
        cache;
    auto& slot = cache[{scene, degree, elements}];
    if (!slot) {
        femrad::UniformMeshOptions o;
        o.degree = degree;
        o.target_elements = elements;
        slot = std::make_unique<femrad::Mesh>(
            femrad::uniform_mesh(femrad::builtin_scene(scene), o));
    }
    return *slot;
}

// Args: resolution N, target elements, degree, threads.
void BM_Hemicubes(benchmark::State& state, const char* scene) {
    const int N = static_cast<int>(state.range(0));
    const int degree = static_cast<int>(state.range(2));
    const femrad::Mesh& mesh =
        cached_mesh(scene, degree, static_cast<int>(state.range(1)));
    std::vector<femrad::FormFactorPoint> points = femrad::node_points(mesh);
    // A fixed, spread-out subset of the nodes: every k-th, 64 points at most.
    const size_t want = 64, stride = std::max<size_t>(1, points.size() / want);
    std::vector<femrad::FormFactorPoint> subset;
    for (size_t i = 0; i < points.size() && subset.size() < want; i += stride)
        subset.push_back(points[i]);
    femrad::FormFactorOptions o;
    o.resolution = N;
    o.threads = static_cast<int>(state.range(3));
    femrad::hemicube_cells(N, o.cells);  // the cached cell table is set-up, not timed
    std::int64_t hemicubes = 0;
    for (auto _ : state) {
        const auto rows = femrad::form_factor_rows(mesh, subset, o);
        benchmark::DoNotOptimize(rows.basis.data());
        hemicubes += static_cast<std::int64_t>(subset.size());
    }
    state.counters["elements"] = static_cast<double>(mesh.elements.size());
    state.counters["hemicubes_per_s"] =
        benchmark::Counter(static_cast<double>(hemicubes), benchmark::Counter::kIsRate);
}

void Grid(benchmark::internal::Benchmark* b) {
    for (int N : {50, 100, 314})
        for (int elements : {1000, 10000})
            for (int degree : {0, 3})
                for (int threads : {1, 2})
                    b->Args({N, elements, degree, threads});
    b->ArgNames({"N", "elements", "degree", "threads"});
    b->Unit(benchmark::kMillisecond);
    b->UseRealTime();
}

BENCHMARK_CAPTURE(BM_Hemicubes, cornell, "cornell")->Apply(Grid);
BENCHMARK_CAPTURE(BM_Hemicubes, fig1, "fig1")->Apply(Grid);

}  // namespace
