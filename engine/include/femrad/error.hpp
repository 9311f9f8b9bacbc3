// femrad — error types and invariant checks.
//
// Three tiers (see docs/errors.md):
//   1. invariants: FEMRAD_CHECK*(...) throw InternalError with both operands printed;
//      a long-lived server must never abort on a failed check.
//   2. bad input: InputError carries where the offending value is and a reason: a job
//      field (femrad/job_field.hpp) for a job, e.g. "job: form_factors.resolution: 3 is
//      not an even number in [2, 2048]", a JSON pointer into any other document, e.g.
//      "scene: /surfaces/3/reflectance/1: 1.2 is not in [0, 1)".
//   3. boundary: solve() lets only InputError, Cancelled and InternalError out, and a
//      route handler turns every exception into a problem document.
#pragma once

#include <femrad/job_field.hpp>

#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>

namespace femrad {

// An input value the engine cannot accept. A job's value is named by its field
// (`field()`; the context is "job" and the pointer empty): a reader maps the field to
// where it sits in its document. Any other value carries an RFC 6901 JSON pointer into
// the document it came from ("" for the whole document); `context` names the document
// ("scene", "job", "mesh", "image").
class InputError : public std::runtime_error {
  public:
    InputError(std::string context, std::string pointer, std::string reason)
        : std::runtime_error(context + ": " + (pointer.empty() ? "/" : pointer) + ": " +
                             reason),
          m_context(std::move(context)),
          m_pointer(std::move(pointer)),
          m_reason(std::move(reason)) {}
    InputError(JobField field, std::string reason)
        : std::runtime_error("job: " + std::string(name(field)) + ": " + reason),
          m_context("job"),
          m_reason(std::move(reason)),
          m_field(field) {}

    const std::string& context() const { return m_context; }
    const std::string& pointer() const { return m_pointer; }
    const std::string& reason() const { return m_reason; }
    // The job field at fault, for an error about a job's value.
    std::optional<JobField> field() const { return m_field; }

    // The same error with another reason (a job field's error stays one).
    InputError with_reason(std::string reason) const {
        return m_field ? InputError(*m_field, std::move(reason))
                       : InputError(m_context, m_pointer, std::move(reason));
    }

  private:
    std::string m_context;
    std::string m_pointer;
    std::string m_reason;
    std::optional<JobField> m_field;
};

// A broken invariant: a bug in femrad, never the user's fault.
class InternalError : public std::logic_error {
  public:
    using std::logic_error::logic_error;
};

// Thrown when a computation sees its cancellation flag set.
class Cancelled : public std::runtime_error {
  public:
    Cancelled() : std::runtime_error("cancelled") {}
};

namespace detail {
template <typename A, typename B>
[[noreturn]] void check_failed(const char* file, int line, const char* expr, const A& a,
                               const B& b) {
    std::ostringstream os;
    os.precision(17);
    os << file << ":" << line << ": check failed: " << expr << " (" << a << " vs " << b
       << ")";
    throw InternalError(os.str());
}
[[noreturn]] inline void check_failed(const char* file, int line, const char* expr) {
    std::ostringstream os;
    os << file << ":" << line << ": check failed: " << expr;
    throw InternalError(os.str());
}
}  // namespace detail

}  // namespace femrad

#define FEMRAD_CHECK(x)                                             \
    do {                                                            \
        if (!(x))                                                   \
            ::femrad::detail::check_failed(__FILE__, __LINE__, #x); \
    } while (false)

#define FEMRAD_CHECK_OP(a, op, b)                                                 \
    do {                                                                          \
        const auto& femrad_a_ = (a);                                              \
        const auto& femrad_b_ = (b);                                              \
        if (!(femrad_a_ op femrad_b_))                                            \
            ::femrad::detail::check_failed(__FILE__, __LINE__, #a " " #op " " #b, \
                                           femrad_a_, femrad_b_);                 \
    } while (false)

#define FEMRAD_CHECK_EQ(a, b) FEMRAD_CHECK_OP(a, ==, b)
#define FEMRAD_CHECK_NE(a, b) FEMRAD_CHECK_OP(a, !=, b)
#define FEMRAD_CHECK_LT(a, b) FEMRAD_CHECK_OP(a, <, b)
#define FEMRAD_CHECK_LE(a, b) FEMRAD_CHECK_OP(a, <=, b)
#define FEMRAD_CHECK_GT(a, b) FEMRAD_CHECK_OP(a, >, b)
#define FEMRAD_CHECK_GE(a, b) FEMRAD_CHECK_OP(a, >=, b)
