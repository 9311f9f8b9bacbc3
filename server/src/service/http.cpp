// femrad service — HTTP routes (docs/service.md), on cpp-httplib 0.11.4. Its traps,
// and how this file avoids them:
// - routes are full-match regexes: ids are captured with [^/:]+ and checked again;
// - a chunked body bypasses the payload limit: any Transfer-Encoding is refused with
//   411 in the pre-routing handler, which runs before the body is read;
// - the error handler overwrites every ≥ 400 body: it only fills empty ones;
// - an escaping exception would leak into a header: the exception handler answers 500;
// - a wrong method is a 404 to httplib: catch-all routes answer 405 or 404 here;
// - every connection holds a pool thread, with per-recv timeouts only, and pipelined
//   requests are dropped: connections are served here instead (Connections, below);
// - SO_REUSEPORT lets a second server share the port: only SO_REUSEADDR is set.
#include "http.hpp"

#include <femrad/scene.hpp>

#include <httplib.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <regex>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "../io/json_util.hpp"
#include "embedded.hpp"

namespace femrad::service {
namespace {

using nlohmann::json;

constexpr int kMaxJsonDepth = 64;
constexpr int kDefaultPageSize = 20;
constexpr int kMaxPageSize = 100;
constexpr std::size_t kMaxIdempotencyKey = 200;

// Bytes from a request (an invalid body quoted in a parse error, a path) may not be
// UTF-8: they are replaced (U+FFFD), never allowed to fail the response.
std::string dump(const json& j) {
    return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

void send_json(httplib::Response& res, int status, const json& body) {
    res.status = status;
    res.set_content(dump(body), "application/json");
}

void send_problem(httplib::Response& res, const Problem& p, const std::string& instance) {
    res.status = p.status();
    res.set_content(dump(p.to_json(instance)), "application/problem+json");
}

// A bug: the request failed, the server keeps running (the cause goes to stderr, never
// to the client).
Problem internal_problem() {
    return Problem(500, "internal", "Internal error",
                   "the server failed on this request; it keeps running");
}

// The generic problem for a status httplib produced on its own (413, 400, 414 ...).
Problem generic_problem(int status) {
    switch (status) {
        case 400:
            return Problem(400, "bad-request", "Bad request",
                           "the request could not be parsed as HTTP");
        case 404:
            return not_found("no such route");
        case 413:
            return Problem(413, "payload-too-large", "The request body is too large",
                           "the body is larger than this server accepts (see "
                           "--max-body)");
        case 414:
            return Problem(414, "uri-too-long", "The URI is too long",
                           "the request line is longer than this server accepts");
        case 416:
            return Problem(416, "range-not-satisfiable", "Range not satisfiable",
                           "the requested byte range is outside the file");
        default:
            return Problem(
                status, "http-" + std::to_string(status), "HTTP error",
                "the request failed with HTTP status " + std::to_string(status));
    }
}

// The deepest nesting of arrays and objects in a JSON text (strings skipped), so that
// a pathological body is refused before a recursive walk could exhaust the stack.
int json_depth(const std::string& text) {
    int depth = 0, deepest = 0;
    bool in_string = false, escaped = false;
    for (const char c : text) {
        if (in_string) {
            if (escaped)
                escaped = false;
            else if (c == '\\')
                escaped = true;
            else if (c == '"')
                in_string = false;
            continue;
        }
        if (c == '"')
            in_string = true;
        else if (c == '[' || c == '{')
            deepest = std::max(deepest, ++depth);
        else if (c == ']' || c == '}')
            --depth;
    }
    return deepest;
}

// Where in a JSON text parsing stopped, as a JSON pointer: a SAX pass that follows
// the keys and indices, used to point at a number too large for a double (1e309),
// which is valid JSON but no value femrad can read.
class PointerTracker : public nlohmann::json_sax<json> {
  public:
    std::string pointer() const {
        std::string p;
        for (const Frame& f : m_stack)
            p += "/" + (f.array ? std::to_string(f.count) : escape(f.key));
        return p;
    }
    bool null() override { return value(); }
    bool boolean(bool) override { return value(); }
    bool number_integer(number_integer_t) override { return value(); }
    bool number_unsigned(number_unsigned_t) override { return value(); }
    bool number_float(number_float_t, const string_t&) override { return value(); }
    bool string(string_t&) override { return value(); }
    bool binary(binary_t&) override { return value(); }
    bool start_object(std::size_t) override {
        m_stack.push_back({false, "", 0});
        return true;
    }
    bool key(string_t& k) override {
        m_stack.back().key = k;
        return true;
    }
    bool end_object() override {
        m_stack.pop_back();
        return value();
    }
    bool start_array(std::size_t) override {
        m_stack.push_back({true, "", 0});
        return true;
    }
    bool end_array() override {
        m_stack.pop_back();
        return value();
    }
    bool parse_error(std::size_t, const std::string&,
                     const nlohmann::detail::exception&) override {
        return false;
    }

  private:
    struct Frame {
        bool array;
        std::string key;
        std::size_t count;
    };
    bool value() {
        if (!m_stack.empty() && m_stack.back().array)
            ++m_stack.back().count;
        return true;
    }
    static std::string escape(const std::string& key) {
        std::string out;
        for (const char c : key)
            out += c == '~' ? "~0" : c == '/' ? "~1" : std::string(1, c);
        return out;
    }
    std::vector<Frame> m_stack;
};

bool is_json_media_type(const std::string& content_type) {
    std::string t = content_type.substr(0, content_type.find(';'));
    while (!t.empty() && (t.back() == ' ' || t.back() == '\t'))
        t.pop_back();
    for (char& c : t)
        c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return t == "application/json" || (t.rfind("application/", 0) == 0 && t.size() > 5 &&
                                       t.compare(t.size() - 5, 5, "+json") == 0);
}

// What reading a job body may allocate: the parsed document (nlohmann::json keeps a
// 16-byte value per number, plus vectors and maps around them) and the JobSpec made from
// it. Measured: a 15.6 MB body of scene vertices peaks at about 35 × its size; the
// claim is kJsonExpansion × the body, plus the body itself.
constexpr std::size_t kJsonExpansion = 40;

// The bytes that job bodies being read claim at once (ServeOptions::max_request_memory).
// A claim that does not fit now is refused (503, the client may retry); one that could
// never fit is 413. So concurrent large bodies cannot take the process past its memory.
class RequestMemory {
  public:
    explicit RequestMemory(std::size_t budget) : m_budget(budget) {}

    class Claim {
      public:
        Claim(RequestMemory& owner, std::size_t bytes) : m_owner(owner), m_bytes(bytes) {}
        ~Claim() {
            std::lock_guard lock(m_owner.m_mutex);
            m_owner.m_used -= m_bytes;
        }
        Claim(const Claim&) = delete;
        Claim& operator=(const Claim&) = delete;

      private:
        RequestMemory& m_owner;
        std::size_t m_bytes;
    };

    // Claims what a body of `body_bytes` may allocate, or throws Problem 413 / 503.
    std::unique_ptr<Claim> claim(std::size_t body_bytes) {
        const std::size_t bytes = body_bytes * (kJsonExpansion + 1);
        if (bytes > m_budget)
            throw Problem(413, "payload-too-large", "The request body is too large",
                          "reading a body of " + std::to_string(body_bytes) +
                              " bytes may take " + std::to_string(bytes) +
                              " bytes, more than this server gives requests (" +
                              std::to_string(m_budget) + ", see --max-request-memory)");
        std::lock_guard lock(m_mutex);
        if (m_used + bytes > m_budget)
            throw Problem(503, "unavailable", "The server is busy reading other requests",
                          "the job bodies being read claim " + std::to_string(m_used) +
                              " of " + std::to_string(m_budget) +
                              " bytes (--max-request-memory); this one needs " +
                              std::to_string(bytes) + "; try again shortly",
                          {{"limit", "max-request-memory"}});
        m_used += bytes;
        return std::make_unique<Claim>(*this, bytes);
    }

  private:
    std::size_t m_budget;
    std::mutex m_mutex;
    std::size_t m_used = 0;
};

// The job document of a POST: JSON, of a JSON media type, not absurdly nested.
json read_job_body(const httplib::Request& req) {
    if (!is_json_media_type(req.get_header_value("Content-Type")))
        throw Problem(415, "unsupported-media-type", "The body must be JSON",
                      "Content-Type is \"" + req.get_header_value("Content-Type") +
                          "\"; send the job as application/json");
    if (req.body.find('\0') != std::string::npos)
        throw Problem(400, "invalid-json", "The body is not valid JSON",
                      "the body contains a NUL byte");
    if (json_depth(req.body) > kMaxJsonDepth)
        throw Problem(400, "invalid-json", "The body is not a usable JSON document",
                      "the body nests arrays and objects more than " +
                          std::to_string(kMaxJsonDepth) + " deep");
    try {
        json j = json::parse(req.body);
        (void)j.dump();  // throws for strings that are not UTF-8 (RFC 8259 §8.1)
        if (const auto pointer = io::detail::duplicate_key(req.body))
            throw Problem(400, "invalid-json", "The body is not a usable JSON document",
                          *pointer +
                              ": the key appears twice in one object; which "
                              "one is meant is not defined (RFC 8259 §4)",
                          {{"pointer", *pointer}});
        return j;
    } catch (const json::type_error& e) {
        throw Problem(400, "invalid-json", "The body is not valid JSON",
                      std::string("the body is not UTF-8: ") + e.what());
    } catch (const json::parse_error& e) {
        throw Problem(400, "invalid-json", "The body is not valid JSON", e.what());
    } catch (const json::out_of_range&) {
        // Valid JSON, but a number beyond the range of a double.
        PointerTracker tracker;
        json::sax_parse(req.body, &tracker);
        throw invalid_job(tracker.pointer(),
                          "the number is too large for a double (not "
                          "finite)");
    }
}

void check_query(const httplib::Request& req,
                 std::initializer_list<const char*> allowed) {
    for (const auto& [name, value] : req.params) {
        bool ok = false;
        for (const char* a : allowed)
            ok = ok || name == a;
        if (!ok)
            throw Problem(400, "invalid-parameter", "Bad query parameter",
                          "unknown query parameter \"" + name + "\"",
                          {{"parameter", name}});
    }
}

int page_size(const httplib::Request& req) {
    if (!req.has_param("page_size"))
        return kDefaultPageSize;
    const std::string v = req.get_param_value("page_size");
    std::size_t used = 0;
    long n = 0;
    try {
        n = std::stol(v, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used == 0 || used != v.size() || n < 1 || n > kMaxPageSize)
        throw Problem(400, "invalid-parameter", "Bad query parameter",
                      "page_size: \"" + v + "\" is not an integer in [1, " +
                          std::to_string(kMaxPageSize) + "]",
                      {{"parameter", "page_size"}});
    return static_cast<int>(n);
}

bool is_job_id(const std::string& s) {
    static const std::regex kId("[0-9a-f]{32}");
    return std::regex_match(s, kId);
}

std::string job_id(const httplib::Request& req) {
    const std::string id = req.matches[1];
    if (!is_job_id(id))
        throw not_found("\"" + id + "\" is not a job id (32 lowercase hex digits)");
    return id;
}

// The service's routes: one table (add_routes) registers the handlers with httplib and
// gives, per path, the methods it allows (405 and OPTIONS, the 411 of a body-less POST).
// Its patterns are httplib's (std::regex, matched against the whole path).
constexpr const char* kRootPath = "/";
constexpr const char* kHealthPath = "/healthz";
constexpr const char* kOpenApiPath = "/openapi.json";
constexpr const char* kSchemaPath = "/schemas/([^/]+)";
constexpr const char* kScenesPath = "/v1/scenes";
constexpr const char* kJobsPath = "/v1/jobs";
constexpr const char* kValidatePath = "/v1/jobs:validate";
constexpr const char* kJobPath = "/v1/jobs/([^/:]+)";
constexpr const char* kCancelPath = "/v1/jobs/([^/:]+):cancel";
constexpr const char* kJobFilePath =
    "/v1/jobs/([^/:]+)/"
    "(job|result|render\\.exr|render\\.png|floor\\.exr|model\\.glb|model\\.ply)";

// schema/openapi.json refers to the schemas beside it ("job.schema.json"), so that its
// references resolve in the repository; served at /openapi.json, they are at
// /schemas/, so each reference to another file gets that prefix.
void prefix_file_refs(nlohmann::json& node) {
    if (node.is_object()) {
        for (auto& [key, value] : node.items()) {
            if (key == "$ref" && value.is_string() && !value.get<std::string>().empty() &&
                value.get<std::string>()[0] != '#')
                value = "schemas/" + value.get<std::string>();
            else
                prefix_file_refs(value);
        }
    } else if (node.is_array()) {
        for (auto& value : node)
            prefix_file_refs(value);
    }
}

std::optional<std::string> served_openapi() {
    const std::string* doc = embedded_schema("openapi.json");
    if (!doc)
        return std::nullopt;
    nlohmann::json j = nlohmann::json::parse(*doc);
    prefix_file_refs(j);
    return j.dump(2);
}

struct Route {
    const char* method;  // "GET" (HEAD comes with it), "POST" or "DELETE"
    const char* pattern;
    httplib::Server::Handler handler;
};

// A path the service knows and the methods it allows ("GET, HEAD, POST").
struct KnownPath {
    std::regex pattern;
    std::string allow;
};

// Filled once by add_routes, before the server accepts a connection; read-only after.
std::vector<KnownPath>& known_paths() {
    static std::vector<KnownPath> paths;
    return paths;
}

void set_known_paths(const std::vector<Route>& routes) {
    std::vector<KnownPath>& paths = known_paths();
    paths.clear();
    std::vector<std::string> patterns;
    for (const Route& r : routes) {
        const std::string method =
            std::strcmp(r.method, "GET") == 0 ? "GET, HEAD" : r.method;
        const auto it = std::find(patterns.begin(), patterns.end(), r.pattern);
        if (it == patterns.end()) {
            patterns.emplace_back(r.pattern);
            paths.push_back({std::regex(r.pattern), method});
        } else {
            paths[static_cast<size_t>(it - patterns.begin())].allow += ", " + method;
        }
    }
}

const KnownPath* find_known(const std::string& path) {
    for (const KnownPath& k : known_paths())
        if (std::regex_match(path, k.pattern))
            return &k;
    return nullptr;
}

// Runs a handler, turning a Problem (or anything else) into a problem response.
template <typename F>
httplib::Server::Handler guarded(F f) {
    return [f](const httplib::Request& req, httplib::Response& res) {
        try {
            f(req, res);
        } catch (const Problem& p) {
            send_problem(res, p, req.path);
        } catch (const std::bad_alloc&) {
            // The last resort behind RequestMemory: the request fails, the server stays.
            res.headers.clear();
            res.body.clear();
            res.body.shrink_to_fit();
            res.set_header("Retry-After", "1");
            send_problem(res,
                         Problem(503, "unavailable", "Out of memory",
                                 "the server could not allocate the memory this request "
                                 "needs; try again later"),
                         req.path);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "femrad: internal error on %s %s: %s\n",
                         req.method.c_str(), req.path.c_str(), e.what());
            send_problem(res, internal_problem(), req.path);
        }
    };
}

// Everything no route takes: a known path with another method is 405, OPTIONS on it is
// 204, any other path is 404.
void unrouted(const httplib::Request& req, httplib::Response& res) {
    const KnownPath* known = find_known(req.path);
    if (!known)
        throw not_found("no route for " + req.path);
    res.set_header("Allow", known->allow + ", OPTIONS");
    if (req.method == "OPTIONS") {
        res.status = 204;
        return;
    }
    throw Problem(
        405, "method-not-allowed", "Method not allowed",
        req.method + " is not allowed on " + req.path + "; allowed: " + known->allow);
}

void add_routes(httplib::Server& svr, JobManager& jobs, RequestMemory& memory) {
    const std::vector<Route> routes = {
        {"GET", kRootPath, guarded([](const httplib::Request&, httplib::Response& res) {
             send_json(res, 200,
                       {{"service", "femrad"},
                        {"version", FEMRAD_VERSION},
                        {"links",
                         {{"jobs", "/v1/jobs"},
                          {"scenes", "/v1/scenes"},
                          {"openapi", "/openapi.json"},
                          {"health", "/healthz"}}}});
         })},
        {"GET", kHealthPath,
         guarded([&jobs](const httplib::Request&, httplib::Response& res) {
             send_json(res, 200, jobs.health());
         })},
        {"GET", kOpenApiPath,
         guarded([](const httplib::Request&, httplib::Response& res) {
             static const std::optional<std::string> served = served_openapi();
             if (!served)
                 throw not_found("this build has no OpenAPI document");
             res.status = 200;
             res.set_content(*served, "application/json");
         })},
        {"GET", kSchemaPath,
         guarded([](const httplib::Request& req, httplib::Response& res) {
             const std::string name = req.matches[1];
             const std::string* doc =
                 name == "openapi.json" ? nullptr : embedded_schema(name);
             if (!doc)
                 throw not_found("no schema named \"" + name + "\"");
             res.status = 200;
             res.set_content(*doc, "application/schema+json");
         })},
        {"GET", kScenesPath, guarded([](const httplib::Request&, httplib::Response& res) {
             json list = json::array();
             for (const BuiltinSceneInfo& s : builtin_scenes())
                 list.push_back({{"name", s.name},
                                 {"units", s.units},
                                 {"description", s.description},
                                 {"surfaces", builtin_scene(s.name).surfaces.size()}});
             send_json(res, 200, {{"scenes", list}});
         })},

        {"GET", kJobsPath,
         guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
             check_query(req, {"page_size", "page_token"});
             send_json(res, 200,
                       jobs.list(page_size(req), req.has_param("page_token")
                                                     ? req.get_param_value("page_token")
                                                     : std::string()));
         })},
        {"POST", kJobsPath,
         guarded([&jobs, &memory](const httplib::Request& req, httplib::Response& res) {
             check_query(req, {});
             const std::string key = req.get_header_value("Idempotency-Key");
             if (req.has_header("Idempotency-Key")) {
                 bool visible = !key.empty() && key.size() <= kMaxIdempotencyKey;
                 for (const char c : key)
                     visible = visible && c > 0x20 && c < 0x7f;
                 if (!visible)
                     throw Problem(
                         400, "invalid-header", "Bad Idempotency-Key",
                         "Idempotency-Key must be 1 to 200 visible ASCII characters",
                         {{"header", "Idempotency-Key"}});
             }
             const auto claim = memory.claim(req.body.size());
             const json body = read_job_body(req);
             JobManager::Submitted s;
             try {
                 s = jobs.submit(body, key);
             } catch (const Problem& p) {
                 if (p.status() == 429)
                     res.set_header("Retry-After",
                                    std::to_string(jobs.retry_after_seconds()));
                 throw;
             }
             res.set_header("Location", "/v1/jobs/" + s.id);
             res.set_header("Retry-After", "1");
             send_json(res, s.created ? 202 : 200, s.status);
         })},
        {"POST", kValidatePath,
         guarded([&jobs, &memory](const httplib::Request& req, httplib::Response& res) {
             check_query(req, {});
             const auto claim = memory.claim(req.body.size());
             send_json(res, 200, jobs.validate(read_job_body(req)));
         })},
        {"GET", kJobPath,
         guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
             check_query(req, {});
             send_json(res, 200, jobs.status(job_id(req)));
         })},
        {"DELETE", kJobPath,
         guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
             jobs.remove(job_id(req));
             res.status = 204;
         })},
        {"POST", kCancelPath,
         guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
             send_json(res, 200, jobs.cancel(job_id(req)));
         })},
        {"GET", kJobFilePath,
         guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
             const std::string id = job_id(req);
             std::string name = req.matches[2];
             if (name == "result") {
                 check_query(req, {"mesh"});
                 const std::string mesh =
                     req.has_param("mesh") ? req.get_param_value("mesh") : "true";
                 if (mesh != "true" && mesh != "false")
                     throw Problem(400, "invalid-parameter", "Bad query parameter",
                                   "mesh: \"" + mesh + "\" is not true or false",
                                   {{"parameter", "mesh"}});
                 name = mesh == "true" ? "result.json" : "result.nomesh.json";
             } else {
                 check_query(req, {});
             }
             JobFile f = jobs.file(id, name);
             res.status = 200;
             res.set_content(std::move(f.bytes), f.content_type);
         })},
    };
    for (const Route& r : routes) {
        if (std::strcmp(r.method, "GET") == 0)
            svr.Get(r.pattern, r.handler);
        else if (std::strcmp(r.method, "POST") == 0)
            svr.Post(r.pattern, r.handler);
        else
            svr.Delete(r.pattern, r.handler);
    }
    set_known_paths(routes);

    const auto fallback = guarded(unrouted);
    svr.Get(".*", fallback);
    svr.Post(".*", fallback);
    svr.Put(".*", fallback);
    svr.Patch(".*", fallback);
    svr.Delete(".*", fallback);
    svr.Options(".*", fallback);
}

