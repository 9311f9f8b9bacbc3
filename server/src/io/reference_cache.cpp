// femrad::io — the on-disk reference cache (reference_cache.hpp).
#include "femrad/io/reference_cache.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "femrad/error.hpp"
#include "femrad/io/job_json.hpp"
#include "femrad/io/scene_json.hpp"
#include "femrad/mesher.hpp"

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

std::shared_ptr<const Reference> ReferenceCache::load(const std::string& key,
                                                      const Scene& scene,
                                                      const ReferenceRecipe& recipe) {
    std::ifstream f(path(key));
    if (!f)
        return nullptr;
    std::ostringstream text;
    text << f.rdbuf();
    auto reject = [&](const char* why) -> std::shared_ptr<const Reference> {
        std::fprintf(stderr, "femrad: reference %s: %s; computing it again\n",
                     key.c_str(), why);
        std::lock_guard lock(m_mutex);
        ++m_stats.rejected;
        return nullptr;
    };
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

std::shared_ptr<const Reference> ReferenceCache::get(const Scene& scene,
                                                     const ReferenceRecipe& recipe,
                                                     ProgressSink& progress,
                                                     const CancelToken& cancel,
                                                     std::string& origin, int threads) {
    const std::string k = key(scene, recipe);
    std::shared_ptr<std::mutex> key_mutex;
    {
        std::lock_guard lock(m_mutex);
        auto& m = m_key_mutex[k];
        if (!m)
            m = std::make_shared<std::mutex>();
        key_mutex = m;
    }
    // One computation per entry: in this process by the entry's mutex, across
    // processes by its lock file; whoever comes second finds the file.
    std::lock_guard in_process(*key_mutex);
    const FileLock across_processes(m_dir / (k + ".lock"));
    if (auto ref = load(k, scene, recipe)) {
        origin = "hit";
        std::lock_guard lock(m_mutex);
        ++m_stats.hits;
        return ref;
    }
    auto ref = std::make_shared<Reference>(
        compute_reference(scene, recipe, progress, cancel, threads));
    store(k, scene, *ref);
    origin = "computed";
    std::lock_guard lock(m_mutex);
    ++m_stats.computed;
    return ref;
}

}  // namespace femrad::io
