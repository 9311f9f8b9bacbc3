// femrad — the engine's entry point: mesh, form factors, assembly, solve
// [TM93, §4; the pipeline of docs/architecture.md].
#include <femrad/job.hpp>
#include <femrad/names.hpp>

#include <femrad/adaptive.hpp>
#include <femrad/assembly.hpp>
#include <femrad/discontinuity.hpp>
#include <femrad/error.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/mesher.hpp>
#include <femrad/metrics.hpp>
#include <femrad/montecarlo.hpp>
#include <femrad/quadrature.hpp>
#include <femrad/refine.hpp>

#include "energy.hpp"
#include "format.hpp"

#include <glm/geometric.hpp>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>
#include <sstream>
#include <thread>
#include <utility>

namespace femrad {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

using detail::shortest;

// A seed as check_value takes it: int64, saturated (any seed above kMaxSeed is refused).
std::int64_t seed_value(std::uint64_t seed) {
    return static_cast<std::int64_t>(std::min<std::uint64_t>(seed, INT64_MAX));
}

// The range of a numeric field (docs/jobs.md, schema/job.schema.json). An integer field
// is [lo, hi]; a real one is (lo, hi) or, with hi infinite, positive.
struct Range {
    bool integer;
    double lo, hi;
    bool even = false;       // a hemicube resolution
    bool hi_closed = false;  // a real field that may be hi itself
};

Range range_of(JobField f) {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const auto max_elements = static_cast<double>(kMaxMeshElements);
    const auto resolution =
        Range{true, kMinHemicubeResolution, kMaxHemicubeResolution, true};
    switch (f) {
        case JobField::kMaxEdge:
        case JobField::kReferenceMaxEdge:
        case JobField::kSampleSpacing:
            return {false, 0.0, kInf};
        case JobField::kTargetElements:
        case JobField::kReferenceTargetElements:
            return {true, 1.0, max_elements};
        case JobField::kDegree:
        case JobField::kReferenceDegree:
            return {true, 0.0, kMaxDegree};
        case JobField::kPrecision:
        case JobField::kReferencePrecision:
            return {true, kMinQuadratureDegree, kMaxQuadratureDegree};
        case JobField::kResolution:
        case JobField::kReferenceResolution:
        case JobField::kResidualResolution:
            return resolution;
        case JobField::kThreads:
            return {true, 0.0, kMaxThreads};
        case JobField::kSeed:
        case JobField::kReferenceSeed:
            return {true, 0.0, static_cast<double>(kMaxSeed)};
        case JobField::kTolerance:
            return {false, 0.0, 1.0};
        case JobField::kMaxIterations:
            return {true, 1.0, kMaxIterations};
        case JobField::kReferenceSolves:
            return {true, 1.0, kMaxReferenceSolves};
        case JobField::kResidualPoints:
            return {true, 0.0, kMaxResidualPoints};
        case JobField::kMonteCarloPoints:
            return {true, 1.0, kMaxMonteCarloPoints};
        case JobField::kMonteCarloSamples:
        case JobField::kMonteCarloMaxSamples:
        case JobField::kProbeSamples:
        case JobField::kProbeMaxSamples:
            return {true, 1.0, static_cast<double>(kMaxMonteCarloSamples)};
        case JobField::kMonteCarloTargetStderr:
        case JobField::kProbeTargetStderr:
            return {false, 0.0, 1.0};
        case JobField::kMonteCarloSeed:
        case JobField::kProbeSeed:
            return {true, 0.0, static_cast<double>(kMaxSeed)};
        case JobField::kProbePoints:
            return {true, 1.0, kMaxProbePoints};
        case JobField::kAdaptiveTargetError:
            return {false, 0.0, 1.0};
        case JobField::kAdaptiveMaxNodes:
            return {true, 1.0, static_cast<double>(kMaxAdaptiveNodes)};
        case JobField::kAdaptiveMaxRounds:
            return {true, 1.0, kMaxAdaptiveRounds};
        case JobField::kAdaptiveFraction:
            return {false, 0.0, 1.0, false, true};
        case JobField::kAdaptiveIndicatorPoints:
            return {true, 1.0, 3.0};
        case JobField::kAdaptiveTimeBudget:
            return {false, 0.0, kInf};
        case JobField::kAdaptiveMinGrowth:
            return {false, 0.0, 1.0};
        case JobField::kAdaptiveIndicatorResolution:
            return resolution;
        default:
            break;
    }
    throw InternalError("check_value: " + std::string(name(f)) + " is not numeric");
}

// Whether a JobSpec value is given: 0 means "not given" for the fields that have no
// other default (check_parameters skips it).
bool given(double value) {
    return value != 0.0;
}

// The recipe a job's error block stands for ("auto": the default one).
ReferenceRecipe recipe_of(const ErrorSpec& err) {
    return err.reference == ErrorSpec::Reference::kAuto ? ReferenceRecipe{} : err.recipe;
}

// What a job's mesh block and a recipe share: an edge or an element target, not both;
// a precision only for Galerkin, in range when given.
void check_discretisation(JobField mesh, JobField max_edge, double edge,
                          JobField target_elements, std::int64_t target, JobField degree,
                          int p, Method m, JobField precision, int q) {
    if (given(edge))
        check_value(max_edge, edge);
    if (target != 0)
        check_value(target_elements, target);
    if (given(edge) && target != 0)
        throw InputError(mesh,
                         "give at most one of \"max_edge\" and \"target_elements\"");
    check_value(degree, std::int64_t{p});
    if (q != 0) {
        if (m != Method::kGalerkin)
            throw InputError(precision,
                             "precision applies only to method \"galerkin\"; "
                             "collocation integrates nothing");
        check_value(precision, std::int64_t{q});
    }
}

}  // namespace

void check_value(JobField field, double value) {
    const Range r = range_of(field);
    if (r.integer) {
        if (!(std::floor(value) == value))
            throw InputError(field, "expected an integer, got " + shortest(value));
        check_value(field, static_cast<std::int64_t>(std::clamp(value, -9.2e18, 9.2e18)));
        return;
    }
    if (std::isinf(r.hi)) {
        if (!(value > r.lo && std::isfinite(value)))
            throw InputError(field, shortest(value) + " is not a positive number");
    } else if (!(value > r.lo && (value < r.hi || (r.hi_closed && value == r.hi)))) {
        throw InputError(field, shortest(value) + " is not in (" + shortest(r.lo) + ", " +
                                    shortest(r.hi) + (r.hi_closed ? "]" : ")"));
    }
}

void check_value(JobField field, std::int64_t value) {
    const Range r = range_of(field);
    if (!r.integer) {
        check_value(field, static_cast<double>(value));
        return;
    }
    const auto lo = static_cast<std::int64_t>(r.lo);
    const auto hi = static_cast<std::int64_t>(r.hi);
    if (field == JobField::kAdaptiveIndicatorPoints && value != 1 && value != 3)
        throw InputError(field, std::to_string(value) + " is not 1 or 3");
    if (value < lo || value > hi || (r.even && value % 2 != 0))
        throw InputError(field,
                         std::to_string(value) +
                             (r.even ? " is not an even number in [" : " is not in [") +
                             std::to_string(lo) + ", " + std::to_string(hi) + "]");
}

void check_parameters(const JobSpec& job) {
    check_discretisation(JobField::kMesh, JobField::kMaxEdge, job.max_edge,
                         JobField::kTargetElements, job.target_elements,
                         JobField::kDegree, job.degree, job.method, JobField::kPrecision,
                         job.precision);
    const FormFactorOptions& ff = job.form_factors;
    check_value(JobField::kResolution, std::int64_t{ff.resolution});
    check_value(JobField::kThreads, std::int64_t{ff.threads});
    check_value(JobField::kSeed, seed_value(job.seed));
    check_value(JobField::kTolerance, job.solver.tolerance);
    check_value(JobField::kMaxIterations, std::int64_t{job.solver.max_iterations});

    if (job.mesh_type == MeshType::kAdaptive) {
        const AdaptiveOptions& a = job.adaptive;
        if (a.start == MeshType::kAdaptive)
            throw InputError(JobField::kAdaptiveStart,
                             "the start mesh is \"uniform\" or \"discontinuity\"");
        check_value(JobField::kAdaptiveTargetError, a.target_error);
        check_value(JobField::kAdaptiveMaxNodes, a.max_nodes);
        check_value(JobField::kAdaptiveMaxRounds, std::int64_t{a.max_rounds});
        check_value(JobField::kAdaptiveFraction, a.fraction);
        check_value(JobField::kAdaptiveIndicatorPoints, std::int64_t{a.indicator_points});
        if (given(a.time_budget))
            check_value(JobField::kAdaptiveTimeBudget, a.time_budget);
        if (given(a.min_growth))
            check_value(JobField::kAdaptiveMinGrowth, a.min_growth);
        if (a.indicator_resolution != 0)
            check_value(JobField::kAdaptiveIndicatorResolution,
                        std::int64_t{a.indicator_resolution});
    }

    const ErrorSpec& err = job.error;
    if (err.reference == ErrorSpec::Reference::kRecipe) {
        const ReferenceRecipe& r = err.recipe;
        // A reference is one mesh that a cache can rebuild from its recipe (mesh_for);
        // an adaptive mesh depends on the solves that made it.
        if (r.mesh_type == MeshType::kAdaptive)
            throw InputError(JobField::kReferenceMeshType,
                             "a reference's mesh is \"uniform\" or \"discontinuity\", "
                             "not \"adaptive\"");
        check_discretisation(JobField::kReference, JobField::kReferenceMaxEdge,
                             r.max_edge, JobField::kReferenceTargetElements,
                             r.target_elements, JobField::kReferenceDegree, r.degree,
                             r.method, JobField::kReferencePrecision, r.precision);
        check_value(JobField::kReferenceResolution, std::int64_t{r.resolution});
        check_value(JobField::kReferenceSolves, std::int64_t{r.solves});
        check_value(JobField::kReferenceSeed, seed_value(r.seed));
    }
    if (given(err.sampling.spacing))
        check_value(JobField::kSampleSpacing, err.sampling.spacing);
    check_value(JobField::kResidualPoints, std::int64_t{err.residual_points});
    check_value(JobField::kResidualResolution, std::int64_t{err.residual_resolution});
    if (err.monte_carlo)
        check_monte_carlo(*err.monte_carlo);
    if (job.probes)
        check_probes(*job.probes);
}

