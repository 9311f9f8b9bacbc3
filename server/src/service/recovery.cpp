// femrad service — recovery of the store at start: the jobs a previous run left in the
// store are read back, and those that had not finished are queued again (docs/service.md,
// "The store").
#include <femrad/io/job_json.hpp>

#include <algorithm>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "jobs.hpp"
#include "jobs_internal.hpp"

namespace femrad::service {
namespace {

using nlohmann::json;

std::optional<JobState> state_from(const std::string& s) {
    for (JobState st : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded,
                        JobState::kFailed, JobState::kCancelled})
        if (to_string(st) == s)
            return st;
    return std::nullopt;
}

}  // namespace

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
        if (meta.contains("warnings") && meta["warnings"].is_array())
            for (const json& w : meta["warnings"])
                if (w.is_string())
                    job->read_warnings.push_back(w.get<std::string>());
        if (meta.contains("estimate") && meta["estimate"].is_object())
            job->estimate = estimate_from_json(meta["estimate"], job->reference_cached,
                                               job->monte_carlo_cached);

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
            job->has_model =
                m_store.exists(id, kModelGlb) && m_store.exists(id, kModelPly);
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

}  // namespace femrad::service
