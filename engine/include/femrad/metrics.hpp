// femrad — measuring a solution: the RMS reconstruction error against a reference
// [TM93, EQ 10, §5.1], reference solutions, and the residual estimate [TM93, EQ 4],
// which needs no reference.
//
// EQ 10 samples every surface on its own at one world-space spacing and compares the
// reconstructions B̃ (never nodal values: collocation nodes superconverge), over all
// samples of all surfaces:
//     e = sqrt( (1/n) Σ_p (B_ref(p) − B_test(p))² ).
// The paper does not say how it normalised B, so e is reported both absolute and
// relative to the RMS of B_ref, per channel and for the luminance.
#pragma once

#include <femrad/job.hpp>
#include <femrad/mesh.hpp>
#include <femrad/scene.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace femrad {

struct SurfaceSample {
    int surface = -1;
    Vec3 position{0.0};
};

// The sample points of EQ 10: on each surface polygon, a square grid of the given
// spacing in the polygon's plane (u along its first edge, v = n × u, from the corner
// of its bounding box); centred takes each cell's centre, jittered one uniformly
// random point per cell (from `seed`). A point counts when it lies inside the polygon.
// Every sample so stands for spacing² of area, as every pixel of the paper's
// equal-distance renders did.
std::vector<SurfaceSample> surface_samples(const Scene& scene,
                                           const SampleOptions& options);

// The spacing a SampleOptions with spacing 0 stands for: 1 % of the scene's bounding-box
// diagonal.
double sample_spacing(const Scene& scene, const SampleOptions& options);

// Refuses, without making the samples, a spacing surface_samples would refuse for its
// count: more than 2e8 grid cells on a surface (InputError at
// JobField::kSampleSpacing). check() runs it, so a job is refused before it is solved,
// not after. A given spacing is positive and finite (check_parameters).
void check_sampling(const Scene& scene, const SampleOptions& options);

// A radiosity field: B at a point of a surface, nullopt where it is not defined.
using Field = std::function<std::optional<Rgb>(int surface, const Vec3& x)>;

// B̃ of a solution [TM93, EQ 1], located element by element (femrad::SurfaceLocator).
// The field keeps its own copy of what it needs; `mesh` and `nodes` may go.
Field mesh_field(const Mesh& mesh, const std::vector<NodeResult>& nodes);

struct SurfaceError {
    int surface = -1;
    std::string name;
    std::int64_t samples = 0;
    Rgb rms_abs{};
    double rms_abs_luminance = 0.0;
    double rms_rel_luminance = 0.0;  // relative to this surface's reference RMS
};

struct ErrorMetrics {
    double spacing = 0.0;
    SamplePattern pattern = SamplePattern::kCentred;
    std::int64_t samples = 0;  // compared
    std::int64_t skipped = 0;  // where either field is undefined
    Rgb rms_abs{};
    double rms_abs_luminance = 0.0;
    Rgb rms_ref{};  // RMS of the reference itself
    double rms_ref_luminance = 0.0;
    Rgb rms_rel{};  // rms_abs / rms_ref (0 where the reference is zero)
    double rms_rel_luminance = 0.0;
    // The largest |B_ref − B_test| of any channel, and where.
    double max_abs = 0.0;
    int max_channel = 0;
    int max_surface = -1;
    std::string max_surface_name;
    Vec3 max_position{0.0};
    std::vector<SurfaceError> surfaces;
};

// EQ 10 between two fields over `samples`.
ErrorMetrics compare(const Scene& scene, const std::vector<SurfaceSample>& samples,
                     const Field& test, const Field& reference);

// A reference solution [TM93, §5.1]: the mean of several solves of one recipe with
// different seeds (random hemicube rotations), and each solve, so that their spread
// can be measured at any sampling.
struct Reference {
    ReferenceRecipe recipe;
    std::string mesh_type = "uniform";
    Mesh mesh;
    std::vector<NodeResult> mean;
    std::vector<std::vector<Rgb>> solves;  // nodal B of each solve
    double seconds = 0.0;                  // to compute it (not to load it)
};

// Solves the recipe's jobs on `scene` and averages them. Progress reports each solve's
// phases; cancellation stops it. `threads` is the form-factor thread count of the job
// that asks (0: every hardware thread); the reference does not depend on it.
Reference compute_reference(const Scene& scene, const ReferenceRecipe& recipe,
                            ProgressSink& progress, const CancelToken& cancel,
                            int threads = 0);

