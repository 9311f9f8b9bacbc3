// femrad::io — reference solutions cached on disk [TM93, §5.1; docs/metrics.md].
//
// A reference is computed once per (scene content, recipe) and kept as a JSON file named
// by a hash of both. A file that does not parse, was cut short, or does not match the
// scene, the recipe or its own checksum is not trusted: it is computed again and
// replaced. Concurrent requests for the same reference compute it once, within a
// process (they wait for the first) and across processes (a lock file per entry).
#pragma once

#include <femrad/metrics.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace femrad::io {

class ReferenceCache : public ReferenceSource {
  public:
    // Creates `dir` when missing.
    explicit ReferenceCache(std::filesystem::path dir);

    // origin: "hit" (read from this cache) or "computed" (and stored).
    std::shared_ptr<const Reference> get(const Scene& scene,
                                         const ReferenceRecipe& recipe,
                                         ProgressSink& progress,
                                         const CancelToken& cancel, std::string& origin,
                                         int threads) override;

    // Whether the cache holds a file for (scene, recipe), as get() would look it up (not
    // whether it will be trusted: that is decided when it is read).
    bool has(const Scene& scene, const ReferenceRecipe& recipe) const;

    // The entry's name: 16 hex digits of FNV-1a over the scene and the recipe.
    static std::string key(const Scene& scene, const ReferenceRecipe& recipe);
    std::filesystem::path path(const std::string& key) const;

    struct Stats {
        std::int64_t hits = 0, computed = 0, rejected = 0;  // rejected: untrusted files
    };
    Stats stats() const;

  private:
    std::shared_ptr<const Reference> load(const std::string& key, const Scene& scene,
                                          const ReferenceRecipe& recipe);
    void store(const std::string& key, const Scene& scene, const Reference& ref);

    std::filesystem::path m_dir;
    mutable std::mutex m_mutex;
    std::map<std::string, std::shared_ptr<std::mutex>> m_key_mutex;  // one per entry
    Stats m_stats;
};

}  // namespace femrad::io