// ---- Connections --------------------------------------------------------------------
// httplib 0.11.4 gives each connection one pool thread from accept to close, times out
// each recv() on its own (a byte every few seconds holds a thread for ever), starts a
// new stream for every request (pipelined bytes are lost) and listens with a backlog of
// 5. The service keeps httplib's request parsing and routing (process_request) and
// owns the connections around it:
// - the accept loop hands every socket to a reactor (epoll) that reads request heads
//   and small bodies without a thread; a connection takes a request thread only once
//   its request is complete, or its body is too large to buffer, and gives the thread
//   back when the response is written;
// - deadlines are per request, not per recv: idle, headers, whole request, response;
// - requests whose bodies are still arriving hold at most half the threads, so that
//   health and status requests always find one;
// - over the connection cap the longest-idle connection is closed, or the newcomer
//   gets a fast 503 with Retry-After;
// - on stop every wait is cut short, and requests in flight get a grace period.

using Clock = std::chrono::steady_clock;

constexpr std::size_t kMaxHead = 64 * 1024;  // request line and header fields, bytes
constexpr int kMaxHeaderFields = 100;
constexpr std::size_t kMaxBufferedBody = 256 * 1024;  // bodies read by the reactor
constexpr int kListenBacklog = 1024;
constexpr std::size_t kMaxRequestsPerConnection = 1000;
constexpr std::size_t kMaxRanges = 8;  // after coalescing; more: the whole file
constexpr auto kPollSlice = std::chrono::milliseconds(100);  // how soon a wait sees stop
constexpr auto kLinger = std::chrono::seconds(1);  // reading what a closed client sends
// Response bytes the connections may hold for clients that do not take them at once
// (the reactor writes them); beyond it a request thread waits for its client.
constexpr std::size_t kMaxBufferedOutput = std::size_t{256} << 20;

