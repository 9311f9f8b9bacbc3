// The on-disk reference cache: reuse, rejection of damaged entries, one computation
// for concurrent requests; the same for the Monte Carlo estimates.
#include <femrad/io/reference_cache.hpp>
#include <femrad/montecarlo.hpp>
#include <femrad/scene.hpp>

#include <gtest/gtest.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <bit>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

namespace femrad::io {
namespace {

namespace fs = std::filesystem;

class ReferenceCacheTest : public ::testing::Test {
  protected:
    void SetUp() override {
        m_dir = fs::temp_directory_path() /
                ("femrad-refcache-" + std::to_string(getpid()) + "-" +
                 ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(m_dir);
        m_recipe.degree = 1;
        m_recipe.target_elements = 40;
        m_recipe.resolution = 16;
        m_recipe.solves = 2;
    }
    void TearDown() override { fs::remove_all(m_dir); }

    std::shared_ptr<const Reference> get(ReferenceCache& cache, std::string& origin) {
        ProgressSink sink;
        CancelToken cancel;
        return cache.get(m_scene, m_recipe, sink, cancel, origin, 0);
    }
    std::string read(const fs::path& p) {
        std::ifstream f(p);
        std::stringstream s;
        s << f.rdbuf();
        return s.str();
    }
    void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

    fs::path m_dir;
    Scene m_scene = builtin_scene("plates");
    ReferenceRecipe m_recipe;
};

TEST_F(ReferenceCacheTest, SecondRequestIsAHit) {
    std::string origin;
    ReferenceCache first(m_dir);
    const auto a = get(first, origin);
    EXPECT_EQ(origin, "computed");
    EXPECT_TRUE(fs::exists(first.path(ReferenceCache::key(m_scene, m_recipe))));
    // A fresh cache on the same directory (another process, a restart) reads the file.
    ReferenceCache second(m_dir);
    const auto b = get(second, origin);
    EXPECT_EQ(origin, "hit");
    EXPECT_EQ(second.stats().hits, 1);
    EXPECT_EQ(second.stats().computed, 0);
    ASSERT_EQ(a->mean.size(), b->mean.size());
    for (size_t i = 0; i < a->mean.size(); ++i) {
        EXPECT_EQ(a->mean[i].radiosity, b->mean[i].radiosity);
        EXPECT_EQ(a->mean[i].position, b->mean[i].position);
    }
    EXPECT_EQ(a->solves, b->solves);
}

TEST_F(ReferenceCacheTest, TruncatedEntryIsRebuilt) {
    std::string origin;
    ReferenceCache cache(m_dir);
    get(cache, origin);
    const fs::path p = cache.path(ReferenceCache::key(m_scene, m_recipe));
    const std::string text = read(p);
    write(p, text.substr(0, text.size() / 2));
    ReferenceCache again(m_dir);
    get(again, origin);
    EXPECT_EQ(origin, "computed");
    EXPECT_EQ(again.stats().rejected, 1);
    // Rebuilt with the same values: the solves are deterministic.
    EXPECT_EQ(nlohmann::json::parse(read(p))["solves"],
              nlohmann::json::parse(text)["solves"]);
}

TEST_F(ReferenceCacheTest, AlteredValueFailsTheChecksum) {
    std::string origin;
    ReferenceCache cache(m_dir);
    get(cache, origin);
    const fs::path p = cache.path(ReferenceCache::key(m_scene, m_recipe));
    std::string text = read(p);
    const auto at = text.find("\"solves\":[[") + 11;
    text.insert(at, "9");  // a valid number, but not the one stored
    write(p, text);
    ReferenceCache again(m_dir);
    get(again, origin);
    EXPECT_EQ(origin, "computed");
    EXPECT_EQ(again.stats().rejected, 1);
}

TEST_F(ReferenceCacheTest, KeyFollowsSceneAndRecipe) {
    const std::string k = ReferenceCache::key(m_scene, m_recipe);
    EXPECT_EQ(k.size(), 16u);
    EXPECT_EQ(k, ReferenceCache::key(m_scene, m_recipe));
    ReferenceRecipe other = m_recipe;
    other.solves = 3;
    EXPECT_NE(k, ReferenceCache::key(m_scene, other));
    Scene moved = m_scene;
    moved.surfaces[1].reflectance[0] = 0.25;
    EXPECT_NE(k, ReferenceCache::key(moved, m_recipe));
}

TEST_F(ReferenceCacheTest, ConcurrentRequestsComputeOnce) {
    ReferenceCache cache(m_dir);
    std::string o1, o2;
    std::thread t1([&] { get(cache, o1); });
    std::thread t2([&] { get(cache, o2); });
    t1.join();
    t2.join();
    EXPECT_EQ(cache.stats().computed, 1);
    EXPECT_EQ(cache.stats().hits, 1);
    EXPECT_NE(o1, o2);
}

// The Monte Carlo estimates of a small spec: 32 points × 64 paths on the plates, a few
// milliseconds.
class MonteCarloCacheTest : public ReferenceCacheTest {
  protected:
    void SetUp() override {
        ReferenceCacheTest::SetUp();
        m_spec.points = 32;
        m_spec.options.samples = 64;
    }
    std::shared_ptr<const MonteCarloReference> get_mc(ReferenceCache& cache,
                                                      std::string& origin) {
        CancelToken cancel;
        return cache.get_monte_carlo(m_scene, m_spec, cancel, origin, 0);
    }
    fs::path mc_path(const ReferenceCache& cache) const {
        return cache.path(ReferenceCache::monte_carlo_key(m_scene, m_spec));
    }

