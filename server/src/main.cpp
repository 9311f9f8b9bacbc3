// femrad — the command-line program.
//
//   femrad scenes [--json] [--export NAME]
//   femrad mesh --scene NAME|FILE [--degree P] [--max-edge H | --target-elements N]
//               [--out mesh.json] [--json]
//   femrad solve JOB.json [-o RESULT.json] [--render out.exr] [--png out.png]
//               [--floor floor.exr] [--exposure STOPS] [--no-mesh]
//               [--reference-cache DIR]
//   femrad probe JOB.json --points POINTS.json [-o OUT.json]
//               [--monte-carlo [--samples S | --target-stderr R | --time-budget T]
//                [--max-samples M]
//                [--seed K]] [--threads T] [--reference-cache DIR]
//   femrad serve [--host H] [--port P] [--data DIR] [--workers N] ... (docs/service.md)
//
// Exit codes: 0 success, 1 solved but the solver did not converge, 2 bad input or
// usage, 3 internal error.
#include <femrad/discontinuity.hpp>
#include <femrad/error.hpp>
#include <femrad/image.hpp>
#include <femrad/io/job_json.hpp>
#include <femrad/io/mesh_json.hpp>
#include <femrad/io/model_export.hpp>
#include <femrad/io/reference_cache.hpp>
#include <femrad/io/scene_json.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/montecarlo.hpp>
#include <femrad/names.hpp>

#include "io/json_util.hpp"
#include "service/artefacts.hpp"
#include "service/http.hpp"
#include "service/jobs.hpp"
#include "service/problem.hpp"
#ifdef FEMRAD_MPI
#include "cluster/mpi_cluster.hpp"
#endif

#include <sched.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace {

constexpr int kExitNotConverged = 1;
constexpr int kExitInput = 2;
constexpr int kExitUsage = 2;
constexpr int kExitInternal = 3;

const char* kUsage =
    "usage: femrad <command> [options]   (femrad --version, femrad --help)\n"
    "\n"
    "commands:\n"
    "  scenes [--json] [--export NAME]\n"
    "      list the built-in scenes, or print one as a scene JSON document\n"
    "  mesh --scene NAME|FILE [--type uniform|discontinuity] [--degree P]\n"
    "       [--max-edge H | --target-elements N] [--out FILE] [--json]\n"
    "       [--svg FILE [--surface NAME|INDEX]]\n"
    "      mesh a scene with degree-P Lagrange triangles (P in 0..3, default 1), "
    "uniformly\n"
    "      or along its discontinuities, and print its statistics; --out writes the\n"
    "      mesh as JSON, --svg draws one receiver (default \"floor\") with its segments\n"
    "  solve [JOB.json] [--scene NAME|FILE] [-o RESULT.json] [--render out.exr]\n"
    "       [--png out.png] [--floor floor.exr] [--exposure STOPS] [--no-mesh]\n"
    "       [--reference-cache DIR] [--export model.glb|model.ply]\n"
    "      run a radiosity job (docs/jobs.md; --scene alone: the defaults on that "
    "scene,\n"
    "      a built-in name or a .json/.obj file; with a job: in place of its scene; a\n"
    "      file a job names is relative to the job file) and write its result as JSON\n"
    "      (stdout without -o), the camera view as 32-bit float OpenEXR and/or a\n"
    "      tone-mapped PNG, and the floor's radiosity as an orthographic EXR; a job\n"
    "      that measures its error (\"error\" block) keeps its references in\n"
    "      --reference-cache DIR; --export writes the solved model as glTF binary or\n"
    "      PLY with the radiosity at its vertices; under mpirun (mpirun -np K femrad\n"
    "      solve ...) the K processes solve the job together (docs/cluster.md);\n"
    "      --artefacts DIR writes the files the service keeps for a job, and\n"
    "      --progress-json reports progress as JSON lines on stdout\n"
    "  probe [JOB.json] [--scene NAME|FILE] --points POINTS.json [-o OUT.json]\n"
    "       [--monte-carlo [--samples S | --target-stderr R | --time-budget SECONDS]\n"
    "       [--max-samples M]\n"
    "       [--seed K]] [--threads T] [--reference-cache DIR]\n"
    "      radiosity at points ({\"points\": [{\"position\": [x, y, z], \"normal\":\n"
    "      [nx, ny, nz]}, ...]}, each on a surface's front): the job's solution there,\n"
    "      or with --monte-carlo the Monte Carlo estimate and its standard error,\n"
    "      without solving the job (docs/metrics.md); JSON to OUT.json or stdout\n"
    "  serve [--host 127.0.0.1] [--port 8080] [--data ./var] [--workers 1]\n"
    "        [--max-queue 16] [--http-threads 16] [--max-body BYTES]\n"
    "        [--max-connections 512] [--idle-timeout 5] [--header-timeout 10]\n"
    "        [--request-timeout 30] [--write-timeout 30]\n"
    "        [--max-elements N] [--max-hemicubes N] [--max-cell-visits N]\n"
    "        [--max-k-bytes BYTES] [--max-image-pixels N] [--max-job-bytes BYTES]\n"
    "        [--max-monte-carlo-paths N] [--max-request-memory BYTES] [--web DIR]\n"
    "        [--mpi \"mpirun -np K ...\"]\n"
    "      run the HTTP job service (docs/service.md) until SIGTERM or SIGINT;\n"
    "      --port 0 picks a free port; --mpi runs every job as COMMAND femrad solve\n"
    "      on the processes the command starts (docs/cluster.md)\n"
    "\n"
    "exit codes: 0 success, 1 solved but the solver did not converge, 2 bad input or\n"
    "usage, 3 internal error; serve: 4 the store is in use by another server, 5 cannot\n"
    "listen on the address\n";

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};
// --help or -h after a command: the usage, on standard output, and exit 0.
struct HelpRequested {};

