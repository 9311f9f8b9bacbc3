// femrad service — the job manager (docs/service.md).
#include "jobs.hpp"

#include <femrad/error.hpp>
#include <femrad/image.hpp>
#include <femrad/io/job_json.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <random>
#include <sstream>

namespace femrad::service {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

const char* kJobFile = "job.json";
const char* kStatusFile = "status.json";
const char* kResultFile = "result.json";
const char* kResultNoMeshFile = "result.nomesh.json";
const char* kRenderExr = "render.exr";
const char* kRenderPng = "render.png";
const char* kFloorExr = "floor.exr";
constexpr int kFloorWidth = 512;

std::string to_string(JobState s) {
    switch (s) {
        case JobState::kQueued:
            return "queued";
        case JobState::kRunning:
            return "running";
        case JobState::kSucceeded:
            return "succeeded";
        case JobState::kFailed:
            return "failed";
        case JobState::kCancelled:
            return "cancelled";
    }
    return "failed";
}

std::optional<JobState> state_from(const std::string& s) {
    for (JobState st : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded,
                        JobState::kFailed, JobState::kCancelled})
        if (to_string(st) == s)
            return st;
    return std::nullopt;
}

bool finished(JobState s) {
    return s == JobState::kSucceeded || s == JobState::kFailed ||
           s == JobState::kCancelled;
}

// RFC 3339, UTC, milliseconds.
std::string now_rfc3339() {
    const auto now = std::chrono::system_clock::now();
    const std::time_t t = std::chrono::system_clock::to_time_t(now);
    const auto ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch())
            .count() %
        1000;
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[96];  // room for any int the compiler imagines
    std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ",
                  tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min,
                  tm.tm_sec, static_cast<int>(ms));
    return buf;
}

std::string new_job_id() {
    thread_local std::mt19937_64 rng([] {
        std::random_device rd;
        return (static_cast<std::uint64_t>(rd()) << 32) ^ rd();
    }());
    char buf[33];
    std::snprintf(buf, sizeof buf, "%016llx%016llx",
                  static_cast<unsigned long long>(rng()),
                  static_cast<unsigned long long>(rng()));
    return buf;
}

// The status document's estimate (schema/status.schema.json#/$defs/estimate).
// reference_cached: the reference cache has the job's reference, which admission did not
// charge (its counts are shown, its solves' cells and memory are not in the totals).
json estimate_to_json(const JobEstimate& e, bool reference_cached) {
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
            {"image_pixels", e.image_pixels},
            {"memory_bytes", e.memory_bytes}};
}