std::int64_t monte_carlo_paths(const MonteCarloSpec& spec) {
    const MonteCarloOptions& o = spec.options;
    if (o.samples > 0)
        return o.samples;
    return o.target_stderr > 0.0 ? o.max_samples : kDefaultMonteCarloSamples;
}

namespace {

// The fields Monte Carlo options are refused at: the error block's or the probes'.
struct MonteCarloFields {
    JobField block, samples, target_stderr, max_samples, seed;
};

void check_options(const MonteCarloOptions& o, const MonteCarloFields& f) {
    if (o.samples != 0)
        check_value(f.samples, o.samples);
    if (given(o.target_stderr))
        check_value(f.target_stderr, o.target_stderr);
    if (o.samples != 0 && given(o.target_stderr))
        throw InputError(f.block,
                         "give at most one of \"samples\" and \"target_stderr\"");
    check_value(f.max_samples, o.max_samples);
    check_value(f.seed, seed_value(o.seed));
    check_value(JobField::kThreads, std::int64_t{o.threads});
}

}  // namespace

void check_monte_carlo(const MonteCarloSpec& spec) {
    check_value(JobField::kMonteCarloPoints, std::int64_t{spec.points});
    check_options(spec.options,
                  {JobField::kMonteCarlo, JobField::kMonteCarloSamples,
                   JobField::kMonteCarloTargetStderr, JobField::kMonteCarloMaxSamples,
                   JobField::kMonteCarloSeed});
}

void check_probes(const ProbeSpec& probes) {
    check_value(JobField::kProbePoints, static_cast<std::int64_t>(probes.points.size()));
    if (probes.monte_carlo)
        check_options(*probes.monte_carlo,
                      {JobField::kProbeMonteCarlo, JobField::kProbeSamples,
                       JobField::kProbeTargetStderr, JobField::kProbeMaxSamples,
                       JobField::kProbeSeed});
}

namespace {

// The rules of check() that need the scene, for a valid scene.
void check_with_scene(const JobSpec& job) {
    const FormFactorOptions& ff = job.form_factors;
    if (ff.kernel == FormFactorKernel::kHemicube) {
        // A row of K sums to at most the table's total T (a point that sees surfaces in
        // every direction), so the reflected power ρ·T of a closed scene exceeds what
        // arrives once ρ·T ≥ 1: (A − K)B = E then has no non-negative solution and a
        // solver returns negative radiosity. T comes without building the table (2 s
        // and 50 MB at N = 2048): exact cells sum to 1 (bounded by 1 + 1e-12 for
        // rounding), the paper's midpoint cells to about 1 + 0.542/N², computed in the
        // table's own order (hemicube.hpp).
        const double total = hemicube_total(ff.resolution, ff.cells);
        double rho_max = 0.0;
        for (const Surface& s : job.scene.surfaces)
            for (double r : s.reflectance)
                rho_max = std::max(rho_max, r);
        if (rho_max * total >= 1.0) {
            const bool midpoint = ff.cells == CellFormFactors::kMidpoint;
            std::ostringstream os;
            os.precision(8);
            os << "the " << (midpoint ? "midpoint" : "exact")
               << " cell form factors at N = " << ff.resolution
               << (midpoint ? " sum to " : " sum to at most ") << total
               << ", so a surface of reflectance " << rho_max
               << " reflects more than it receives (" << rho_max * total
               << " ≥ 1) and the system has no physical solution; "
               << (midpoint ? "use \"exact\" cells or a larger resolution"
                            : "lower the reflectance");
            throw InputError(JobField::kCells, os.str());
        }
    }
    // What the job measures is checked now too: a refusal after the solve and the
    // reference wastes both, and admission would accept a job that cannot finish.
    if (job.error.reference != ErrorSpec::Reference::kNone)
        check_sampling(job.scene, job.error.sampling);
}

}  // namespace

std::vector<SceneWarning> check(const JobSpec& job) {
    check_parameters(job);
    std::vector<SceneWarning> warnings = validate(job.scene);
    check_with_scene(job);
    // Every probe point on a surface's front (InputError("points", "/points/<i>...")).
    if (job.probes)
        (void)MonteCarloScene(job.scene).locate(job.probes->points);
    return warnings;
}

int default_precision(int degree) {
    // [TM93, §5.3]: the thesis found degrees of precision 1, 1, 4, 4 optimal for
    // constant, linear, quadratic and cubic elements.
    static constexpr int kDefault[] = {1, 1, 4, 4};
    return kDefault[std::clamp(degree, 0, kMaxDegree)];
}

namespace {

// E ≥ 0 and ρ ≥ 0 make the exact radiosity non-negative everywhere. Nodal values below
// zero mean that the discretisation overshoots where the radiosity changes faster than
// the mesh resolves (a shadow edge the mesh does not follow): the Lagrange basis of
// degree ≥ 2 is not positive, and a Galerkin projection oscillates at a step for any
// degree. Collocation at degree ≤ 1 takes point values through K ≥ 0, so there a
// negative value means the system was not a physical one. Either way the user is told
// where.
std::optional<Warning> negative_radiosity_warning(const JobSpec& job,
                                                  const Result& result) {
    double largest = 0.0;
    for (const NodeResult& node : result.nodes)
        for (double b : node.radiosity)
            largest = std::max(largest, std::abs(b));
    std::size_t count = 0;
    double lowest = 0.0;
    int where = -1;
    for (const NodeResult& node : result.nodes)
        for (double b : node.radiosity)
            if (b < -1e-12 * largest) {
                ++count;
                if (b < lowest) {
                    lowest = b;
                    where = node.surface;
                }
                break;
            }
    if (count == 0)
        return std::nullopt;
    std::ostringstream os;
    os.precision(4);
    const std::string& name = job.scene.surfaces[static_cast<std::size_t>(where)].name;
    const bool galerkin = job.method == Method::kGalerkin;
    const bool overshoot = galerkin || job.degree >= 2;
    os << count << " of " << result.nodes.size()
       << " nodes have negative radiosity (lowest " << lowest << ", on surface " << where
       << (name.empty() ? "" : " '" + name + "'") << ", /surfaces/" << where << ")";
    if (overshoot)
        os << ": "
           << (galerkin ? "the Galerkin projection"
                        : "the degree-" + std::to_string(job.degree) + " interpolation")
           << " overshoots where the radiosity changes faster than the mesh "
              "resolves (shadow boundaries); refine there or use a discontinuity mesh"
           << (galerkin ? "" : " or a lower degree");
    else
        os << ": with E ≥ 0 and ρ ≥ 0 this cannot be right; the system is not a physical "
              "one (see the solver report)";
    return Warning::about(galerkin    ? JobField::kMethod
                          : overshoot ? JobField::kDegree
                                      : JobField::kSolver,
                          os.str());
}

}  // namespace

namespace {
// The mesh of a job in the job's own coordinates (solve() calls it in the scene's frame).
// An adaptive job's is its start mesh.
Mesh mesh_in_place(const JobSpec& job, std::int64_t max_elements) {
    const MeshType type =
        job.mesh_type == MeshType::kAdaptive ? job.adaptive.start : job.mesh_type;
    if (type == MeshType::kDiscontinuity) {
        DiscontinuityOptions o;
        o.degree = job.degree;
        o.max_edge = job.max_edge;
        o.target_elements = job.target_elements;
        o.max_elements = max_elements;
        return discontinuity_mesh(job.scene, o);
    }
    UniformMeshOptions o;
    o.degree = job.degree;
    o.max_edge = job.max_edge;
    o.target_elements = job.target_elements;
    o.max_elements = max_elements;
    return uniform_mesh(job.scene, o);
}
}  // namespace

int galerkin_precision(const JobSpec& job) {
    return job.precision > 0 ? job.precision : default_precision(job.degree);
}

