// femrad — a radiosity job and its result: the engine's entry point, solve().
//
// JobSpec ─► mesh ─► form factors (hemicubes) ─► assembly (A, E, K) ─► solver ─► Result
// [TM93, §4]. The service turns JSON into a JobSpec and the Result back into JSON;
// the engine knows neither.
#pragma once

#include <femrad/cluster.hpp>
#include <femrad/formfactor.hpp>
#include <femrad/job_field.hpp>
#include <femrad/mesh.hpp>
#include <femrad/mesher.hpp>
#include <femrad/radiosity.hpp>
#include <femrad/scene.hpp>
#include <femrad/solver.hpp>

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace femrad {

enum class Method {
    kCollocation,  // W_i = δ(x − x_i) [TM93, EQ 7]
    kGalerkin,     // W_i = N_i [TM93, EQ 8–9]
};

enum class MeshType {
    kUniform,        // femrad/mesher.hpp
    kDiscontinuity,  // femrad/discontinuity.hpp
    kAdaptive,       // a start mesh of either kind, refined where the residual is
                     // large (femrad/adaptive.hpp, AdaptiveOptions)
};

// Adaptive refinement (femrad/adaptive.hpp): solve on the start mesh, estimate each
// element's share of the EQ 4 residual, refine the elements that hold `fraction` of it
// (Dörfler marking) by conforming longest-edge bisection, solve again from the last
// solution, until the residual's area RMS relative to B̃'s is at most target_error, the
// next mesh would pass max_nodes, max_rounds solves are done or time_budget seconds are
// spent. The start mesh is the job's max_edge or target_elements, of type `start`.
struct AdaptiveOptions {
    MeshType start = MeshType::kDiscontinuity;
    double target_error = 0.01;
    std::int64_t max_nodes = 20'000;
    int max_rounds = 8;
    double fraction = 0.5;     // Dörfler's θ in (0, 1]
    int indicator_points = 1;  // residual points per element: 1 or 3
    double time_budget = 0.0;  // seconds; 0: none
    // At least this fraction of the elements is marked each round (the largest η² first)
    // when Dörfler's set is smaller: concentrated error otherwise grows the mesh by a
    // few per cent a round, each round paying a whole solve.
    double min_growth = 0.0;
    // Points that stay from one round to the next replay their last hemicube view
    // (FormFactorViews) instead of rendering it again.
    bool reuse = true;
    // The residual's hemicube resolution N; 0: the job's (form_factors.resolution). The
    // indicator only ranks elements, and its hemicube is a third of an adaptive job's
    // time at the job's N.
    int indicator_resolution = 0;
};
constexpr int kMaxAdaptiveRounds = 64;
constexpr std::int64_t kMaxAdaptiveNodes = 50'000'000;

// How EQ 10 samples the surfaces (femrad/metrics.hpp).
enum class SamplePattern { kCentred, kJittered };
struct SampleOptions {
    double spacing = 0.0;  // world units; 0 = 1 % of the scene's bounding-box diagonal
    SamplePattern pattern = SamplePattern::kCentred;
    std::uint64_t seed = 1;  // of the jitter
};

// How a reference solution is made [TM93, §5.1]: the paper's recipe is quadratic
// elements (on a discontinuity mesh), a 314 × 314 × 157 hemicube, random rotation, and
// several solves averaged. The mesh is a discontinuity mesh (or, if asked, a uniform
// one) within a budget: `target_elements` (default 3,000) or `max_edge`.
struct ReferenceRecipe {
    MeshType mesh_type = MeshType::kDiscontinuity;
    int degree = 2;
    Method method = Method::kCollocation;
    int precision = 0;  // Galerkin only; 0 = the degree's default
    double max_edge = 0.0;
    std::int64_t target_elements = 0;  // 0 with max_edge 0: kDefaultReferenceElements
    int resolution = 314;
    int solves = 3;
    std::uint64_t seed = 1;  // solve k uses seed + k
};
constexpr std::int64_t kDefaultReferenceElements = 3000;

// The Monte Carlo ground truth (femrad/montecarlo.hpp): how many paths each point gets.
// At most one of `samples` and `target_stderr` is given (neither:
// kDefaultMonteCarloSamples paths):
//   samples        paths per point;
//   target_stderr  paths in rounds of kMonteCarloRound until the standard error of the
//                  point's luminance is at most target_stderr × its estimate, or
//                  max_samples are spent.
// Every path is drawn from a generator keyed by (seed, point, path), so an estimate is
// the same for any thread count. (target_stderr stops on the point's own estimate, which
// biases the mean by a small fraction of its standard error; docs/metrics.md.)
struct MonteCarloOptions {
    std::int64_t samples = 0;
    double target_stderr = 0.0;
    std::int64_t max_samples = std::int64_t{1} << 16;
    std::uint64_t seed = 1;
    int threads = 0;  // 0: every hardware thread
};
constexpr std::int64_t kDefaultMonteCarloSamples = 1024;
constexpr std::int64_t kMonteCarloRound = 64;
constexpr std::int64_t kMaxMonteCarloSamples = std::int64_t{1} << 30;
constexpr int kMaxMonteCarloPoints = 1'000'000;
constexpr int kDefaultMonteCarloPoints = 4096;
constexpr int kMaxProbePoints = 1'000'000;

// A point where B is asked for: on a surface's front, given by position and normal.
struct ProbePoint {
    Vec3 position{0.0};
    Vec3 normal{0.0};
};

// The estimate at one point: B, the standard error of each channel's mean, and the
// paths it took.
struct PointEstimate {
    Rgb radiosity{};
    Rgb standard_error{};
    double luminance_standard_error = 0.0;  // of the luminance's mean
    std::int64_t samples = 0;
};

struct MonteCarloStats {
    std::int64_t paths = 0;
    std::int64_t rays = 0;  // every ray cast: path segments and shadow rays
    double mean_path_vertices = 0.0;
    double seconds = 0.0;
};

// Points where a job reports B (JobSpec::probes): the finite-element solution B̃ there,
// and the Monte Carlo estimate too when `monte_carlo` is set (femrad/montecarlo.hpp).
struct ProbeSpec {
    std::vector<ProbePoint> points;
    std::optional<MonteCarloOptions> monte_carlo;
};

// EQ 10 against the Monte Carlo estimate at `points` area-uniform random points (drawn
// from options.seed), docs/metrics.md.
struct MonteCarloSpec {
    int points = kDefaultMonteCarloPoints;
    MonteCarloOptions options;  // options.threads: the job's form-factor threads
};

// What a job measures about its own solution (all off by default; measuring() gives
// what an error block asks for unless it says otherwise).
struct ErrorSpec {
    enum class Reference { kNone, kAuto, kRecipe };
    Reference reference = Reference::kNone;
    ReferenceRecipe recipe;  // kAuto: the default recipe; kRecipe: this one
    SampleOptions sampling;
    int residual_points = 0;  // 0: no residual estimate [TM93, EQ 4]
    int residual_resolution = 200;
    // EQ 10 against the Monte Carlo ground truth as well (or instead, with reference
    // kNone): independent of any finite-element discretisation.
    std::optional<MonteCarloSpec> monte_carlo;

    // The EQ 10 error against the default reference and the EQ 4 residual at 300 points.
    static ErrorSpec measuring() {
        ErrorSpec e;
        e.reference = Reference::kAuto;
        e.residual_points = 300;
        return e;
    }
};

struct JobSpec {
    Scene scene;
    MeshType mesh_type = MeshType::kUniform;
    double max_edge = 0.0;             // 0: not given (see UniformMeshOptions)
    std::int64_t target_elements = 0;  // 0: not given
    int degree = 1;                    // basis degree p in [0, 3]
    Method method = Method::kCollocation;
    FormFactorOptions form_factors;  // kernel, hemicube N, rotation, cells, seed, threads
    // Galerkin degree of precision in [1, 20]; 0 = the thesis' optimum for the degree
    // (1, 1, 4, 4 for p = 0..3 [TM93, §5.3]).
    int precision = 0;
    SolverOptions solver;
    std::uint64_t seed = 1;
    ErrorSpec error;
    std::optional<ProbeSpec> probes;
    AdaptiveOptions adaptive;  // mesh_type kAdaptive only
};

// The limits of a job's fields that no other header defines (docs/jobs.md): the rest
// are kMaxDegree (basis.hpp), k{Min,Max}QuadratureDegree (quadrature.hpp),
// k{Min,Max}HemicubeResolution (hemicube.hpp) and kMaxMeshElements (mesher.hpp).
constexpr int kMaxThreads = 1024;           // a guard against absurd requests
constexpr int kMaxIterations = 10'000'000;  // per channel
// Seeds are exact in a double, so that every document format can carry them.
constexpr std::int64_t kMaxSeed = (std::int64_t{1} << 53) - 1;
constexpr int kMaxResidualPoints = 1'000'000;
constexpr int kMaxReferenceSolves = 64;

// The one place that knows what a job may hold. Each throws InputError(field, reason)
// for the first value it refuses.
//
// check_value: the rule for one value of a field, given (the ranges of docs/jobs.md; a
// field whose JobSpec value 0 means "not given" refuses a given 0). A reader calls it
// for each value it reads, so that a document is refused at its first bad value.
void check_value(JobField field, double value);
void check_value(JobField field, std::int64_t value);
// check_parameters: every field alone (check_value on each one set) and the fields that
// exclude each other, without the scene.
void check_parameters(const JobSpec& job);
// The Monte Carlo options alone (check_parameters runs it for job.error.monte_carlo; a
// probe runs it for its own), at the kMonteCarlo* fields.
void check_monte_carlo(const MonteCarloSpec& spec);
// The probes alone: their count and Monte Carlo options (check_parameters runs it; where
// the points lie is check()'s, with the scene).
void check_probes(const ProbeSpec& probes);
// The most paths a point of `spec` gets: samples, max_samples with a target standard
// error, kDefaultMonteCarloSamples with neither.
std::int64_t monte_carlo_paths(const MonteCarloSpec& spec);
// check: check_parameters, then the scene (validate(), whose warnings it returns) and
// the rules that need it: a hemicube whose cells reflect more than they receive, a
// sample spacing that gives no samples or too many. solve() and estimate() run it; a
// JobSpec that passes it meets every precondition of the kernels, which only assert.
std::vector<SceneWarning> check(const JobSpec& job);

// The Galerkin degree of precision for a degree when a job gives none [TM93, §5.3].
int default_precision(int degree);

// The mesh a job is solved on: uniform_mesh or discontinuity_mesh with the job's degree
// and edge length (or element target), refusing more than max_elements elements.
Mesh mesh_for(const JobSpec& job, std::int64_t max_elements = kMaxMeshElements);

// The precision Galerkin uses for a job (resolving 0 to default_precision).
int galerkin_precision(const JobSpec& job);

enum class Phase { kMesh, kFormFactors, kAssembly, kSolve, kReference, kMetrics, kDone };
// Its name: to_string (femrad/names.hpp).

struct JobEstimate;

// Receives progress from solve(), possibly from several threads at once.
class ProgressSink {
  public:
    virtual ~ProgressSink() = default;
    virtual void phase(Phase) {}
    // Hemicubes (or analytic rows) done out of total, during kFormFactors.
    virtual void hemicubes(std::size_t /*done*/, std::size_t /*total*/) {}
    // The job's cost on its real mesh (JobEstimate, counts exact, without the reference,
    // residual and images), once it is meshed and before the form factors allocate
    // anything proportional to it. A sink may refuse the job here by throwing
    // InputError; solve() lets it through. A reference's solves (job.error) report
    // theirs as the reference's share: counts in the reference_* fields, no elements of
    // the job's own, cell_visits over all its solves.
    virtual void meshed(const JobEstimate& /*cost*/) {}
    // An adaptive job starts its round k (from 0) of at most `rounds`; the phases and
    // the hemicube counts that follow are that round's.
    virtual void round(int /*k*/, int /*rounds*/) {}
};

class CancelToken {
  public:
    void cancel() { m_flag.store(true); }
    bool cancelled() const { return m_flag.load(std::memory_order_relaxed); }
    const std::atomic<bool>* flag() const { return &m_flag; }

  private:
    std::atomic<bool> m_flag{false};
};

struct Counts {
    std::int64_t elements = 0;
    std::int64_t nodes = 0;
    std::int64_t hemicubes = 0;  // form-factor rows computed (analytic rows included)
    std::int64_t k_nonzeros = 0;
    std::int64_t k_bytes = 0;
    int k_value_bytes = 8;  // 4 when K is stored in single precision (KValues)
};

// How the processes of a distributed solve shared it (cluster.hpp): per process, in
// rank order, its rows, the hemicubes it computed (a Galerkin element touching the rows
// of two processes is computed by both), its K's bytes and its seconds in form factors
// (the last round's, for an adaptive job).
struct ClusterReport {
    int processes = 1;
    std::vector<int> rows;
    std::vector<double> hemicubes, k_bytes, form_factors_s;
};

// Seconds of each stage; an adaptive job's are summed over its rounds, and `adapt_s`
// holds its residual indicators and refinements.
struct Timings {
    double mesh_s = 0, form_factors_s = 0, assembly_s = 0, solve_s = 0, total_s = 0;
    double adapt_s = 0;
};

struct SolverResult {
    std::string name;  // the solver that produced the answer (per channel if they differ)
    bool converged = false;
    int iterations = 0;     // the largest over the channels
    double residual = 0.0;  // the largest over the channels
    std::vector<ChannelReport> channels;
};

// Power balance, per channel, in the scene's units of power (radiosity × area).
struct Energy {
    Rgb emitted{};    // Σ_s E_s A_s
    Rgb absorbed{};   // Σ_s (1 − ρ_s) ∫_s H dA, H the irradiance (energy.cpp)
    Rgb escaped{};    // ∫ B̃ (1 − Σ_j F_j) dA: what leaves through openings
    Rgb imbalance{};  // |emitted − absorbed − escaped| / emitted
};

struct ErrorMetrics;
struct ResidualEstimate;
struct ReferenceUncertainty;
struct MonteCarloError;
class ReferenceSource;

// What a job measured about its solution (ErrorSpec). The types are in
// femrad/metrics.hpp.
struct Metrics {
    Metrics();
    ~Metrics();
    Metrics(const Metrics&);
    Metrics& operator=(const Metrics&);
    Metrics(Metrics&&) noexcept;
    Metrics& operator=(Metrics&&) noexcept;

    // EQ 10 against the reference, when the job asked for one.
    std::unique_ptr<ErrorMetrics> error;
    ReferenceRecipe recipe;
    std::string reference_mesh_type;
    std::int64_t reference_nodes = 0;
    std::string reference_origin;  // "computed" or "hit" (a cached reference)
    double reference_seconds = 0.0;
    std::unique_ptr<ReferenceUncertainty> uncertainty;
    // EQ 4, when the job asked for it.
    std::unique_ptr<ResidualEstimate> residual;
    // EQ 10 against the Monte Carlo ground truth, when the job asked for it.
    std::unique_ptr<MonteCarloError> monte_carlo;
    double seconds = 0.0;  // measuring, without the references
};

// A warning about a job's solution: what it concerns and why. Most concern a job field
// (`field`); a warning about a value of the scene carries its pointer into the scene
// (`scene_pointer`, as SceneWarning's), and one about a part of the result names the
// Result member (`result_member`, "energy"). A reader places each in its document.
struct Warning {
    std::optional<JobField> field;
    std::string scene_pointer;
    std::string result_member;
    std::string message;

    static Warning about(JobField f, std::string message) {
        return {f, "", "", std::move(message)};
    }
    static Warning about_scene(std::string pointer, std::string message) {
        return {std::nullopt, std::move(pointer), "", std::move(message)};
    }
    static Warning about_result(std::string member, std::string message) {
        return {std::nullopt, "", std::move(member), std::move(message)};
    }
    bool operator==(const Warning&) const = default;
};

// What a job's probes found (ProbeSpec): each point's surface and its position on it,
// B̃ there (none where the solution is not defined), and the Monte Carlo estimates.
struct ProbeResult {
    std::vector<int> surface;
    std::vector<Vec3> position;
    std::vector<std::optional<Rgb>> radiosity;
    std::vector<PointEstimate> monte_carlo;  // empty without ProbeSpec::monte_carlo
    MonteCarloStats stats;
};

// One round of adaptive refinement: the mesh it solved on, the residual indicator of
// its solution (the area RMS of the EQ 4 residual's luminance, absolute and relative to
// B̃'s), how many elements it marked for the next round, its seconds (solve: mesh,
// form factors, assembly and solver; indicator: the residual's hemicubes), and EQ 10
// against the job's references when it asks for them (the luminance's relative RMS).
struct AdaptiveRound {
    std::int64_t elements = 0;
    std::int64_t nodes = 0;
    std::int64_t hemicubes = 0;            // the solve's rows
    std::int64_t indicator_hemicubes = 0;  // the residual's points
    // Of those, the ones that replayed the last round's view of their point instead of
    // rendering it (FormFactorViews).
    std::int64_t replayed = 0, indicator_replayed = 0;
    double indicator = 0.0;
    double indicator_rel = 0.0;
    std::int64_t marked = 0;
    double solve_s = 0.0, indicator_s = 0.0;
    std::optional<double> error_rel;        // against the finite-element reference
    std::optional<double> monte_carlo_rel;  // against the Monte Carlo ground truth
    std::optional<double> monte_carlo_rel_uncertainty;  // its 95 % half-width
};

// Where the reconstruction B̃ of the final mesh is negative: at its nodes and at the
// indicator's residual points (an undershoot of degree ≥ 2 at a contact lies between
// nodes). `lowest` relative to the largest |B̃| seen.
struct Undershoot {
    std::int64_t points = 0;    // nodes and residual points looked at
    std::int64_t negative = 0;  // of them below zero in some channel
    double lowest = 0.0;        // the most negative channel value (0: none)
    double lowest_rel = 0.0;
    int surface = -1;
    Vec3 position{0.0};
};

struct AdaptiveReport {
    std::vector<AdaptiveRound> rounds;
    // Why it stopped: "target_error", "max_nodes", "max_rounds", "time_budget", or
    // "stalled" (the indicator fell by less than 5 % in each of the last two rounds).
    std::string stop;
    // η_T of each element of the final mesh: sqrt(∫_T r² dA) of the residual's
    // luminance, estimated at its residual points.
    std::vector<double> indicator;
    Undershoot undershoot;
};

struct Result {
    std::string scene_name;
    Method method = Method::kCollocation;
    int degree = 1;
    int precision = 0;  // Galerkin precision used (0 for collocation)
    // The hemicube kernel the rows were computed with (kAuto resolved); none for the
    // analytic kernel.
    std::optional<HemicubeKernel> hemicube_kernel;
    Mesh mesh;
    std::vector<NodeResult> nodes;  // nodal radiosity B_i
    Counts counts;
    Timings timings;
    SolverResult solver;
    Energy energy;
    std::vector<Warning> warnings;
    std::optional<Metrics> metrics;          // when job.error asks for any
    std::optional<ProbeResult> probes;       // when the job has probes
    std::optional<AdaptiveReport> adaptive;  // mesh_type kAdaptive
    std::optional<ClusterReport> cluster;    // solved by several processes
};

// Runs a job. Throws InputError for a bad job (with the field at fault),
// Cancelled when `cancel` is set (within a fraction of a second), never anything else
// for valid input (internal failures are InternalError). No global state: several
// solves may run at once.
Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel);
// The same, taking the references a job's error measurement needs from `references`
// (a cache, say) instead of computing them.
Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
             ReferenceSource& references);