// --name value pairs and bare --flags, in any order.
class Args {
  public:
    Args(int argc, char** argv, int first, const std::vector<std::string>& with_value,
         const std::vector<std::string>& flags) {
        for (int i = first; i < argc; ++i) {
            const std::string a = argv[i];
            if (a == "--help" || a == "-h")
                throw HelpRequested{};
            if (std::find(flags.begin(), flags.end(), a) != flags.end()) {
                m_values[a] = "";
            } else if (std::find(with_value.begin(), with_value.end(), a) !=
                       with_value.end()) {
                if (i + 1 >= argc)
                    throw UsageError(a + " needs a value");
                m_values[a] = argv[++i];
            } else {
                throw UsageError("unknown option '" + a + "'");
            }
        }
    }
    bool has(const std::string& k) const { return m_values.count(k) > 0; }
    std::optional<std::string> get(const std::string& k) const {
        auto it = m_values.find(k);
        if (it == m_values.end())
            return std::nullopt;
        return it->second;
    }
    template <typename T>
    std::optional<T> number(const std::string& k) const {
        const auto v = get(k);
        if (!v)
            return std::nullopt;
        size_t used = 0;
        T out{};
        try {
            if constexpr (std::is_floating_point_v<T>)
                out = static_cast<T>(std::stod(*v, &used));
            else
                out = static_cast<T>(std::stoll(*v, &used));
        } catch (const std::exception&) {
            used = 0;
        }
        if (used == 0 || used != v->size())
            throw UsageError(k + ": '" + *v + "' is not a number");
        return out;
    }

  private:
    std::map<std::string, std::string> m_values;
};

int cmd_scenes(const Args& args) {
    if (const auto name = args.get("--export")) {
        std::cout << femrad::io::scene_to_json(femrad::builtin_scene(*name)).dump(2)
                  << "\n";
        return 0;
    }
    if (args.has("--json")) {
        nlohmann::json list = nlohmann::json::array();
        for (const auto& s : femrad::builtin_scenes())
            list.push_back(
                {{"name", s.name}, {"units", s.units}, {"description", s.description}});
        std::cout << list.dump(2) << "\n";
        return 0;
    }
    for (const auto& s : femrad::builtin_scenes())
        std::printf("%-14s %-12s %s\n", s.name.c_str(), s.units.c_str(),
                    s.description.c_str());
    return 0;
}