Clock::duration to_duration(double seconds) {
    return std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(seconds));
}

int poll_ms(Clock::time_point deadline) {
    const auto left = deadline - Clock::now();
    if (left <= Clock::duration::zero())
        return 0;
    return static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                std::min<Clock::duration>(left, kPollSlice))
                                .count()) +
           1;
}

// One client connection. Owned by exactly one of: the reactor (parked), a work queue,
// a request thread.
struct Conn {
    int fd = -1;
    std::string in;                   // bytes read and not consumed yet
    Clock::time_point idle_since;     // parked with nothing in `in`
    Clock::time_point request_start;  // the first byte of the request in `in`
    bool draining = false;  // answered and half-closed: discard until EOF or kLinger
    std::size_t requests = 0;
    // A response the socket did not take at once: the reactor writes out[out_pos..]
    // by write_deadline, then closes (close_after_write) or reads the next request.
    std::string out;
    std::size_t out_pos = 0;
    std::size_t out_claim = 0;  // bytes of Connections' output budget `out` holds
    Clock::time_point write_deadline;
    bool close_after_write = false;
    bool writing() const { return out_pos < out.size(); }
};

// What a connection's buffered bytes allow.
enum class Readiness { kWait, kComplete, kPartial, kRefuse };

struct Evaluation {
    Readiness readiness = Readiness::kWait;
    std::optional<Problem> problem;  // kRefuse
    std::string instance;
};

bool iequals(std::string_view a, std::string_view b) {
    if (a.size() != b.size())
        return false;
    for (std::size_t i = 0; i < a.size(); ++i)
        if (std::tolower(static_cast<unsigned char>(a[i])) !=
            std::tolower(static_cast<unsigned char>(b[i])))
            return false;
    return true;
}

std::string_view trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t'))
        s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t'))
        s.remove_suffix(1);
    return s;
}

Problem bad_request(const std::string& detail) {
    return Problem(400, "bad-request", "Bad request", detail);
}

