// femrad service — admission: a posted job is read, estimated and held to the server's
// limits before it is queued (admit, validate), and held to them again once a worker has
// meshed it (check_meshed) (docs/service.md).
#include <femrad/error.hpp>
#include <femrad/io/job_json.hpp>

#include <sstream>
#include <string>

#include "jobs.hpp"
#include "jobs_internal.hpp"

namespace femrad::service {
namespace {

using nlohmann::json;

// The field that decides the mesh size, for a limit problem's pointer.
JobField mesh_field(const JobSpec& job) {
    if (job.target_elements > 0)
        return JobField::kTargetElements;
    if (job.max_edge > 0.0)
        return JobField::kMaxEdge;
    return JobField::kMesh;
}

Problem limit_problem(const std::string& limit, const std::string& pointer,
                      double estimate, double maximum, const std::string& what) {
    std::ostringstream d;
    d << pointer << ": the job needs an estimated " << estimate << " " << what
      << ", above this server's limit of " << maximum << " (" << limit << ")";
    return Problem(422, "limit-exceeded", "The job is larger than this server accepts",
                   d.str(),
                   {{"pointer", pointer},
                    {"limit", limit},
                    {"estimate", estimate},
                    {"maximum", maximum}});
}

}  // namespace

// An engine input error as a problem pointing into the job document (io::job_pointer:
// a field's pointer, a scene's under /scene).
Problem problem_from(const InputError& e) {
    return invalid_job(io::job_pointer(e), e.reason());
}

// The limits a job is held to once it is meshed (a discontinuity mesh is only guessed at
// admission): the same as admission's, as an InputError that fails the job.
// The reference's solves report their mesh as the reference's share (the reference_*
// fields, no elements of the job's own): held to the same limits at /error/reference.
void check_meshed(const JobEstimate& e, const Limits& L) {
    const bool reference = e.reference_solves > 0;
    auto over = [&](const char* limit, double value, double maximum, const char* what) {
        std::ostringstream d;
        d << (reference ? "the reference's mesh" : "the job's mesh") << " needs " << value
          << " " << what << ", above this server's limit of " << maximum << " (" << limit
          << ")";
        throw InputError(reference ? JobField::kReference : JobField::kMesh, d.str());
    };
    const std::int64_t elements = reference ? e.reference_elements : e.elements;
    const std::int64_t hemicubes = reference ? e.reference_hemicubes : e.hemicubes;
    const std::int64_t k_bytes = reference ? e.reference_k_bytes : e.k_bytes;
    if (elements > L.max_elements)
        over("max-elements", static_cast<double>(elements),
             static_cast<double>(L.max_elements), "elements");
    if (hemicubes > L.max_hemicubes)
        over("max-hemicubes", static_cast<double>(hemicubes),
             static_cast<double>(L.max_hemicubes),
             reference ? "hemicubes for each solve" : "hemicubes");
    if (e.cell_visits > L.max_cell_visits)
        over("max-cell-visits", e.cell_visits, L.max_cell_visits,
             reference ? "hemicube cell visits over its solves" : "hemicube cell visits");
    if (k_bytes > L.max_k_bytes)
        over("max-k-bytes", static_cast<double>(k_bytes),
             static_cast<double>(L.max_k_bytes),
             reference ? "bytes for its matrix K" : "bytes for the matrix K");
    if (e.memory_bytes > L.max_job_bytes)
        over("max-job-bytes", static_cast<double>(e.memory_bytes),
             static_cast<double>(L.max_job_bytes), "bytes of memory");
}

JobManager::Admission JobManager::admit(const json& body) const {
    Admission a;
    if (!body.is_object())
        throw invalid_job(
            "", "a job must be a JSON object, not " + std::string(body.type_name()));
    try {
        a.spec = io::job_from_json(body, &a.warnings);
        a.estimate = femrad::estimate(a.spec, m_options.limits.max_elements);
        a.normalized = io::job_to_json(a.spec);
        const ErrorSpec& err = a.spec.error;
        if (err.reference != ErrorSpec::Reference::kNone &&
            m_references.has(a.spec.scene, err.reference == ErrorSpec::Reference::kAuto
                                               ? ReferenceRecipe{}
                                               : err.recipe)) {
            // The worker reads the reference from the cache instead of computing it:
            // the job is charged its own work only. (Should the file turn out not to be
            // trusted, it is computed again, and its real mesh is still held to the
            // limits in the worker, check_meshed.)
            JobSpec own = a.spec;
            own.error.reference = ErrorSpec::Reference::kNone;
            const JobEstimate without =
                femrad::estimate(own, m_options.limits.max_elements);
            a.estimate.cell_visits = without.cell_visits;
            a.estimate.memory_bytes = without.memory_bytes;
            a.reference_cached = true;
        }
        // The same for the Monte Carlo estimates: read, not traced, so their paths are
        // not charged (their points' memory still is: the worker holds them either way).
        // A file that is not trusted is traced after all, uncharged; its paths are
        // bounded by the job's own spec.
        a.monte_carlo_cached = err.monte_carlo && m_references.has_monte_carlo(
                                                      a.spec.scene, *err.monte_carlo);
    } catch (const InputError& e) {
        throw problem_from(e);
    }
    const Limits& L = m_options.limits;
    const JobEstimate& e = a.estimate;
    const bool charge_reference = !a.reference_cached;
    const std::string mesh = io::job_pointer(mesh_field(a.spec));
    const std::string reference = io::job_pointer(JobField::kReference);
    if (e.elements > L.max_elements)
        throw limit_problem("max-elements", mesh, static_cast<double>(e.elements),
                            static_cast<double>(L.max_elements), "elements");
    if (charge_reference && e.reference_elements > L.max_elements)
        throw limit_problem(
            "max-elements", reference, static_cast<double>(e.reference_elements),
            static_cast<double>(L.max_elements), "elements for the reference");
    if (e.hemicubes > L.max_hemicubes)
        throw limit_problem("max-hemicubes", mesh, static_cast<double>(e.hemicubes),
                            static_cast<double>(L.max_hemicubes), "hemicubes");
    if (charge_reference && e.reference_hemicubes > L.max_hemicubes)
        throw limit_problem(
            "max-hemicubes", reference, static_cast<double>(e.reference_hemicubes),
            static_cast<double>(L.max_hemicubes), "hemicubes for each reference solve");
    // Every cell the job visits: its own hemicubes, the reference's over all its solves
    // and the residual's; the pointer names the largest share.
    if (e.cell_visits > L.max_cell_visits) {
        const double own =
            static_cast<double>(e.hemicubes) * static_cast<double>(e.cells_per_hemicube);
        const double reference_visits = e.cell_visits - own - e.residual_cell_visits;
        JobField largest = JobField::kResolution;
        if (reference_visits > own && reference_visits > e.residual_cell_visits)
            largest = JobField::kReference;
        else if (e.residual_cell_visits > own)
            largest = JobField::kResidualPoints;
        throw limit_problem("max-cell-visits", io::job_pointer(largest), e.cell_visits,
                            L.max_cell_visits, "hemicube cell visits");
    }
    if (e.k_bytes > L.max_k_bytes)
        throw limit_problem("max-k-bytes", mesh, static_cast<double>(e.k_bytes),
                            static_cast<double>(L.max_k_bytes), "bytes for the matrix K");
    if (charge_reference && e.reference_k_bytes > L.max_k_bytes)
        throw limit_problem(
            "max-k-bytes", reference, static_cast<double>(e.reference_k_bytes),
            static_cast<double>(L.max_k_bytes), "bytes for the reference's matrix K");
    if (e.image_pixels > L.max_image_pixels)
        throw limit_problem(
            "max-image-pixels", "/scene/camera", static_cast<double>(e.image_pixels),
            static_cast<double>(L.max_image_pixels), "pixels for the camera's image");
    // Every path the job traces: its Monte Carlo reference's (unless cached) and its
    // probes'; the pointer names the larger share.
    const double reference_paths =
        a.monte_carlo_cached ? 0.0 : static_cast<double>(e.monte_carlo_paths);
    const double paths = reference_paths + static_cast<double>(e.probe_paths);
    if (paths > L.max_monte_carlo_paths)
        throw limit_problem(
            "max-monte-carlo-paths",
            io::job_pointer(reference_paths >= static_cast<double>(e.probe_paths)
                                ? JobField::kMonteCarlo
                                : JobField::kProbeMonteCarlo),
            paths, L.max_monte_carlo_paths, "Monte Carlo paths");
    if (e.memory_bytes > L.max_job_bytes)
        throw limit_problem("max-job-bytes", mesh, static_cast<double>(e.memory_bytes),
                            static_cast<double>(L.max_job_bytes), "bytes of memory");
    return a;
}

json JobManager::validate(const json& body) const {
    Admission a = admit(body);
    return {{"valid", true},
            {"job", a.normalized},
            {"estimate",
             estimate_to_json(a.estimate, a.reference_cached, a.monte_carlo_cached)},
            {"warnings", a.warnings}};
}

}  // namespace femrad::service
