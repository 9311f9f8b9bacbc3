// femrad — an independent ground truth: radiosity at points by Monte Carlo path tracing,
// and EQ 10 measured against it.
//
// The estimator solves the same scene model as the finite elements (one-sided planar
// Lambertian polygons, constant E and ρ per surface) without discretising anything:
//     B(x) = E(x) + ρ(x) Γ(x),   Γ(x) = ∫_Ω B(y(x, ω)) cos θ_x / π dω,
// the rendering equation for radiance B/π [Kaj86] written in radiosity ([TM93, EQ 1]).
// Γ is estimated by paths that gather light at every vertex from the emitters
// (next-event estimation) and from the surfaces they hit (cosine-weighted directions),
// the two combined by multiple importance sampling with the power heuristic [VG95], and
// ended by Russian roulette without bias [AK90]. Rays are cast by
// Embree [Wal14] through the scene's own polygons, triangulated (exact geometry, not a
// mesh). docs/metrics.md, "Monte Carlo ground truth".
#pragma once

#include <femrad/job.hpp>
#include <femrad/metrics.hpp>
#include <femrad/scene.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace femrad {

// The scene as the path tracer sees it: its polygons triangulated into an Embree BVH in
// the scene's centred, size-normalised frame (so any scale and position keeps the
// floats' relative precision), each triangle knowing its surface and plane group.
class MonteCarloScene {
  public:
    // The scene is validated (femrad::validate; InputError at its first fault).
    explicit MonteCarloScene(const Scene& scene);
    ~MonteCarloScene();
    MonteCarloScene(const MonteCarloScene&) = delete;
    MonteCarloScene& operator=(const MonteCarloScene&) = delete;

    const Scene& scene() const;

    // The surface a probe point lies on: the front of a surface whose plane is within
    // 1e-6 of the scene's size of the position, with the normal within 25° of the
    // surface's. Throws InputError("points", "/points/<i>/...", reason) naming the
    // point `index` when there is none.
    SurfaceSample locate(const ProbePoint& point, int index) const;
    std::vector<SurfaceSample> locate(const std::vector<ProbePoint>& points) const;

    // B at each sample (surface and a position on its plane), by `options`. Cancelled
    // when `cancel` is set. Deterministic for a seed.
    std::vector<PointEstimate> estimate(const std::vector<SurfaceSample>& points,
                                        const MonteCarloOptions& options,
                                        const CancelToken& cancel,
                                        MonteCarloStats* stats = nullptr) const;

    // `n` points area-uniform over every surface (surfaces chosen in proportion to
    // their area, then uniform on one of their triangles chosen by area), from `seed`.
    std::vector<SurfaceSample> area_samples(int n, std::uint64_t seed) const;

    struct Impl;

  private:
    std::unique_ptr<Impl> m_impl;
};

// EQ 10 against Monte Carlo (ErrorSpec::monte_carlo, femrad/job.hpp): at n area-uniform
// random points p, d_p = B̃(p) − B̂(p), with B̂ the estimate and σ_p² the variance of its
// mean. E[d_p²] = (B̃ − B)² + σ_p², so
//     e² = (1/n) Σ_p (d_p² − σ_p²)
// is unbiased for the squared RMS error over the surfaces: a perfect solution scores 0
// in expectation. Its standard error, from the scatter of d_p² − σ_p² over the points,
// holds both the estimator's noise and the choice of points. e is reported as
// sqrt(max(0, e²)), relative to the RMS of B over the same points (σ² also taken out).
// The estimates at a spec's points: a job's Monte Carlo reference, cacheable by
// (scene, spec).
struct MonteCarloReference {
    MonteCarloSpec spec;
    std::vector<SurfaceSample> points;
    std::vector<PointEstimate> estimates;
    MonteCarloStats stats;
};
MonteCarloReference compute_monte_carlo_reference(const Scene& scene,
                                                  const MonteCarloSpec& spec,
                                                  const CancelToken& cancel,
                                                  int threads = 0);

struct MonteCarloChannelError {
    double rms_abs = 0.0;          // sqrt(max(0, e²))
    double rms_abs_squared = 0.0;  // e² itself (may be < 0 by noise)
    double stderr_squared = 0.0;   // standard error of e²
    double rms_ref = 0.0;          // RMS of B (σ² taken out)
    double noise = 0.0;            // sqrt of the mean σ_p²: the estimator's own noise
};

// EQ 10 against Monte Carlo on one surface (its share of the points).
struct MonteCarloSurfaceError {
    int surface = -1;
    std::string name;
    int points = 0;
    double rms_abs_luminance = 0.0;  // σ² taken out, as the whole's
    double rms_ref_luminance = 0.0;
    double rms_rel_luminance = 0.0;
    double uncertainty_rel_luminance = 0.0;  // half-width of the 95 % interval
};

struct MonteCarloError {
    int points = 0;
    std::int64_t skipped = 0;  // points where B̃ is undefined
    std::int64_t paths = 0;
    double mean_samples = 0.0;
    double seconds = 0.0;  // to compute the reference (not to load it)
    std::string origin = "computed";
    MonteCarloChannelError channel[3];
    MonteCarloChannelError luminance;
    double rms_rel_luminance = 0.0;  // luminance.rms_abs / luminance.rms_ref
    // Half-width of the 95 % interval of the relative error, from stderr_squared: the
    // error cannot be told apart from zero when rms_rel_luminance is below it.
    double uncertainty_rel_luminance = 0.0;
    // The largest |d_p| − 2σ_p (luminance), and where: a place to look at.
    double max_abs_luminance = 0.0;
    int max_surface = -1;
    Vec3 max_position{0.0};
    std::vector<MonteCarloSurfaceError> surfaces;  // those with points, by index
};

MonteCarloError compare_monte_carlo(const MonteCarloReference& reference,
                                    const Field& test, const Scene& scene);

// The Monte Carlo estimates at probe points of a scene, without solving it (`femrad
// probe --monte-carlo`): each point located (InputError("points", ...) for one on no
// surface), then estimated by `options` (refused at the kProbe* fields). The result's
// finite-element radiosity is left empty (nullopt).
ProbeResult probe_monte_carlo(const Scene& scene, const std::vector<ProbePoint>& points,
                              const MonteCarloOptions& options,
                              const CancelToken& cancel);

}  // namespace femrad