// Reads what estimate_to_json wrote (a job stored before a field existed reads 0).
JobEstimate estimate_from_json(const json& j, bool& reference_cached) {
    JobEstimate e;
    e.elements = j.value("elements", std::int64_t{0});
    e.nodes = j.value("nodes", std::int64_t{0});
    e.hemicubes = j.value("hemicubes", std::int64_t{0});
    e.cells_per_hemicube = j.value("cells_per_hemicube", std::int64_t{0});
    e.k_bytes = j.value("k_bytes", std::int64_t{0});
    e.meshed = j.value("meshed", false);
    e.cell_visits = j.value("cell_visits", 0.0);
    e.residual_cell_visits = j.value("residual_cell_visits", 0.0);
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

// An engine input error as a problem pointing into the job document. The engine's
// scene errors point into the scene, which sits at /scene in a job.
Problem problem_from(const InputError& e) {
    std::string pointer = e.pointer();
    if (e.context() == "scene")
        pointer = "/scene" + pointer;
    return invalid_job(pointer, e.reason());
}

// The field that decides the mesh size, for a limit problem's pointer.
std::string mesh_pointer(const json& body) {
    const json* mesh = body.contains("mesh") ? &body["mesh"] : nullptr;
    if (mesh && mesh->is_object()) {
        if (mesh->contains("target_elements"))
            return "/mesh/target_elements";
        if (mesh->contains("max_edge"))
            return "/mesh/max_edge";
    }
    return "/mesh";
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

// One job. Its fields are guarded by JobManager::m_mutex, except the atomics, which the
// engine's threads update through JobProgress.
struct Job {
    std::string id;
    std::int64_t seq = 0;
    JobState state = JobState::kQueued;
    std::string created, started, finished;
    bool cancel_requested = false;
    JobEstimate estimate;
    bool reference_cached = false;  // admission found the reference in the cache
    json error;                     // null, or the problem a failed job ended with
    std::string idempotency_key;
    std::string body_canonical;
    std::optional<JobSpec> spec;  // kept while the job is queued or running
    CancelToken cancel;

    // Progress.
    std::string phase = "queued";
    std::atomic<std::size_t> hemicubes_done{0}, hemicubes_total{0};
    mutable double fraction = 0.0;  // the largest fraction reported: never goes back
    Clock::time_point run_start{};
    Clock::time_point phase_start{};

    // What a finished job can serve.
    bool has_result = false;
    std::string no_render_reason = "the job has not produced images";
    std::string no_floor_reason = "the job has not produced images";
    bool has_render = false, has_floor = false;

    std::mutex io;  // orders this job's status writes
};

struct JobManager::Admission {
    JobSpec spec;
    JobEstimate estimate;
    bool reference_cached = false;
    json normalized;
    std::vector<std::string> warnings;
};

namespace {

// Reports the engine's progress into the job record.
// The limits a job is held to once it is meshed (a discontinuity mesh is only guessed at
// admission): the same as admission's, as an InputError that fails the job.
// The reference's solves report their mesh as the reference's share (the reference_*
// fields, no elements of the job's own): held to the same limits at /error/reference.
void check_meshed(const JobEstimate& e, const Limits& L) {
    if (e.reference_solves > 0) {
        auto over = [](const char* limit, double value, double maximum,
                       const char* what) {
            std::ostringstream d;
            d << "the reference's mesh needs " << value << " " << what
              << ", above this server's limit of " << maximum << " (" << limit << ")";
            throw InputError("job", "/error/reference", d.str());
        };
        if (e.reference_elements > L.max_elements)
            over("max-elements", static_cast<double>(e.reference_elements),
                 static_cast<double>(L.max_elements), "elements");
        if (e.reference_hemicubes > L.max_hemicubes)
            over("max-hemicubes", static_cast<double>(e.reference_hemicubes),
                 static_cast<double>(L.max_hemicubes), "hemicubes for each solve");
        if (e.cell_visits > L.max_cell_visits)
            over("max-cell-visits", e.cell_visits, L.max_cell_visits,
                 "hemicube cell visits over its solves");
        if (e.reference_k_bytes > L.max_k_bytes)
            over("max-k-bytes", static_cast<double>(e.reference_k_bytes),
                 static_cast<double>(L.max_k_bytes), "bytes for its matrix K");
        if (e.memory_bytes > L.max_job_bytes)
            over("max-job-bytes", static_cast<double>(e.memory_bytes),
                 static_cast<double>(L.max_job_bytes), "bytes of memory");
        return;
    }
    auto over = [](const char* limit, double value, double maximum, const char* what) {
        std::ostringstream d;
        d << "the job's mesh needs " << value << " " << what
          << ", above this server's limit of " << maximum << " (" << limit << ")";
        throw InputError("job", "/mesh", d.str());
    };
    if (e.elements > L.max_elements)
        over("max-elements", static_cast<double>(e.elements),
             static_cast<double>(L.max_elements), "elements");
    if (e.hemicubes > L.max_hemicubes)
        over("max-hemicubes", static_cast<double>(e.hemicubes),
             static_cast<double>(L.max_hemicubes), "hemicubes");
    if (e.cell_visits > L.max_cell_visits)
        over("max-cell-visits", e.cell_visits, L.max_cell_visits, "hemicube cell visits");
    if (e.k_bytes > L.max_k_bytes)
        over("max-k-bytes", static_cast<double>(e.k_bytes),
             static_cast<double>(L.max_k_bytes), "bytes for the matrix K");
    if (e.memory_bytes > L.max_job_bytes)
        over("max-job-bytes", static_cast<double>(e.memory_bytes),
             static_cast<double>(L.max_job_bytes), "bytes of memory");
}

class JobProgress : public ProgressSink {
  public:
    JobProgress(Job& job, std::mutex& mutex, const Limits& limits)
        : m_job(job), m_mutex(mutex), m_limits(limits) {}
    void meshed(const JobEstimate& cost) override { check_meshed(cost, m_limits); }
    void phase(Phase p) override {
        std::lock_guard lock(m_mutex);
        m_job.phase = femrad::to_string(p);
        m_job.phase_start = Clock::now();
        if (p == Phase::kReference) {
            // The reference's solves count their own hemicubes from zero.
            m_job.hemicubes_done = 0;
            m_job.hemicubes_total = 0;
        }
    }
    void hemicubes(std::size_t done, std::size_t total) override {
        m_job.hemicubes_total.store(total, std::memory_order_relaxed);
        // Several threads report; keep the largest count.
        std::size_t seen = m_job.hemicubes_done.load(std::memory_order_relaxed);
        while (done > seen && !m_job.hemicubes_done.compare_exchange_weak(
                                  seen, done, std::memory_order_relaxed)) {
        }
    }

  private:
    Job& m_job;
    std::mutex& m_mutex;
    const Limits& m_limits;
};

// The fraction of a job's work that is done, from its phase: the hemicubes are nearly
// all of it (docs/service.md).
double phase_fraction(const Job& job) {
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

}  // namespace

JobManager::JobManager(Store& store, ManagerOptions options)
    : m_store(store),
      m_options(options),
      m_references(store.dir() / "references"),
      m_started(Clock::now()) {
    load();
    for (int i = 0; i < std::max(1, m_options.workers); ++i)
        m_workers.emplace_back([this] { worker_loop(); });
}

JobManager::~JobManager() {
    shutdown();
}

void JobManager::load() {
    std::vector<std::shared_ptr<Job>> jobs;
    for (const std::string& id : m_store.recover()) {
        const auto job_text = m_store.read(id, kJobFile);
        json meta;
        if (!job_text || !json::accept(*job_text) ||
            !(meta = json::parse(*job_text)).is_object() || !meta.contains("job")) {
            std::fprintf(stderr, "femrad: store: job %s has no readable %s; ignored\n",
                         id.c_str(), kJobFile);
            continue;
        }
        auto job = std::make_shared<Job>();
        job->id = id;
        job->seq = meta.value("seq", std::int64_t{0});
        job->created = meta.value("created", std::string());
        if (meta.contains("idempotency_key") && meta["idempotency_key"].is_string())
            job->idempotency_key = meta["idempotency_key"].get<std::string>();
        if (meta.contains("body"))
            job->body_canonical = meta["body"].dump();
        if (meta.contains("estimate") && meta["estimate"].is_object())
            job->estimate = estimate_from_json(meta["estimate"], job->reference_cached);

        // The last status written; a missing or unreadable one counts as interrupted.
        std::optional<JobState> state;
        json status;
        if (const auto text = m_store.read(id, kStatusFile);
            text && json::accept(*text)) {
            status = json::parse(*text);
            if (status.is_object() && status.contains("status") &&
                status["status"].is_string())
                state = state_from(status["status"].get<std::string>());
        }
        if (state == JobState::kSucceeded) {
            const auto result = m_store.read(id, kResultFile);
            const auto nomesh = m_store.read(id, kResultNoMeshFile);
            if (!result || !json::accept(*result) || !nomesh || !json::accept(*nomesh)) {
                std::fprintf(stderr,
                             "femrad: store: job %s lost its result; it will be solved "
                             "again\n",
                             id.c_str());
                state = JobState::kQueued;
            }
        }
        if (!state || *state == JobState::kRunning)
            state = JobState::kQueued;
        job->state = *state;
        if (finished(*state)) {
            job->started = status.value("started", json()).is_string()
                               ? status["started"].get<std::string>()
                               : "";
            job->finished = status.value("finished", json()).is_string()
                                ? status["finished"].get<std::string>()
                                : "";
            job->error = status.value("error", json());
            job->phase = "done";
            if (*state != JobState::kSucceeded && status["progress"].is_object() &&
                status["progress"]["phase"].is_string())
                job->phase = status["progress"]["phase"].get<std::string>();
            job->fraction = *state == JobState::kSucceeded ? 1.0 : 0.0;
            if (const json& pr = status["progress"]; pr.is_object()) {
                if (pr.value("fraction", json()).is_number())
                    job->fraction = pr["fraction"].get<double>();
                if (pr.value("hemicubes_done", json()).is_number_unsigned())
                    job->hemicubes_done = pr["hemicubes_done"].get<std::size_t>();
                if (pr.value("hemicubes_total", json()).is_number_unsigned())
                    job->hemicubes_total = pr["hemicubes_total"].get<std::size_t>();
            }
            job->cancel_requested = status.value("cancel_requested", false) == true;
            job->has_result =
                m_store.exists(id, kResultFile) && m_store.exists(id, kResultNoMeshFile);
            job->has_render =
                m_store.exists(id, kRenderExr) && m_store.exists(id, kRenderPng);
            job->has_floor = m_store.exists(id, kFloorExr);
            job->no_render_reason = "the scene has no camera";
            job->no_floor_reason = "the scene has no surface named \"floor\"";
            if (*state != JobState::kSucceeded)
                job->no_render_reason = job->no_floor_reason =
                    "the job " + to_string(*state) + " before producing images";
        } else {
            try {
                job->spec = io::job_from_json(meta["job"]);
            } catch (const std::exception& e) {
                std::fprintf(stderr,
                             "femrad: store: job %s cannot be read again (%s); ignored\n",
                             id.c_str(), e.what());
                continue;
            }
        }
        jobs.push_back(job);
    }
    std::sort(jobs.begin(), jobs.end(),
              [](const auto& a, const auto& b) { return a->seq < b->seq; });
    int requeued = 0;
    for (const auto& job : jobs) {
        m_jobs[job->seq] = job;
        m_by_id[job->id] = job;
        if (!job->idempotency_key.empty())
            m_by_key[job->idempotency_key] = job;
        m_next_seq = std::max(m_next_seq, job->seq + 1);
        if (job->state == JobState::kQueued) {
            m_queue.push_back(job);
            ++requeued;
        }
    }
    for (const auto& job : m_queue)
        persist_status(job);
    if (!jobs.empty())
        std::fprintf(stderr, "femrad: store: %zu jobs, %d queued again\n", jobs.size(),
                     requeued);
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
    } catch (const InputError& e) {
        throw problem_from(e);
    }
    const Limits& L = m_options.limits;
    const JobEstimate& e = a.estimate;
    const bool charge_reference = !a.reference_cached;
    const std::string mesh = mesh_pointer(body);
    if (e.elements > L.max_elements)
        throw limit_problem("max-elements", mesh, static_cast<double>(e.elements),
                            static_cast<double>(L.max_elements), "elements");
    if (charge_reference && e.reference_elements > L.max_elements)
        throw limit_problem(
            "max-elements", "/error/reference", static_cast<double>(e.reference_elements),
            static_cast<double>(L.max_elements), "elements for the reference");
    if (e.hemicubes > L.max_hemicubes)
        throw limit_problem("max-hemicubes", mesh, static_cast<double>(e.hemicubes),
                            static_cast<double>(L.max_hemicubes), "hemicubes");
    if (charge_reference && e.reference_hemicubes > L.max_hemicubes)
        throw limit_problem("max-hemicubes", "/error/reference",
                            static_cast<double>(e.reference_hemicubes),
                            static_cast<double>(L.max_hemicubes),
                            "hemicubes for each reference solve");
    // Every cell the job visits: its own hemicubes, the reference's over all its solves
    // and the residual's; the pointer names the largest share.
    if (e.cell_visits > L.max_cell_visits) {
        const double own =
            static_cast<double>(e.hemicubes) * static_cast<double>(e.cells_per_hemicube);
        const double reference = e.cell_visits - own - e.residual_cell_visits;
        const char* pointer = "/hemicube/resolution";
        if (reference > own && reference > e.residual_cell_visits)
            pointer = "/error/reference";
        else if (e.residual_cell_visits > own)
            pointer = "/error/residual/points";
        throw limit_problem("max-cell-visits", pointer, e.cell_visits, L.max_cell_visits,
                            "hemicube cell visits");
    }
    if (e.k_bytes > L.max_k_bytes)
        throw limit_problem("max-k-bytes", mesh, static_cast<double>(e.k_bytes),
                            static_cast<double>(L.max_k_bytes), "bytes for the matrix K");
    if (charge_reference && e.reference_k_bytes > L.max_k_bytes)
        throw limit_problem(
            "max-k-bytes", "/error/reference", static_cast<double>(e.reference_k_bytes),
            static_cast<double>(L.max_k_bytes), "bytes for the reference's matrix K");
    if (e.image_pixels > L.max_image_pixels)
        throw limit_problem(
            "max-image-pixels", "/scene/camera", static_cast<double>(e.image_pixels),
            static_cast<double>(L.max_image_pixels), "pixels for the camera's image");
    if (e.memory_bytes > L.max_job_bytes)
        throw limit_problem("max-job-bytes", mesh, static_cast<double>(e.memory_bytes),
                            static_cast<double>(L.max_job_bytes), "bytes of memory");
    return a;
}

json JobManager::validate(const json& body) const {
    Admission a = admit(body);
    return {{"valid", true},
            {"job", a.normalized},
            {"estimate", estimate_to_json(a.estimate, a.reference_cached)},
            {"warnings", a.warnings}};
}

JobManager::Submitted JobManager::submit(const json& body, const std::string& key) {
    const std::string canonical = body.dump();
    // A repeat of an earlier request needs no new admission.
    auto repeat = [&]() -> std::optional<Submitted> {
        std::lock_guard lock(m_mutex);
        const auto it = m_by_key.find(key);
        if (it == m_by_key.end())
            return std::nullopt;
        if (it->second->body_canonical != canonical)
            throw Problem(422, "idempotency-key-reused",
                          "The idempotency key was used for another job",
                          "Idempotency-Key \"" + key + "\" belongs to job " +
                              it->second->id + ", which was posted with a different body",
                          {{"job", it->second->id}});
        return Submitted{status_locked(*it->second), it->second->id, false};
    };
    if (!key.empty())
        if (auto s = repeat())
            return *s;

    Admission a = admit(body);

    std::lock_guard submit_lock(m_submit_mutex);
    if (!key.empty())
        if (auto s = repeat())  // posted again while this one was being admitted
            return *s;
    auto job = std::make_shared<Job>();
    {
        std::lock_guard lock(m_mutex);
        if (m_stopping)
            throw Problem(503, "unavailable", "The server is stopping",
                          "the server is shutting down and accepts no new jobs");
        if (static_cast<int>(m_queue.size()) >= m_options.max_queue)
            throw Problem(429, "queue-full", "Too many queued jobs",
                          "the queue holds " + std::to_string(m_queue.size()) +
                              " jobs, its limit; try again later",
                          {{"limit", "max-queue"}, {"maximum", m_options.max_queue}});
        job->seq = m_next_seq++;
    }
    job->id = new_job_id();
    job->created = now_rfc3339();
    job->idempotency_key = key;
    job->body_canonical = canonical;
    job->estimate = a.estimate;
    job->reference_cached = a.reference_cached;
    job->spec = std::move(a.spec);

    json meta = {{"id", job->id},
                 {"seq", job->seq},
                 {"created", job->created},
                 {"job", a.normalized},
                 {"body", body},
                 {"idempotency_key", key.empty() ? json() : json(key)},
                 {"estimate", estimate_to_json(job->estimate, job->reference_cached)},
                 {"warnings", a.warnings}};
    json status;
    {
        std::lock_guard lock(m_mutex);
        status = status_locked(*job);
    }
    try {
        m_store.create_job(job->id,
                           {{kJobFile, meta.dump()}, {kStatusFile, status.dump()}});
    } catch (const std::exception& e) {
        throw Problem(500, "internal", "The store could not be written", e.what());
    }
    {
        std::lock_guard lock(m_mutex);
        m_jobs[job->seq] = job;
        m_by_id[job->id] = job;
        if (!key.empty())
            m_by_key[key] = job;
        m_queue.push_back(job);
        status = status_locked(*job);
    }
    m_wake.notify_one();
    return {status, job->id, true};
}

std::shared_ptr<Job> JobManager::find_locked(const std::string& id) const {
    const auto it = m_by_id.find(id);
    if (it == m_by_id.end())
        throw not_found("no job with id " + id);
    return it->second;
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
              {"eta_seconds", eta}}},
            {"estimate", estimate_to_json(job.estimate, job.reference_cached)},
            {"error", job.error},
            {"links", links}};
}