int cmd_mesh(const Args& args) {
    const auto scene_name = args.get("--scene");
    if (!scene_name)
        throw UsageError("mesh: --scene NAME|FILE is required");
    std::vector<femrad::SceneWarning> warnings;
    const femrad::Scene scene = femrad::io::resolve_scene(*scene_name, &warnings);

    femrad::JobSpec job;
    job.scene = scene;
    job.degree = args.number<int>("--degree").value_or(1);
    job.max_edge = args.number<double>("--max-edge").value_or(0.0);
    job.target_elements = args.number<std::int64_t>("--target-elements").value_or(0);
    // A given value is held to the job's rule (0 would read as "not given").
    if (args.has("--max-edge"))
        femrad::check_value(femrad::JobField::kMaxEdge, job.max_edge);
    if (args.has("--target-elements"))
        femrad::check_value(femrad::JobField::kTargetElements, job.target_elements);
    const std::string type = args.get("--type").value_or("uniform");
    if (type == "discontinuity")
        job.mesh_type = femrad::MeshType::kDiscontinuity;
    else if (type != "uniform")
        throw femrad::InputError(
            "job", "/mesh/type",
            "\"" + type + "\" is not \"uniform\" or \"discontinuity\"");

    const auto t0 = std::chrono::steady_clock::now();
    const femrad::Mesh mesh = femrad::mesh_for(job);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const femrad::MeshStats st = femrad::mesh_stats(mesh);

    if (const auto out = args.get("--out")) {
        std::ofstream f(*out);
        if (!f)
            throw femrad::InputError("job", "", "cannot write " + *out);
        f << femrad::io::mesh_to_json(mesh, scene).dump() << "\n";
        if (!f)
            throw femrad::InputError("job", "", "failed writing " + *out);
    }
    if (const auto svg = args.get("--svg")) {
        // The receiver to draw: --surface NAME|INDEX, by default the first named
        // "floor", else surface 0.
        int surface = -1;
        const std::string want = args.get("--surface").value_or("floor");
        for (size_t s = 0; s < scene.surfaces.size(); ++s)
            if (scene.surfaces[s].name == want)
                surface = static_cast<int>(s);
        if (surface < 0 && !want.empty() &&
            want.find_first_not_of("0123456789") == std::string::npos)
            surface = std::stoi(want);
        if (surface < 0 && !args.has("--surface"))
            surface = 0;
        if (surface < 0 || surface >= static_cast<int>(scene.surfaces.size()))
            throw femrad::InputError("job", "/surface", "no surface \"" + want + "\"");
        std::ofstream f(*svg);
        f << femrad::receiver_svg(scene, mesh, surface);
        if (!f)
            throw femrad::InputError("job", "", "failed writing " + *svg);
    }

    // The same elements carry 1, 3, 6 or 10 nodes per element at degrees 0..3.
    std::vector<int> nodes_per_degree;
    for (int p = 0; p <= femrad::kMaxDegree; ++p) {
        if (p == mesh.degree) {
            nodes_per_degree.push_back(st.nodes);
            continue;
        }
        femrad::JobSpec o = job;
        o.degree = p;
        o.max_edge = mesh.max_edge;
        o.target_elements = 0;
        nodes_per_degree.push_back(static_cast<int>(femrad::mesh_for(o).nodes.size()));
    }
    // The node counts at the other degrees mesh the scene three times more.
    const double all_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    if (args.has("--json")) {
        nlohmann::json j = {{"scene", scene.name},
                            {"type", type},
                            {"stats", femrad::io::mesh_stats_to_json(st)},
                            {"nodes_per_degree", nodes_per_degree},
                            {"mesh_seconds", seconds},
                            {"total_seconds", all_seconds}};
        if (mesh.discontinuity)
            j["discontinuity"] = femrad::io::discontinuity_to_json(*mesh.discontinuity);
        for (const auto& w : warnings)
            j["warnings"].push_back({{"pointer", w.pointer}, {"message", w.message}});
        std::cout << j.dump(2) << "\n";
        return 0;
    }
    for (const auto& w : warnings)
        std::printf("warning: %s: %s\n", w.pointer.c_str(), w.message.c_str());
    std::printf("scene      %s (%d surfaces)\n", scene.name.c_str(), st.surfaces);
    std::printf("mesh       %s, degree %d, max edge %g\n", type.c_str(), st.degree,
                st.max_edge_requested);
    std::printf("elements   %d\n", st.elements);
    std::printf("nodes      %d\n", st.nodes);
    std::printf("nodes by degree (same elements):");
    for (int p = 0; p <= femrad::kMaxDegree; ++p)
        std::printf("  p=%d: %d", p, nodes_per_degree[p]);
    std::printf("\n");
    std::printf("area       %.10g\n", st.total_area);
    std::printf("edges      %.6g .. %.6g, smallest angle %.2f deg\n", st.min_edge,
                st.max_edge, st.min_angle_degrees);
    if (mesh.discontinuity) {
        const femrad::DiscontinuityStats& d = mesh.discontinuity->stats;
        std::printf("segments   %-4s %7s %7s %7s %7s %7s %7s %7s\n", "", "found",
                    "hidden", "boundary", "merged", "tiny", "capped", "kept");
        for (int k = 0; k < 3; ++k) {
            const auto& c = d.kinds[static_cast<size_t>(k)];
            std::printf("           %-4s %7lld %7lld %8lld %7lld %7lld %7lld %7lld\n",
                        femrad::to_string(static_cast<femrad::SegmentKind>(k)).c_str(),
                        static_cast<long long>(c.found), static_cast<long long>(c.hidden),
                        static_cast<long long>(c.boundary),
                        static_cast<long long>(c.merged), static_cast<long long>(c.tiny),
                        static_cast<long long>(c.capped), static_cast<long long>(c.kept));
        }
        std::printf("emitters   %lld emitter-receiver pairs, %lld negligible\n",
                    static_cast<long long>(d.emitter_receiver_pairs),
                    static_cast<long long>(d.negligible_pairs));
        std::printf("dropped    %lld closed-off regions, area %.6g\n",
                    static_cast<long long>(d.regions_dropped), d.area_dropped);
        std::printf("duplicated %lld nodes across D0 edges\n",
                    static_cast<long long>(d.duplicated_nodes));
        std::printf("stages     segments %.3f s, triangulation %.3f s\n", d.segments_s,
                    d.triangulation_s);
    }
    std::printf("time       %.3f s to mesh; %.3f s with the other degrees' node counts\n",
                seconds, all_seconds);
    return 0;
}