// The job solved by every process of `cluster` together (cluster.hpp, docs/cluster.md):
// each process calls this with the same job and keeps the form-factor rows of its own
// nodes. Every process returns the solution (the mesh, the nodes, the solver's and the
// energy's reports, summed over the group); only process 0's result has the metrics and
// the probes, which it computes alone. A group of one is solve() above.
Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
             ReferenceSource& references, const Cluster& cluster);

// What a job will cost, known before it runs, from closed-form counts (nothing
// proportional to the mesh is built): the sizes that drive its time (hemicubes × cells,
// of the solve, its reference and its residual) and its memory (the matrix K, the peak of
// the whole job). Used to refuse a job that would exhaust the machine before it is
// queued. tests/engine/estimate_test.cpp holds it against measured solves.
struct JobEstimate {
    std::int64_t elements = 0;
    std::int64_t nodes = 0;
    std::int64_t hemicubes = 0;           // form-factor rows: nodes, or Gauss points
    std::int64_t cells_per_hemicube = 0;  // 3N² (N² top, 4 × N²/2 sides); 0 if analytic
    // An upper bound on K's CSR storage and A's (Counts::k_bytes): per row, the nodes of
    // the surfaces in front of it, and no more than its hemicubes' cells can see.
    std::int64_t k_bytes = 0;
    // The counts are those of the mesh solve() builds (a uniform mesh, counted in closed
    // form, within the mesh limit); false: extrapolated, or a discontinuity mesh's guess.
    bool meshed = false;
    // Everything the job visits: its hemicubes' cells, the reference's over all its
    // solves, and the residual's.
    double cell_visits = 0.0;
    // The reference a job measuring its error computes (0 without one): one solve's
    // elements and rows, the number of solves, and one solve's K.
    std::int64_t reference_elements = 0;
    std::int64_t reference_hemicubes = 0;
    std::int64_t reference_solves = 0;
    std::int64_t reference_k_bytes = 0;
    double residual_cell_visits = 0.0;  // EQ 4: points × 3 r²
    std::int64_t image_pixels = 0;      // the scene camera's render
    // The Monte Carlo ground truth's paths at most (0 without one): points × paths per
    // point (monte_carlo_paths). 0.3–0.7 µs each on the built-in scenes
    // (docs/metrics.md).
    std::int64_t monte_carlo_paths = 0;
    // The probes' Monte Carlo paths at most (probes.monte_carlo; 0 without).
    std::int64_t probe_paths = 0;
    // An upper estimate of the job's peak memory: mesh, hemicube buffers, stored rows, K
    // and A, the reference's solve, the residual's rows and the image.
    std::int64_t memory_bytes = 0;
};

// Estimates a job's cost without meshing it. The counts of a uniform mesh are exact
// (`meshed`) when it has at most `mesh_limit` elements, and marked as extrapolated
// above. Throws InputError for the same bad jobs as solve() (except the ones only a
// discontinuity mesher finds).
JobEstimate estimate(const JobSpec& job, std::int64_t mesh_limit);

}  // namespace femrad
