// femrad — the fields of a job (JobSpec) as the engine names them.
//
// check() (femrad/job.hpp) and the kernels refuse a job against one of these fields;
// the engine knows no document format, so where a field sits in a document is the
// reader's business (femrad::io keeps one table of JSON pointers, job_json.cpp).
#pragma once

#include <string_view>

namespace femrad {

enum class JobField {
    kJob,             // the job as a whole
    kMesh,            // mesh_type, max_edge and target_elements together
    kMeshType,        // JobSpec::mesh_type
    kMaxEdge,         // JobSpec::max_edge
    kTargetElements,  // JobSpec::target_elements
    kDegree,          // JobSpec::degree
    kMethod,          // JobSpec::method
    kPrecision,       // JobSpec::precision
    kKernel,          // FormFactorOptions::kernel
    kResolution,      // FormFactorOptions::resolution
    kRotation,        // FormFactorOptions::rotation
    kCells,           // FormFactorOptions::cells
    kHemicubeKernel,  // FormFactorOptions::hemicube_kernel
    kThreads,         // FormFactorOptions::threads
    kSeed,            // JobSpec::seed
    kSolver,          // SolverOptions as a whole (a solve that did not converge)
    kSolverKind,      // SolverOptions::kind
    kTolerance,       // SolverOptions::tolerance
    kMaxIterations,   // SolverOptions::max_iterations
    kKValues,         // SolverOptions::k_values
    kError,           // ErrorSpec as a whole
    kReference,       // ErrorSpec::reference, and the recipe as a whole
    kReferenceMeshType,
    kReferenceDegree,
    kReferenceMethod,
    kReferencePrecision,
    kReferenceMaxEdge,
    kReferenceTargetElements,
    kReferenceResolution,
    kReferenceSolves,
    kReferenceSeed,
    kSampleSpacing,                // SampleOptions::spacing
    kSamplePattern,                // SampleOptions::pattern
    kResidualPoints,               // ErrorSpec::residual_points
    kResidualResolution,           // ErrorSpec::residual_resolution
    kMonteCarlo,                   // ErrorSpec::monte_carlo as a whole
    kMonteCarloPoints,             // MonteCarloSpec::points
    kMonteCarloSamples,            // MonteCarloOptions::samples
    kMonteCarloTargetStderr,       // MonteCarloOptions::target_stderr
    kMonteCarloMaxSamples,         // MonteCarloOptions::max_samples
    kMonteCarloSeed,               // MonteCarloOptions::seed
    kProbes,                       // JobSpec::probes as a whole
    kProbePoints,                  // ProbeSpec::points
    kProbeMonteCarlo,              // ProbeSpec::monte_carlo as a whole
    kProbeSamples,                 // ... its samples
    kProbeTargetStderr,            // ... its target_stderr
    kProbeMaxSamples,              // ... its max_samples
    kProbeSeed,                    // ... its seed
    kAdaptiveStart,                // AdaptiveOptions::start
    kAdaptiveTargetError,          // AdaptiveOptions::target_error
    kAdaptiveMaxNodes,             // AdaptiveOptions::max_nodes
    kAdaptiveMaxRounds,            // AdaptiveOptions::max_rounds
    kAdaptiveFraction,             // AdaptiveOptions::fraction
    kAdaptiveIndicatorPoints,      // AdaptiveOptions::indicator_points
    kAdaptiveTimeBudget,           // AdaptiveOptions::time_budget
    kAdaptiveMinGrowth,            // AdaptiveOptions::min_growth
    kAdaptiveReuse,                // AdaptiveOptions::reuse
    kAdaptiveIndicatorResolution,  // AdaptiveOptions::indicator_resolution
};
// One past the last field, for tables that cover every field.
constexpr int kJobFieldCount =
    static_cast<int>(JobField::kAdaptiveIndicatorResolution) + 1;

// The field's name in the engine's terms: the member of JobSpec that holds it
// ("form_factors.resolution", "error.recipe.degree").
constexpr std::string_view name(JobField f) {
    switch (f) {
        case JobField::kJob:
            return "job";
        case JobField::kMesh:
            return "mesh";
        case JobField::kMeshType:
            return "mesh_type";
        case JobField::kMaxEdge:
            return "max_edge";
        case JobField::kTargetElements:
            return "target_elements";
        case JobField::kDegree:
            return "degree";
        case JobField::kMethod:
            return "method";
        case JobField::kPrecision:
            return "precision";
        case JobField::kKernel:
            return "form_factors.kernel";
        case JobField::kResolution:
            return "form_factors.resolution";
        case JobField::kRotation:
            return "form_factors.rotation";
        case JobField::kCells:
            return "form_factors.cells";
        case JobField::kHemicubeKernel:
            return "form_factors.hemicube_kernel";
        case JobField::kThreads:
            return "form_factors.threads";
        case JobField::kSeed:
            return "seed";
        case JobField::kSolver:
            return "solver";
        case JobField::kSolverKind:
            return "solver.kind";
        case JobField::kTolerance:
            return "solver.tolerance";
        case JobField::kMaxIterations:
            return "solver.max_iterations";
        case JobField::kKValues:
            return "solver.k_values";
        case JobField::kError:
            return "error";
        case JobField::kReference:
            return "error.reference";
        case JobField::kReferenceMeshType:
            return "error.recipe.mesh_type";
        case JobField::kReferenceDegree:
            return "error.recipe.degree";
        case JobField::kReferenceMethod:
            return "error.recipe.method";
        case JobField::kReferencePrecision:
            return "error.recipe.precision";
        case JobField::kReferenceMaxEdge:
            return "error.recipe.max_edge";
        case JobField::kReferenceTargetElements:
            return "error.recipe.target_elements";
        case JobField::kReferenceResolution:
            return "error.recipe.resolution";
        case JobField::kReferenceSolves:
            return "error.recipe.solves";
        case JobField::kReferenceSeed:
            return "error.recipe.seed";
        case JobField::kSampleSpacing:
            return "error.sampling.spacing";
        case JobField::kSamplePattern:
            return "error.sampling.pattern";
        case JobField::kResidualPoints:
            return "error.residual_points";
        case JobField::kResidualResolution:
            return "error.residual_resolution";
        case JobField::kMonteCarlo:
            return "error.monte_carlo";
        case JobField::kMonteCarloPoints:
            return "error.monte_carlo.points";
        case JobField::kMonteCarloSamples:
            return "error.monte_carlo.options.samples";
        case JobField::kMonteCarloTargetStderr:
            return "error.monte_carlo.options.target_stderr";
        case JobField::kMonteCarloMaxSamples:
            return "error.monte_carlo.options.max_samples";
        case JobField::kMonteCarloSeed:
            return "error.monte_carlo.options.seed";
        case JobField::kProbes:
            return "probes";
        case JobField::kProbePoints:
            return "probes.points";
        case JobField::kProbeMonteCarlo:
            return "probes.monte_carlo";
        case JobField::kProbeSamples:
            return "probes.monte_carlo.samples";
        case JobField::kProbeTargetStderr:
            return "probes.monte_carlo.target_stderr";
        case JobField::kProbeMaxSamples:
            return "probes.monte_carlo.max_samples";
        case JobField::kProbeSeed:
            return "probes.monte_carlo.seed";
        case JobField::kAdaptiveStart:
            return "adaptive.start";
        case JobField::kAdaptiveTargetError:
            return "adaptive.target_error";
        case JobField::kAdaptiveMaxNodes:
            return "adaptive.max_nodes";
        case JobField::kAdaptiveMaxRounds:
            return "adaptive.max_rounds";
        case JobField::kAdaptiveFraction:
            return "adaptive.fraction";
        case JobField::kAdaptiveIndicatorPoints:
            return "adaptive.indicator_points";
        case JobField::kAdaptiveTimeBudget:
            return "adaptive.time_budget";
        case JobField::kAdaptiveMinGrowth:
            return "adaptive.min_growth";
        case JobField::kAdaptiveReuse:
            return "adaptive.reuse";
        case JobField::kAdaptiveIndicatorResolution:
            return "adaptive.indicator_resolution";
    }
    return "job";
}

}  // namespace femrad