    MonteCarloSpec m_spec;
};

std::uint64_t bits(double x) {
    return std::bit_cast<std::uint64_t>(x);
}

// Every double as it was computed, not merely close: the cache stands in for the
// computation.
void expect_same_bits(const MonteCarloReference& a, const MonteCarloReference& b) {
    ASSERT_EQ(a.points.size(), b.points.size());
    ASSERT_EQ(a.estimates.size(), b.estimates.size());
    for (std::size_t i = 0; i < a.points.size(); ++i) {
        EXPECT_EQ(a.points[i].surface, b.points[i].surface) << "point " << i;
        const PointEstimate &ea = a.estimates[i], &eb = b.estimates[i];
        for (int k = 0; k < 3; ++k) {
            EXPECT_EQ(bits(a.points[i].position[k]), bits(b.points[i].position[k]))
                << "point " << i << " position " << k << ": " << a.points[i].position[k]
                << " vs " << b.points[i].position[k];
            EXPECT_EQ(bits(ea.radiosity[k]), bits(eb.radiosity[k]))
                << "point " << i << " channel " << k;
            EXPECT_EQ(bits(ea.standard_error[k]), bits(eb.standard_error[k]))
                << "point " << i << " channel " << k;
        }
        EXPECT_EQ(bits(ea.luminance_standard_error), bits(eb.luminance_standard_error))
            << "point " << i;
        EXPECT_EQ(ea.samples, eb.samples) << "point " << i;
    }
    EXPECT_EQ(a.stats.paths, b.stats.paths);
    EXPECT_EQ(a.stats.rays, b.stats.rays);
    EXPECT_EQ(bits(a.stats.mean_path_vertices), bits(b.stats.mean_path_vertices));
}

// An entry's values without the time it took, which no two computations share.
nlohmann::json untimed_values(const std::string& text) {
    nlohmann::json values = nlohmann::json::parse(text)["values"];
    values["stats"].erase("seconds");
    return values;
}

TEST_F(MonteCarloCacheTest, RoundTripIsBitForBit) {
    std::string origin;
    ReferenceCache first(m_dir);
    EXPECT_FALSE(first.has_monte_carlo(m_scene, m_spec));
    const auto computed = get_mc(first, origin);
    EXPECT_EQ(origin, "computed");
    EXPECT_TRUE(first.has_monte_carlo(m_scene, m_spec));
    ASSERT_EQ(computed->points.size(), 32u);
    EXPECT_EQ(computed->stats.paths, 32 * 64);
    // A fresh cache on the same directory (another process, a restart) reads the file.
    ReferenceCache second(m_dir);
    const auto loaded = get_mc(second, origin);
    EXPECT_EQ(origin, "hit");
    expect_same_bits(*computed, *loaded);
    EXPECT_EQ(bits(computed->stats.seconds), bits(loaded->stats.seconds));
    // And the file holds what the engine computes afresh (the estimates are
    // deterministic for a seed, on any thread count).
    CancelToken cancel;
    expect_same_bits(compute_monte_carlo_reference(m_scene, m_spec, cancel, 1), *loaded);
}

TEST_F(MonteCarloCacheTest, SecondRequestIsAHit) {
    std::string origin;
    ReferenceCache cache(m_dir);
    get_mc(cache, origin);
    EXPECT_EQ(origin, "computed");
    get_mc(cache, origin);
    EXPECT_EQ(origin, "hit");
    EXPECT_EQ(cache.stats().computed, 1);
    EXPECT_EQ(cache.stats().hits, 1);
    // The finite-element reference of the same scene is another entry.
    EXPECT_FALSE(cache.has(m_scene, m_recipe));
}

TEST_F(MonteCarloCacheTest, CorruptedEntriesAreRecomputed) {
    std::string origin;
    ReferenceCache cache(m_dir);
    const auto good = get_mc(cache, origin);
    const fs::path p = mc_path(cache);
    const std::string text = read(p);
    // Cut short; a valid number that is not the one stored (the checksum); the values
    // rewritten with a matching checksum but a surface the scene does not have (the
    // shape); another spec's file under this name (the identity).
    nlohmann::json bad_surface = nlohmann::json::parse(text);
    bad_surface["values"]["surface"][0] = 99;
    // The checksum format: 16 hex digits of FNV-1a over the values' canonical dump.
    {
        std::uint64_t h = 0xcbf29ce484222325ULL;
        for (const unsigned char c : bad_surface["values"].dump()) {
            h ^= c;
            h *= 0x100000001b3ULL;
        }
        char buf[17];
        std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
        bad_surface["checksum"] = buf;
    }
    nlohmann::json other_spec = nlohmann::json::parse(text);
    other_spec["identity"]["monte_carlo"]["seed"] = 2;
    std::string altered = text;
    altered.insert(altered.find("\"radiosity\":[") + 13, "9");
    const std::string cases[] = {text.substr(0, text.size() / 2), altered,
                                 bad_surface.dump(), other_spec.dump()};
    std::int64_t rejected = 0;
    for (const std::string& damaged : cases) {
        write(p, damaged);
        ReferenceCache again(m_dir);
        const auto ref = get_mc(again, origin);
        EXPECT_EQ(origin, "computed") << damaged.substr(0, 200);
        EXPECT_EQ(again.stats().rejected, 1) << damaged.substr(0, 200);
        rejected += again.stats().rejected;
        // Recomputed with the same values, and stored again.
        expect_same_bits(*good, *ref);
        EXPECT_EQ(untimed_values(read(p)), untimed_values(text));
    }
    EXPECT_EQ(rejected, 4);
}

TEST_F(MonteCarloCacheTest, KeyFollowsSceneAndSpecNotThreads) {
    const std::string k = ReferenceCache::monte_carlo_key(m_scene, m_spec);
    EXPECT_EQ(k.size(), 16u);
    EXPECT_NE(k, ReferenceCache::key(m_scene, m_recipe));
    MonteCarloSpec threads = m_spec;
    threads.options.threads = 7;
    EXPECT_EQ(k, ReferenceCache::monte_carlo_key(m_scene, threads));
    for (int change = 0; change < 5; ++change) {
        MonteCarloSpec other = m_spec;
        switch (change) {
            case 0:
                other.points = 33;
                break;
            case 1:
                other.options.samples = 128;
                break;
            case 2:
                other.options.samples = 0;
                other.options.target_stderr = 0.05;
                break;
            case 3:
                other.options.max_samples = 1024;
                break;
            default:
                other.options.seed = 2;
        }
        EXPECT_NE(k, ReferenceCache::monte_carlo_key(m_scene, other)) << change;
    }
    // Neither samples nor a target stands for the default samples, as the normalised
    // job writes them.
    MonteCarloSpec implicit = m_spec, explicit_default = m_spec;
    implicit.options.samples = 0;
    explicit_default.options.samples = kDefaultMonteCarloSamples;
    EXPECT_EQ(ReferenceCache::monte_carlo_key(m_scene, implicit),
              ReferenceCache::monte_carlo_key(m_scene, explicit_default));
    Scene moved = m_scene;
    moved.surfaces[1].reflectance[0] = 0.25;
    EXPECT_NE(k, ReferenceCache::monte_carlo_key(moved, m_spec));
}

}  // namespace
}  // namespace femrad::io
