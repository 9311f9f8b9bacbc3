// femrad::io — the on-disk reference cache (reference_cache.hpp).
#include "femrad/io/reference_cache.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "femrad/error.hpp"
#include "femrad/io/job_json.hpp"
#include "femrad/io/scene_json.hpp"
#include "femrad/mesher.hpp"
#include "femrad/montecarlo.hpp"

namespace femrad::io {
namespace {

using nlohmann::json;
constexpr int kFormat = 1;

// FNV-1a, 64 bit [Fowler, Noll & Vo]: a stable hash, the same on every platform.
std::uint64_t fnv1a(const std::string& s) {
    std::uint64_t h = 0xcbf29ce484222325ULL;
    for (const unsigned char c : s) {
        h ^= c;
        h *= 0x100000001b3ULL;
    }
    return h;
}

std::string hex(std::uint64_t x) {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(x));
    return buf;
}

// What identifies an entry: the scene and recipe as canonical JSON.
std::string identity(const Scene& scene, const ReferenceRecipe& recipe) {
    return json({{"format", kFormat},
                 {"scene", scene_to_json(scene)},
                 {"recipe", recipe_to_json(recipe)}})
        .dump();
}

// The solves' nodal values as one canonical string, for the checksum.
std::string solves_text(const json& solves) {
    return solves.dump();
}

// The Monte Carlo entries have a layout of their own, versioned apart from the
// finite-element references'. The version is also the estimator's: it is part of the
// key, so entries traced by an earlier estimator are not found and are traced again
// (2: a front face beats a back face at the same distance).
constexpr int kMonteCarloFormat = 2;

// What identifies a Monte Carlo entry: the scene and what decides the estimates (the
// points, how many paths each gets, the seed), as canonical JSON. Not the threads: every
// path is keyed by (seed, point, path). A spec that gives neither samples nor a target
// is keyed by the samples it stands for, as the normalised job writes it, so that
// posting the normalised job again finds the entry.
std::string monte_carlo_identity(const Scene& scene, const MonteCarloSpec& spec) {
    const MonteCarloOptions& o = spec.options;
    const std::int64_t samples =
        o.samples > 0 ? o.samples
                      : (o.target_stderr > 0.0 ? 0 : kDefaultMonteCarloSamples);
    return json({{"format", kMonteCarloFormat},
                 {"scene", scene_to_json(scene)},
                 {"monte_carlo",
                  {{"points", spec.points},
                   {"samples", samples},
                   {"target_stderr", o.target_stderr},
                   {"max_samples", o.max_samples},
                   {"seed", o.seed}}}})
        .dump();
}

// Reads `n` finite numbers from a JSON array of exactly that length into `out`.
bool read_reals(const json& a, std::size_t n, std::vector<double>& out) {
    if (!a.is_array() || a.size() != n)
        return false;
    out.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        if (!a[i].is_number())
            return false;
        out[i] = a[i].get<double>();
        if (!std::isfinite(out[i]))
            return false;
    }
    return true;
}

// Reads `n` integers in [lo, hi] from a JSON array of exactly that length into `out`.
bool read_integers(const json& a, std::size_t n, std::int64_t lo, std::int64_t hi,
                   std::vector<std::int64_t>& out) {
    if (!a.is_array() || a.size() != n)
        return false;
    out.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const json& v = a[i];
        if (!v.is_number_integer())
            return false;
        // An unsigned value above the int64 range would wrap in get<std::int64_t>().
        if (v.is_number_unsigned() &&
            v.get<std::uint64_t>() >
                static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
            return false;
        out[i] = v.get<std::int64_t>();
        if (out[i] < lo || out[i] > hi)
            return false;
    }
    return true;
}

// Holds an exclusive flock on a file for its life.
class FileLock {
  public:
    explicit FileLock(const std::filesystem::path& path)
        : m_fd(::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644)) {
        if (m_fd >= 0)
            while (::flock(m_fd, LOCK_EX) != 0 && errno == EINTR) {
            }
    }
    ~FileLock() {
        if (m_fd >= 0)
            ::close(m_fd);
    }
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;

  private:
    int m_fd;
};