json JobManager::status(const std::string& id) const {
    std::lock_guard lock(m_mutex);
    return status_locked(*find_locked(id));
}

json JobManager::list(int page_size, const std::string& page_token) const {
    std::int64_t before = std::numeric_limits<std::int64_t>::max();
    if (!page_token.empty()) {
        std::size_t used = 0;
        try {
            before = std::stoll(page_token, &used);
        } catch (const std::exception&) {
            used = 0;
        }
        if (used == 0 || used != page_token.size() || before <= 0)
            throw Problem(
                400, "invalid-parameter", "Bad query parameter",
                "page_token: \"" + page_token + "\" is not a token of this server",
                {{"parameter", "page_token"}});
    }
    std::lock_guard lock(m_mutex);
    json jobs = json::array();
    auto it = m_jobs.lower_bound(before);  // the first sequence ≥ before: not included
    while (it != m_jobs.begin() && static_cast<int>(jobs.size()) < page_size) {
        --it;
        jobs.push_back(status_locked(*it->second));
    }
    json out = {{"jobs", jobs}};
    if (it != m_jobs.begin())
        out["next_page_token"] = std::to_string(it->first);
    return out;
}

json JobManager::cancel(const std::string& id) {
    std::shared_ptr<Job> job;
    {
        std::lock_guard lock(m_mutex);
        job = find_locked(id);
        if (finished(job->state))
            throw Problem(409, "conflict", "The job has finished",
                          "job " + id + " has already " + to_string(job->state) +
                              "; there is nothing to cancel");
        job->cancel_requested = true;
        if (job->state == JobState::kQueued) {
            m_queue.erase(std::remove(m_queue.begin(), m_queue.end(), job),
                          m_queue.end());
            job->state = JobState::kCancelled;
            job->finished = now_rfc3339();
            job->spec.reset();
            job->no_render_reason = job->no_floor_reason =
                "the job was cancelled before producing images";
        } else {
            job->cancel.cancel();
        }
    }
    persist_status(job);
    std::lock_guard lock(m_mutex);
    return status_locked(*job);
}