// Checks a request head (the bytes before the blank line) that httplib would take
// as it is, and says whether its body is in `in` yet. Refused here: a path with a
// NUL, a control character or an encoded NUL, '/' or '\'; more than kMaxHeaderFields
// fields; Content-Length that is not a number, or given twice with two values; a body
// over the limit.
Evaluation evaluate(const std::string& in, std::size_t max_body) {
    Evaluation e;
    const std::size_t end = in.find("\r\n\r\n");
    if (end == std::string::npos) {
        if (in.size() > kMaxHead) {
            e.readiness = Readiness::kRefuse;
            e.problem =
                Problem(431, "header-fields-too-large", "Request header fields too large",
                        "the request line and header fields are over " +
                            std::to_string(kMaxHead) + " bytes");
        }
        return e;
    }
    const std::string_view head(in.data(), end + 2);  // every line ends with CRLF
    const std::size_t line_end = head.find("\r\n");
    const std::string_view request_line = head.substr(0, line_end);
    const std::size_t sp1 = request_line.find(' ');
    const std::size_t sp2 =
        sp1 == std::string_view::npos ? sp1 : request_line.find(' ', sp1 + 1);
    if (sp2 != std::string_view::npos) {
        const std::string_view target = request_line.substr(sp1 + 1, sp2 - sp1 - 1);
        const std::string_view path = target.substr(0, target.find_first_of("?#"));
        e.instance = std::string(path);
        for (const char c : target)
            if (static_cast<unsigned char>(c) < 0x21 || c == 0x7f) {
                e.readiness = Readiness::kRefuse;
                e.problem =
                    bad_request("the request target contains a control character");
                return e;
            }
        for (std::size_t i = 0; i + 2 < path.size(); ++i) {
            if (path[i] != '%')
                continue;
            const std::string code{
                static_cast<char>(std::tolower(static_cast<unsigned char>(path[i + 1]))),
                static_cast<char>(std::tolower(static_cast<unsigned char>(path[i + 2])))};
            if (code == "00" || code == "2f" || code == "5c") {
                e.readiness = Readiness::kRefuse;
                e.problem = not_found("the path contains an encoded NUL, '/' or '\\' (%" +
                                      code + "); no resource has one in its name");
                return e;
            }
        }
    }
    int fields = 0;
    std::optional<std::uint64_t> content_length;
    bool transfer_encoding = false, expect_continue = false;
    for (std::size_t pos = line_end + 2; pos < head.size();) {
        const std::size_t next = head.find("\r\n", pos);
        const std::string_view line = head.substr(pos, next - pos);
        pos = next + 2;
        if (++fields > kMaxHeaderFields) {
            e.readiness = Readiness::kRefuse;
            e.problem =
                Problem(431, "header-fields-too-large", "Request header fields too large",
                        "the request has more than " + std::to_string(kMaxHeaderFields) +
                            " header fields");
            return e;
        }
        const std::size_t colon = line.find(':');
        if (colon == std::string_view::npos)
            continue;  // httplib skips it
        const std::string_view name = trim(line.substr(0, colon));
        const std::string_view value = trim(line.substr(colon + 1));
        if (iequals(name, "Content-Length")) {
            std::uint64_t n = 0;
            bool digits = !value.empty() && value.size() <= 18;
            for (const char c : value) {
                digits = digits && c >= '0' && c <= '9';
                n = n * 10 + static_cast<std::uint64_t>(c - '0');
            }
            if (!digits) {
                e.readiness = Readiness::kRefuse;
                e.problem =
                    bad_request("Content-Length is not a decimal number of bytes");
                return e;
            }
            if (content_length && *content_length != n) {
                e.readiness = Readiness::kRefuse;
                e.problem = bad_request(
                    "the request has Content-Length headers with different values");
                return e;
            }
            content_length = n;
        } else if (iequals(name, "Transfer-Encoding")) {
            transfer_encoding = true;
        } else if (iequals(name, "Expect")) {
            expect_continue = iequals(value, "100-continue");
        }
    }
    // Transfer-Encoding is answered (411) before any body is read.
    const std::uint64_t body = transfer_encoding ? 0 : content_length.value_or(0);
    if (body > max_body) {
        e.readiness = Readiness::kRefuse;
        e.problem = generic_problem(413);
        return e;
    }
    if (expect_continue || body > kMaxBufferedBody)
        e.readiness = Readiness::kPartial;
    else if (in.size() >= end + 4 + body)
        e.readiness = Readiness::kComplete;
    return e;
}

const char* reason_phrase(int status) {
    switch (status) {
        case 400:
            return "Bad Request";
        case 404:
            return "Not Found";
        case 408:
            return "Request Timeout";
        case 413:
            return "Payload Too Large";
        case 431:
            return "Request Header Fields Too Large";
        case 503:
            return "Service Unavailable";
        default:
            return "Error";
    }
}

std::string problem_response(const Problem& p, const std::string& instance,
                             bool retry_after) {
    const std::string body = dump(p.to_json(instance));
    std::string out = "HTTP/1.1 " + std::to_string(p.status()) + " " +
                      reason_phrase(p.status()) +
                      "\r\nContent-Type: application/problem+json\r\nContent-Length: " +
                      std::to_string(body.size()) + "\r\nConnection: close\r\n";
    if (retry_after)
        out += "Retry-After: 1\r\n";
    return out + "\r\n" + body;
}

Problem request_timeout_problem() {
    return Problem(408, "request-timeout", "Request timeout",
                   "the request did not arrive in time (see --header-timeout and "
                   "--request-timeout)");
}

class Connections;

// What one request on a request thread tells the connection layer.
struct RequestState {
    const Connections* owner = nullptr;
    bool close = false;      // the response says Connection: close
    bool timed_out = false;  // reading the body ran past the request's deadline
};
thread_local RequestState* t_request = nullptr;

class HttpServer : public httplib::Server {
  public:
    void set_connections(Connections* c) { m_connections = c; }
    int listen_socket() const { return svr_sock_; }
    // One request from a stream that holds a complete head.
    bool serve_request(httplib::Stream& strm, bool close_connection, bool& closed);

  private:
    bool process_and_close_socket(socket_t sock) override;
    Connections* m_connections = nullptr;
};

// httplib's accept loop runs each accepted socket's task at once, on its own thread:
// the task only hands the socket to the reactor.
class InlineQueue : public httplib::TaskQueue {
  public:
    void enqueue(std::function<void()> fn) override { fn(); }
    void shutdown() override {}
};

class Connections {
  public:
    Connections(HttpServer& server, const ServeOptions& o);
    ~Connections();
    Connections(const Connections&) = delete;
    Connections& operator=(const Connections&) = delete;

    void adopt(int fd);  // from the accept thread
    // Closes every idle connection, cuts every wait and gives requests in flight
    // stop_grace to finish. False when some did not (their threads are left running).
    bool stop();

    bool stopping() const { return m_stopping.load(); }
    Clock::time_point stop_deadline() const {
        return Clock::time_point(Clock::duration(m_stop_deadline.load()));
    }
    Clock::duration write_timeout() const { return m_write_timeout; }

    // Claims `bytes` of the output budget (kMaxBufferedOutput) for `c.out`; false when
    // it is spent.
    bool claim_output(Conn& c, std::size_t bytes);
    void release_output(Conn& c);

  private:
    void reactor_loop();
    void worker_loop();
    void serve(std::unique_ptr<Conn> c);
    void receive(std::unique_ptr<Conn>& c);
    void take(std::unique_ptr<Conn> c, bool fresh);
    void dispatch(std::unique_ptr<Conn> c, Readiness r);
    void park(std::unique_ptr<Conn> c);  // back to the reactor (any thread)
    void refuse(std::unique_ptr<Conn> c, const Problem& p, const std::string& instance,
                bool retry_after);
    void half_close(std::unique_ptr<Conn> c);
    void close_now(std::unique_ptr<Conn> c);
    void reset(std::unique_ptr<Conn> c);  // close with RST: a client that did not read
    void flush(int fd);                   // writes a parked connection's output
    void scan_deadlines();
    void wake();

    HttpServer& m_server;
    const std::size_t m_max_body;
    const int m_max_connections;
    const Clock::duration m_idle, m_header, m_request, m_write_timeout, m_grace;
    const int m_threads, m_max_partial;

    std::atomic<bool> m_stopping{false};
    std::atomic<Clock::rep> m_stop_deadline{
        Clock::time_point::max().time_since_epoch().count()};
    std::atomic<int> m_open{0};
    std::atomic<std::size_t> m_output{0};  // bytes claimed by connections' `out`

    int m_epoll = -1, m_wake_fd = -1;
    std::thread m_reactor;
    std::map<int, std::unique_ptr<Conn>> m_parked;  // reactor thread only

    std::mutex m_inbox_mutex;
    std::vector<std::pair<std::unique_ptr<Conn>, bool>> m_inbox;  // (connection, fresh)
    bool m_reactor_done = false;  // guarded by m_inbox_mutex