void write_atomic(const std::filesystem::path& path, const std::string& text) {
    const std::filesystem::path tmp =
        path.parent_path() /
        (".tmp." + std::to_string(getpid()) + "." + path.filename().string());
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0)
        throw std::runtime_error("reference cache: cannot write " + tmp.string());
    const char* p = text.data();
    std::size_t left = text.size();
    while (left > 0) {
        const ssize_t n = ::write(fd, p, left);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            ::close(fd);
            ::unlink(tmp.c_str());
            throw std::runtime_error("reference cache: cannot write " + tmp.string());
        }
        p += n;
        left -= static_cast<std::size_t>(n);
    }
    ::fsync(fd);
    ::close(fd);
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        ::unlink(tmp.c_str());
        throw std::runtime_error("reference cache: cannot rename to " + path.string());
    }
}

}  // namespace

ReferenceCache::ReferenceCache(std::filesystem::path dir) : m_dir(std::move(dir)) {
    std::filesystem::create_directories(m_dir);
}

std::string ReferenceCache::key(const Scene& scene, const ReferenceRecipe& recipe) {
    return hex(fnv1a(identity(scene, recipe)));
}

std::filesystem::path ReferenceCache::path(const std::string& key) const {
    return m_dir / (key + ".json");
}

ReferenceCache::Stats ReferenceCache::stats() const {
    std::lock_guard lock(m_mutex);
    return m_stats;
}

std::nullptr_t ReferenceCache::reject(const std::string& entry, const char* why) {
    std::fprintf(stderr, "femrad: %s: %s; computing it again\n", entry.c_str(), why);
    std::lock_guard lock(m_mutex);
    ++m_stats.rejected;
    return nullptr;
}

std::shared_ptr<std::mutex> ReferenceCache::entry_mutex(const std::string& key) {
    std::lock_guard lock(m_mutex);
    auto& m = m_key_mutex[key];
    if (!m)
        m = std::make_shared<std::mutex>();
    return m;
}

std::shared_ptr<const Reference> ReferenceCache::load(const std::string& key,
                                                      const Scene& scene,
                                                      const ReferenceRecipe& recipe) {
    std::ifstream f(path(key));
    if (!f)
        return nullptr;
    std::ostringstream text;
    text << f.rdbuf();
    auto reject = [&](const char* why) { return this->reject("reference " + key, why); };
    if (!json::accept(text.str()))
        return reject("the file does not parse (cut short?)");
    const json j = json::parse(text.str());
    if (!j.is_object() || j.value("format", 0) != kFormat || !j.contains("identity") ||
        !j["solves"].is_array() || !j["checksum"].is_string())
        return reject("not a reference file of this version");
    if (j["identity"].dump() != json::parse(identity(scene, recipe)).dump())
        return reject("it belongs to another scene or recipe");
    if (j["checksum"].get<std::string>() != hex(fnv1a(solves_text(j["solves"]))))
        return reject("its checksum does not match");

    // The mesh is rebuilt, not stored: the mesher is deterministic.
    auto ref = std::make_shared<Reference>();
    ref->recipe = recipe;
    ref->mesh_type = j.value("mesh_type", "uniform");
    ref->seconds = j.value("seconds", 0.0);
    ref->mesh = mesh_for(reference_job(scene, recipe, 0));
    const std::size_t n = ref->mesh.nodes.size();
    for (const json& s : j["solves"]) {
        if (!s.is_array() || s.size() != 3 * n)
            return reject("its node count does not match the mesh");
        std::vector<Rgb> b(n);
        for (std::size_t i = 0; i < n; ++i)
            for (int c = 0; c < 3; ++c) {
                const json& v = s[3 * i + c];
                if (!v.is_number())
                    return reject("a value is not a number");
                b[i][c] = v.get<double>();
            }
        ref->solves.push_back(std::move(b));
    }
    if (static_cast<int>(ref->solves.size()) != recipe.solves)
        return reject("it has the wrong number of solves");
    ref->mean.resize(n);
    const double inv = 1.0 / static_cast<double>(ref->solves.size());
    for (std::size_t i = 0; i < n; ++i) {
        ref->mean[i].position = ref->mesh.nodes[i].position;
        ref->mean[i].surface = ref->mesh.nodes[i].surface;
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (const auto& b : ref->solves)
                sum += b[i][c];
            ref->mean[i].radiosity[c] = sum * inv;
        }
    }
    return ref;
}