// Progress on stderr: a redrawn bar on a terminal, a line per phase otherwise.
class TerminalProgress : public femrad::ProgressSink {
  public:
    TerminalProgress() : m_tty(isatty(STDERR_FILENO) != 0) {}
    void phase(femrad::Phase p) override {
        std::lock_guard lock(m_mutex);
        if (m_tty && m_bar_shown)
            std::fputs("\n", stderr);
        m_bar_shown = false;
        m_last_percent = -1;  // a new phase counts from the start (a reference solve)
        std::fprintf(stderr, "femrad: %s\n", femrad::to_string(p).c_str());
    }
    void round(int k, int rounds) override {
        std::lock_guard lock(m_mutex);
        if (m_tty && m_bar_shown)
            std::fputs("\n", stderr);
        m_bar_shown = false;
        std::fprintf(stderr, "femrad: round %d of at most %d\n", k + 1, rounds);
    }
    void hemicubes(std::size_t done, std::size_t total) override {
        if (total == 0)
            return;
        const int percent = static_cast<int>(100 * done / total);
        std::lock_guard lock(m_mutex);
        if (!m_tty) {
            // A log: one line per tenth done.
            if (percent / 10 > m_last_percent / 10 ||
                (done == total && m_last_percent < 100)) {
                m_last_percent = percent;
                std::fprintf(stderr, "femrad:   %3d%%  %zu/%zu hemicubes\n", percent,
                             done, total);
            }
            return;
        }
        if (percent == m_last_percent && done != total)
            return;
        m_last_percent = percent;
        const int width = 40, filled = width * percent / 100;
        std::fprintf(stderr, "\r  [%s%s] %3d%%  %zu/%zu hemicubes",
                     std::string(filled, '#').c_str(),
                     std::string(width - filled, ' ').c_str(), percent, done, total);
        m_bar_shown = true;
    }

  private:
    bool m_tty;
    bool m_bar_shown = false;
    int m_last_percent = -1;
    std::mutex m_mutex;
};

// Progress for another program (--progress-json): one JSON object a line on stdout,
// {"phase": NAME}, {"hemicubes": [DONE, TOTAL]} (at most every hundredth), {"round":
// [K, ROUNDS]} (an adaptive job's round K from 0, of at most ROUNDS), {"meshed":
// ESTIMATE} with the real mesh's cost (the status document's estimate, which a server
// holds to its limits), and {"problem": {...}} for a
// refused job (the service's problem document). The service reads them from a job it
// runs through MPI (docs/cluster.md).
class JsonProgress : public femrad::ProgressSink {
  public:
    void phase(femrad::Phase p) override {
        std::lock_guard lock(m_mutex);
        m_last_percent = -1;
        say({{"phase", femrad::to_string(p)}});
    }
    void hemicubes(std::size_t done, std::size_t total) override {
        if (total == 0)
            return;
        const int percent = static_cast<int>(100 * done / total);
        std::lock_guard lock(m_mutex);
        if (percent == m_last_percent && done != total)
            return;
        m_last_percent = percent;
        say({{"hemicubes", {done, total}}});
    }
    void round(int k, int rounds) override {
        std::lock_guard lock(m_mutex);
        m_last_percent = -1;
        say({{"round", {k, rounds}}});
    }
    void meshed(const femrad::JobEstimate& e) override {
        std::lock_guard lock(m_mutex);
        say({{"meshed", femrad::service::estimate_to_json(e, false, false)}});
    }
    static void problem(const femrad::InputError& e) {
        say({{"problem", femrad::service::problem_from(e).to_json()}});
    }

  private:
    static void say(const nlohmann::json& j) {
        std::fputs((j.dump() + "\n").c_str(), stdout);
        std::fflush(stdout);
    }
    int m_last_percent = -1;
    std::mutex m_mutex;
};

nlohmann::json read_json_file(const std::string& path) {
    const std::string text = femrad::io::detail::read_text_file(path, "job");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
        throw femrad::InputError("job", "", path + ": not valid JSON: " + e.what());
    }
    if (const auto pointer = femrad::io::detail::duplicate_key(text))
        throw femrad::InputError("job", *pointer,
                                 "the key appears twice in one object (RFC 8259 §4)");
    return j;
}

// The job of a solve or probe command: JOB.json (argv[2]) and/or --scene.
femrad::JobSpec read_job(char** argv, bool has_job, const Args& args,
                         std::vector<std::string>& read_warnings) {
    const auto scene = args.get("--scene");
    if (!has_job && !scene)
        throw UsageError(std::string(argv[1]) +
                         ": JOB.json or --scene NAME|FILE is required");
    // The job's defaults when only a scene is given; a scene given replaces the job's.
    // A file a job names is relative to the job file; --scene's to the working folder.
    nlohmann::json document =
        has_job ? read_json_file(argv[2]) : nlohmann::json::object();
    femrad::io::JobReadOptions read;
    read.base_dir = ".";  // --scene's path is the caller's
    if (scene)
        document["scene"] = *scene;
    else if (const auto dir = std::filesystem::path(argv[2]).parent_path(); !dir.empty())
        read.base_dir = dir.string();
    return femrad::io::job_from_json(document, &read_warnings, read);
}