    std::mutex m_work_mutex;
    std::condition_variable m_work_cv;
    std::deque<std::unique_ptr<Conn>> m_complete, m_partial;
    int m_partial_active = 0, m_busy = 0;
    std::vector<std::thread> m_workers;
};

// A stream over a connection's buffered bytes and its socket, with the request's
// deadlines; reads stop at once on stop, writes get the grace.
class ConnStream : public httplib::Stream {
  public:
    ConnStream(Conn& c, Connections& owner, Clock::time_point read_deadline,
               RequestState& state)
        : m_conn(c), m_owner(owner), m_read_deadline(read_deadline), m_state(state) {}

    std::size_t consumed() const { return m_pos; }

    bool is_readable() const override { return m_pos < m_conn.in.size() || wait(POLLIN); }
    bool is_writable() const override { return true; }  // write() buffers or waits

    ssize_t read(char* ptr, size_t size) override {
        if (m_pos >= m_conn.in.size()) {
            // Everything buffered is consumed: refill from the socket.
            m_conn.in.clear();
            m_pos = 0;
            char buf[16384];
            for (;;) {
                if (!wait(POLLIN))
                    return -1;
                const ssize_t n = ::recv(m_conn.fd, buf, sizeof buf, MSG_DONTWAIT);
                if (n > 0) {
                    m_conn.in.append(buf, static_cast<std::size_t>(n));
                    break;
                }
                if (n == 0)
                    return 0;
                if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
                    return -1;
            }
        }
        const std::size_t n = std::min(size, m_conn.in.size() - m_pos);
        std::memcpy(ptr, m_conn.in.data() + m_pos, n);
        m_pos += n;
        return static_cast<ssize_t>(n);
    }

    // Never waits for a client that does not read while the output budget lasts: what
    // the socket does not take at once goes to the connection's `out`, which the reactor
    // writes once the request thread is free (Connections::flush).
    ssize_t write(const char* ptr, size_t size) override {
        if (!m_writing) {
            m_writing = true;
            m_write_deadline = Clock::now() + m_owner.write_timeout();
            m_conn.write_deadline = m_write_deadline;
        }
        if (m_conn.writing()) {
            // Earlier bytes are waiting: these go after them.
            if (m_owner.claim_output(m_conn, size)) {
                m_conn.out.append(ptr, size);
                return static_cast<ssize_t>(size);
            }
            if (!drain_output())
                return -1;
        }
        for (;;) {
            const ssize_t n = ::send(m_conn.fd, ptr, size, MSG_DONTWAIT | MSG_NOSIGNAL);
            if (n >= 0)
                return n;
            if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
                return -1;
            if (m_owner.claim_output(m_conn, size)) {
                m_conn.out.assign(ptr, size);
                m_conn.out_pos = 0;
                return static_cast<ssize_t>(size);
            }
            if (!wait(POLLOUT))  // the budget is spent: wait for this client
                return -1;
        }
    }

    void get_remote_ip_and_port(std::string& ip, int& port) const override {
        address(false, ip, port);
    }
    void get_local_ip_and_port(std::string& ip, int& port) const override {
        address(true, ip, port);
    }
    socket_t socket() const override { return m_conn.fd; }

  private:
    // Writes the connection's `out` on this thread (the output budget is spent).
    bool drain_output() {
        while (m_conn.writing()) {
            const ssize_t n =
                ::send(m_conn.fd, m_conn.out.data() + m_conn.out_pos,
                       m_conn.out.size() - m_conn.out_pos, MSG_DONTWAIT | MSG_NOSIGNAL);
            if (n > 0) {
                m_conn.out_pos += static_cast<std::size_t>(n);
                continue;
            }
            if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
                return false;
            if (!wait(POLLOUT))
                return false;
        }
        return true;
    }

    // Waits for the socket until the deadline of the direction (reads: the request's,
    // cut at stop; writes: the response's, cut at the end of the grace).
    bool wait(short events) const {
        for (;;) {
            Clock::time_point deadline;
            if (events == POLLIN) {
                if (m_owner.stopping())
                    return false;
                deadline = m_read_deadline;
            } else {
                deadline = std::min(
                    m_writing ? m_write_deadline : Clock::now() + m_owner.write_timeout(),
                    m_owner.stop_deadline());
            }
            if (Clock::now() >= deadline) {
                if (events == POLLIN)
                    m_state.timed_out = true;
                return false;
            }
            pollfd p{m_conn.fd, events, 0};
            const int r = ::poll(&p, 1, poll_ms(deadline));
            if (r > 0)
                return true;  // ready, or an error the next call reports
            if (r < 0 && errno != EINTR)
                return false;
        }
    }

    void address(bool local, std::string& ip, int& port) const {
        sockaddr_storage addr{};
        socklen_t len = sizeof addr;
        const int r =
            local ? ::getsockname(m_conn.fd, reinterpret_cast<sockaddr*>(&addr), &len)
                  : ::getpeername(m_conn.fd, reinterpret_cast<sockaddr*>(&addr), &len);
        char host[NI_MAXHOST] = "", serv[NI_MAXSERV] = "";
        if (r == 0 &&
            ::getnameinfo(reinterpret_cast<sockaddr*>(&addr), len, host, sizeof host,
                          serv, sizeof serv, NI_NUMERICHOST | NI_NUMERICSERV) == 0) {
            ip = host;
            port = std::atoi(serv);
        }
    }

    Conn& m_conn;
    Connections& m_owner;
    const Clock::time_point m_read_deadline;
    RequestState& m_state;
    std::size_t m_pos = 0;
    bool m_writing = false;
    Clock::time_point m_write_deadline;
};

bool HttpServer::process_and_close_socket(socket_t sock) {
    m_connections->adopt(sock);
    return true;
}

// Several ranges are coalesced (sorted, overlapping and adjacent ones merged); a
// request still asking for more than kMaxRanges, or for a suffix range among others,
// gets the whole representation (RFC 9110 §14.2 lets a server ignore Range), so
// that no Range header makes a response larger than the file and its part headers.
void coalesce_ranges(httplib::Request& req) {
    httplib::Ranges& ranges = req.ranges;
    if (ranges.size() <= 1)
        return;
    for (const httplib::Range& r : ranges)
        if (r.first < 0) {
            ranges.clear();
            return;
        }
    std::sort(ranges.begin(), ranges.end());
    httplib::Ranges merged;
    for (const httplib::Range& r : ranges) {
        if (!merged.empty() &&
            (merged.back().second < 0 || r.first <= merged.back().second + 1)) {
            httplib::Range& last = merged.back();
            last.second =
                last.second < 0 || r.second < 0 ? -1 : std::max(last.second, r.second);
        } else {
            merged.push_back(r);
        }
    }
    if (merged.size() > kMaxRanges)
        merged.clear();
    ranges = std::move(merged);
}

bool HttpServer::serve_request(httplib::Stream& strm, bool close_connection,
                               bool& closed) {
    return process_request(strm, close_connection, closed, coalesce_ranges);
}

Connections::Connections(HttpServer& server, const ServeOptions& o)
    : m_server(server),
      m_max_body(o.max_body),
      m_max_connections(std::max(1, o.max_connections)),
      m_idle(to_duration(o.idle_timeout)),
      m_header(to_duration(o.header_timeout)),
      m_request(to_duration(o.request_timeout)),
      m_write_timeout(to_duration(o.write_timeout)),
      m_grace(to_duration(o.stop_grace)),
      m_threads(std::max(2, o.http_threads)),
      m_max_partial(std::max(1, std::max(2, o.http_threads) / 2)) {
    m_epoll = ::epoll_create1(EPOLL_CLOEXEC);
    m_wake_fd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (m_epoll < 0 || m_wake_fd < 0)
        throw std::runtime_error(std::string("epoll: ") + std::strerror(errno));
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.fd = m_wake_fd;
    ::epoll_ctl(m_epoll, EPOLL_CTL_ADD, m_wake_fd, &ev);
    m_reactor = std::thread([this] { reactor_loop(); });
    for (int i = 0; i < m_threads; ++i)
        m_workers.emplace_back([this] { worker_loop(); });
}

Connections::~Connections() {
    if (!m_stopping.load())
        stop();
    for (std::thread& t : m_workers)
        if (t.joinable())
            t.detach();
    if (m_reactor.joinable())
        m_reactor.join();
    ::close(m_epoll);
    ::close(m_wake_fd);
}

void Connections::wake() {
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(m_wake_fd, &one, sizeof one);
}