void ReferenceCache::store(const std::string& key, const Scene& scene,
                           const Reference& ref) {
    json solves = json::array();
    for (const auto& b : ref.solves) {
        json flat = json::array();
        for (const Rgb& c : b)
            for (int k = 0; k < 3; ++k)
                flat.push_back(c[k]);
        solves.push_back(std::move(flat));
    }
    const json j = {{"format", kFormat},
                    {"identity", json::parse(identity(scene, ref.recipe))},
                    {"mesh_type", ref.mesh_type},
                    {"nodes", ref.mean.size()},
                    {"seconds", ref.seconds},
                    {"checksum", hex(fnv1a(solves_text(solves)))},
                    {"solves", solves}};
    write_atomic(path(key), j.dump());
}

bool ReferenceCache::has(const Scene& scene, const ReferenceRecipe& recipe) const {
    std::error_code ec;
    return std::filesystem::is_regular_file(path(key(scene, recipe)), ec);
}

template <typename T, typename Load, typename Compute, typename Save>
std::shared_ptr<const T> ReferenceCache::load_or_compute(const std::string& k,
                                                         std::string& origin,
                                                         const Load& load,
                                                         const Compute& compute,
                                                         const Save& save) {
    const std::shared_ptr<std::mutex> key_mutex = entry_mutex(k);
    // One computation per entry: in this process by the entry's mutex, across
    // processes by its lock file; whoever comes second finds the file.
    std::lock_guard in_process(*key_mutex);
    const FileLock across_processes(m_dir / (k + ".lock"));
    if (std::shared_ptr<const T> found = load()) {
        origin = "hit";
        std::lock_guard lock(m_mutex);
        ++m_stats.hits;
        return found;
    }
    auto made = std::make_shared<T>(compute());
    save(*made);
    origin = "computed";
    std::lock_guard lock(m_mutex);
    ++m_stats.computed;
    return made;
}

std::shared_ptr<const Reference> ReferenceCache::get(const Scene& scene,
                                                     const ReferenceRecipe& recipe,
                                                     ProgressSink& progress,
                                                     const CancelToken& cancel,
                                                     std::string& origin, int threads) {
    const std::string k = key(scene, recipe);
    return load_or_compute<Reference>(
        k, origin, [&] { return load(k, scene, recipe); },
        [&] { return compute_reference(scene, recipe, progress, cancel, threads); },
        [&](const Reference& ref) { store(k, scene, ref); });
}

std::string ReferenceCache::monte_carlo_key(const Scene& scene,
                                            const MonteCarloSpec& spec) {
    return hex(fnv1a(monte_carlo_identity(scene, spec)));
}

bool ReferenceCache::has_monte_carlo(const Scene& scene,
                                     const MonteCarloSpec& spec) const {
    std::error_code ec;
    return std::filesystem::is_regular_file(path(monte_carlo_key(scene, spec)), ec);
}

// A Monte Carlo entry: the identity, and the points and their estimates as flat arrays
// (one JSON value per number, as the solves are: an array per point would about double
// what a reader allocates) with the run's statistics, all under one checksum.
// nlohmann::json writes a double as the shortest text that reads back to the same
// double, so the values round-trip bit for bit.
void ReferenceCache::store_monte_carlo(const std::string& key, const Scene& scene,
                                       const MonteCarloReference& ref) {
    json surface = json::array(), position = json::array(), radiosity = json::array(),
         standard_error = json::array(), luminance_standard_error = json::array(),
         samples = json::array();
    for (const SurfaceSample& p : ref.points) {
        surface.push_back(p.surface);
        for (int k = 0; k < 3; ++k)
            position.push_back(p.position[k]);
    }
    for (const PointEstimate& e : ref.estimates) {
        for (int k = 0; k < 3; ++k) {
            radiosity.push_back(e.radiosity[k]);
            standard_error.push_back(e.standard_error[k]);
        }
        luminance_standard_error.push_back(e.luminance_standard_error);
        samples.push_back(e.samples);
    }
    const json values = {{"surface", surface},
                         {"position", position},
                         {"radiosity", radiosity},
                         {"standard_error", standard_error},
                         {"luminance_standard_error", luminance_standard_error},
                         {"samples", samples},
                         {"stats",
                          {{"paths", ref.stats.paths},
                           {"rays", ref.stats.rays},
                           {"mean_path_vertices", ref.stats.mean_path_vertices},
                           {"seconds", ref.stats.seconds}}}};
    const json j = {{"format", kMonteCarloFormat},
                    {"identity", json::parse(monte_carlo_identity(scene, ref.spec))},
                    {"points", ref.points.size()},
                    {"checksum", hex(fnv1a(values.dump()))},
                    {"values", values}};
    write_atomic(path(key), j.dump());
}

