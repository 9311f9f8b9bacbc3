// The on-disk reference cache: reuse, rejection of damaged entries, one computation
// for concurrent requests.
#include <femrad/io/reference_cache.hpp>
#include <femrad/scene.hpp>

#include <gtest/gtest.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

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

}  // namespace
}  // namespace femrad::io