namespace {

// ---- Estimates ----------------------------------------------------------------------
// What a job will allocate and visit, from closed-form counts: nothing here is
// proportional to the mesh (a request thread calls it). The counts of a uniform mesh are
// exact; the rest are upper bounds, checked against measured solves in
// tests/engine/estimate_test.cpp.

// Per surface, the elements and nodes of a job's mesh.
struct MeshCounts {
    std::vector<double> elements, nodes;
    bool exact = false;  // a uniform mesh's counts, or a real mesh's
    double total_elements() const {
        double n = 0.0;
        for (double e : elements)
            n += e;
        return n;
    }
    double total_nodes() const {
        double n = 0.0;
        for (double v : nodes)
            n += v;
        return n;
    }
};

// The relative slack mesher.cpp's subdivision count n = ⌈L_max / h⌉ is taken with.
constexpr double kMesherCeilSlack = 1e-12;

// The counts uniform_mesh builds for edge length h (mesher.cpp): each surface's coarse
// triangles (T of them, on C corners with E distinct edges) split n × n with
// n = ⌈L_max / h⌉; the degree-p lattice of resolution R = n p has its corner and edge
// points shared, so a surface has T n² elements and C + E (R − 1) + T (R − 1)(R − 2)/2
// nodes (T n², one centroid each, for p = 0).
MeshCounts uniform_counts(const Scene& scene, int degree, double h) {
    MeshCounts c;
    c.exact = true;
    for (const Surface& s : scene.surfaces) {
        const auto tris =
            triangulate_polygon(s.vertices, polygon_frame(s.vertices).normal);
        double longest = 0.0;
        std::vector<std::pair<int, int>> edges;
        std::vector<int> corners;
        for (const auto& t : tris)
            for (int k = 0; k < 3; ++k) {
                const int a = t[k], b = t[(k + 1) % 3];
                longest = std::max(longest, glm::length(s.vertices[b] - s.vertices[a]));
                edges.push_back({std::min(a, b), std::max(a, b)});
                corners.push_back(a);
            }
        std::sort(edges.begin(), edges.end());
        std::sort(corners.begin(), corners.end());
        const double E =
            static_cast<double>(std::unique(edges.begin(), edges.end()) - edges.begin());
        const double C = static_cast<double>(std::unique(corners.begin(), corners.end()) -
                                             corners.begin());
        const double T = static_cast<double>(tris.size());
        const double n = std::max(1.0, std::ceil(longest / h * (1.0 - kMesherCeilSlack)));
        const double R = n * degree;
        c.elements.push_back(T * n * n);
        c.nodes.push_back(degree == 0
                              ? T * n * n
                              : C + E * (R - 1.0) + T * (R - 1.0) * (R - 2.0) / 2.0);
    }
    return c;
}

// The counts of a real mesh.
MeshCounts counts_of(const Scene& scene, const Mesh& mesh) {
    MeshCounts c;
    c.exact = true;
    c.elements.assign(scene.surfaces.size(), 0.0);
    c.nodes.assign(scene.surfaces.size(), 0.0);
    for (const Element& e : mesh.elements)
        c.elements[static_cast<size_t>(e.surface)] += 1.0;
    for (const Node& v : mesh.nodes)
        c.nodes[static_cast<size_t>(v.surface)] += 1.0;
    return c;
}

// Per surface s, the nodes of the surfaces a point of s can see: those with a vertex in
// front of s's plane (a hemicube sees nothing behind or on its own plane). Above
// kMaxVisibilityWork vertex tests every surface counts as seen.
std::vector<double> visible_nodes(const Scene& scene, const MeshCounts& c) {
    constexpr double kMaxVisibilityWork = 5e7;
    const double total = c.total_nodes();
    const size_t S = scene.surfaces.size();
    double vertices = 0.0;
    for (const Surface& t : scene.surfaces)
        vertices += static_cast<double>(t.vertices.size());
    std::vector<double> out(S, total);
    if (static_cast<double>(S) * vertices > kMaxVisibilityWork)
        return out;
    // In front: farther than this from the plane, relative to the scene's diagonal (far
    // above rounding, far below any gap the hemicube's near plane resolves).
    const double tol = 1e-9 * scene_diagonal(scene);
    for (size_t s = 0; s < S; ++s) {
        const PolygonFrame f = polygon_frame(scene.surfaces[s].vertices);
        const Vec3 x0 = scene.surfaces[s].vertices[0];
        double seen = 0.0;
        for (size_t t = 0; t < S; ++t) {
            bool front = false;
            for (const Vec3& v : scene.surfaces[t].vertices)
                front = front || glm::dot(f.normal, v - x0) > tol;
            if (front)
                seen += c.nodes[t];
        }
        out[s] = seen;
    }
    return out;
}

// A Galerkin row of K gathers the hemicubes of the quadrature points of the elements
// around its node: taken as at most kGalerkinValence elements (the uniform mesher's
// valence is 6 inside a surface).
constexpr double kGalerkinValence = 8.0;
// Bytes of one CSR entry (a 4-byte column and an 8-byte value) and of a row start.
constexpr double kEntryBytes = 12.0;
constexpr double kSingleEntryBytes = 8.0;  // a 4-byte column and a 4-byte value
constexpr double kRowStartBytes = 8.0;
// A SparseRow's two vector headers, per stored row.
constexpr double kRowHeaderBytes = 48.0;

// The cost of solving `job` on a mesh with counts `c`: the counts, and bounds on K and
// on the memory of the solve (mesh, hemicube buffers, the stored rows, K and A).
JobEstimate cost(const JobSpec& job, const MeshCounts& c) {
    JobEstimate est;
    const bool galerkin = job.method == Method::kGalerkin;
    const int precision = galerkin ? galerkin_precision(job) : 0;
    const double elements = c.total_elements(), nodes = c.total_nodes();
    const double rule = galerkin ? triangle_rule_size(precision) : 1.0;
    const double rows = galerkin ? elements * rule : nodes;
    est.elements = saturated_count(elements);
    est.nodes = saturated_count(nodes);
    est.hemicubes = saturated_count(rows);
    est.meshed = c.exact;
    const bool hemicube = job.form_factors.kernel == FormFactorKernel::kHemicube;
    const double N = job.form_factors.resolution;
    const double cells = hemicube ? 3.0 * N * N : 0.0;
    est.cells_per_hemicube = saturated_count(cells);
    est.cell_visits = rows * cells;

    // A row sees at most the nodes in front of its surface, and a hemicube at most one
    // element per cell, each with (p + 1)(p + 2)/2 nodes. The analytic kernel's rows
    // hold every node in front.
    const double per_element = nodes_per_element(job.degree);
    const std::vector<double> seen = visible_nodes(job.scene, c);
    double k_entries = 0.0, point_entries = 0.0, largest_point = 0.0;
    for (size_t s = 0; s < seen.size(); ++s) {
        const double per_point =
            hemicube ? std::min(seen[s], cells * per_element) : seen[s];
        largest_point = std::max(largest_point, per_point);
        const double per_row =
            galerkin ? std::min(seen[s], per_point * rule * kGalerkinValence) : per_point;
        k_entries += c.nodes[s] * per_row;
        point_entries += (galerkin ? c.elements[s] * rule : c.nodes[s]) * per_point;
    }
    // A: the identity for collocation (one entry a row), the mass matrix for Galerkin
    // (the nodes of the elements around a node).
    const double a_entries =
        galerkin ? nodes * std::min(nodes, kGalerkinValence * per_element) : nodes;
    // K's values in single precision (solver.k_values) take 4 bytes, not 8.
    const double k_double = kEntryBytes * k_entries + kRowStartBytes * (nodes + 1.0);
    const bool single = job.solver.k_values == KValues::kFloat ||
                        (job.solver.k_values == KValues::kAuto &&
                         k_double > static_cast<double>(kSingleKBytes));
    const double k_bytes = (single ? kSingleEntryBytes : kEntryBytes) * k_entries +
                           kEntryBytes * a_entries + 2.0 * kRowStartBytes * (nodes + 1.0);
    est.k_bytes = saturated_count(k_bytes);

    // Peak memory of the form factors: the mesh and its node→element lists, the
    // hemicube scene (an Item of 4 vectors and a group per element), the cell table,
    // each thread's hemicube buffers (a depth and an item per cell), accumulators (a
    // value and a mark per node and per element) and moments (per_element values per
    // element); then the rows: for Galerkin every Gauss point's, stored until K is
    // assembled from them; for collocation only the few in flight per thread, each
    // appended to K as it is done (assemble_collocation).
    const double threads = job.form_factors.threads > 0
                               ? job.form_factors.threads
                               : std::max(1u, std::thread::hardware_concurrency());
    const double mesh_bytes = elements * (sizeof(Element) + per_element * sizeof(int)) +
                              nodes * (sizeof(Node) + 2.0 * sizeof(int));
    const double scene_bytes = elements * sizeof(HemicubeScene::Item);
    const double table_bytes = hemicube ? N * N * 1.5 * sizeof(double) : 0.0;
    const double per_thread = cells * (sizeof(double) + sizeof(int)) +
                              (nodes + elements) * (sizeof(double) + 1.0) +
                              elements * (per_element * sizeof(double) + 1.0);
    const double rows_bytes = galerkin
                                  ? kEntryBytes * point_entries + kRowHeaderBytes * rows
                                  : threads * kFormFactorRowsInFlight *
                                        (kEntryBytes * largest_point + kRowHeaderBytes);
    est.memory_bytes = saturated_count(mesh_bytes + scene_bytes + table_bytes +
                                       threads * per_thread + rows_bytes + k_bytes);
    return est;
}

// The mesh counts of a job without meshing: exact for a uniform mesh; for a
// discontinuity mesh a guess (its target, or twice the uniform mesh of the same h: the
// refinement's slack, discontinuity_mesh.cpp), spread over the surfaces as the uniform
// mesh's are, with nodes of (p + 1)(p + 2)/2 per element (none shared: an upper bound).
MeshCounts mesh_counts(const JobSpec& job) {
    check_mesh_options(job.scene, job.degree, job.max_edge, job.target_elements,
                       kMaxMeshElements);
    UniformMeshOptions mo;
    mo.degree = job.degree;
    mo.max_edge = job.max_edge;
    mo.target_elements = job.target_elements;
    const UniformMeshSize size = uniform_mesh_size(job.scene, mo);
    MeshCounts c = uniform_counts(job.scene, job.degree, size.max_edge);
    const MeshType type =
        job.mesh_type == MeshType::kAdaptive ? job.adaptive.start : job.mesh_type;
    if (type == MeshType::kDiscontinuity) {
        const double uniform = c.total_elements();
        const double wanted = job.target_elements > 0
                                  ? static_cast<double>(job.target_elements)
                                  : 2.0 * uniform;
        const double scale = uniform > 0.0 ? wanted / uniform : 0.0;
        for (size_t s = 0; s < c.elements.size(); ++s) {
            c.elements[s] *= scale;
            c.nodes[s] = c.elements[s] * nodes_per_element(job.degree);
        }
        c.exact = false;
    }
    // An adaptive mesh grows from its start mesh up to max_nodes: counted at that size,
    // the start's proportions kept.
    if (job.mesh_type == MeshType::kAdaptive) {
        const double nodes = c.total_nodes();
        const double scale =
            nodes > 0.0
                ? std::max(1.0, static_cast<double>(job.adaptive.max_nodes) / nodes)
                : 1.0;
        for (size_t s = 0; s < c.elements.size(); ++s) {
            c.elements[s] *= scale;
            c.nodes[s] *= scale;
        }
        c.exact = false;
    }
    return c;
}

// The job a reference recipe solves: metrics.cpp's reference solve (the first of
// `solves`; the others differ only in their seed), on the job's threads.
JobSpec reference_job(const JobSpec& job) {
    const ReferenceRecipe r = recipe_of(job.error);
    return femrad::reference_job(job.scene, r, 0, job.form_factors.threads);
}

// A reference's solve is a job built from the recipe (reference_job), so what its checks
// refuse names a job's field: this is the recipe's field that holds it (docs/metrics.md).
// Scene errors are the scene's.
[[noreturn]] void rethrow_for_reference(const InputError& e) {
    if (!e.field())
        throw e;
    static constexpr std::pair<JobField, JobField> kRecipeField[] = {
        {JobField::kMaxEdge, JobField::kReferenceMaxEdge},
        {JobField::kTargetElements, JobField::kReferenceTargetElements},
        {JobField::kMeshType, JobField::kReferenceMeshType},
        {JobField::kDegree, JobField::kReferenceDegree},
        {JobField::kMethod, JobField::kReferenceMethod},
        {JobField::kPrecision, JobField::kReferencePrecision},
        {JobField::kResolution, JobField::kReferenceResolution},
        {JobField::kSeed, JobField::kReferenceSeed},
    };
    JobField field = JobField::kReference;
    for (const auto& [job_field, recipe_field] : kRecipeField)
        if (*e.field() == job_field || *e.field() == recipe_field)
            field = recipe_field;
    throw InputError(field, "the reference: " + e.reason());
}

// Refuses, before the job is solved, a reference that could not be: its recipe's checks
// and its mesh's size against the mesher's limit, at the recipe's fields. Returns the
// counts of the reference's mesh (none without a reference).
MeshCounts check_reference(const JobSpec& job) {
    if (job.error.reference == ErrorSpec::Reference::kNone)
        return {};
    try {
        const JobSpec ref = reference_job(job);
        check_parameters(ref);
        check_with_scene(ref);
        MeshCounts c = mesh_counts(ref);
        if (c.total_elements() > static_cast<double>(kMaxMeshElements)) {
            std::string what =
                "an element target of " + format_count(ref.target_elements);
            if (ref.target_elements <= 0)
                what = "an edge length of " + format_length(ref.max_edge);
            const std::int64_t n = saturated_count(c.total_elements());
            throw InputError(
                ref.target_elements > 0 ? JobField::kTargetElements : JobField::kMaxEdge,
                what + " gives " + (c.exact || n == kSaturatedCount ? "" : "about ") +
                    format_count(n) + " elements, above the limit of " +
                    format_count(kMaxMeshElements));
        }
        return c;
    } catch (const InputError& e) {
        rethrow_for_reference(e);
    }
}

// Bytes per pixel of a camera render: the float RGB image (12), the depth and element
// buffers of the rasteriser (8 + 4), and the PNG and EXR encoders' copies (≤ 16).
constexpr double kImageBytesPerPixel = 40.0;

// estimate() in the job's frame.
// A Monte Carlo point's memory: its sample and estimate.
constexpr double kMonteCarloPointBytes = sizeof(SurfaceSample) + sizeof(PointEstimate);

// The bytes of hemicube views an adaptive job keeps from one round for the next (the
// rows' and the residual points'; while a round replays the last round's it keeps its
// own, so twice this at most). Measured on the Cornell box (2,700 elements): about
// 11 KB a view at N = 50, 26 KB at N = 100, 55 KB at N = 200 (docs/jobs.md, "Reuse of
// hemicubes between rounds"): some 20,000 points at N = 100; points past it render.
constexpr std::size_t kAdaptiveViewBytes = std::size_t{512} << 20;

// An upper estimate of one view's bytes at resolution N: 6 bytes a run, the runs of
// 3N rows of cells, each crossing up to 32 elements (the Cornell box's views cross 14),
// and never more runs than cells.
double view_bytes(int resolution) {
    const double N = resolution;
    return 6.0 * std::min(3.0 * N * N, 3.0 * N * 32.0);
}

JobEstimate estimate_local(const JobSpec& job, std::int64_t mesh_limit) {
    (void)check(job);
    MeshCounts counts = mesh_counts(job);
    if (counts.total_elements() > static_cast<double>(mesh_limit))
        counts.exact = false;  // the API's promise: above the limit, an extrapolation
    JobEstimate est = cost(job, counts);
    double memory = static_cast<double>(est.memory_bytes);
    // An adaptive job solves once a round on a mesh no larger than its last, and gathers
    // the residual at its indicator points (a hemicube each) after every solve. A mesh
    // that grows by a factor g a round costs g / (g − 1) of its last round in all: taken
    // as kAdaptiveRoundsCost (g = 4/3), at most max_rounds.
    if (job.mesh_type == MeshType::kAdaptive) {
        constexpr double kAdaptiveRoundsCost = 4.0;
        const double rounds =
            std::min(static_cast<double>(job.adaptive.max_rounds), kAdaptiveRoundsCost);
        const double indicator_n = job.adaptive.indicator_resolution > 0
                                       ? job.adaptive.indicator_resolution
                                       : job.form_factors.resolution;
        // Cells of the residual's hemicubes (none with the analytic kernel).
        const double indicator = est.cells_per_hemicube > 0
                                     ? static_cast<double>(est.elements) *
                                           job.adaptive.indicator_points * 3.0 *
                                           indicator_n * indicator_n
                                     : 0.0;
        est.cell_visits = rounds * (est.cell_visits + indicator);
        // The views kept between rounds, two rounds' at once.
        if (job.adaptive.reuse &&
            job.form_factors.kernel == FormFactorKernel::kHemicube) {
            const double residual_points =
                job.adaptive.indicator_points > 1
                    ? static_cast<double>(est.elements) * job.adaptive.indicator_points
                    : 0.0;
            memory += 2.0 * std::min(static_cast<double>(kAdaptiveViewBytes),
                                     static_cast<double>(est.hemicubes) *
                                             view_bytes(job.form_factors.resolution) +
                                         residual_points *
                                             view_bytes(static_cast<int>(indicator_n)));
        }
    }

    // The reference (computed, not found in a cache): `solves` solves of its recipe on
    // one mesh, run while the job's own system is still held.
    const ErrorSpec& err = job.error;
    if (err.reference != ErrorSpec::Reference::kNone) {
        const MeshCounts counts_of_reference = check_reference(job);
        const int solves = recipe_of(err).solves;
        const JobEstimate r = cost(reference_job(job), counts_of_reference);
        est.reference_elements = r.elements;
        est.reference_hemicubes = r.hemicubes;
        est.reference_solves = solves;
        est.reference_k_bytes = r.k_bytes;
        est.cell_visits += solves * r.cell_visits;
        memory += static_cast<double>(r.memory_bytes);
    }
    // The EQ 4 residual: one hemicube of its own resolution per point, on the job's
    // mesh, each row stored.
    if (err.residual_points > 0) {
        JobSpec res = job;
        res.method = Method::kCollocation;
        res.form_factors.kernel = FormFactorKernel::kHemicube;
        res.form_factors.resolution = err.residual_resolution;
        const JobEstimate r = cost(res, counts);
        const double points = err.residual_points;
        const double cells = static_cast<double>(r.cells_per_hemicube);
        est.residual_cell_visits = points * cells;
        est.cell_visits += est.residual_cell_visits;
        const double per_point = std::min(static_cast<double>(est.nodes),
                                          cells * nodes_per_element(job.degree));
        memory += points * (kEntryBytes * per_point + kRowHeaderBytes);
    }
    // The Monte Carlo ground truth: at most points × paths per point (a target standard
    // error may stop sooner); its points and estimates, and the scene's triangles.
    if (err.monte_carlo) {
        const MonteCarloSpec& mc = *err.monte_carlo;
        est.monte_carlo_paths = saturated_count(
            static_cast<double>(mc.points) * static_cast<double>(monte_carlo_paths(mc)));
        memory += static_cast<double>(mc.points) * kMonteCarloPointBytes;
    }
    // The probes' Monte Carlo estimates, never cached: points × the most paths each gets.
    if (job.probes && job.probes->monte_carlo) {
        MonteCarloSpec as_spec;
        as_spec.options = *job.probes->monte_carlo;
        const double n = static_cast<double>(job.probes->points.size());
        est.probe_paths =
            saturated_count(n * static_cast<double>(monte_carlo_paths(as_spec)));
        memory += n * kMonteCarloPointBytes;
    }
    if (job.scene.camera) {
        est.image_pixels = static_cast<std::int64_t>(job.scene.camera->width) *
                           static_cast<std::int64_t>(job.scene.camera->height);
        memory += kImageBytesPerPixel * static_cast<double>(est.image_pixels);
    }
    est.memory_bytes = saturated_count(memory);
    return est;
}

}  // namespace