void Connections::adopt(int fd) {
    const int one = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    auto c = std::make_unique<Conn>();
    c->fd = fd;
    c->idle_since = Clock::now();
    ++m_open;
    {
        std::lock_guard lock(m_inbox_mutex);
        if (!m_stopping.load()) {
            m_inbox.emplace_back(std::move(c), true);
            c = nullptr;
        }
    }
    if (c)
        close_now(std::move(c));
    else
        wake();
}

bool Connections::claim_output(Conn& c, std::size_t bytes) {
    if (!c.writing())
        release_output(c);
    std::size_t used = m_output.load();
    do {
        if (used + bytes > kMaxBufferedOutput)
            return false;
    } while (!m_output.compare_exchange_weak(used, used + bytes));
    c.out_claim += bytes;
    return true;
}

void Connections::release_output(Conn& c) {
    m_output -= c.out_claim;
    c.out_claim = 0;
    c.out.clear();
    c.out.shrink_to_fit();
    c.out_pos = 0;
}

void Connections::park(std::unique_ptr<Conn> c) {
    {
        std::lock_guard lock(m_inbox_mutex);
        // While stopping, a response still being written gets the grace.
        if (!m_reactor_done && (!m_stopping.load() || c->writing())) {
            m_inbox.emplace_back(std::move(c), false);
            c = nullptr;
        }
    }
    if (c)
        close_now(std::move(c));
    else
        wake();
}

void Connections::close_now(std::unique_ptr<Conn> c) {
    release_output(*c);
    ::close(c->fd);
    --m_open;
}

// A reset frees the socket's unsent bytes at once (a plain close would keep them queued
// for a client that reads nothing) and tells the client its response was cut.
void Connections::reset(std::unique_ptr<Conn> c) {
    const linger abort{1, 0};
    ::setsockopt(c->fd, SOL_SOCKET, SO_LINGER, &abort, sizeof abort);
    close_now(std::move(c));
}

// The response is written: FIN now, close once the client has closed too (or after
// kLinger), so that what it still sends does not reset the connection under the
// response it has not read yet.
void Connections::half_close(std::unique_ptr<Conn> c) {
    ::shutdown(c->fd, SHUT_WR);
    c->draining = true;
    c->in.clear();
    c->idle_since = Clock::now();
    park(std::move(c));
}

void Connections::refuse(std::unique_ptr<Conn> c, const Problem& p,
                         const std::string& instance, bool retry_after) {
    const std::string out = problem_response(p, instance, retry_after);
    // A small response into an empty socket buffer: written whole, or not at all.
    [[maybe_unused]] const ssize_t n =
        ::send(c->fd, out.data(), out.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
    half_close(std::move(c));
}

void Connections::dispatch(std::unique_ptr<Conn> c, Readiness r) {
    {
        std::lock_guard lock(m_work_mutex);
        (r == Readiness::kComplete ? m_complete : m_partial).push_back(std::move(c));
    }
    m_work_cv.notify_all();
}

// A connection arrives in the reactor: accepted, or back from a request thread.
void Connections::take(std::unique_ptr<Conn> c, bool fresh) {
    if (fresh && m_open.load() > m_max_connections) {
        // Make room by closing the longest-idle connection, else refuse this one.
        auto oldest = m_parked.end();
        for (auto it = m_parked.begin(); it != m_parked.end(); ++it) {
            const Conn& p = *it->second;
            if ((!p.draining && !p.in.empty()) || p.writing())
                continue;
            if (oldest == m_parked.end() || p.draining > oldest->second->draining ||
                (p.draining == oldest->second->draining &&
                 p.idle_since < oldest->second->idle_since))
                oldest = it;
        }
        if (oldest == m_parked.end()) {
            refuse(std::move(c),
                   Problem(503, "too-many-connections", "Too many connections",
                           "the server has " + std::to_string(m_max_connections) +
                               " connections with requests in progress (see "
                               "--max-connections); retry later"),
                   "", true);
            return;
        }
        ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, oldest->first, nullptr);
        std::unique_ptr<Conn> victim = std::move(oldest->second);
        m_parked.erase(oldest);
        close_now(std::move(victim));
    }
    const int fd = c->fd;
    epoll_event ev{};
    // A connection with a response to write is not read until it is written (what the
    // client sends meanwhile waits in the socket).
    ev.events = c->writing() ? EPOLLOUT : EPOLLIN | EPOLLRDHUP;
    ev.data.fd = fd;
    if (::epoll_ctl(m_epoll, EPOLL_CTL_ADD, fd, &ev) != 0) {
        close_now(std::move(c));
        return;
    }
    m_parked[fd] = std::move(c);
    // Bytes that arrived before it was parked are read at the next readiness event:
    // epoll reports a socket that is readable (or writable) when it is added.
}

// Writes what a parked connection's client takes now; once the response is out, the
// connection is closed (half-close) or goes on with its next request.
void Connections::flush(int fd) {
    std::unique_ptr<Conn>& c = m_parked[fd];
    while (c->writing()) {
        const std::size_t left = c->out.size() - c->out_pos;
        const ssize_t n =
            ::send(fd, c->out.data() + c->out_pos, left, MSG_DONTWAIT | MSG_NOSIGNAL);
        if (n > 0) {
            c->out_pos += static_cast<std::size_t>(n);
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR))
            return;
        ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
        std::unique_ptr<Conn> gone = std::move(c);
        m_parked.erase(fd);
        close_now(std::move(gone));
        return;
    }
    release_output(*c);
    ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
    std::unique_ptr<Conn> own = std::move(c);
    m_parked.erase(fd);
    if (own->close_after_write || m_stopping.load()) {
        half_close(std::move(own));
        return;
    }
    const Clock::time_point now = Clock::now();
    if (own->in.empty()) {
        own->idle_since = now;
        take(std::move(own), false);
        return;
    }
    // A pipelined request waited behind the response.
    own->request_start = now;
    Evaluation e = evaluate(own->in, m_max_body);
    if (e.readiness == Readiness::kRefuse)
        refuse(std::move(own), *e.problem, e.instance, false);
    else if (e.readiness == Readiness::kWait)
        take(std::move(own), false);
    else
        dispatch(std::move(own), e.readiness);
}

// Reads what a parked connection has, then decides what it is ready for.
void Connections::receive(std::unique_ptr<Conn>& c) {
    char buf[65536];
    bool eof = false;
    for (int rounds = 0; rounds < 8; ++rounds) {
        const ssize_t n = ::recv(c->fd, buf, sizeof buf, MSG_DONTWAIT);
        if (n > 0) {
            if (c->draining)
                continue;
            if (c->in.empty())
                c->request_start = Clock::now();
            c->in.append(buf, static_cast<std::size_t>(n));
            if (c->in.size() > kMaxHead + kMaxBufferedBody)
                break;
            continue;
        }
        if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR))
            eof = true;
        break;
    }
    const int fd = c->fd;
    if (!eof && (c->draining || c->in.empty()))
        return;
    if (eof && (c->draining || c->in.empty() ||
                evaluate(c->in, m_max_body).readiness != Readiness::kComplete)) {
        ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
        close_now(std::move(c));
        m_parked.erase(fd);
        return;
    }
    // A complete request from a client that has half-closed its side is still
    // answered.
    // Empty lines before a request line are ignored (RFC 9112 §2.2).
    std::size_t skip = 0;
    while (c->in.compare(skip, 2, "\r\n") == 0)
        skip += 2;
    if (skip)
        c->in.erase(0, skip);
    Evaluation e = evaluate(c->in, m_max_body);
    if (e.readiness == Readiness::kWait)
        return;
    ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
    std::unique_ptr<Conn> own = std::move(c);
    m_parked.erase(fd);
    if (e.readiness == Readiness::kRefuse)
        refuse(std::move(own), *e.problem, e.instance, false);
    else
        dispatch(std::move(own), e.readiness);
}

void Connections::scan_deadlines() {
    const Clock::time_point now = Clock::now();
    std::vector<int> expired;
    for (const auto& [fd, c] : m_parked) {
        const bool late = c->writing()    ? now >= c->write_deadline
                          : c->draining   ? now >= c->idle_since + kLinger
                          : c->in.empty() ? now >= c->idle_since + m_idle
                          : c->in.find("\r\n\r\n") == std::string::npos
                              ? now >= c->request_start + m_header
                              : now >= c->request_start + m_request;
        if (late)
            expired.push_back(fd);
    }
    for (const int fd : expired) {
        ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
        std::unique_ptr<Conn> c = std::move(m_parked[fd]);
        m_parked.erase(fd);
        if (c->writing())
            reset(std::move(c));  // the response was not taken by --write-timeout
        else if (c->draining || c->in.empty())
            close_now(std::move(c));
        else
            refuse(std::move(c), request_timeout_problem(), "", false);
    }
}

