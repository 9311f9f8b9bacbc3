// femrad service — HTTP routes (docs/service.md), on cpp-httplib 0.11.4. Its traps
// (DESIGN.md) and how this file avoids them:
// - routes are full-match regexes: ids are captured with [^/:]+ and checked again;
// - a chunked body bypasses the payload limit: any Transfer-Encoding is refused with
//   411 in the pre-routing handler, which runs before the body is read;
// - the error handler overwrites every ≥ 400 body: it only fills empty ones;
// - an escaping exception would leak into a header: the exception handler answers 500;
// - a wrong method is a 404 to httplib: catch-all routes answer 405 or 404 here;
// - every connection holds a pool thread: the pool is sized, and no solve runs on it.
#include "http.hpp"

#include <femrad/scene.hpp>

#include <httplib.h>
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <regex>
#include <thread>
#include <utility>
#include <vector>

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

// The paths the service knows and the methods each allows, for 405 and OPTIONS.
struct KnownPath {
    std::regex pattern;
    std::string allow;
};

const std::vector<KnownPath>& known_paths() {
    static const std::vector<KnownPath> paths = {
        {std::regex("/"), "GET, HEAD"},
        {std::regex("/healthz"), "GET, HEAD"},
        {std::regex("/openapi.json"), "GET, HEAD"},
        {std::regex("/schemas/[^/]+"), "GET, HEAD"},
        {std::regex("/v1/scenes"), "GET, HEAD"},
        {std::regex("/v1/jobs"), "GET, HEAD, POST"},
        {std::regex("/v1/jobs:validate"), "POST"},
        {std::regex("/v1/jobs/[^/:]+:cancel"), "POST"},
        {std::regex("/v1/jobs/[^/:]+/(job|result|render\\.exr|render\\.png|floor\\.exr)"),
         "GET, HEAD"},
        {std::regex("/v1/jobs/[^/:]+"), "GET, HEAD, DELETE"},
    };
    return paths;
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
        } catch (const std::exception& e) {
            std::fprintf(stderr, "femrad: internal error on %s %s: %s\n",
                         req.method.c_str(), req.path.c_str(), e.what());
            send_problem(res, internal_problem(), req.path);
        }
    };
}

void add_routes(httplib::Server& svr, JobManager& jobs) {
    svr.Get("/", guarded([](const httplib::Request&, httplib::Response& res) {
                send_json(res, 200,
                          {{"service", "femrad"},
                           {"version", "0.1.0"},
                           {"links",
                            {{"jobs", "/v1/jobs"},
                             {"scenes", "/v1/scenes"},
                             {"openapi", "/openapi.json"},
                             {"health", "/healthz"}}}});
            }));
    svr.Get("/healthz", guarded([&jobs](const httplib::Request&, httplib::Response& res) {
                send_json(res, 200, jobs.health());
            }));
    svr.Get("/openapi.json", guarded([](const httplib::Request&, httplib::Response& res) {
                const std::string* doc = embedded_schema("openapi.json");
                if (!doc)
                    throw not_found("this build has no OpenAPI document");
                res.status = 200;
                res.set_content(*doc, "application/json");
            }));
    svr.Get("/schemas/([^/]+)",
            guarded([](const httplib::Request& req, httplib::Response& res) {
                const std::string name = req.matches[1];
                const std::string* doc =
                    name == "openapi.json" ? nullptr : embedded_schema(name);
                if (!doc)
                    throw not_found("no schema named \"" + name + "\"");
                res.status = 200;
                res.set_content(*doc, "application/schema+json");
            }));
    svr.Get("/v1/scenes", guarded([](const httplib::Request&, httplib::Response& res) {
                json list = json::array();
                for (const BuiltinSceneInfo& s : builtin_scenes())
                    list.push_back({{"name", s.name},
                                    {"units", s.units},
                                    {"description", s.description},
                                    {"surfaces", builtin_scene(s.name).surfaces.size()}});
                send_json(res, 200, {{"scenes", list}});
            }));

    svr.Get(
        "/v1/jobs", guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
            check_query(req, {"page_size", "page_token"});
            send_json(res, 200,
                      jobs.list(page_size(req), req.has_param("page_token")
                                                    ? req.get_param_value("page_token")
                                                    : std::string()));
        }));
    svr.Post("/v1/jobs",
             guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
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
             }));
    svr.Post("/v1/jobs:validate",
             guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
                 check_query(req, {});
                 send_json(res, 200, jobs.validate(read_job_body(req)));
             }));
    svr.Get("/v1/jobs/([^/:]+)",
            guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
                check_query(req, {});
                send_json(res, 200, jobs.status(job_id(req)));
            }));
    svr.Delete("/v1/jobs/([^/:]+)",
               guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
                   jobs.remove(job_id(req));
                   res.status = 204;
               }));
    svr.Post("/v1/jobs/([^/:]+):cancel",
             guarded([&jobs](const httplib::Request& req, httplib::Response& res) {
                 send_json(res, 200, jobs.cancel(job_id(req)));
             }));
    svr.Get("/v1/jobs/([^/:]+)/(job|result|render\\.exr|render\\.png|floor\\.exr)",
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
            }));

    // Everything else: a known path with another method is 405, OPTIONS on it is 204,
    // any other path is 404.
    const auto fallback =
        guarded([](const httplib::Request& req, httplib::Response& res) {
            const KnownPath* known = find_known(req.path);
            if (!known)
                throw not_found("no route for " + req.path);
            res.set_header("Allow", known->allow + ", OPTIONS");
            if (req.method == "OPTIONS") {
                res.status = 204;
                return;
            }
            throw Problem(405, "method-not-allowed", "Method not allowed",
                          req.method + " is not allowed on " + req.path +
                              "; allowed: " + known->allow);
        });
    svr.Get(".*", fallback);
    svr.Post(".*", fallback);
    svr.Put(".*", fallback);
    svr.Patch(".*", fallback);
    svr.Delete(".*", fallback);
    svr.Options(".*", fallback);
}

void configure(httplib::Server& svr, const ServeOptions& options, JobManager& jobs) {
    const int threads = std::max(2, options.http_threads);
    svr.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
    svr.set_payload_max_length(options.max_body);
    svr.set_tcp_nodelay(true);  // small responses: no 40 ms Nagle–delayed-ACK stalls
    svr.set_keep_alive_max_count(1000);
    svr.set_keep_alive_timeout(5);
    svr.set_read_timeout(10);
    svr.set_write_timeout(30);
    svr.set_pre_routing_handler([&jobs](const httplib::Request& req,
                                        httplib::Response& res) {
        // httplib answers 400 to a POST without Content-Length (as `curl -X POST` sends
        // it), though such a request simply has no body. The one POST that needs no
        // body, the cancel, is answered here; the others need a body and get 411.
        if (req.method == "POST" && !req.has_header("Content-Length") &&
            !req.has_header("Transfer-Encoding")) {
            static const std::regex kCancel("/v1/jobs/([^/:]+):cancel");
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
            (req.path == "/v1/jobs" || req.path == "/v1/jobs:validate") &&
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
        if (!res.body.empty())
            return;  // a handler's own problem body
        send_problem(res, generic_problem(res.status), req.path);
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

    httplib::Server svr;
    configure(svr, options, jobs);
    add_routes(svr, jobs);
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
    jobs.shutdown();
    std::fprintf(stderr, "femrad: stopped\n");
    return ok ? kServeOk : kServeInternal;
}

}  // namespace femrad::service