namespace {

// Whether an error block asks for any measurement.
bool measures(const ErrorSpec& e) {
    return e.reference != ErrorSpec::Reference::kNone || e.residual_points > 0 ||
           e.monte_carlo.has_value();
}

// Measures a solved job as job.error asks [TM93, EQ 10 and EQ 4].
void measure(const JobSpec& job, Result& result, ReferenceSource& references,
             ProgressSink& progress, const CancelToken& cancel) {
    const ErrorSpec& spec = job.error;
    if (!measures(spec))
        return;
    Metrics m;
    double seconds = 0.0;
    if (spec.reference != ErrorSpec::Reference::kNone) {
        progress.phase(Phase::kReference);
        m.recipe = recipe_of(spec);
        // The reference's solves report their hemicubes as one count over all of them
        // (they share one mesh), and no phases: the job stays in "reference".
        class ReferenceProgress : public ProgressSink {
          public:
            ReferenceProgress(ProgressSink& outer, int solves)
                : m_outer(outer), m_solves(solves) {}
            void phase(Phase p) override {
                if (p == Phase::kMesh)
                    ++m_solve;
            }
            // The reference's real mesh (a discontinuity mesh is only guessed at
            // admission), passed on as the reference's share of the job: the counts of
            // one solve in the reference_* fields, its cells over all the solves.
            void meshed(const JobEstimate& cost) override {
                JobEstimate share;
                share.reference_elements = cost.elements;
                share.reference_hemicubes = cost.hemicubes;
                share.reference_solves = m_solves;
                share.reference_k_bytes = cost.k_bytes;
                share.cell_visits = m_solves * cost.cell_visits;
                share.memory_bytes = cost.memory_bytes;
                m_outer.meshed(share);
            }
            void hemicubes(std::size_t done, std::size_t total) override {
                // The reference's rows run on several threads, whose reports may arrive
                // out of order: only a count above the last one is passed on.
                const auto k = static_cast<std::size_t>(std::max(m_solve, 0));
                const std::size_t value = k * total + done;
                std::lock_guard lock(m_mutex);
                if (value <= m_last && m_last != 0)
                    return;
                m_last = value;
                m_outer.hemicubes(value, static_cast<std::size_t>(m_solves) * total);
            }

          private:
            ProgressSink& m_outer;
            int m_solves;
            int m_solve = -1;  // solves run one after another
            std::mutex m_mutex;
            std::size_t m_last = 0;
        };
        ReferenceProgress reference_progress(progress, m.recipe.solves);
        std::shared_ptr<const Reference> ref;
        try {
            ref = references.get(job.scene, m.recipe, reference_progress, cancel,
                                 m.reference_origin, job.form_factors.threads);
        } catch (const InputError& e) {
            rethrow_for_reference(e);
        }
        m.reference_mesh_type = ref->mesh_type;
        m.reference_nodes = static_cast<std::int64_t>(ref->mean.size());
        m.reference_seconds = ref->seconds;

        progress.phase(Phase::kMetrics);
        const Clock::time_point t = Clock::now();
        const std::vector<SurfaceSample> samples =
            surface_samples(job.scene, spec.sampling);
        m.error = std::make_unique<ErrorMetrics>(
            compare(job.scene, samples, mesh_field(result.mesh, result.nodes),
                    mesh_field(ref->mesh, ref->mean)));
        m.error->spacing = sample_spacing(job.scene, spec.sampling);
        m.error->pattern = spec.sampling.pattern;
        m.uncertainty = std::make_unique<ReferenceUncertainty>(
            reference_uncertainty(job.scene, *ref, samples));
        seconds += seconds_since(t);
    }
    if (spec.residual_points > 0) {
        progress.phase(Phase::kMetrics);
        const Clock::time_point t = Clock::now();
        m.residual = std::make_unique<ResidualEstimate>(residual_estimate(
            job.scene, result.mesh, result.nodes, spec.residual_points,
            spec.residual_resolution, job.seed, job.form_factors.threads, cancel));
        if (std::string w = residual_bias_warning(*m.residual); !w.empty())
            result.warnings.push_back(Warning::about(JobField::kMethod, std::move(w)));
        seconds += seconds_since(t);
    }
    if (spec.monte_carlo) {
        progress.phase(Phase::kReference);
        std::string origin;
        const std::shared_ptr<const MonteCarloReference> ref = references.get_monte_carlo(
            job.scene, *spec.monte_carlo, cancel, origin, job.form_factors.threads);
        progress.phase(Phase::kMetrics);
        const Clock::time_point t = Clock::now();
        m.monte_carlo = std::make_unique<MonteCarloError>(
            compare_monte_carlo(*ref, mesh_field(result.mesh, result.nodes), job.scene));
        m.monte_carlo->origin = origin;
        if (origin != "computed")
            m.monte_carlo->seconds = 0.0;
        seconds += seconds_since(t);
    }
    m.seconds = seconds;
    result.metrics = std::move(m);
}

}  // namespace

Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel) {
    ComputeReferences references;
    return solve(job, progress, cancel, references);
}

