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

namespace {

// What a problem repeats from a request (a key in the detail and the pointer)
// is cut to this many bytes, so that a 10 MB unknown key is not echoed back whole.
constexpr std::size_t kMaxEchoed = 1024;

// Cut at a UTF-8 character boundary; a pointer also never ends inside a "~0"/"~1"
// escape, and stays a pointer (no marker added).
std::string shorten(const std::string& s, bool pointer) {
    if (s.size() <= kMaxEchoed)
        return s;
    std::size_t n = kMaxEchoed;
    while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80)
        --n;
    if (pointer) {
        if (n > 0 && s[n - 1] == '~')
            --n;
        return s.substr(0, n);
    }
    return s.substr(0, n) + "\u2026 (" + std::to_string(s.size()) + " bytes)";
}

}  // namespace

std::string problem_type(const std::string& slug) {
    return "urn:femrad:problem:" + slug;
}

nlohmann::json Problem::to_json(const std::string& instance) const {
    nlohmann::json j = {{"type", problem_type(m_slug)},
                        {"title", m_title},
                        {"status", m_status},
                        {"detail", shorten(m_detail, false)}};
    if (!instance.empty())
        j["instance"] = instance;
    for (const auto& [key, value] : m_extra.items())
        j[key] = value.is_string()
                     ? nlohmann::json(shorten(value.get<std::string>(), key == "pointer"))
                     : value;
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