std::shared_ptr<const MonteCarloReference> ReferenceCache::load_monte_carlo(
    const std::string& key, const Scene& scene, const MonteCarloSpec& spec) {
    std::ifstream f(path(key));
    if (!f)
        return nullptr;
    std::ostringstream text;
    text << f.rdbuf();
    const std::string entry = "Monte Carlo reference " + key;
    auto reject = [&](const char* why) { return this->reject(entry, why); };
    if (!json::accept(text.str()))
        return reject("the file does not parse (cut short?)");
    const json j = json::parse(text.str());
    if (!j.is_object() || j.value("format", 0) != kMonteCarloFormat ||
        !j.contains("identity") || !j.contains("values") || !j["values"].is_object() ||
        !j.contains("checksum") || !j["checksum"].is_string())
        return reject("not a Monte Carlo reference file of this version");
    if (j["identity"].dump() != json::parse(monte_carlo_identity(scene, spec)).dump())
        return reject("it belongs to another scene or Monte Carlo spec");
    const json& v = j["values"];
    if (j["checksum"].get<std::string>() != hex(fnv1a(v.dump())))
        return reject("its checksum does not match");

    // The checksum catches damage; the shape is still checked, so that no file can make
    // the comparison index a surface that is not there.
    const std::size_t n = static_cast<std::size_t>(spec.points);
    std::vector<std::int64_t> surface, samples;
    std::vector<double> position, radiosity, standard_error, luminance_standard_error;
    static const json kMissing;
    const auto field = [&v](const char* name) -> const json& {
        const auto it = v.find(name);
        return it != v.end() ? *it : kMissing;
    };
    if (!read_integers(field("surface"), n, 0,
                       static_cast<std::int64_t>(scene.surfaces.size()) - 1, surface) ||
        !read_reals(field("position"), 3 * n, position))
        return reject("its points do not match the spec or the scene");
    if (!read_reals(field("radiosity"), 3 * n, radiosity) ||
        !read_reals(field("standard_error"), 3 * n, standard_error) ||
        !read_reals(field("luminance_standard_error"), n, luminance_standard_error) ||
        !read_integers(field("samples"), n, 1, kMaxMonteCarloSamples, samples))
        return reject("its estimates do not match its points");
    const json& stats = field("stats");
    if (!stats.is_object() || !stats.contains("paths") ||
        !stats["paths"].is_number_integer() || !stats.contains("rays") ||
        !stats["rays"].is_number_integer() || !stats.contains("mean_path_vertices") ||
        !stats["mean_path_vertices"].is_number() || !stats.contains("seconds") ||
        !stats["seconds"].is_number())
        return reject("its statistics are missing");

    auto ref = std::make_shared<MonteCarloReference>();
    ref->spec = spec;
    ref->points.resize(n);
    ref->estimates.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        ref->points[i].surface = static_cast<int>(surface[i]);
        PointEstimate& e = ref->estimates[i];
        for (int k = 0; k < 3; ++k) {
            ref->points[i].position[k] = position[3 * i + k];
            e.radiosity[k] = radiosity[3 * i + k];
            e.standard_error[k] = standard_error[3 * i + k];
        }
        e.luminance_standard_error = luminance_standard_error[i];
        e.samples = samples[i];
    }
    ref->stats.paths = stats["paths"].get<std::int64_t>();
    ref->stats.rays = stats["rays"].get<std::int64_t>();
    ref->stats.mean_path_vertices = stats["mean_path_vertices"].get<double>();
    ref->stats.seconds = stats["seconds"].get<double>();
    return ref;
}

std::shared_ptr<const MonteCarloReference> ReferenceCache::get_monte_carlo(
    const Scene& scene, const MonteCarloSpec& spec, const CancelToken& cancel,
    std::string& origin, int threads) {
    const std::string k = monte_carlo_key(scene, spec);
    return load_or_compute<MonteCarloReference>(
        k, origin, [&] { return load_monte_carlo(k, scene, spec); },
        [&] { return compute_monte_carlo_reference(scene, spec, cancel, threads); },
        [&](const MonteCarloReference& ref) { store_monte_carlo(k, scene, ref); });
}

}  // namespace femrad::io