// The jobs a recipe stands for (solve k uses seed recipe.seed + k), on `threads`
// form-factor threads: the one definition of a reference solve, for computing it and
// for estimating its cost (femrad::estimate).
JobSpec reference_job(const Scene& scene, const ReferenceRecipe& recipe, int solve,
                      int threads = 0);

// The reference's own uncertainty at the samples: spread = the RMS over solves k of
// e(B_k, B_mean), and the standard error of the mean, spread / sqrt(K − 1) (null for
// K = 1). Errors below it cannot be told apart.
struct ReferenceUncertainty {
    Rgb spread_abs{};
    double spread_abs_luminance = 0.0;
    std::optional<double> uncertainty_abs_luminance;
    std::optional<double> uncertainty_rel_luminance;
    std::optional<Rgb> uncertainty_abs;
};
ReferenceUncertainty reference_uncertainty(const Scene& scene, const Reference& reference,
                                           const std::vector<SurfaceSample>& samples);

struct MonteCarloReference;

// Where a solve gets its references from: computed afresh, or from a cache.
class ReferenceSource {
  public:
    virtual ~ReferenceSource() = default;
    // The reference for (scene, recipe); `origin` is set to how it was obtained
    // ("computed", "hit"). A reference that is computed runs on `threads` form-factor
    // threads (the asking job's; 0: every hardware thread).
    virtual std::shared_ptr<const Reference> get(const Scene& scene,
                                                 const ReferenceRecipe& recipe,
                                                 ProgressSink& progress,
                                                 const CancelToken& cancel,
                                                 std::string& origin, int threads) = 0;
    // The Monte Carlo estimates for (scene, spec) (femrad/montecarlo.hpp), computed on
    // `threads` threads unless the source has them; `origin` as for get(). By default,
    // computed (compute_monte_carlo_reference).
    virtual std::shared_ptr<const MonteCarloReference> get_monte_carlo(
        const Scene& scene, const MonteCarloSpec& spec, const CancelToken& cancel,
        std::string& origin, int threads);
};

// Computes every reference (no cache).
class ComputeReferences : public ReferenceSource {
  public:
    std::shared_ptr<const Reference> get(const Scene& scene,
                                         const ReferenceRecipe& recipe,
                                         ProgressSink& progress,
                                         const CancelToken& cancel, std::string& origin,
                                         int threads) override;
};

// The residual r(x) = B̃(x) − E(x) − ρ(x) ∫_S G(x,y) B̃(y) dA_y [TM93, EQ 4] at random
// points, area-uniform over the mesh, with a hemicube of its own resolution: an
// error estimate that needs no reference.
//
// Its signed mean is the area mean of B̃ minus that of the light it gathers, so it
// measures a bias that the RMS cannot tell from scatter: collocation at degree 1 makes
// B̃ the interpolant of nodal values, whose surface integral is the nodal (trapezoidal)
// rule of the gathered light, below it wherever that light is peaked (a light in the
// ceiling of a room: docs/metrics.md, "Bias"). The reflected light B̃ − E is then low
// by at least −mean_rel (interreflection amplifies it).
struct ResidualEstimate {
    int points = 0;
    int resolution = 0;
    Rgb rms_abs{};
    double rms_abs_luminance = 0.0;
    double rms_rel_luminance = 0.0;  // relative to the RMS of B̃ at the points
    Rgb mean_abs{};                  // signed mean of r per channel
    double mean_abs_luminance = 0.0;
    double mean_rel_luminance = 0.0;  // relative to the mean of B̃ − E at the points
    double mean_rel_stderr = 0.0;     // standard error of mean_rel_luminance
};

// A warning when the residual's mean says the solution is biased: |mean_rel| above 1 %
// and above 4 standard errors (about JobField::kMethod); "" otherwise.
std::string residual_bias_warning(const ResidualEstimate& r);
ResidualEstimate residual_estimate(const Scene& scene, const Mesh& mesh,
                                   const std::vector<NodeResult>& nodes, int points,
                                   int resolution, std::uint64_t seed, int threads,
                                   const CancelToken& cancel);

}  // namespace femrad
