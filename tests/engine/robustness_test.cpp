// Jobs at the extremes of what the validator accepts: each is either solved right or
// refused with the pointer of the field at fault, never solved wrongly in silence.
#include <femrad/error.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace femrad {
namespace {

ProgressSink& no_progress() {
    static ProgressSink sink;
    return sink;
}

Result run(const JobSpec& job) {
    CancelToken cancel;
    return solve(job, no_progress(), cancel);
}

// The pointer of the InputError that f throws ("<none>" when it throws none).
template <typename F>
std::string refusal(F&& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.pointer();
    }
    return "<none>";
}

// Counts never wrap: from 100 mm down to the smallest subnormal the element count of
// the Cornell box never falls as the edge shrinks, and saturates at kSaturatedCount.
TEST(Robustness, ElementCountsSaturateInsteadOfWrapping) {
    const Scene cornell = builtin_scene("cornell");
    std::int64_t previous = 0;
    for (double h = 100.0; h > 0.0; h /= 7.0) {
        const std::int64_t n = uniform_element_count(cornell, h);
        EXPECT_GE(n, previous) << "h=" << h;
        EXPECT_LE(n, kSaturatedCount) << "h=" << h;
        previous = n;
    }
    EXPECT_EQ(previous, kSaturatedCount);
    EXPECT_EQ(uniform_element_count(cornell, std::numeric_limits<double>::denorm_min()),
              kSaturatedCount);
    EXPECT_EQ(saturated_count(std::numeric_limits<double>::infinity()), kSaturatedCount);
    EXPECT_EQ(saturated_count(std::numeric_limits<double>::quiet_NaN()), kSaturatedCount);
}

// A tiny max_edge is refused at /mesh/max_edge by solve() and estimated above every
// limit (never a wrapped or negative count), for both meshers.
TEST(Robustness, TinyEdgesAreRefusedAtTheirPointer) {
    for (double h : {1e-3, 2.5e-7, 1e-7, 1e-8, 1e-100, 4.9e-324})
        for (MeshType type : {MeshType::kUniform, MeshType::kDiscontinuity}) {
            JobSpec job;
            job.scene = builtin_scene("cornell");
            job.mesh_type = type;
            job.max_edge = h;
            job.degree = 3;
            job.method = Method::kGalerkin;
            const JobEstimate e = estimate(job, 1000);
            EXPECT_FALSE(e.meshed) << h;
            EXPECT_GT(e.elements, kMaxMeshElements) << h;
            EXPECT_GE(e.nodes, e.elements) << h;
            EXPECT_GE(e.hemicubes, e.elements) << h;
            EXPECT_GT(e.k_bytes, 0) << h;
            EXPECT_EQ(refusal([&] { run(job); }), "/mesh/max_edge") << h;
            EXPECT_EQ(refusal([&] { mesh_for(job); }), "/mesh/max_edge") << h;
        }
}

}  // namespace
}  // namespace femrad