void Connections::reactor_loop() {
    std::vector<epoll_event> events(256);
    Clock::time_point last_scan = Clock::now();
    while (!m_stopping.load()) {
        const int n =
            ::epoll_wait(m_epoll, events.data(), static_cast<int>(events.size()),
                         static_cast<int>(kPollSlice.count()));
        std::vector<std::pair<std::unique_ptr<Conn>, bool>> inbox;
        {
            std::lock_guard lock(m_inbox_mutex);
            inbox.swap(m_inbox);
        }
        for (int i = 0; i < n; ++i) {
            const int fd = events[i].data.fd;
            if (fd == m_wake_fd) {
                std::uint64_t count;
                [[maybe_unused]] const ssize_t r =
                    ::read(m_wake_fd, &count, sizeof count);
                continue;
            }
            auto it = m_parked.find(fd);
            if (it == m_parked.end())
                continue;
            if (it->second->writing())
                flush(fd);
            else
                receive(it->second);
        }
        for (auto& [c, fresh] : inbox)
            take(std::move(c), fresh);
        if (Clock::now() - last_scan >= kPollSlice) {
            scan_deadlines();
            last_scan = Clock::now();
        }
    }
    // Stopping: nothing parked has a request in progress on a thread. Responses still
    // being written (and those the request threads finish meanwhile) get the grace;
    // everything else is closed.
    for (;;) {
        std::vector<std::pair<std::unique_ptr<Conn>, bool>> inbox;
        {
            std::lock_guard lock(m_inbox_mutex);
            inbox.swap(m_inbox);
        }
        for (auto& [c, fresh] : inbox) {
            if (c->writing())
                take(std::move(c), false);
            else
                close_now(std::move(c));
        }
        std::vector<int> idle;
        for (const auto& [fd, c] : m_parked)
            if (!c->writing())
                idle.push_back(fd);
        for (const int fd : idle) {
            ::epoll_ctl(m_epoll, EPOLL_CTL_DEL, fd, nullptr);
            close_now(std::move(m_parked[fd]));
            m_parked.erase(fd);
        }
        bool busy;
        {
            std::lock_guard lock(m_work_mutex);
            busy = m_busy > 0;
        }
        if ((m_parked.empty() && !busy) || Clock::now() >= stop_deadline())
            break;
        const int n =
            ::epoll_wait(m_epoll, events.data(), static_cast<int>(events.size()),
                         poll_ms(stop_deadline()));
        for (int i = 0; i < n; ++i)
            if (m_parked.count(events[i].data.fd))
                flush(events[i].data.fd);
    }
    std::vector<std::pair<std::unique_ptr<Conn>, bool>> inbox;
    {
        std::lock_guard lock(m_inbox_mutex);
        inbox.swap(m_inbox);
        m_reactor_done = true;
    }
    for (auto& [c, fresh] : inbox)
        close_now(std::move(c));
    for (auto& [fd, c] : m_parked)
        close_now(std::move(c));
    m_parked.clear();
}

void Connections::worker_loop() {
    for (;;) {
        std::unique_ptr<Conn> c;
        bool partial = false;
        {
            std::unique_lock lock(m_work_mutex);
            m_work_cv.wait(lock, [&] {
                return m_stopping.load() || !m_complete.empty() ||
                       (!m_partial.empty() && m_partial_active < m_max_partial);
            });
            if (m_stopping.load())
                return;
            if (!m_complete.empty()) {
                c = std::move(m_complete.front());
                m_complete.pop_front();
            } else {
                c = std::move(m_partial.front());
                m_partial.pop_front();
                partial = true;
                ++m_partial_active;
            }
            ++m_busy;
        }
        serve(std::move(c));
        {
            std::lock_guard lock(m_work_mutex);
            --m_busy;
            if (partial)
                --m_partial_active;
        }
        m_work_cv.notify_all();
    }
}

// Requests on one connection, as long as the next one is complete in its buffer
// (pipelining: answered in order); then back to the reactor, or closed.
void Connections::serve(std::unique_ptr<Conn> c) {
    for (;;) {
        if (m_stopping.load()) {
            close_now(std::move(c));
            return;
        }
        if (Clock::now() >= c->request_start + m_request) {
            refuse(std::move(c), request_timeout_problem(), "", false);
            return;
        }
        RequestState state;
        state.owner = this;
        t_request = &state;
        ConnStream strm(*c, *this, c->request_start + m_request, state);
        bool closed = false;
        ++c->requests;
        const bool ok = m_server.serve_request(
            strm, c->requests >= kMaxRequestsPerConnection, closed);
        t_request = nullptr;
        c->in.erase(0, std::min(strm.consumed(), c->in.size()));
        const bool last = !ok || closed || state.close || state.timed_out ||
                          c->requests >= kMaxRequestsPerConnection || m_stopping.load();
        if (ok && c->writing()) {
            // The client has not taken the whole response: the reactor writes the rest
            // and this thread is free for other requests.
            c->close_after_write = last;
            park(std::move(c));
            return;
        }
        if (last) {
            half_close(std::move(c));
            return;
        }
        const Clock::time_point now = Clock::now();
        if (c->in.empty()) {
            c->idle_since = now;
            park(std::move(c));
            return;
        }
        c->request_start = now;
        Evaluation e = evaluate(c->in, m_max_body);
        if (e.readiness == Readiness::kRefuse) {
            refuse(std::move(c), *e.problem, e.instance, false);
            return;
        }
        if (e.readiness == Readiness::kWait) {
            park(std::move(c));  // the reactor reads the rest of it
            return;
        }
    }
}

bool Connections::stop() {
    {
        std::lock_guard lock(m_work_mutex);
        m_stop_deadline = (Clock::now() + m_grace).time_since_epoch().count();
        m_stopping = true;
    }
    wake();
    m_work_cv.notify_all();
    if (m_reactor.joinable())
        m_reactor.join();
    std::deque<std::unique_ptr<Conn>> queued;
    bool finished;
    {
        std::unique_lock lock(m_work_mutex);
        for (auto& c : m_complete)
            queued.push_back(std::move(c));
        for (auto& c : m_partial)
            queued.push_back(std::move(c));
        m_complete.clear();
        m_partial.clear();
        finished = m_work_cv.wait_until(lock, stop_deadline() + kPollSlice,
                                        [&] { return m_busy == 0; });
    }
    for (auto& c : queued)
        close_now(std::move(c));
    if (!finished)
        return false;
    for (std::thread& t : m_workers)
        t.join();
    m_workers.clear();
    return true;
}

