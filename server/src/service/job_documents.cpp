// femrad service — what a client reads about jobs: the status document with its progress
// and links, the estimate's JSON, the files a finished job serves, and health
// (docs/service.md, schema/status.schema.json).
#include <algorithm>
#include <chrono>
#include <string>

#include "jobs.hpp"
#include "jobs_internal.hpp"

namespace femrad::service {
namespace {

using nlohmann::json;

// A round's (or a job's) fraction from its phase: the hemicubes are nearly all of it
// (docs/service.md).
double phase_fraction_within(const Job& job) {
    // The share of the phase's hemicubes done.
    const auto hemicubes = [&job] {
        const double total = static_cast<double>(job.hemicubes_total.load());
        const double done = static_cast<double>(job.hemicubes_done.load());
        return total > 0 ? std::min(1.0, done / total) : 0.0;
    };
    if (job.phase == "queued" || job.phase == "mesh")
        return 0.0;
    if (job.phase == "form_factors")
        return 0.02 + 0.88 * hemicubes();
    if (job.phase == "assembly")
        return 0.9;
    if (job.phase == "solve")
        return 0.95;
    if (job.phase == "reference")
        return 0.96 + 0.02 * hemicubes();
    if (job.phase == "metrics")
        return 0.98;
    return 1.0;
}

// The fraction of a job's work that is done. An adaptive job's rounds are equal shares
// of at most `rounds`, each with its phases' fractions within it: the fraction jumps to
// 1 when the job stops early, and a later round, on a larger mesh, takes longer than its
// share.
double phase_fraction(const Job& job) {
    const int rounds = job.rounds.load(), round = job.round.load();
    const double within = phase_fraction_within(job);
    if (rounds > 0 && round >= 0 && job.phase != "done")
        return std::min(1.0, (std::min(round, rounds - 1) + within) / rounds);
    return within;
}

}  // namespace

// The status document's estimate (schema/status.schema.json#/$defs/estimate).
// reference_cached: the reference cache has the job's reference, which admission did not
// charge (its counts are shown, its solves' cells and memory are not in the totals).
// monte_carlo_cached: the cache has the job's Monte Carlo estimates, whose paths
// admission did not charge (they are shown all the same).
json estimate_to_json(const JobEstimate& e, bool reference_cached,
                      bool monte_carlo_cached) {
    json reference = nullptr;
    if (e.reference_solves > 0)
        reference = {{"elements", e.reference_elements},
                     {"hemicubes", e.reference_hemicubes},
                     {"solves", e.reference_solves},
                     {"k_bytes", e.reference_k_bytes},
                     {"cached", reference_cached}};
    return {{"elements", e.elements},
            {"nodes", e.nodes},
            {"hemicubes", e.hemicubes},
            {"cells_per_hemicube", e.cells_per_hemicube},
            {"k_bytes", e.k_bytes},
            {"meshed", e.meshed},
            {"cell_visits", e.cell_visits},
            {"reference", reference},
            {"residual_cell_visits", e.residual_cell_visits},
            {"monte_carlo_paths", e.monte_carlo_paths},
            {"probe_paths", e.probe_paths},
            {"monte_carlo_cached", monte_carlo_cached},
            {"image_pixels", e.image_pixels},
            {"memory_bytes", e.memory_bytes}};
}

// Reads what estimate_to_json wrote (a job stored before a field existed reads 0).
JobEstimate estimate_from_json(const json& j, bool& reference_cached,
                               bool& monte_carlo_cached) {
    JobEstimate e;
    e.elements = j.value("elements", std::int64_t{0});
    e.nodes = j.value("nodes", std::int64_t{0});
    e.hemicubes = j.value("hemicubes", std::int64_t{0});
    e.cells_per_hemicube = j.value("cells_per_hemicube", std::int64_t{0});
    e.k_bytes = j.value("k_bytes", std::int64_t{0});
    e.meshed = j.value("meshed", false);
    e.cell_visits = j.value("cell_visits", 0.0);
    e.residual_cell_visits = j.value("residual_cell_visits", 0.0);
    e.monte_carlo_paths = j.value("monte_carlo_paths", std::int64_t{0});
    e.probe_paths = j.value("probe_paths", std::int64_t{0});
    monte_carlo_cached = j.value("monte_carlo_cached", false);
    e.image_pixels = j.value("image_pixels", std::int64_t{0});
    e.memory_bytes = j.value("memory_bytes", std::int64_t{0});
    reference_cached = false;
    if (j.contains("reference") && j["reference"].is_object()) {
        const json& r = j["reference"];
        e.reference_elements = r.value("elements", std::int64_t{0});
        e.reference_hemicubes = r.value("hemicubes", std::int64_t{0});
        e.reference_solves = r.value("solves", std::int64_t{0});
        e.reference_k_bytes = r.value("k_bytes", std::int64_t{0});
        reference_cached = r.value("cached", false);
    }
    return e;
}

json JobManager::status_locked(const Job& job) const {
    auto nullable = [](const std::string& s) { return s.empty() ? json() : json(s); };
    const bool running = job.state == JobState::kRunning;
    if (running || job.state == JobState::kSucceeded)
        job.fraction = std::max(
            job.fraction, job.state == JobState::kSucceeded ? 1.0 : phase_fraction(job));
    json eta;
    const double ref_done = static_cast<double>(job.hemicubes_done.load());
    const double ref_total = static_cast<double>(job.hemicubes_total.load());
    if (running && job.phase == "reference" && ref_done > 0 && ref_total >= ref_done) {
        // A reference being computed: its own hemicube rate, not the job's fraction.
        const double elapsed =
            std::chrono::duration<double>(Clock::now() - job.phase_start).count();
        eta = elapsed * (ref_total - ref_done) / ref_done;
    } else if (running && job.fraction > 0.02) {
        const double elapsed =
            std::chrono::duration<double>(Clock::now() - job.run_start).count();
        eta = elapsed * (1.0 - job.fraction) / job.fraction;
    } else if (job.state == JobState::kSucceeded) {
        eta = 0.0;
    }
    const std::string self = "/v1/jobs/" + job.id;
    json links = {{"self", self}};
    if (job.has_result)
        links["result"] = self + "/result";
    if (job.has_render) {
        links["render.exr"] = self + "/render.exr";
        links["render.png"] = self + "/render.png";
    }
    if (job.has_floor)
        links["floor.exr"] = self + "/floor.exr";
    if (job.has_model) {
        links["model.glb"] = self + "/model.glb";
        links["model.ply"] = self + "/model.ply";
    }
    if (!finished(job.state))
        links["cancel"] = self + ":cancel";
    return {{"id", job.id},
            {"status", to_string(job.state)},
            {"created", job.created},
            {"started", nullable(job.started)},
            {"finished", nullable(job.finished)},
            {"cancel_requested", job.cancel_requested},
            {"progress",
             {{"phase", job.phase},
              {"fraction", job.fraction},
              {"hemicubes_done", job.hemicubes_done.load()},
              {"hemicubes_total", job.hemicubes_total.load()},
              {"round", job.rounds.load() > 0 ? json(job.round.load()) : json()},
              {"rounds", job.rounds.load() > 0 ? json(job.rounds.load()) : json()},
              {"eta_seconds", eta}}},
            {"estimate", estimate_to_json(job.estimate, job.reference_cached,
                                          job.monte_carlo_cached)},
            {"error", job.error},
            {"links", links}};
}

json JobManager::status(const std::string& id) const {
    std::lock_guard lock(m_mutex);
    return status_locked(*find_locked(id));
}

JobFile JobManager::file(const std::string& id, const std::string& name) const {
    std::string content_type = "application/json";
    if (name == "job") {
        // The normalised job, at any state: what the engine is asked to solve.
        {
            std::lock_guard lock(m_mutex);
            (void)find_locked(id);
        }
        const auto text = m_store.read(id, kJobFile);
        if (!text || !json::accept(*text))
            throw not_found("job " + id + " has no readable job document");
        return {json::parse(*text).value("job", json::object()).dump(), content_type};
    }
    {
        std::lock_guard lock(m_mutex);
        const auto job = find_locked(id);
        const bool is_result = name == kResultFile || name == kResultNoMeshFile;
        if (!finished(job->state))
            throw Problem(409, "not-ready", "The job has not finished",
                          "job " + id + " is " + to_string(job->state) + "; " +
                              (is_result ? "its result" : name) +
                              " exists once it has succeeded",
                          {{"job_status", to_string(job->state)}});
        if (is_result) {
            if (!job->has_result)
                throw Problem(
                    409, "not-ready", "The job has no result",
                    "job " + id + " " + to_string(job->state) + " without a result",
                    {{"job_status", to_string(job->state)}});
        } else if (name == kRenderExr || name == kRenderPng) {
            if (!job->has_render)
                throw not_found("job " + id + " has no " + name + ": " +
                                job->no_render_reason);
            content_type = name == kRenderPng ? "image/png" : "image/x-exr";
        } else if (name == kModelGlb || name == kModelPly) {
            if (!job->has_model)
                throw not_found("job " + id + " has no " + name + ": it has no result");
            content_type =
                name == kModelGlb ? "model/gltf-binary" : "application/octet-stream";
        } else if (name == kFloorExr) {
            if (!job->has_floor)
                throw not_found("job " + id + " has no " + name + ": " +
                                job->no_floor_reason);
            content_type = "image/x-exr";
        } else {
            throw not_found("job " + id + " has no file " + name);
        }
    }
    auto bytes = m_store.read(id, name);
    if (!bytes)
        throw not_found("job " + id + " has no " + name + " (deleted?)");
    return {std::move(*bytes), content_type};
}

json JobManager::health() const {
    std::lock_guard lock(m_mutex);
    return {{"status", m_stopping ? "stopping" : "ok"},
            {"version", FEMRAD_VERSION},
            {"workers", m_options.workers},
            {"queued", m_queue.size()},
            {"running", m_running},
            {"jobs", m_jobs.size()},
            {"uptime_seconds",
             std::chrono::duration<double>(Clock::now() - m_started).count()}};
}

}  // namespace femrad::service
