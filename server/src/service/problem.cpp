// femrad service — problem details [RFC 9457].
#include "problem.hpp"

#include <utility>

namespace femrad::service {

Problem::Problem(int status, std::string slug, std::string title, std::string detail,
                 nlohmann::json extra)
    : std::runtime_error(detail),
      m_status(status),
      m_slug(std::move(slug)),
      m_title(std::move(title)),
      m_detail(std::move(detail)),
      m_extra(std::move(extra)) {}

std::string problem_type(const std::string& slug) {
    return "urn:femrad:problem:" + slug;
}

nlohmann::json Problem::to_json(const std::string& instance) const {
    nlohmann::json j = {{"type", problem_type(m_slug)},
                        {"title", m_title},
                        {"status", m_status},
                        {"detail", m_detail}};
    if (!instance.empty())
        j["instance"] = instance;
    for (const auto& [key, value] : m_extra.items())
        j[key] = value;
    return j;
}

Problem invalid_job(const std::string& pointer, const std::string& reason) {
    const std::string where = pointer.empty() ? "the job" : pointer;
    return Problem(422, "invalid-job", "The job is not valid", where + ": " + reason,
                   {{"pointer", pointer}});
}

Problem not_found(const std::string& what) {
    return Problem(404, "not-found", "Not found", what);
}

}  // namespace femrad::service
