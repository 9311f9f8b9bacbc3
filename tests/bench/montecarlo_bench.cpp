// The Monte Carlo ground truth's speed (femrad/montecarlo.hpp): paths per second on the
// built-in scenes and on a subdivided Cornell box (the path tracer sees the scene's
// polygons, so a finer scene is one with more polygons), by thread count.
#include <femrad/mesher.hpp>
#include <femrad/montecarlo.hpp>

#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

namespace {

// A scene whose every polygon is a triangle of a uniform mesh of about `triangles`
// elements: the same geometry as `name` with more polygons for the BVH.
const femrad::Scene& scene_of(const char* name, int triangles) {
    static std::map<std::pair<std::string, int>, std::unique_ptr<femrad::Scene>> cache;
    auto& slot = cache[{name, triangles}];
    if (!slot) {
        const femrad::Scene base = femrad::builtin_scene(name);
        if (triangles == 0) {
            slot = std::make_unique<femrad::Scene>(base);
        } else {
            femrad::UniformMeshOptions o;
            o.degree = 0;
            o.target_elements = triangles;
            const femrad::Mesh mesh = femrad::uniform_mesh(base, o);
            femrad::Scene s;
            s.name = base.name;
            for (const femrad::Element& e : mesh.elements) {
                femrad::Surface f = base.surfaces[e.surface];
                f.vertices = {e.vertices[0], e.vertices[1], e.vertices[2]};
                s.surfaces.push_back(std::move(f));
            }
            slot = std::make_unique<femrad::Scene>(std::move(s));
        }
    }
    return *slot;
}

// Args: triangles (0: the scene's own polygons), threads.
void BM_MonteCarloPaths(benchmark::State& state, const char* name) {
    const femrad::Scene& scene = scene_of(name, static_cast<int>(state.range(0)));
    const femrad::MonteCarloScene mc(scene);  // the BVH is set-up, not timed
    const auto points = mc.area_samples(256, 1);
    femrad::MonteCarloOptions o;
    o.samples = 256;
    o.threads = static_cast<int>(state.range(1));
    femrad::CancelToken cancel;
    std::int64_t paths = 0, rays = 0;
    double vertices = 0.0;
    for (auto _ : state) {
        femrad::MonteCarloStats stats;
        const auto est = mc.estimate(points, o, cancel, &stats);
        benchmark::DoNotOptimize(est.data());
        paths += stats.paths;
        rays += stats.rays;
        vertices = stats.mean_path_vertices;
    }
    state.counters["surfaces"] = static_cast<double>(scene.surfaces.size());
    state.counters["paths_per_s"] =
        benchmark::Counter(static_cast<double>(paths), benchmark::Counter::kIsRate);
    state.counters["rays_per_s"] =
        benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
    state.counters["vertices_per_path"] = vertices;
}

void Grid(benchmark::internal::Benchmark* b) {
    for (int triangles : {0, 10000, 100000})
        for (int threads : {1, 2})
            b->Args({triangles, threads});
    b->ArgNames({"triangles", "threads"});
    b->Unit(benchmark::kMillisecond);
    b->UseRealTime();
}

BENCHMARK_CAPTURE(BM_MonteCarloPaths, fig1, "fig1")->Apply(Grid);
BENCHMARK_CAPTURE(BM_MonteCarloPaths, cornell, "cornell")->Apply(Grid);

}  // namespace