namespace {

// The job in its scene's frame (SceneFrame, scene.hpp): the scene centred and, if its
// size is far from ordinary, scaled by a power of two, with every length of the job
// (element edge, the reference's edge, the sample spacing) in the same units.
JobSpec local_job(const JobSpec& job, SceneFrame& frame) {
    frame = scene_frame(job.scene);
    JobSpec local = job;
    local.scene = to_local(job.scene, frame);
    local.max_edge = frame.to_local(job.max_edge);
    local.error.recipe.max_edge = frame.to_local(job.error.recipe.max_edge);
    local.error.sampling.spacing = frame.to_local(job.error.sampling.spacing);
    if (local.probes)
        for (ProbePoint& p : local.probes->points)
            p.position = frame.point_to_local(p.position);
    return local;
}

void to_world(std::vector<NodeResult>& nodes, const SceneFrame& f) {
    for (NodeResult& n : nodes)
        n.position = f.point_to_world(n.position);
}

void to_local(std::vector<NodeResult>& nodes, const SceneFrame& f) {
    for (NodeResult& n : nodes)
        n.position = f.point_to_local(n.position);
}

// Everything of a result that has a length in it, back in the scene's own units.
void to_world(Result& result, const SceneFrame& f) {
    to_world(result.mesh, f);
    to_world(result.nodes, f);
    // Power is radiosity × area: for a scene of 1e200 units it is beyond the double
    // range in the scene's units, and then it stays in the frame's, and says so.
    const int area_exponent = 2 * f.exponent;
    bool fits = true;
    for (const Rgb* terms :
         {&result.energy.emitted, &result.energy.absorbed, &result.energy.escaped})
        for (double x : *terms)
            fits = fits && (x == 0.0 || std::isnormal(std::ldexp(x, area_exponent)));
    if (fits) {
        for (Rgb* terms :
             {&result.energy.emitted, &result.energy.absorbed, &result.energy.escaped})
            for (double& x : *terms)
                x = std::ldexp(x, area_exponent);
    } else {
        result.warnings.push_back(Warning::about_result(
            "energy",
            "the scene's power (radiosity × area) is beyond the double range in its "
            "units; emitted, absorbed and escaped are in units of 2^" +
                std::to_string(area_exponent) + " of them"));
    }
    if (result.metrics) {
        result.metrics->recipe.max_edge = f.to_world(result.metrics->recipe.max_edge);
        if (result.metrics->error) {
            result.metrics->error->spacing = f.to_world(result.metrics->error->spacing);
            result.metrics->error->max_position =
                f.point_to_world(result.metrics->error->max_position);
        }
        if (result.metrics->monte_carlo)
            result.metrics->monte_carlo->max_position =
                f.point_to_world(result.metrics->monte_carlo->max_position);
    }
    if (result.probes) {
        for (Vec3& p : result.probes->position)
            p = f.point_to_world(p);
    }
    if (result.adaptive)
        result.adaptive->undershoot.position =
            f.point_to_world(result.adaptive->undershoot.position);
}

// A refusal from the scaled frame: its lengths are in the frame's units, and the
// message says so.
[[noreturn]] void rethrow_in_frame(const InputError& e, const SceneFrame& f) {
    if (f.exponent == 0)
        throw e;
    throw e.with_reason(e.reason() + " (lengths in this message are in units of 2^" +
                        std::to_string(f.exponent) +
                        " of the scene's: the scene is solved scaled by a power of two)");
}

// The references of a scene that solve() put in its frame: asked of `outer` for the
// scene and recipe as the user gave them (so caches keep their keys), and brought into
// the same frame.
class FramedReferences : public ReferenceSource {
  public:
    FramedReferences(ReferenceSource& outer, const Scene& world, const SceneFrame& frame)
        : m_outer(outer), m_world(world), m_frame(frame) {}
    std::shared_ptr<const Reference> get(const Scene&, const ReferenceRecipe& recipe,
                                         ProgressSink& progress,
                                         const CancelToken& cancel, std::string& origin,
                                         int threads) override {
        ReferenceRecipe world = recipe;
        world.max_edge = m_frame.to_world(recipe.max_edge);
        auto ref = std::make_shared<Reference>(
            *m_outer.get(m_world, world, progress, cancel, origin, threads));
        to_local(ref->mesh, m_frame);
        to_local(ref->mean, m_frame);
        return ref;
    }
    // The estimates do not depend on the frame (B has no length in it); the points are
    // moved into it.
    std::shared_ptr<const MonteCarloReference> get_monte_carlo(const Scene&,
                                                               const MonteCarloSpec& spec,
                                                               const CancelToken& cancel,
                                                               std::string& origin,
                                                               int threads) override {
        auto ref = std::make_shared<MonteCarloReference>(
            *m_outer.get_monte_carlo(m_world, spec, cancel, origin, threads));
        for (SurfaceSample& p : ref->points)
            p.position = m_frame.point_to_local(p.position);
        return ref;
    }