// References come from the cache when --reference-cache is given, else they are
// computed.
std::unique_ptr<femrad::ReferenceSource> reference_source(const Args& args) {
    if (const auto dir = args.get("--reference-cache"))
        return std::make_unique<femrad::io::ReferenceCache>(*dir);
    return std::make_unique<femrad::ComputeReferences>();
}

void write_output(const nlohmann::json& doc, const std::optional<std::string>& out) {
    const std::string text = doc.dump();
    if (out) {
        std::ofstream f(*out);
        f << text << "\n";
        if (!f)
            throw femrad::InputError("job", "", "cannot write " + *out);
    } else {
        std::cout << text << "\n";
    }
}

// The option a probe's Monte Carlo field came from, for its errors.
const char* probe_flag(femrad::JobField f) {
    switch (f) {
        case femrad::JobField::kProbeSamples:
            return "--samples";
        case femrad::JobField::kProbeTargetStderr:
            return "--target-stderr";
        case femrad::JobField::kProbeMaxSamples:
            return "--max-samples";
        case femrad::JobField::kProbeSeed:
            return "--seed";
        case femrad::JobField::kThreads:
            return "--threads";
        case femrad::JobField::kProbePoints:
            return "--points";
        default:
            return nullptr;
    }
}

int cmd_probe(int argc, char** argv) {
    const bool has_job = argc >= 3 && argv[2][0] != '-';
    const Args args(
        argc, argv, has_job ? 3 : 2,
        {"-o", "--points", "--samples", "--target-stderr", "--time-budget",
         "--max-samples", "--seed", "--threads", "--reference-cache", "--scene"},
        {"--monte-carlo"});
    const auto points_file = args.get("--points");
    if (!points_file)
        throw UsageError("probe: --points POINTS.json is required");
    const bool monte_carlo = args.has("--monte-carlo");
    for (const char* flag :
         {"--samples", "--target-stderr", "--time-budget", "--max-samples", "--seed"})
        if (args.has(flag) && !monte_carlo)
            throw UsageError(std::string("probe: ") + flag + " needs --monte-carlo");
    if (args.has("--samples") + args.has("--target-stderr") + args.has("--time-budget") >
        1)
        throw UsageError(
            "probe: give at most one of --samples, --target-stderr and --time-budget");
    const std::optional<double> budget = args.number<double>("--time-budget");
    if (budget && !(*budget > 0.0 && *budget <= 1e7))
        throw UsageError("probe: --time-budget: " + std::to_string(*budget) +
                         " is not a number of seconds in (0, 1e7]");
    std::vector<std::string> read_warnings;
    femrad::JobSpec job = read_job(argv, has_job, args, read_warnings);
    const std::string text = femrad::io::detail::read_text_file(*points_file, "points");
    nlohmann::json points_doc;
    try {
        points_doc = nlohmann::json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
        throw femrad::InputError("points", "",
                                 *points_file + ": not valid JSON: " + e.what());
    }
    const std::vector<femrad::ProbePoint> points =
        femrad::io::probe_points_from_json(points_doc);
    if (const auto threads = args.number<int>("--threads"))
        job.form_factors.threads = *threads;
    for (const std::string& w : read_warnings)
        std::fprintf(stderr, "warning: %s\n", w.c_str());
    femrad::CancelToken cancel;
    nlohmann::json doc;
    bool converged = true;  // the solve's, without --monte-carlo
    try {
        if (monte_carlo) {
            femrad::MonteCarloOptions o;
            // A given value is held to the job's rule (0 would read as "not given", and
            // a negative seed would wrap around).
            if (const auto samples = args.number<std::int64_t>("--samples")) {
                femrad::check_value(femrad::JobField::kProbeSamples, *samples);
                o.samples = *samples;
            }
            if (const auto target = args.number<double>("--target-stderr")) {
                femrad::check_value(femrad::JobField::kProbeTargetStderr, *target);
                o.target_stderr = *target;
            }
            o.max_samples =
                args.number<std::int64_t>("--max-samples").value_or(o.max_samples);
            if (const auto seed = args.number<std::int64_t>("--seed")) {
                femrad::check_value(femrad::JobField::kProbeSeed, *seed);
                o.seed = static_cast<std::uint64_t>(*seed);
            }
            o.threads = job.form_factors.threads;
            // A time budget becomes a number of paths: a pilot round of
            // kMonteCarloRound paths a point is timed, and every point then gets as many
            // rounds as fit (the pilot's paths are the first of them: paths are keyed by
            // their index). The output says how many, so `--samples` reproduces it.
            if (budget) {
                o.samples = femrad::kMonteCarloRound;
                const double pilot =
                    femrad::probe_monte_carlo(job.scene, points, o, cancel).stats.seconds;
                const double rounds = std::floor(*budget / std::max(pilot, 1e-9) + 1e-9);
                // At least one round, at most max_samples (which may be below one).
                o.samples = std::min<std::int64_t>(
                    std::max<std::int64_t>(
                        static_cast<std::int64_t>(std::min(rounds, 1e15)) *
                            femrad::kMonteCarloRound,
                        femrad::kMonteCarloRound),
                    o.max_samples);
            }
            const femrad::ProbeResult pr =
                femrad::probe_monte_carlo(job.scene, points, o, cancel);
            doc = femrad::io::probe_to_json(points, pr);
            if (budget)
                doc["stats"]["time_budget"] = {{"seconds", *budget},
                                               {"samples", o.samples}};
        } else {
            job.probes.emplace();
            job.probes->points = points;
            TerminalProgress progress;
            const std::unique_ptr<femrad::ReferenceSource> references =
                reference_source(args);
            const femrad::Result result =
                femrad::solve(job, progress, cancel, *references);
            doc = femrad::io::probe_to_json(points, *result.probes);
            doc["job"] = {{"nodes", result.counts.nodes},
                          {"elements", result.counts.elements},
                          {"total_s", result.timings.total_s}};
            for (const femrad::Warning& w : result.warnings)
                std::fprintf(stderr, "warning: %s\n",
                             femrad::io::warning_text(w).c_str());
            converged = result.solver.converged;
        }
    } catch (const femrad::InputError& e) {
        if (e.field())
            if (const char* flag = probe_flag(*e.field()))
                throw UsageError(std::string("probe: ") + flag + ": " + e.reason());
        throw;
    }
    write_output(doc, args.get("-o"));
    if (!converged)
        std::fprintf(stderr, "femrad: the solver DID NOT CONVERGE\n");
    return converged ? 0 : kExitNotConverged;
}

