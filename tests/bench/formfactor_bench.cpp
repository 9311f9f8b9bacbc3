// Hemicube throughput: hemicubes per second for N ∈ {50, 100, 314} on `cornell` and
// `fig1` meshed to about 10³ and 10⁴ elements, degree 0 and 3, on 1 and 2 threads.
// Targets: ≥ 1,000 hemicubes/s per core at N = 100 with 10³ elements, and ≥ 1.8× from
// 1 to 2 threads.
//
// The ray caster in the same grid at N = 100 (raycast:1), for its speed-up from 1 to 2
// threads. The two kernels against the element count (BM_Kernels): the Cornell box at
// 10³ to 10⁶ elements, N = 50 and 100, one thread. Target: the ray caster's log–log
// slope of time per hemicube against elements at most 0.2 (docs/performance.md).
#include <femrad/formfactor.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/mesher.hpp>

#include <benchmark/benchmark.h>

#include <chrono>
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
    o.hemicube_kernel = state.range(4) ? femrad::HemicubeKernel::kRaycast
                                       : femrad::HemicubeKernel::kRaster;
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
                    for (int raycast : {0, 1})
                        if (!raycast || N == 100)
                            b->Args({N, elements, degree, threads, raycast});
    b->ArgNames({"N", "elements", "degree", "threads", "raycast"});
    b->Unit(benchmark::kMillisecond);
    b->UseRealTime();
}

// One kernel alone: hemicubes rendered and their samples visited (ΔF summed), on one
// thread, with the scene (and the ray caster's BVH) built before the clock starts; the
// BVH's build time is reported as a counter. Args: N, elements, raycast (0/1).
void BM_Kernels(benchmark::State& state) {
    const int N = static_cast<int>(state.range(0));
    const bool raycast = state.range(2) != 0;
    const femrad::Mesh& mesh =
        cached_mesh("cornell", 0, static_cast<int>(state.range(1)));
    const std::vector<femrad::FormFactorPoint> points = femrad::node_points(mesh);
    const auto t0 = std::chrono::steady_clock::now();
    const femrad::HemicubeScene scene(mesh, raycast ? femrad::HemicubeKernel::kRaycast
                                                    : femrad::HemicubeKernel::kRaster);
    const double build_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    femrad::Hemicube cube(scene,
                          femrad::hemicube_cells(N, femrad::CellFormFactors::kExact));
    const size_t stride = std::max<size_t>(1, points.size() / 97);
    size_t i = 0;
    std::int64_t hemicubes = 0;
    double seen = 0.0;
    for (auto _ : state) {
        const femrad::FormFactorPoint& pt = points[i];
        i = (i + stride) % points.size();
        const int home = pt.element;
        cube.render(femrad::hemicube_eye(mesh, home, pt.position),
                    mesh.surface_normals[mesh.elements[home].surface],
                    femrad::hemicube_rotation(1, i), scene.items[home].plane_group);
        cube.for_each_sample(
            [&](const femrad::HemicubeSample& smp) { seen += smp.delta_form_factor; });
        ++hemicubes;
    }
    benchmark::DoNotOptimize(seen);
    state.counters["elements"] = static_cast<double>(mesh.elements.size());
    state.counters["bvh_build_s"] = raycast ? build_s : 0.0;
    state.counters["hemicubes_per_s"] =
        benchmark::Counter(static_cast<double>(hemicubes), benchmark::Counter::kIsRate);
}

void KernelGrid(benchmark::internal::Benchmark* b) {
    for (int N : {50, 100})
        for (int elements : {1000, 10000, 100000, 1000000})
            for (int raycast : {0, 1})
                b->Args({N, elements, raycast});
    b->ArgNames({"N", "elements", "raycast"});
    b->Unit(benchmark::kMillisecond);
    b->UseRealTime();
    b->MinTime(1.0);
}

BENCHMARK_CAPTURE(BM_Hemicubes, cornell, "cornell")->Apply(Grid);
BENCHMARK(BM_Kernels)->Apply(KernelGrid);
BENCHMARK_CAPTURE(BM_Hemicubes, fig1, "fig1")->Apply(Grid);

}  // namespace