  private:
    ReferenceSource& m_outer;
    const Scene& m_world;
    SceneFrame m_frame;
};

// The job's form-factor options on `mesh`: its seed, and the hemicube kernel (kAuto
// resolved for the mesh's size).
FormFactorOptions mesh_form_factors(const JobSpec& job, const Mesh& mesh) {
    FormFactorOptions ff = job.form_factors;
    ff.seed = job.seed;
    if (ff.kernel == FormFactorKernel::kHemicube)
        ff.hemicube_kernel = choose_hemicube_kernel(ff.hemicube_kernel,
                                                    mesh.elements.size(), ff.resolution);
    return ff;
}

// Solves the job on result.mesh: form factors, assembly and the solver [TM93, §4], from
// `initial` nodal values (none: each surface's emission). Sets the result's nodes,
// counts, solver report and energy, and adds to its timings.
// On a cluster, each process assembles and keeps the rows of its own nodes
// (partition_rows, by their hemicubes) and the solver exchanges the radiosity.
// `views`: hemicube views to replay and keep (adaptive rounds), or none.
void solve_on_mesh(const JobSpec& job, const std::array<std::vector<double>, 3>* initial,
                   ProgressSink& progress, const CancelToken& cancel, Result& result,
                   const Cluster* cluster, FormFactorViews* views = nullptr) {
    const Mesh& mesh = result.mesh;
    Clock::time_point t;
    // Form factors and assembly.
    const bool galerkin = job.method == Method::kGalerkin;
    const int precision = galerkin ? galerkin_precision(job) : 0;
    const FormFactorOptions ff = mesh_form_factors(job, mesh);
    if (ff.kernel == FormFactorKernel::kHemicube)
        result.hemicube_kernel = ff.hemicube_kernel;
    // This process's rows: blocks dealt out by their hemicubes (partition_rows; a
    // Galerkin row costs its elements' Gauss points, shared among their nodes).
    const int n_nodes = static_cast<int>(mesh.nodes.size());
    std::vector<int> owner;
    std::vector<std::vector<int>> parts;
    RowSet part;
    if (cluster) {
        std::vector<double> row_cost(n_nodes, 1.0);
        if (galerkin) {
            const double per_node =
                static_cast<double>(triangle_rule(precision).points.size()) /
                mesh.nodes_per_element();
            for (int i = 0; i < n_nodes; ++i)
                row_cost[i] = per_node * static_cast<double>(mesh.elements_of(i).size());
        }
        owner = partition_rows(row_cost, cluster->size(),
                               galerkin ? kGalerkinBlocks : kCollocationBlocks);
        parts = rows_of_each(owner, cluster->size());
        part.all = false;
        part.rows = parts[static_cast<std::size_t>(cluster->rank())];
    }
    // The hemicubes this process computes (a Galerkin part: its elements' points).
    std::size_t total_rows = static_cast<std::size_t>(
        galerkin ? galerkin_points(mesh, precision) : collocation_points(mesh));
    if (cluster && !galerkin)
        total_rows = static_cast<std::size_t>(part.size(n_nodes));
    if (cluster && galerkin) {
        const std::size_t n_g = triangle_rule(precision).points.size();
        total_rows = 0;
        for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
            const auto ids = mesh.element_nodes(e);
            if (std::any_of(ids.begin(), ids.end(),
                            [&](int i) { return owner[i] == cluster->rank(); }))
                total_rows += n_g;
        }
    }
    FormFactorHooks hooks;
    hooks.cancel = cancel.flag();
    hooks.progress = [&](std::size_t done) { progress.hemicubes(done, total_rows); };
    hooks.views = views;
    progress.phase(Phase::kFormFactors);
    t = Clock::now();
    const RadiositySystem sys =
        galerkin ? assemble_galerkin(job.scene, mesh, precision, ff, hooks,
                                     job.solver.k_values, kSingleKBytes, part)
                 : assemble_collocation(job.scene, mesh, ff, hooks, job.solver.k_values,
                                        kSingleKBytes, part);
    // The rows (hemicubes) and the assembly after them, timed apart.
    result.timings.assembly_s += sys.assembly_seconds;
    result.timings.form_factors_s += seconds_since(t) - sys.assembly_seconds;
    progress.phase(Phase::kAssembly);
    result.counts.elements = static_cast<std::int64_t>(mesh.elements.size());
    result.counts.nodes = static_cast<std::int64_t>(mesh.nodes.size());
    result.counts.hemicubes = sys.hemicubes;
    result.counts.k_nonzeros = static_cast<std::int64_t>(sys.F.nonzeros());
    result.counts.k_value_bytes = sys.F.single() ? 4 : 8;
    result.counts.k_bytes = static_cast<std::int64_t>(sys.F.bytes() + sys.A.bytes());
    if (cluster) {
        // The whole system's counts, and each process's share (ClusterReport).
        const int P = cluster->size(), me = cluster->rank();
        ClusterReport& cr = result.cluster.emplace();
        cr.processes = P;
        for (const std::vector<int>& rows : parts)
            cr.rows.push_back(static_cast<int>(rows.size()));
        // Each process's entries in its own slots, and K's non-zeros summed in the last.
        std::vector<double> shares(3 * static_cast<std::size_t>(P) + 1, 0.0);
        shares[me] = static_cast<double>(sys.hemicubes);
        shares[P + me] = static_cast<double>(result.counts.k_bytes);
        shares[2 * P + me] = seconds_since(t) - sys.assembly_seconds;
        shares[3 * P] = static_cast<double>(sys.F.nonzeros());
        cluster->sum(shares);
        cr.hemicubes.assign(shares.begin(), shares.begin() + P);
        cr.k_bytes.assign(shares.begin() + P, shares.begin() + 2 * P);
        cr.form_factors_s.assign(shares.begin() + 2 * P, shares.begin() + 3 * P);
        result.counts.k_nonzeros = static_cast<std::int64_t>(shares[3 * P]);
        result.counts.hemicubes = 0;
        result.counts.k_bytes = 0;
        for (int q = 0; q < P; ++q) {
            result.counts.hemicubes += static_cast<std::int64_t>(cr.hemicubes[q]);
            result.counts.k_bytes += static_cast<std::int64_t>(cr.k_bytes[q]);
        }
    }
    if (cancel.cancelled())
        throw Cancelled();

    // Solve (A − K) B = E per channel [TM93, EQ 5].
    progress.phase(Phase::kSolve);
    t = Clock::now();
    const size_t n = mesh.nodes.size();
    std::array<std::vector<double>, 3> B;
    result.solver = SolverResult{};
    result.solver.converged = true;
    // The channels are independent systems: solved at once, one per thread (each
    // sweeps the shared K; the answer does not depend on the thread count).
    std::array<ChannelReport, 3> reports;
    // Start from the given values, or from the emission of each node's surface.
    for (int c = 0; c < 3; ++c) {
        if (initial) {
            B[c] = (*initial)[c];
        } else {
            B[c].resize(n);
            for (size_t i = 0; i < n; ++i)
                B[c][i] = job.scene.surfaces[mesh.nodes[i].surface].emission[c];
        }
    }
    if (cluster) {
        reports = distributed_solve(sys.A, sys.A_is_identity, sys.F, sys.rho, sys.E,
                                    parts, B, job.solver, *cluster, cancel.flag());
    } else {
        const int threads = job.form_factors.threads > 0
                                ? job.form_factors.threads
                                : tbb::this_task_arena::max_concurrency();
        tbb::task_arena arena(std::min(threads, 3));
        arena.execute([&] {
            tbb::parallel_for(0, 3, [&](int c) {
                reports[c] = solve_channel(sys.A, sys.A_is_identity, sys.F, sys.rho[c],
                                           sys.E[c], B[c], job.solver, cancel.flag());
            });
        });
    }
    for (int c = 0; c < 3; ++c) {
        ChannelReport& rep = reports[c];
        result.solver.converged = result.solver.converged && rep.converged;
        result.solver.iterations = std::max(result.solver.iterations, rep.iterations);
        result.solver.residual = std::max(result.solver.residual, rep.residual);
        if (result.solver.name.empty())
            result.solver.name = rep.solver;
        else if (result.solver.name.find(rep.solver) == std::string::npos)
            result.solver.name += "+" + rep.solver;
        result.solver.channels.push_back(std::move(rep));
    }
    result.timings.solve_s += seconds_since(t);

    result.nodes.resize(n);
    for (size_t i = 0; i < n; ++i)
        result.nodes[i] = {
            mesh.nodes[i].position, mesh.nodes[i].surface, {B[0][i], B[1][i], B[2][i]}};

    result.energy = detail::power_balance(job.scene, mesh, sys, B, result.nodes, cluster);
}

// The references of one adaptive job, fetched once and kept for all its rounds.
class KeptReferences : public ReferenceSource {
  public:
    explicit KeptReferences(ReferenceSource& outer) : m_outer(outer) {}
    std::shared_ptr<const Reference> get(const Scene& scene,
                                         const ReferenceRecipe& recipe,
                                         ProgressSink& progress,
                                         const CancelToken& cancel, std::string& origin,
                                         int threads) override {
        if (!m_reference)
            m_reference =
                m_outer.get(scene, recipe, progress, cancel, m_reference_origin, threads);
        origin = m_reference_origin;
        return m_reference;
    }
    std::shared_ptr<const MonteCarloReference> get_monte_carlo(const Scene& scene,
                                                               const MonteCarloSpec& spec,
                                                               const CancelToken& cancel,
                                                               std::string& origin,
                                                               int threads) override {
        if (!m_monte_carlo)
            m_monte_carlo = m_outer.get_monte_carlo(scene, spec, cancel,
                                                    m_monte_carlo_origin, threads);
        origin = m_monte_carlo_origin;
        return m_monte_carlo;
    }

  private:
    ReferenceSource& m_outer;
    std::shared_ptr<const Reference> m_reference;
    std::shared_ptr<const MonteCarloReference> m_monte_carlo;
    std::string m_reference_origin, m_monte_carlo_origin;
};

// Where the nodal values of a solution are negative (Undershoot), merged into `u`.
// `largest`: the largest |B̃| of the points already in `u`.
void node_undershoot(const Result& result, double largest, Undershoot& u) {
    for (const NodeResult& node : result.nodes) {
        ++u.points;
        double lowest = 0.0;
        for (double b : node.radiosity) {
            largest = std::max(largest, std::abs(b));
            lowest = std::min(lowest, b);
        }
        if (lowest < 0.0) {
            ++u.negative;
            if (lowest < u.lowest) {
                u.lowest = lowest;
                u.surface = node.surface;
                u.position = node.position;
            }
        }
    }
    u.lowest_rel = largest > 0.0 ? u.lowest / largest : 0.0;
}

// The largest-η² `keep` of `marked`, sorted by element.
std::vector<int> strongest(std::vector<int> marked, std::span<const double> eta2,
                           std::size_t keep) {
    std::stable_sort(marked.begin(), marked.end(), [&](int a, int b) {
        return eta2[static_cast<std::size_t>(a)] > eta2[static_cast<std::size_t>(b)];
    });
    marked.resize(std::min(keep, marked.size()));
    std::sort(marked.begin(), marked.end());
    return marked;
}

// The frames of one kind of point (the solve's rows, or the residual's points) by
// canonical index, the last round's views, and the next unused rotation index.
struct CarriedViews {
    std::vector<ViewFrame> frames;
    std::vector<HemicubeView> views;
    std::uint64_t next_rotation = 0;
    std::vector<std::uint8_t> chosen;  // residual points, one a element: the rule's point
};

// Round 0: every point's frame as form_factor_rows makes it without frames (the eye of
// its home element, the rotation of its canonical index), so that round 0 is the solve
// of the start mesh.
// `rule`: Galerkin's Gauss points (none: collocation's nodes).
CarriedViews first_row_frames(const Mesh& mesh, const TriangleRule* rule) {
    CarriedViews c;
    if (rule) {
        for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e)
            for (const auto& g : rule->points)
                c.frames.push_back({hemicube_eye(mesh, e, mesh.point(e, g.bary)),
                                    static_cast<std::uint64_t>(c.frames.size()), -1});
    } else {
        for (const FormFactorPoint& p : node_points(mesh))
            c.frames.push_back({hemicube_eye(mesh, p.element, p.position),
                                static_cast<std::uint64_t>(c.frames.size()), -1});
    }
    c.next_rotation = c.frames.size();
    return c;
}

CarriedViews first_indicator_frames(const Mesh& mesh, int points) {
    CarriedViews c;
    for (int e = 0; e < static_cast<int>(mesh.elements.size()); ++e) {
        const auto k = static_cast<std::uint8_t>(e % 3);  // indicator_points, round 0
        c.chosen.push_back(k);
        for (const auto& L :
             points == 1 ? indicator_points(k, 0, 1) : indicator_points(e, 0, points))
            c.frames.push_back({hemicube_eye(mesh, e, mesh.point(e, L)),
                                static_cast<std::uint64_t>(c.frames.size()), -1});
    }
    c.next_rotation = c.frames.size();
    return c;
}