// `cluster`: the group of processes under mpirun (docs/cluster.md), or none. Every
// process solves its part; process 0 alone writes the result and the images.
// `sharing`: the group's processes on this machine, which share its cores (a job that
// names no thread count gets its share of them).
int cmd_solve(int argc, char** argv, const femrad::Cluster* cluster, int sharing) {
    const bool has_job = argc >= 3 && argv[2][0] != '-';
    const Args args(argc, argv, has_job ? 3 : 2,
                    {"-o", "--render", "--png", "--floor", "--exposure", "--export",
                     "--reference-cache", "--scene", "--artefacts"},
                    {"--no-mesh", "--progress-json"});
    const bool root = !cluster || cluster->rank() == 0;
    const bool json_progress = args.has("--progress-json");
    // The reader's warnings (a model's import, the scene's validation) and the solve's.
    std::vector<std::string> read_warnings;
    femrad::Result result;
    std::optional<femrad::JobSpec> read;
    try {
        read = read_job(argv, has_job, args, read_warnings);
        if (cluster && read->form_factors.threads == 0) {
            // Its share of the machine's cores, within the cores the launcher bound it
            // to (Open MPI binds each of 2 processes to one core by default).
            const int machine = static_cast<int>(std::thread::hardware_concurrency());
            const int share = std::max(1, machine / std::max(1, sharing));
            cpu_set_t set;
            CPU_ZERO(&set);
            const int bound =
                sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : machine;
            read->form_factors.threads = std::min(share, std::max(1, bound));
            if (bound < share && cluster->rank() == 0)
                std::fprintf(stderr,
                             "femrad: warning: the launcher bound this process to %d of "
                             "the %d cores its share would be; for every core, launch "
                             "with `mpirun --bind-to none` (docs/cluster.md)\n",
                             bound, share);
        }
        TerminalProgress terminal;
        JsonProgress machine;
        femrad::ProgressSink quiet;
        femrad::ProgressSink& progress =
            !root ? quiet
                  : (json_progress ? static_cast<femrad::ProgressSink&>(machine)
                                   : terminal);
        femrad::CancelToken cancel;
        const std::unique_ptr<femrad::ReferenceSource> references =
            reference_source(args);
        result = cluster ? femrad::solve(*read, progress, cancel, *references, *cluster)
                         : femrad::solve(*read, progress, cancel, *references);
    } catch (const femrad::InputError& e) {
        if (json_progress && root)
            JsonProgress::problem(e);
        throw;
    }
    const femrad::JobSpec& job = *read;
    if (!root)
        return result.solver.converged ? 0 : kExitNotConverged;
    if (const auto dir = args.get("--artefacts")) {
        // The files the service keeps for a job, under their names in its store.
        femrad::service::write_artefacts(
            job, result, read_warnings,
            [&](const std::string& name,
                const std::function<void(const std::filesystem::path&)>& writer) {
                writer(std::filesystem::path(*dir) / name);
            });
    }
    nlohmann::json doc = femrad::io::result_to_json(result, !args.has("--no-mesh"));
    femrad::io::prepend_warnings(doc, read_warnings);
    for (const nlohmann::json& w : doc["warnings"])
        std::fprintf(stderr, "warning: %s\n", w.get<std::string>().c_str());

    write_output(doc, args.get("-o"));
    if (const auto model = args.get("--export")) {
        // The solved model for other tools, by its extension (docs/jobs.md, "Exported
        // models").
        const std::string ext = std::filesystem::path(*model).extension().string();
        if (ext != ".glb" && ext != ".ply")
            throw UsageError("--export " + *model +
                             ": the file must end in .glb or .ply");
        std::ofstream f(*model, std::ios::binary);
        f << (ext == ".glb" ? femrad::io::result_to_glb(result)
                            : femrad::io::result_to_ply(result));
        if (!f)
            throw femrad::InputError("job", "", "cannot write " + *model);
    }
    if (args.has("--render") || args.has("--png")) {
        if (!job.scene.camera)
            throw femrad::InputError("job", "/scene/camera",
                                     "the scene has no camera to render from");
        const femrad::Image image =
            femrad::render_camera(result.mesh, result.nodes, *job.scene.camera);
        if (const auto exr = args.get("--render"))
            femrad::write_exr(*exr, image);
        if (const auto png = args.get("--png"))
            femrad::write_png(
                *png, image,
                args.number<double>("--exposure").value_or(femrad::auto_exposure(image)));
    }
    if (const auto floor = args.get("--floor")) {
        const int s = femrad::find_surface(job.scene, "floor");
        if (s < 0)
            throw femrad::InputError("job", "/scene/surfaces",
                                     "the scene has no surface named floor");
        femrad::write_exr(*floor, femrad::render_surface_orthographic(
                                      job.scene, result.mesh, result.nodes, s, 512));
    }
    std::fprintf(
        stderr, "femrad: %lld nodes, %lld hemicubes, %s %s in %d iterations, %.3f s\n",
        static_cast<long long>(result.counts.nodes),
        static_cast<long long>(result.counts.hemicubes), result.solver.name.c_str(),
        result.solver.converged ? "converged" : "DID NOT CONVERGE",
        result.solver.iterations, result.timings.total_s);
    return result.solver.converged ? 0 : kExitNotConverged;
}

