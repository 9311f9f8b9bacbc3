// femrad service — RFC 9457 problem details: every error the service answers with, and
// the error a failed job carries (docs/service.md, schema/problem.schema.json).
#pragma once

#include <femrad/error.hpp>

#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>

namespace femrad::service {

// An error with an HTTP status. `slug` names the problem type
// ("urn:femrad:problem:<slug>"); `extra` holds the extension members (pointer,
// parameter, limit, estimate, maximum).
class Problem : public std::runtime_error {
  public:
    Problem(int status, std::string slug, std::string title, std::string detail,
            nlohmann::json extra = nlohmann::json::object());

    int status() const { return m_status; }
    const std::string& slug() const { return m_slug; }

    // The problem document; `instance` is the request path (left out when empty).
    nlohmann::json to_json(const std::string& instance = "") const;

  private:
    int m_status;
    std::string m_slug, m_title, m_detail;
    nlohmann::json m_extra;
};

std::string problem_type(const std::string& slug);

// The problem for an input error of the job reader or the engine ("job: /basis/degree:
// ..."), with its pointer.
Problem invalid_job(const std::string& pointer, const std::string& reason);

Problem not_found(const std::string& what);

// An engine input error as a problem pointing into the job document (admission.cpp).
Problem problem_from(const InputError& e);

}  // namespace femrad::service