// After a refinement: a kept node keeps its frame and replays its view; a new node
// sits as form_factor_rows would place it, turned by a fresh rotation index.
CarriedViews next_node_frames(CarriedViews& last, const Mesh& coarse, const Mesh& fine,
                              std::span<const int> parent) {
    CarriedViews c;
    c.next_rotation = last.next_rotation;
    const std::vector<int> kept = kept_nodes(coarse, fine, parent);
    const std::vector<FormFactorPoint> points = node_points(fine);
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (kept[i] >= 0) {
            ViewFrame f = last.frames[static_cast<std::size_t>(kept[i])];
            f.view = kept[i];
            c.frames.push_back(f);
        } else {
            c.frames.push_back({hemicube_eye(fine, points[i].element, points[i].position),
                                c.next_rotation++, -1});
        }
    }
    c.views = std::move(last.views);
    return c;
}

// After a refinement, for the points of each element (the Gauss points of `rule`, or
// the residual points of `adaptive`): an element that was not refined keeps its points'
// frames, a child gets new ones. With one residual point an element takes the next of
// the rule's points each round (so that over the rounds it samples all three: a point
// where the residual happens to vanish must not hide an element's error for good, and
// without the turn the indicator stalls on the perpendicular pair), and a child the
// point (element + round) mod 3 (indicator_points): those are new points every round,
// which render.
CarriedViews next_element_frames(CarriedViews& last, const Mesh& fine,
                                 std::span<const int> first_child,
                                 const TriangleRule* rule,
                                 const AdaptiveOptions* adaptive, int round) {
    CarriedViews c;
    c.next_rotation = last.next_rotation;
    const int points =
        adaptive ? adaptive->indicator_points : static_cast<int>(rule->points.size());
    for (std::size_t P = 0; P + 1 < first_child.size(); ++P) {
        const int lo = first_child[P], hi = first_child[P + 1];
        for (int e = lo; e < hi; ++e) {
            const bool stays = hi - lo == 1;
            if (stays && !(adaptive && points == 1)) {
                if (adaptive)
                    c.chosen.push_back(last.chosen[P]);
                for (int k = 0; k < points; ++k) {
                    const std::size_t from = P * static_cast<std::size_t>(points) + k;
                    ViewFrame f = last.frames[from];
                    f.view = static_cast<std::int64_t>(from);
                    c.frames.push_back(f);
                }
                continue;
            }
            // New points: a child's, or a lone residual point that moves on.
            std::vector<std::array<double, 3>> Ls;
            if (adaptive) {
                const auto k = static_cast<std::uint8_t>(stays ? (last.chosen[P] + 1) % 3
                                                               : (e + round) % 3);
                c.chosen.push_back(k);
                Ls = points == 1 ? indicator_points(k, 0, 1)
                                 : indicator_points(e, round, points);
            } else {
                for (const auto& g : rule->points)
                    Ls.push_back(g.bary);
            }
            for (const auto& L : Ls)
                c.frames.push_back(
                    {hemicube_eye(fine, e, fine.point(e, L)), c.next_rotation++, -1});
        }
    }
    c.views = std::move(last.views);
    return c;
}

// Adaptive refinement (JobSpec::adaptive, femrad/adaptive.hpp) from the start mesh in
// result.mesh: solve, estimate each element's residual, stop or refine the Dörfler set,
// carry the solution to the new mesh as the next solve's start, and again. The result
// holds the last round's solution, its measurements (job.error, taken every round) and
// the report of every round. Returns the seconds spent measuring.
// On a cluster every process runs the rounds: the indicator and the refinement are the
// same everywhere (the same solution, the same hemicube rotations); the decisions that
// depend on time are process 0's (agree).
double adapt(const JobSpec& job, Clock::time_point t_start, ProgressSink& progress,
             const CancelToken& cancel, ReferenceSource& references, Result& result,
             const Cluster* cluster) {
    const bool root = !cluster || cluster->rank() == 0;
    // The stops, numbered for agree(): 0 is "go on".
    static constexpr std::array<const char*, 6> kStops{
        "", "target_error", "max_rounds", "stalled", "max_nodes", "time_budget"};
    auto agreed = [&](const std::string& stop) {
        if (!cluster)
            return stop;
        const auto at = std::find(kStops.begin(), kStops.end(), stop);
        FEMRAD_CHECK(at != kStops.end());
        const int k =
            static_cast<int>(agree(*cluster, static_cast<double>(at - kStops.begin())));
        FEMRAD_CHECK(k >= 0 && k < static_cast<int>(kStops.size()));
        return std::string(kStops[k]);
    };
    const AdaptiveOptions& opt = job.adaptive;
    KeptReferences kept(references);
    AdaptiveReport& report = result.adaptive.emplace();
    std::array<std::vector<double>, 3> start;
    bool warm = false;
    bool cut = false;  // a refinement was cut to the node budget
    double measuring_s = 0.0;
    FormFactorHooks hooks;
    hooks.cancel = cancel.flag();
    // The hemicubes of the rows and of the indicator, carried from round to round: a
    // point that stays (a kept node, a Gauss or residual point of an element that was
    // not refined) keeps its frame and replays its last view (FormFactorViews).
    const bool galerkin = job.method == Method::kGalerkin;
    const TriangleRule* rule =
        galerkin ? &triangle_rule(galerkin_precision(job)) : nullptr;
    CarriedViews rows = first_row_frames(result.mesh, rule);
    CarriedViews residuals = first_indicator_frames(result.mesh, opt.indicator_points);
    std::vector<int> first_child;  // the last refinement's (first_children)
    for (int round = 0;; ++round) {
        AdaptiveRound r;
        progress.round(round, opt.max_rounds);
        Clock::time_point t = Clock::now();
        // The views' budget, shared by the rows and the residual points by their count;
        // a single residual point moves every round, so its views are not kept.
        const bool keep_residuals = opt.indicator_points > 1;
        const double points =
            static_cast<double>(rows.frames.size()) +
            (keep_residuals ? static_cast<double>(residuals.frames.size()) : 0.0);
        std::vector<HemicubeView> kept_rows(rows.frames.size());
        FormFactorViews row_views;
        row_views.frames = rows.frames;
        row_views.previous = &rows.views;
        row_views.first_child = first_child;
        // The last round possible keeps nothing.
        const bool keep = opt.reuse && round + 1 < opt.max_rounds;
        row_views.kept = keep ? &kept_rows : nullptr;
        row_views.budget = static_cast<std::size_t>(
            static_cast<double>(kAdaptiveViewBytes) * rows.frames.size() / points);
        solve_on_mesh(job, warm ? &start : nullptr, progress, cancel, result, cluster,
                      &row_views);
        rows.views = std::move(kept_rows);
        r.solve_s = seconds_since(t);
        r.elements = static_cast<std::int64_t>(result.mesh.elements.size());
        r.nodes = static_cast<std::int64_t>(result.mesh.nodes.size());
        r.hemicubes = result.counts.hemicubes;
        r.replayed = row_views.replayed.load();

        // The residual at each element's points, with the solve's form factors.
        progress.phase(Phase::kMetrics);
        t = Clock::now();
        std::vector<HemicubeView> kept_residuals(keep_residuals ? residuals.frames.size()
                                                                : 0);
        FormFactorViews residual_views;
        residual_views.frames = residuals.frames;
        residual_views.previous = &residuals.views;
        residual_views.first_child = first_child;
        residual_views.kept = keep_residuals && keep ? &kept_residuals : nullptr;
        residual_views.budget = kAdaptiveViewBytes - row_views.budget;
        FormFactorHooks residual_hooks = hooks;
        residual_hooks.views = &residual_views;
        FormFactorOptions residual_ff = mesh_form_factors(job, result.mesh);
        if (opt.indicator_resolution > 0 &&
            residual_ff.kernel == FormFactorKernel::kHemicube) {
            residual_ff.resolution = opt.indicator_resolution;
            residual_ff.hemicube_kernel = choose_hemicube_kernel(
                job.form_factors.hemicube_kernel, result.mesh.elements.size(),
                residual_ff.resolution);
        }
        ElementIndicator ind = residual_indicator(
            job.scene, result.mesh, result.nodes, residual_ff, opt.indicator_points,
            round, residual_hooks, cluster, residuals.chosen);
        residuals.views = std::move(kept_residuals);
        if (cancel.cancelled())
            throw Cancelled();
        r.indicator_s = seconds_since(t);
        result.timings.adapt_s += r.indicator_s;
        r.indicator_hemicubes = ind.hemicubes;
        r.indicator_replayed = residual_views.replayed.load();
        r.indicator = ind.rms();
        r.indicator_rel = ind.rms_rel();

        // EQ 10 of every round, against references fetched once. Only the last round's
        // measurement stays in the result, with its warnings.
        if (measures(job.error) && root) {
            t = Clock::now();
            const std::size_t warnings = result.warnings.size();
            measure(job, result, kept, progress, cancel);
            const Metrics& m = *result.metrics;
            if (m.error)
                r.error_rel = m.error->rms_rel_luminance;
            if (m.monte_carlo) {
                r.monte_carlo_rel = m.monte_carlo->rms_rel_luminance;
                r.monte_carlo_rel_uncertainty = m.monte_carlo->uncertainty_rel_luminance;
            }
            result.warnings.resize(warnings);
            measuring_s += seconds_since(t);
        }

        // Stop at the target, the round limit, or when the next round would pass the
        // time budget (its time taken as this round's, scaled by the nodes).
        const double elapsed = seconds_since(t_start) - measuring_s;
        const double round_s = r.solve_s + r.indicator_s;
        // Stalled: the indicator fell by less than kStall in each of the last two
        // rounds. It cannot fall below the hemicube's own noise in the gathered light
        // (about 1e−3 of B at N = 100, docs/performance.md), and there it only ranks
        // noise.
        constexpr double kStall = 0.05;
        const auto& done = report.rounds;
        const bool stalled =
            done.size() >= 2 &&
            r.indicator_rel > (1.0 - kStall) * done[done.size() - 1].indicator_rel &&
            done[done.size() - 1].indicator_rel >
                (1.0 - kStall) * done[done.size() - 2].indicator_rel;
        if (r.indicator_rel <= opt.target_error)
            report.stop = "target_error";
        else if (round + 1 >= opt.max_rounds)
            report.stop = "max_rounds";
        else if (stalled)
            report.stop = "stalled";
        else if (cut)
            report.stop = "max_nodes";  // the last refinement was cut to fit already
        else if (opt.time_budget > 0.0 && elapsed + round_s > opt.time_budget)
            report.stop = "time_budget";
        report.stop = agreed(report.stop);

        std::vector<int> marked;
        RefinedMesh fine;
        if (report.stop.empty()) {
            // Refine the Dörfler set; above the node budget, only its strongest half,
            // and so on, until the mesh fits.
            t = Clock::now();
            marked = dorfler_mark(ind.eta2, opt.fraction);
            const auto least = static_cast<std::size_t>(
                std::ceil(opt.min_growth * static_cast<double>(ind.eta2.size())));
            if (marked.size() < least) {
                std::vector<int> all(ind.eta2.size());
                std::iota(all.begin(), all.end(), 0);
                marked = strongest(std::move(all), ind.eta2, least);
            }
            fine = refine(result.mesh, marked);
            while (static_cast<std::int64_t>(fine.mesh.nodes.size()) > opt.max_nodes &&
                   marked.size() > 1) {
                marked = strongest(std::move(marked), ind.eta2, marked.size() / 2);
                fine = refine(result.mesh, marked);
                cut = true;
            }
            if (marked.empty() ||
                static_cast<std::int64_t>(fine.mesh.nodes.size()) > opt.max_nodes)
                report.stop = "max_nodes";
            else if (elapsed + round_s * static_cast<double>(fine.mesh.nodes.size()) /
                                   static_cast<double>(r.nodes) >
                         opt.time_budget &&
                     opt.time_budget > 0.0)
                report.stop = "time_budget";
            report.stop = agreed(report.stop);
            result.timings.mesh_s += seconds_since(t);
        }
        if (!report.stop.empty()) {
            report.rounds.push_back(r);
            report.indicator.resize(ind.eta2.size());
            for (std::size_t e = 0; e < ind.eta2.size(); ++e)
                report.indicator[e] = std::sqrt(ind.eta2[e]);
            report.undershoot = ind.undershoot;
            node_undershoot(result, ind.largest, report.undershoot);
            return measuring_s;
        }
        r.marked = static_cast<std::int64_t>(marked.size());
        report.rounds.push_back(r);

        // The next round starts from this solution, carried to the refined mesh, and
        // from this round's views of the points that stay.
        start = transfer(result.mesh, result.nodes, fine.mesh, fine.parent);
        warm = true;
        first_child = first_children(fine.parent, result.mesh.elements.size());
        rows = galerkin ? next_element_frames(rows, fine.mesh, first_child, rule, nullptr,
                                              round + 1)
                        : next_node_frames(rows, result.mesh, fine.mesh, fine.parent);
        residuals = next_element_frames(residuals, fine.mesh, first_child, nullptr, &opt,
                                        round + 1);
        result.mesh = std::move(fine.mesh);
        progress.phase(Phase::kMesh);
        progress.meshed(cost(job, counts_of(job.scene, result.mesh)));
        if (cancel.cancelled())
            throw Cancelled();
    }
}

