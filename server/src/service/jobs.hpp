// femrad service — the job manager: admission (validation, cost estimate, limits,
// idempotency, the bounded queue), the worker pool that runs femrad::solve, progress,
// cancellation, and the job records in the store (docs/service.md).
// Its definition, by part: jobs.cpp (the queue, the workers and the lifecycle: submit,
// list, cancel, remove, shutdown), admission.cpp (admit, validate and the limits, also
// those a meshed job is held to), recovery.cpp (load: the store read back at start) and
// job_documents.cpp (the status document and its links, the estimate's JSON, the files
// a finished job serves, health); jobs_internal.hpp holds what they share.
#pragma once

#include <femrad/io/reference_cache.hpp>
#include <femrad/job.hpp>

#include <nlohmann/json.hpp>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "problem.hpp"
#include "store.hpp"

namespace femrad::service {

// Admission limits: a job whose estimate exceeds one is refused with 422
// limit-exceeded before it is queued (docs/service.md).
struct Limits {
    std::int64_t max_elements = 2'000'000;
    std::int64_t max_hemicubes = 2'000'000;
    double max_cell_visits = 2e11;  // hemicubes × cells per hemicube
    std::int64_t max_k_bytes = std::int64_t{8} << 30;
    // The scene camera's image, width × height (16384² is 3 GB of floats).
    std::int64_t max_image_pixels = std::int64_t{4096} * 4096;
    // The estimated peak memory of a job (JobEstimate::memory_bytes).
    std::int64_t max_job_bytes = std::int64_t{16} << 30;
    // The paths of the job's Monte Carlo ground truth (JobEstimate::monte_carlo_paths):
    // the Cornell box takes 4096 × 1024 of them in 1.3 s on this project's 2 cores, so
    // 2e10 is about 1.7 hours.
    double max_monte_carlo_paths = 2e10;
};

struct ManagerOptions {
    int workers = 1;
    int max_queue = 16;
    Limits limits;
    // A launch command ("mpirun -np 4 --hostfile hosts"): every job then runs as
    // `COMMAND femrad solve` on the processes it starts (docs/cluster.md), with the same
    // progress, cancellation, files and durability as a job solved here. Empty: here.
    std::string mpi;
};

enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };

struct Job;
class JobProgress;

// A file a client may fetch from a finished job.
struct JobFile {
    std::string bytes;
    std::string content_type;
};

class JobManager {
  public:
    // Loads every job in the store (docs/service.md, "The store") and starts the
    // workers.
    JobManager(Store& store, ManagerOptions options);
    ~JobManager();
    JobManager(const JobManager&) = delete;
    JobManager& operator=(const JobManager&) = delete;

    struct Submitted {
        nlohmann::json status;
        std::string id;
        bool created = false;  // false: an idempotent repeat of an existing job
    };
    // Validates, estimates and queues a job. Throws Problem (422 invalid-job,
    // limit-exceeded or idempotency-key-reused, 429 queue-full).
    Submitted submit(const nlohmann::json& body, const std::string& idempotency_key);

    // Validates and estimates a job without queueing it: {"valid", "job", "estimate",
    // "warnings"}. Throws Problem as submit() does (but never queue-full).
    nlohmann::json validate(const nlohmann::json& body) const;

    // The status document. Throws Problem 404.
    nlohmann::json status(const std::string& id) const;
    // Newest first. `page_token` is empty or a token from a previous page.
    nlohmann::json list(int page_size, const std::string& page_token) const;
    // Throws Problem 404, or 409 when the job has finished.
    nlohmann::json cancel(const std::string& id);
    // Forgets a finished job. Throws Problem 404, or 409 when queued or running.
    void remove(const std::string& id);
    // "job" (the normalised job, at any state), "result.json", "result.nomesh.json",
    // "render.exr", "render.png", "floor.exr".
    // Throws Problem 404 (no such job or file) or 409 (not finished).
    JobFile file(const std::string& id, const std::string& name) const;

    nlohmann::json health() const;
    // Seconds a client should wait before asking again when the queue is full.
    int retry_after_seconds() const;

    // Stops the workers: running solves are cancelled and go back to `queued` in the
    // store, so that the next start solves them again. Idempotent.
    void shutdown();

  private:
    struct Admission;
    Admission admit(const nlohmann::json& body) const;
    void load();
    void worker_loop();
    void run(const std::shared_ptr<Job>& job);
    // A job run by options.mpi's launch command; it leaves its files in `staging`.
    // Returns the solver's report from its result; throws as solve() would (Cancelled,
    // InputError) and std::runtime_error when the launch fails.
    nlohmann::json run_launched(const std::shared_ptr<Job>& job, JobProgress& progress,
                                const std::filesystem::path& staging);
    void persist_status(const std::shared_ptr<Job>& job);
    nlohmann::json status_locked(const Job& job) const;
    std::shared_ptr<Job> find_locked(const std::string& id) const;

    Store& m_store;
    ManagerOptions m_options;
    io::ReferenceCache m_references;  // DIR/references
    std::chrono::steady_clock::time_point m_started;

    mutable std::mutex m_mutex;  // guards everything below and every Job's fields
    std::condition_variable m_wake;
    std::map<std::int64_t, std::shared_ptr<Job>> m_jobs;  // by sequence number
    std::unordered_map<std::string, std::shared_ptr<Job>> m_by_id;
    std::unordered_map<std::string, std::shared_ptr<Job>> m_by_key;  // idempotency
    std::deque<std::shared_ptr<Job>> m_queue;
    std::int64_t m_next_seq = 1;
    int m_running = 0;
    bool m_stopping = false;
    double m_recent_seconds = 0.0;  // a running mean of solve times, for Retry-After

    std::mutex m_submit_mutex;  // one admission at a time writes to the store
    std::vector<std::thread> m_workers;
};

// job_documents.cpp: the status document's estimate, and reading it back (from the
// store, and from a launched job's progress lines, docs/cluster.md). The flags say what
// admission found in the reference cache (and did not charge).
nlohmann::json estimate_to_json(const JobEstimate& e, bool reference_cached,
                                bool monte_carlo_cached);
JobEstimate estimate_from_json(const nlohmann::json& j, bool& reference_cached,
                               bool& monte_carlo_cached);

}  // namespace femrad::service