int cmd_serve(const Args& args) {
    femrad::service::ServeOptions o;
    o.host = args.get("--host").value_or(o.host);
    o.port = args.number<int>("--port").value_or(o.port);
    o.data = args.get("--data").value_or(o.data);
#ifdef FEMRAD_WEB_DIR
    o.web = FEMRAD_WEB_DIR;
#endif
    o.web = args.get("--web").value_or(o.web);
    o.http_threads = args.number<int>("--http-threads").value_or(o.http_threads);
    const auto max_body = args.number<long long>("--max-body");
    o.max_connections = args.number<int>("--max-connections").value_or(o.max_connections);
    o.idle_timeout = args.number<double>("--idle-timeout").value_or(o.idle_timeout);
    o.header_timeout = args.number<double>("--header-timeout").value_or(o.header_timeout);
    o.request_timeout =
        args.number<double>("--request-timeout").value_or(o.request_timeout);
    o.write_timeout = args.number<double>("--write-timeout").value_or(o.write_timeout);
    femrad::service::ManagerOptions& m = o.manager;
    m.workers = args.number<int>("--workers").value_or(m.workers);
    m.max_queue = args.number<int>("--max-queue").value_or(m.max_queue);
    m.mpi = args.get("--mpi").value_or(m.mpi);
    if (args.has("--mpi") && m.mpi.find_first_not_of(" \t") == std::string::npos)
        throw UsageError("--mpi needs a launch command, e.g. --mpi \"mpirun -np 4\"");
#ifndef FEMRAD_MPI
    if (args.has("--mpi"))
        throw UsageError("--mpi: this femrad was built without MPI (FEMRAD_MPI=OFF)");
#endif
    femrad::service::Limits& L = m.limits;
    L.max_elements = args.number<std::int64_t>("--max-elements").value_or(L.max_elements);
    L.max_hemicubes =
        args.number<std::int64_t>("--max-hemicubes").value_or(L.max_hemicubes);
    L.max_cell_visits =
        args.number<double>("--max-cell-visits").value_or(L.max_cell_visits);
    L.max_k_bytes = args.number<std::int64_t>("--max-k-bytes").value_or(L.max_k_bytes);
    L.max_image_pixels =
        args.number<std::int64_t>("--max-image-pixels").value_or(L.max_image_pixels);
    L.max_job_bytes =
        args.number<std::int64_t>("--max-job-bytes").value_or(L.max_job_bytes);
    L.max_monte_carlo_paths =
        args.number<double>("--max-monte-carlo-paths").value_or(L.max_monte_carlo_paths);
    const auto request_memory = args.number<long long>("--max-request-memory");
    if (o.port < 0 || o.port > 65535)
        throw UsageError("--port must be in [0, 65535]");
    if (o.host.empty())
        throw UsageError("--host must not be empty");
    if (m.workers < 1 || m.workers > 256)
        throw UsageError("--workers must be in [1, 256]");
    if (m.max_queue < 0)
        throw UsageError("--max-queue must be ≥ 0");
    if (o.http_threads < 2 || o.http_threads > 1024)
        throw UsageError("--http-threads must be in [2, 1024]");
    if (o.max_connections < 1 || o.max_connections > 100000)
        throw UsageError("--max-connections must be in [1, 100000]");
    for (const double t :
         {o.idle_timeout, o.header_timeout, o.request_timeout, o.write_timeout})
        if (!(t >= 0.1 && t <= 86400))
            throw UsageError("timeouts must be in [0.1, 86400] seconds");
    if (o.header_timeout > o.request_timeout)
        throw UsageError("--header-timeout must not exceed --request-timeout");
    if (max_body) {
        if (*max_body < 1)
            throw UsageError("--max-body must be positive");
        o.max_body = static_cast<std::size_t>(*max_body);
    }
    if (L.max_elements < 1 || L.max_hemicubes < 1 || !(L.max_cell_visits >= 1) ||
        L.max_k_bytes < 1 || L.max_image_pixels < 1 || L.max_job_bytes < 1 ||
        !(L.max_monte_carlo_paths >= 1))
        throw UsageError("limits must be positive");
    if (request_memory) {
        if (*request_memory < 1)
            throw UsageError("--max-request-memory must be positive");
        o.max_request_memory = static_cast<std::size_t>(*request_memory);
    }
    return femrad::service::serve(o);
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fputs(kUsage, stderr);
        return kExitUsage;
    }
    const std::string cmd = argv[1];