Result solve_local(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
                   ReferenceSource& references, const Cluster* cluster) {
    const Clock::time_point t_start = Clock::now();
    const std::vector<SceneWarning> scene_warnings = check(job);
    (void)check_reference(job);
    if (cluster && job.solver.kind == SolverKind::kMassIteration)
        throw InputError(JobField::kSolverKind,
                         "mass-iteration needs all of A on one process; on several "
                         "processes use auto, gauss-seidel or bicgstab");
    const bool root = !cluster || cluster->rank() == 0;
    Result result;
    result.scene_name = job.scene.name;
    result.method = job.method;
    result.degree = job.degree;
    for (const SceneWarning& w : scene_warnings)
        result.warnings.push_back(Warning::about_scene(w.pointer, w.message));

    // Mesh.
    progress.phase(Phase::kMesh);
    Clock::time_point t = Clock::now();
    result.mesh = mesh_in_place(job, kMaxMeshElements);
    result.timings.mesh_s = seconds_since(t);
    // The job's cost on its real mesh, before anything proportional to it is allocated:
    // a caller may refuse it here (ProgressSink::meshed).
    progress.meshed(cost(job, counts_of(job.scene, result.mesh)));
    if (cancel.cancelled())
        throw Cancelled();

    const bool galerkin = job.method == Method::kGalerkin;
    result.precision = galerkin ? galerkin_precision(job) : 0;
    if (galerkin && result.precision < job.degree)
        result.warnings.push_back(Warning::about(
            JobField::kPrecision,
            std::to_string(result.precision) + " is below the basis degree " +
                std::to_string(job.degree) +
                ": the quadrature no longer integrates the basis functions exactly, so K "
                "and A disagree and even a uniform radiosity is not reproduced exactly"));
    double measuring_s = 0.0;
    if (job.mesh_type == MeshType::kAdaptive)
        measuring_s = adapt(job, t_start, progress, cancel, references, result, cluster);
    else
        solve_on_mesh(job, nullptr, progress, cancel, result, cluster);
    if (!result.solver.converged)
        result.warnings.push_back(Warning::about(
            JobField::kSolver,
            "did not converge; the radiosity is the last iterate, not a solution"));
    if (std::optional<Warning> w = negative_radiosity_warning(job, result))
        result.warnings.push_back(std::move(*w));

    // The solve's time; measuring it is timed apart (Metrics::seconds). An adaptive
    // job measured its last round already.
    result.timings.total_s = seconds_since(t_start) - measuring_s;
    if (job.mesh_type != MeshType::kAdaptive && root)
        measure(job, result, references, progress, cancel);
    // The probes' B̃, here in the frame; their Monte Carlo estimates come in the scene's
    // own units (solve()).
    if (job.probes && root) {
        const std::vector<SurfaceSample> at =
            MonteCarloScene(job.scene).locate(job.probes->points);
        const Field field = mesh_field(result.mesh, result.nodes);
        ProbeResult& pr = result.probes.emplace();
        for (const SurfaceSample& p : at) {
            pr.surface.push_back(p.surface);
            pr.position.push_back(p.position);
            pr.radiosity.push_back(field(p.surface, p.position));
        }
    }
    return result;
}

}  // namespace

// The same mesh solve() builds: meshed in the scene's frame, then moved back, so that
// it is bit for bit the mesh of a solve (a reference cache rebuilds it).
Mesh mesh_for(const JobSpec& job, std::int64_t max_elements) {
    check_parameters(job);
    (void)validate(job.scene);
    SceneFrame frame;
    const JobSpec local = local_job(job, frame);
    try {
        Mesh mesh = mesh_in_place(local, max_elements);
        to_world(mesh, frame);
        return mesh;
    } catch (const InputError& e) {
        rethrow_in_frame(e, frame);
    }
}

JobEstimate estimate(const JobSpec& job, std::int64_t mesh_limit) {
    SceneFrame frame;
    const JobSpec local = local_job(job, frame);
    try {
        return estimate_local(local, mesh_limit);
    } catch (const InputError& e) {
        rethrow_in_frame(e, frame);
    }
}

// Neither position nor units may change the answer. A scene far from the origin (fig1
// moved by 1e8) keeps only ~1e-8 of its size in each coordinate, and every relative
// tolerance of the hemicube, the meshers and point location is far below that; a scene
// of 1e100 units has areas near the top of the double range and squared areas beyond
// it. So the job is solved in its scene's frame (SceneFrame): coordinates relative to
// the centre of the scene's bounding box, where the precision is that of the scene's own
// size, scaled by a power of two when the size is far from ordinary, and the result is
// moved back at the end. The subtraction is exact for coordinates within a factor of 2
// of the centre (Sterbenz) and the scaling is exact, so the scene's geometry changes by
// nothing beyond the rounding of its input.
namespace {

Result solve_framed(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
                    ReferenceSource& references, const Cluster* cluster) {
    SceneFrame frame;
    const JobSpec local = local_job(job, frame);
    FramedReferences framed(references, job.scene, frame);
    Result result;
    try {
        result = solve_local(local, progress, cancel, framed, cluster);
    } catch (const InputError& e) {
        rethrow_in_frame(e, frame);
    }
    to_world(result, frame);
    // The probes' Monte Carlo estimates, on the scene as given: the same as `femrad
    // probe --monte-carlo` computes (probe_monte_carlo), bit for bit.
    if (job.probes && job.probes->monte_carlo && result.probes) {
        progress.phase(Phase::kMetrics);
        ProbeResult& pr = *result.probes;
        const MonteCarloScene mc(job.scene);
        MonteCarloOptions o = *job.probes->monte_carlo;
        o.threads = job.form_factors.threads;
        pr.monte_carlo = mc.estimate(mc.locate(job.probes->points), o, cancel, &pr.stats);
    }
    progress.phase(Phase::kDone);
    return result;
}

}  // namespace

Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
             ReferenceSource& references) {
    return solve_framed(job, progress, cancel, references, nullptr);
}

Result solve(const JobSpec& job, ProgressSink& progress, const CancelToken& cancel,
             ReferenceSource& references, const Cluster& cluster) {
    return solve_framed(job, progress, cancel, references,
                        cluster.size() > 1 ? &cluster : nullptr);
}

ProbeResult probe_monte_carlo(const Scene& scene, const std::vector<ProbePoint>& points,
                              const MonteCarloOptions& options,
                              const CancelToken& cancel) {
    ProbeSpec spec;
    spec.points = points;
    spec.monte_carlo = options;
    check_probes(spec);
    const MonteCarloScene mc(scene);
    const std::vector<SurfaceSample> at = mc.locate(points);
    ProbeResult pr;
    for (const SurfaceSample& p : at) {
        pr.surface.push_back(p.surface);
        pr.position.push_back(p.position);
    }
    pr.radiosity.assign(at.size(), std::nullopt);
    pr.monte_carlo = mc.estimate(at, options, cancel, &pr.stats);
    return pr;
}

}  // namespace femrad
