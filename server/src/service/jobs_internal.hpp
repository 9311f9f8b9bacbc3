// femrad service — what the job manager's files share (the map of which file holds
// what is in jobs.hpp): the job record, an admission's outcome, the names of a job's
// files in the store, and the few helpers more than one of them calls. Private to
// server/src/service/.
#pragma once

#include <femrad/error.hpp>
#include <femrad/job.hpp>

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "jobs.hpp"
#include "problem.hpp"

namespace femrad::service {

using Clock = std::chrono::steady_clock;

// A job's files in the store.
inline constexpr const char* kJobFile = "job.json";
inline constexpr const char* kStatusFile = "status.json";
inline constexpr const char* kResultFile = "result.json";
inline constexpr const char* kResultNoMeshFile = "result.nomesh.json";
inline constexpr const char* kRenderExr = "render.exr";
inline constexpr const char* kRenderPng = "render.png";
inline constexpr const char* kFloorExr = "floor.exr";
// The solved model for other tools (io/model_export.hpp).
inline constexpr const char* kModelGlb = "model.glb";
inline constexpr const char* kModelPly = "model.ply";

// One job. Its fields are guarded by JobManager::m_mutex, except the atomics, which the
// engine's threads update through JobProgress.
struct Job {
    std::string id;
    std::int64_t seq = 0;
    JobState state = JobState::kQueued;
    std::string created, started, finished;
    bool cancel_requested = false;
    JobEstimate estimate;
    bool reference_cached = false;    // admission found the reference in the cache
    bool monte_carlo_cached = false;  // ... and the Monte Carlo estimates
    nlohmann::json error;             // null, or the problem a failed job ended with
    std::string idempotency_key;
    std::string body_canonical;
    std::optional<JobSpec> spec;  // kept while the job is queued or running
    // The reader's warnings (a model's import, the scene's validation), which the result
    // lists with the solve's.
    std::vector<std::string> read_warnings;
    CancelToken cancel;

    // Progress.
    std::string phase = "queued";
    std::atomic<std::size_t> hemicubes_done{0}, hemicubes_total{0};
    // An adaptive job's round (from 0) and its most rounds; −1 and 0 for other jobs.
    std::atomic<int> round{-1}, rounds{0};
    mutable double fraction = 0.0;  // the largest fraction reported: never goes back
    Clock::time_point run_start{};
    Clock::time_point phase_start{};

    // What a finished job can serve.
    bool has_result = false;
    std::string no_render_reason = "the job has not produced images";
    std::string no_floor_reason = "the job has not produced images";
    bool has_render = false, has_floor = false, has_model = false;

    std::mutex io;  // orders this job's status writes
};

struct JobManager::Admission {
    JobSpec spec;
    JobEstimate estimate;
    bool reference_cached = false;
    bool monte_carlo_cached = false;
    nlohmann::json normalized;
    std::vector<std::string> warnings;
};

// jobs.cpp: a state's name ("queued", ...), and whether the state is final.
std::string to_string(JobState s);
bool finished(JobState s);

// admission.cpp: the limits a meshed job is held to (throws InputError); problem_from
// is in problem.hpp.
void check_meshed(const JobEstimate& e, const Limits& L);

// job_documents.cpp's estimate_to_json and estimate_from_json are in jobs.hpp.

}  // namespace femrad::service