void configure(httplib::Server& svr, const ServeOptions& options, JobManager& jobs) {
    // Connections are served by Connections (above), not by httplib's pool.
    svr.new_task_queue = [] { return new InlineQueue; };
    svr.set_payload_max_length(options.max_body);
    svr.set_tcp_nodelay(true);  // small responses: no 40 ms Nagle–delayed-ACK stalls
    svr.set_keep_alive_max_count(kMaxRequestsPerConnection);
    svr.set_keep_alive_timeout(
        static_cast<time_t>(std::max(1.0, std::floor(options.idle_timeout))));
    // httplib's default also sets SO_REUSEPORT, with which a second server binds the
    // same port and the kernel shares connections between the two: only
    // SO_REUSEADDR (rebinding a port whose old connections are in TIME_WAIT).
    svr.set_socket_options([](socket_t sock) {
        const int yes = 1;
        ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    });
    svr.set_pre_routing_handler([&jobs](const httplib::Request& req,
                                        httplib::Response& res) {
        // A request with neither Content-Length nor Transfer-Encoding has no body (RFC
        // 9112 §6.3), but httplib waits for one from PUT and PATCH until the client
        // closes (the request deadline, 30 s). No route takes either: answered now.
        if ((req.method == "PUT" || req.method == "PATCH") &&
            !req.has_header("Content-Length") && !req.has_header("Transfer-Encoding")) {
            guarded(unrouted)(req, res);
            return httplib::Server::HandlerResponse::Handled;
        }
        // httplib answers 400 to a POST without Content-Length (as `curl -X POST` sends
        // it), though such a request simply has no body. The one POST that needs no
        // body, the cancel, is answered here; the others need a body and get 411.
        if (req.method == "POST" && !req.has_header("Content-Length") &&
            !req.has_header("Transfer-Encoding")) {
            static const std::regex kCancel(kCancelPath);
            std::smatch m;
            if (std::regex_match(req.path, m, kCancel)) {
                const std::string id = m[1];
                try {
                    if (!is_job_id(id))
                        throw not_found("\"" + id +
                                        "\" is not a job id (32 lowercase hex digits)");
                    send_json(res, 200, jobs.cancel(id));
                } catch (const Problem& p) {
                    send_problem(res, p, req.path);
                }
                return httplib::Server::HandlerResponse::Handled;
            }
            if (find_known(req.path)) {
                send_problem(res,
                             Problem(411, "length-required", "Length required",
                                     "this request needs a body with a Content-Length"),
                             req.path);
                return httplib::Server::HandlerResponse::Handled;
            }
        }
        if (req.has_header("Transfer-Encoding")) {
            // The body was not read: the connection cannot be reused.
            res.set_header("Connection", "close");
            send_problem(res,
                         Problem(411, "length-required", "Length required",
                                 "send the body with a Content-Length; Transfer-Encoding "
                                 "(chunked bodies) is not accepted"),
                         req.path);
            return httplib::Server::HandlerResponse::Handled;
        }
        // A job body must be JSON. Checked before httplib reads the body, which it
        // would otherwise parse as a form or as multipart by its content type.
        if (req.method == "POST" &&
            (req.path == kJobsPath || req.path == kValidatePath) &&
            !is_json_media_type(req.get_header_value("Content-Type"))) {
            res.set_header("Connection", "close");
            send_problem(
                res,
                Problem(415, "unsupported-media-type", "The body must be JSON",
                        "Content-Type is \"" + req.get_header_value("Content-Type") +
                            "\"; send the job as application/json"),
                req.path);
            return httplib::Server::HandlerResponse::Handled;
        }
        return httplib::Server::HandlerResponse::Unhandled;
    });
    svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
        if (t_request && t_request->timed_out) {
            // httplib answers 400 to a body that stopped arriving.
            res.set_header("Connection", "close");
            send_problem(res, request_timeout_problem(), req.path);
            return;
        }
        if (!res.body.empty())
            return;  // a handler's own problem body
        send_problem(res, generic_problem(res.status), req.path);
    });
    svr.set_post_routing_handler([](const httplib::Request& req, httplib::Response& res) {
        // httplib cuts the body to the requested ranges but keeps the handler's 200,
        // which tells a client that the part is the whole file.
        if (res.status == 200 &&
            (res.has_header("Content-Range") ||
             res.get_header_value("Content-Type").rfind("multipart/byteranges", 0) == 0))
            res.status = 206;
        if (res.status == 416 && res.body.empty()) {
            // A range beyond the file: httplib empties the body and sends "bytes
            // first-last/size"; RFC 9110 §14.4 wants "bytes */size", and the client gets
            // the problem document every other refusal has.
            const std::string range = res.get_header_value("Content-Range");
            const std::size_t slash = range.rfind('/');
            const std::string size =
                slash == std::string::npos ? "" : range.substr(slash + 1);
            for (const char* h : {"Content-Range", "Content-Length", "Content-Type"})
                res.headers.erase(h);
            send_problem(res, generic_problem(416), req.path);
            res.set_header("Content-Length", std::to_string(res.body.size()));
            if (!size.empty())
                res.set_header("Content-Range", "bytes */" + size);
        }
        if (!t_request)
            return;
        if (t_request->owner && t_request->owner->stopping())
            res.set_header("Connection", "close");
        if (res.get_header_value("Connection") == "close")
            t_request->close = true;
    });
    svr.set_exception_handler(
        [](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
            std::string what = "unknown exception";
            try {
                std::rethrow_exception(ep);
            } catch (const std::exception& e) {
                what = e.what();
            } catch (...) {
            }
            std::fprintf(stderr, "femrad: internal error on %s %s: %s\n",
                         req.method.c_str(), req.path.c_str(), what.c_str());
            send_problem(res, internal_problem(), req.path);
        });
}

}  // namespace

int serve(const ServeOptions& options) {
    // SIGTERM and SIGINT are taken by one thread with sigwait(), so they must be
    // blocked before any other thread (workers, TBB, the HTTP pool) starts.
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGTERM);
    sigaddset(&stop_signals, SIGINT);
    pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
    ::signal(SIGPIPE, SIG_IGN);

    std::unique_ptr<Store> store;
    try {
        store = std::make_unique<Store>(options.data);
    } catch (const StoreLocked& e) {
        std::fprintf(stderr, "femrad: %s\n", e.what());
        return kServeStoreLocked;
    }
    JobManager jobs(*store, options.manager);

    // Connections beyond a few hundred need more descriptors than the usual soft
    // limit of 1024.
    rlimit files{};
    if (::getrlimit(RLIMIT_NOFILE, &files) == 0 && files.rlim_cur < files.rlim_max) {
        files.rlim_cur = files.rlim_max;
        ::setrlimit(RLIMIT_NOFILE, &files);
    }

    // Declared before the server, whose handlers use it: destroyed after it.
    RequestMemory memory(options.max_request_memory);
    HttpServer svr;
    configure(svr, options, jobs);
    add_routes(svr, jobs, memory);
    if (!options.web.empty()) {
        // Files are looked up before the routes, so only the viewer's own directories
        // are mounted; their names never collide with an API path.
        const std::filesystem::path web(options.web);
        if (std::filesystem::is_directory(web / "public"))
            svr.set_mount_point("/", (web / "public").string());
        else
            std::fprintf(stderr, "femrad: no viewer at %s/public\n", options.web.c_str());
        if (std::filesystem::is_directory(web / "node_modules" / "three"))
            svr.set_mount_point("/vendor/three",
                                (web / "node_modules" / "three").string());
        else
            std::fprintf(
                stderr,
                "femrad: the viewer needs three.js at %s/node_modules/three (make "
                "web-deps): the page will say it cannot start\n",
                options.web.c_str());
        // The sweep's plots (docs/sweep), shown by the viewer: DIR/../../docs/sweep.
        const std::filesystem::path sweep = web / ".." / ".." / "docs" / "sweep";
        if (std::filesystem::is_directory(sweep))
            svr.set_mount_point("/sweep", sweep.lexically_normal().string());
        svr.set_file_extension_and_mimetype_mapping("svg", "image/svg+xml");
        svr.set_file_extension_and_mimetype_mapping("js", "text/javascript");
        svr.set_file_extension_and_mimetype_mapping("mjs", "text/javascript");
    }

    int port = options.port;
    if (port == 0) {
        port = svr.bind_to_any_port(options.host);
        if (port < 0)
            port = 0;
    } else if (!svr.bind_to_port(options.host, port)) {
        port = 0;
    }
    if (port == 0) {
        std::fprintf(stderr,
                     "femrad: cannot listen on %s:%d (in use, or not an address "
                     "of this machine)\n",
                     options.host.c_str(), options.port);
        jobs.shutdown();
        return kServeCannotBind;
    }

    // A backlog that holds a burst of new connections (httplib listens with 5; a
    // dropped SYN costs the client a 1 s retransmission).
    ::listen(svr.listen_socket(), kListenBacklog);
    Connections connections(svr, options);
    svr.set_connections(&connections);

    std::atomic<bool> done{false};
    std::thread signals([&] {
        const timespec tick{0, 200'000'000};
        while (!done.load()) {
            const int sig = sigtimedwait(&stop_signals, nullptr, &tick);
            if (sig == SIGTERM || sig == SIGINT) {
                std::fprintf(stderr, "femrad: %s: stopping\n",
                             sig == SIGTERM ? "SIGTERM" : "SIGINT");
                svr.stop();
                return;
            }
        }
    });

    std::printf("femrad: listening on http://%s:%d (store %s)\n", options.host.c_str(),
                port, options.data.c_str());
    std::fflush(stdout);
    const bool ok = svr.listen_after_bind();
    done = true;
    signals.join();
    const bool finished = connections.stop();
    jobs.shutdown();
    if (!finished) {
        // A request handler still runs after the grace: the store is consistent at
        // every step (as after kill -9), so exit without waiting for it.
        std::fprintf(stderr, "femrad: stopped (requests still in progress abandoned)\n");
        std::fflush(stderr);
        std::_Exit(ok ? kServeOk : kServeInternal);
    }
    std::fprintf(stderr, "femrad: stopped\n");
    return ok ? kServeOk : kServeInternal;
}

}  // namespace femrad::service