#ifdef FEMRAD_MPI
    std::unique_ptr<femrad::cluster::MpiCluster> mpi;
    // A failure on one process of a group ends the group: the others would wait for it
    // in the solver's exchange. Process 0 says what a bad job or command is (every
    // process reads the same), every process what failed inside it.
    const auto fail = [&](int code, const std::string& message, bool everywhere) {
        if (!mpi || mpi->size() == 1) {
            std::fputs(message.c_str(), stderr);
            return code;
        }
        if (everywhere || mpi->rank() == 0)
            std::fprintf(stderr, "[process %d of %d] %s", mpi->rank(), mpi->size(),
                         message.c_str());
        std::fflush(stderr);
        mpi->abort(code);
    };
#else
    const auto fail = [](int code, const std::string& message, bool) {
        std::fputs(message.c_str(), stderr);
        return code;
    };
#endif
    try {
        if (cmd == "--version" || cmd == "version") {
            std::printf("femrad %s\n", FEMRAD_VERSION);
            return 0;
        }
        if (cmd == "--help" || cmd == "-h" || cmd == "help") {
            std::fputs(kUsage, stdout);
            return 0;
        }
        if (cmd == "scenes")
            return cmd_scenes(Args(argc, argv, 2, {"--export"}, {"--json"}));
        if (cmd == "mesh")
            return cmd_mesh(Args(argc, argv, 2,
                                 {"--scene", "--type", "--degree", "--max-edge",
                                  "--target-elements", "--out", "--svg", "--surface"},
                                 {"--json"}));
        if (cmd == "solve") {
#ifdef FEMRAD_MPI
            // Under mpirun: one job on every process of the group.
            mpi = femrad::cluster::MpiCluster::start_if_launched(argc, argv);
            const int code =
                cmd_solve(argc, argv, mpi.get(), mpi ? mpi->local_size() : 1);
            mpi.reset();
            return code;
#else
            return cmd_solve(argc, argv, nullptr, 1);
#endif
        }
        if (cmd == "probe")
            return cmd_probe(argc, argv);
        if (cmd == "serve")
            return cmd_serve(Args(argc, argv, 2,
                                  {"--host",
                                   "--port",
                                   "--data",
                                   "--workers",
                                   "--max-queue",
                                   "--http-threads",
                                   "--max-body",
                                   "--max-connections",
                                   "--idle-timeout",
                                   "--header-timeout",
                                   "--request-timeout",
                                   "--write-timeout",
                                   "--max-elements",
                                   "--max-hemicubes",
                                   "--max-cell-visits",
                                   "--max-k-bytes",
                                   "--max-image-pixels",
                                   "--max-job-bytes",
                                   "--max-monte-carlo-paths",
                                   "--max-request-memory",
                                   "--mpi",
                                   "--web"},
                                  {}));
        throw UsageError("unknown command '" + cmd + "'");
    } catch (const HelpRequested&) {
        std::fputs(kUsage, stdout);
        return 0;
    } catch (const UsageError& e) {
        return fail(kExitUsage, "femrad: " + std::string(e.what()) + "\n\n" + kUsage,
                    false);
    } catch (const femrad::InputError& e) {
        return fail(kExitInput, "femrad: " + femrad::io::describe(e) + "\n", false);
    } catch (const std::exception& e) {
        return fail(kExitInternal,
                    "femrad: internal error: " + std::string(e.what()) + "\n", true);
    }
}