void JobManager::remove(const std::string& id) {
    std::shared_ptr<Job> job;
    {
        std::lock_guard lock(m_mutex);
        job = find_locked(id);
        if (!finished(job->state))
            throw Problem(409, "conflict", "The job has not finished",
                          "job " + id + " is " + to_string(job->state) +
                              "; cancel it before deleting it");
        m_jobs.erase(job->seq);
        m_by_id.erase(job->id);
        if (!job->idempotency_key.empty())
            m_by_key.erase(job->idempotency_key);
    }
    std::lock_guard io(job->io);
    try {
        m_store.remove_job(id);
    } catch (const std::exception& e) {
        throw Problem(500, "internal", "The store could not be changed", e.what());
    }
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

int JobManager::retry_after_seconds() const {
    std::lock_guard lock(m_mutex);
    const double per_job = m_recent_seconds > 0.0 ? m_recent_seconds : 1.0;
    const double wait = per_job / std::max(1, m_options.workers);
    return static_cast<int>(std::clamp(std::ceil(wait), 1.0, 3600.0));
}

void JobManager::persist_status(const std::shared_ptr<Job>& job) {
    std::lock_guard io(job->io);
    json status;
    {
        std::lock_guard lock(m_mutex);
        if (!m_by_id.count(job->id))
            return;  // deleted meanwhile
        status = status_locked(*job);
    }
    try {
        m_store.write(job->id, kStatusFile, status.dump());
    } catch (const std::exception& e) {
        std::fprintf(stderr, "femrad: store: %s\n", e.what());
    }
}

void JobManager::shutdown() {
    {
        std::lock_guard lock(m_mutex);
        if (m_stopping && m_workers.empty())
            return;
        m_stopping = true;
        for (const auto& [seq, job] : m_jobs)
            if (job->state == JobState::kRunning)
                job->cancel.cancel();
    }
    m_wake.notify_all();
    for (auto& t : m_workers)
        if (t.joinable())
            t.join();
    m_workers.clear();
}

void JobManager::worker_loop() {
    for (;;) {
        std::shared_ptr<Job> job;
        {
            std::unique_lock lock(m_mutex);
            m_wake.wait(lock, [&] { return m_stopping || !m_queue.empty(); });
            if (m_stopping)
                return;
            job = m_queue.front();
            m_queue.pop_front();
            job->state = JobState::kRunning;
            job->started = now_rfc3339();
            job->run_start = Clock::now();
            job->phase = "mesh";
            ++m_running;
        }
        persist_status(job);
        std::fprintf(stderr, "femrad: job %s running\n", job->id.c_str());
        run(job);
        {
            std::lock_guard lock(m_mutex);
            --m_running;
        }
    }
}

void JobManager::run(const std::shared_ptr<Job>& job) {
    JobProgress progress(*job, m_mutex, m_options.limits);
    JobState outcome = JobState::kFailed;
    json error;
    bool requeue = false;
    bool has_result = false, has_render = false, has_floor = false;
    std::string no_render = "the scene has no camera",
                no_floor = "the scene has no surface named \"floor\"";
    const JobSpec& spec = *job->spec;
    try {
        Result result = femrad::solve(spec, progress, job->cancel, m_references);
        m_store.write(job->id, kResultFile, io::result_to_json(result, true).dump());
        m_store.write(job->id, kResultNoMeshFile,
                      io::result_to_json(result, false).dump());
        has_result = true;
        // The images a scene allows: its camera's view, and its floor from above.
        const std::filesystem::path dir = m_store.dir() / "jobs" / job->id;
        auto write_image = [&](const char* name, auto&& writer) {
            const std::filesystem::path tmp = dir / (std::string(".tmp.") + name);
            writer(tmp.string());
            m_store.commit(job->id, name, tmp);
        };
        if (spec.scene.camera) {
            const Image image =
                render_camera(result.mesh, result.nodes, *spec.scene.camera);
            write_image(kRenderExr, [&](const std::string& p) { write_exr(p, image); });
            write_image(kRenderPng, [&](const std::string& p) {
                write_png(p, image, auto_exposure(image));
            });
            has_render = true;
        }
        if (const int floor = find_surface(spec.scene, "floor"); floor >= 0) {
            const Image image = render_surface_orthographic(result.mesh, result.nodes,
                                                            floor, kFloorWidth);
            write_image(kFloorExr, [&](const std::string& p) { write_exr(p, image); });
            has_floor = true;
        }
        if (result.solver.converged) {
            outcome = JobState::kSucceeded;
        } else {
            std::ostringstream d;
            d << result.solver.name << " did not reach the tolerance "
              << spec.solver.tolerance << " in " << result.solver.iterations
              << " iterations (relative residual " << result.solver.residual
              << "); the result is stored for inspection";
            error = Problem(422, "solver-not-converged", "The solver did not converge",
                            d.str(), {{"pointer", "/solver"}})
                        .to_json();
        }
    } catch (const Cancelled&) {
        std::lock_guard lock(m_mutex);
        if (job->cancel_requested || !m_stopping)
            outcome = JobState::kCancelled;
        else
            requeue = true;  // the server is stopping: solve it on the next start
        no_render = no_floor = "the job was cancelled before producing images";
    } catch (const InputError& e) {
        const Problem p = problem_from(e);
        error = Problem(422, "engine-error", "The engine refused the job", p.what(),
                        {{"pointer", p.to_json().value("pointer", "")}})
                    .to_json();
        no_render = no_floor = "the job failed";
    } catch (const std::bad_alloc&) {
        error = Problem(500, "engine-error", "The engine ran out of memory",
                        "the solve needed more memory than the machine could give")
                    .to_json();
        no_render = no_floor = "the job failed";
    } catch (const std::exception& e) {
        error = Problem(500, "engine-error", "The engine failed",
                        std::string("internal error: ") + e.what())
                    .to_json();
        no_render = no_floor = "the job failed";
    }
    {
        std::lock_guard lock(m_mutex);
        if (requeue) {
            job->state = JobState::kQueued;
            job->started.clear();
            job->phase = "queued";
            job->fraction = 0.0;
            job->hemicubes_done = 0;
            job->hemicubes_total = 0;
        } else {
            job->state = outcome;
            job->finished = now_rfc3339();
            job->phase = outcome == JobState::kSucceeded ? "done" : job->phase;
            job->error = error;
            job->has_result = has_result;
            job->has_render = has_render;
            job->has_floor = has_floor;
            job->no_render_reason = no_render;
            job->no_floor_reason = no_floor;
            job->spec.reset();
            const double seconds =
                std::chrono::duration<double>(Clock::now() - job->run_start).count();
            m_recent_seconds =
                m_recent_seconds > 0.0 ? 0.8 * m_recent_seconds + 0.2 * seconds : seconds;
        }
    }
    persist_status(job);
    std::fprintf(
        stderr, "femrad: job %s %s\n", job->id.c_str(),
        requeue ? "interrupted; queued for the next start" : to_string(outcome).c_str());
}

}  // namespace femrad::service
