// femrad::io — reference solutions cached on disk [TM93, §5.1; docs/metrics.md].
//
// A reference is computed once per (scene content, recipe) and kept as a JSON file named
// by a hash of both; so are the Monte Carlo estimates of a job's ground truth, per
// (scene content, Monte Carlo spec). A file that does not parse, was cut short, or does
// not match the scene, the recipe (or spec) or its own checksum is not trusted: it is
// computed again and replaced. Concurrent requests for the same entry compute it once,
// within a process (they wait for the first) and across processes (a lock file per
// entry).
#pragma once

#include <femrad/metrics.hpp>

#include <cstddef>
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

    // The Monte Carlo estimates for (scene, spec), read from the cache or computed and
    // stored; origin as for get(). The estimates do not depend on `threads` (every path
    // is keyed by seed, point and path), so neither does the entry.
    std::shared_ptr<const MonteCarloReference> get_monte_carlo(const Scene& scene,
                                                               const MonteCarloSpec& spec,
                                                               const CancelToken& cancel,
                                                               std::string& origin,
                                                               int threads) override;

    // Whether the cache holds a file for (scene, recipe), as get() would look it up (not
    // whether it will be trusted: that is decided when it is read).
    bool has(const Scene& scene, const ReferenceRecipe& recipe) const;
    // The same for the Monte Carlo estimates of (scene, spec), as get_monte_carlo().
    bool has_monte_carlo(const Scene& scene, const MonteCarloSpec& spec) const;

    // The entry's name: 16 hex digits of FNV-1a over the scene and the recipe.
    static std::string key(const Scene& scene, const ReferenceRecipe& recipe);
    // The Monte Carlo entry's name: the same hash over the scene and the spec's points,
    // samples, target_stderr, max_samples and seed (not its threads).
    static std::string monte_carlo_key(const Scene& scene, const MonteCarloSpec& spec);
    std::filesystem::path path(const std::string& key) const;

    struct Stats {
        std::int64_t hits = 0, computed = 0, rejected = 0;  // rejected: untrusted files
    };
    Stats stats() const;

  private:
    std::shared_ptr<const Reference> load(const std::string& key, const Scene& scene,
                                          const ReferenceRecipe& recipe);
    void store(const std::string& key, const Scene& scene, const Reference& ref);
    std::shared_ptr<const MonteCarloReference> load_monte_carlo(
        const std::string& key, const Scene& scene, const MonteCarloSpec& spec);
    void store_monte_carlo(const std::string& key, const Scene& scene,
                           const MonteCarloReference& ref);
    // The in-process mutex of an entry, created on first use.
    std::shared_ptr<std::mutex> entry_mutex(const std::string& key);
    // The entry `k` as load() finds it, or compute()d, save()d and counted; `origin`
    // says which. One computation per entry (get, get_monte_carlo).
    template <typename T, typename Load, typename Compute, typename Save>
    std::shared_ptr<const T> load_or_compute(const std::string& k, std::string& origin,
                                             const Load& load, const Compute& compute,
                                             const Save& save);
    // Reports an untrusted file on standard error (`entry` names it) and counts it;
    // returns nullptr.
    std::nullptr_t reject(const std::string& entry, const char* why);

    std::filesystem::path m_dir;
    mutable std::mutex m_mutex;
    std::map<std::string, std::shared_ptr<std::mutex>> m_key_mutex;  // one per entry
    Stats m_stats;
};

}  // namespace femrad::io
