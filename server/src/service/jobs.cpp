// femrad service — the job manager's queue, workers and lifecycle: submit, list, cancel
// and delete, the worker pool that runs femrad::solve with its progress, and the status
// writes to the store (docs/service.md).
#include "jobs.hpp"

#include <femrad/error.hpp>
#include <femrad/image.hpp>
#include <femrad/io/job_json.hpp>
#include <femrad/io/model_export.hpp>
#include <femrad/names.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include "artefacts.hpp"
#include "jobs_internal.hpp"
#include "launch.hpp"

namespace femrad::service {
using nlohmann::json;

namespace {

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

// Reports the engine's progress into the job record.
}  // namespace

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
    void round(int k, int rounds) override {
        std::lock_guard lock(m_mutex);
        m_job.rounds = rounds;
        m_job.round = k;
        // Each round counts its own hemicubes from zero.
        m_job.hemicubes_done = 0;
        m_job.hemicubes_total = 0;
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

bool finished(JobState s) {
    return s == JobState::kSucceeded || s == JobState::kFailed ||
           s == JobState::kCancelled;
}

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
    job->monte_carlo_cached = a.monte_carlo_cached;
    job->spec = std::move(a.spec);
    job->read_warnings = a.warnings;

    json meta = {{"id", job->id},
                 {"seq", job->seq},
                 {"created", job->created},
                 {"job", a.normalized},
                 {"body", body},
                 {"idempotency_key", key.empty() ? json() : json(key)},
                 {"estimate", estimate_to_json(job->estimate, job->reference_cached,
                                               job->monte_carlo_cached)},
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

json JobManager::run_launched(const std::shared_ptr<Job>& job, JobProgress& progress,
                              const std::filesystem::path& staging) {
    // The job as the reader wrote it back (every field, the scene inline).
    {
        std::ofstream f(staging / kJobFile, std::ios::trunc);
        f << io::job_to_json(*job->spec).dump();
        if (!f)
            throw std::runtime_error("cannot write " + (staging / kJobFile).string());
    }
    const std::string command =
        m_options.mpi + " " + shell_quote(own_executable().string()) + " solve " +
        shell_quote((staging / kJobFile).string()) + " --artefacts " +
        shell_quote(staging.string()) + " --progress-json --reference-cache " +
        shell_quote((m_store.dir() / "references").string());
    json problem;
    const LaunchOutcome out = run_command(
        command,
        [&](const std::string& line) {
            json j = json::parse(line, nullptr, false);
            if (!j.is_object())
                return;  // not one of ours (a launcher's message)
            if (j.contains("phase")) {
                if (const auto p = from_string<Phase>(j["phase"].get<std::string>()))
                    progress.phase(*p);
            } else if (j.contains("hemicubes") && j["hemicubes"].size() == 2) {
                progress.hemicubes(j["hemicubes"][0].get<std::size_t>(),
                                   j["hemicubes"][1].get<std::size_t>());
            } else if (j.contains("round") && j["round"].size() == 2) {
                progress.round(j["round"][0].get<int>(), j["round"][1].get<int>());
            } else if (j.contains("meshed")) {
                // The real mesh's cost, held to this server's limits (check_meshed):
                // a refusal ends the launch.
                bool reference_cached = false, monte_carlo_cached = false;
                progress.meshed(estimate_from_json(j["meshed"], reference_cached,
                                                   monte_carlo_cached));
            } else if (j.contains("problem")) {
                problem = j["problem"];
            }
        },
        job->cancel);
    if (out.cancelled)
        throw Cancelled();
    if (out.exit_code == 0 || out.exit_code == 1) {
        // Solved (1: without converging): the solver's report from its result.
        std::ifstream f(staging / kResultNoMeshFile);
        const json result = json::parse(f, nullptr, false);
        if (result.is_object() && result.contains("solver"))
            return result["solver"];
    }
    if (problem.is_object())
        throw Problem(422, "engine-error", "The engine refused the job",
                      problem.value("detail", std::string("the job was refused")),
                      {{"pointer", problem.value("pointer", std::string())}});
    // The tail of its standard error: the launcher says which process failed and how.
    std::string tail = out.stderr_tail;
    while (!tail.empty() && (tail.back() == '\n' || tail.back() == ' '))
        tail.pop_back();
    if (tail.size() > 1500)
        tail = "…" + tail.substr(tail.size() - 1500);
    std::ostringstream d;
    d << "`" << m_options.mpi << " femrad solve` ended "
      << (out.signal ? "on signal " + std::to_string(out.signal)
                     : "with exit code " + std::to_string(out.exit_code))
      << " without a result" << (tail.empty() ? "" : ": " + tail);
    throw Problem(500, "engine-error", "The launched processes failed", d.str());
}

void JobManager::run(const std::shared_ptr<Job>& job) {
    JobProgress progress(*job, m_mutex, m_options.limits);
    JobState outcome = JobState::kFailed;
    json error;
    bool requeue = false;
    bool has_result = false, has_render = false, has_floor = false, has_model = false;
    std::string no_render = "the scene has no camera",
                no_floor = "the scene has no surface named \"floor\"";
    const JobSpec& spec = *job->spec;
    const std::filesystem::path dir = m_store.dir() / "jobs" / job->id;
    // Which of the job's files are in place (the flags of its status).
    auto mark = [&](const std::string& name) {
        if (name == kResultNoMeshFile)
            has_result = true;
        else if (name == kModelPly)
            has_model = true;
        else if (name == kRenderPng)
            has_render = true;
        else if (name == kFloorExr)
            has_floor = true;
    };
    try {
        json solver;  // the solver's report: converged, name, iterations, residual
        if (m_options.mpi.empty()) {
            const Result result =
                femrad::solve(spec, progress, job->cancel, m_references);
            solver = {{"converged", result.solver.converged},
                      {"name", result.solver.name},
                      {"iterations", result.solver.iterations},
                      {"residual", result.solver.residual}};
            // Each file written beside its place and committed there (fsync, rename).
            write_artefacts(spec, result, job->read_warnings,
                            [&](const std::string& name, const auto& writer) {
                                const std::filesystem::path tmp = dir / (".tmp." + name);
                                writer(tmp);
                                m_store.commit(job->id, name, tmp);
                                mark(name);
                            });
        } else {
            // The launched processes leave the same files in a staging directory;
            // they are committed only once the launch has succeeded.
            const std::filesystem::path staging = dir / ".tmp.launch";
            std::filesystem::remove_all(staging);
            std::filesystem::create_directory(staging);
            solver = run_launched(job, progress, staging);
            for (const char* name : {kResultFile, kResultNoMeshFile, kModelGlb, kModelPly,
                                     kRenderExr, kRenderPng, kFloorExr})
                if (std::filesystem::exists(staging / name)) {
                    m_store.commit(job->id, name, staging / name);
                    mark(name);
                }
            std::filesystem::remove_all(staging);
        }
        if (solver.value("converged", false)) {
            outcome = JobState::kSucceeded;
        } else {
            std::ostringstream d;
            d << solver.value("name", std::string("the solver"))
              << " did not reach the tolerance " << spec.solver.tolerance << " in "
              << solver.value("iterations", 0) << " iterations (relative residual "
              << (solver["residual"].is_number() ? solver["residual"].get<double>()
                                                 : std::nan(""))
              << "); the result is stored for inspection";
            error = Problem(422, "solver-not-converged", "The solver did not converge",
                            d.str(), {{"pointer", io::job_pointer(JobField::kSolver)}})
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
    } catch (const Problem& p) {
        // A launched job's refusal, as its processes reported it.
        error = p.to_json();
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
            job->has_model = has_model;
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
