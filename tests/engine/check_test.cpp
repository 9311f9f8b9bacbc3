// check_value, check_parameters and check: the one place that knows what a job may
// hold. Every numeric field is held at both ends of its range; every refused value is
// refused by solve() and estimate() before anything is meshed, at its own field; and
// random valid jobs pass while the same jobs with one field broken are refused at it.
#include <femrad/basis.hpp>
#include <femrad/error.hpp>
#include <femrad/hemicube.hpp>
#include <femrad/job.hpp>
#include <femrad/mesher.hpp>
#include <femrad/quadrature.hpp>
#include <femrad/scene.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace femrad {
namespace {

// A numeric field, its range as docs/jobs.md gives it, and where it sits in a JobSpec.
// For max_edge, target_elements, precision and the sample spacing, a JobSpec's 0 means
// "not given" (a reader refuses a given 0 through check_value).
bool zero_is_unset(JobField f) {
    return f == JobField::kMaxEdge || f == JobField::kTargetElements ||
           f == JobField::kPrecision || f == JobField::kReferenceMaxEdge ||
           f == JobField::kReferenceTargetElements ||
           f == JobField::kReferencePrecision || f == JobField::kSampleSpacing;
}

struct NumericField {
    JobField field;
    bool integer;
    double lo, hi;      // integers: [lo, hi]; reals: (lo, hi), hi infinite for "positive"
    bool even = false;  // hemicube resolutions
    std::function<void(JobSpec&, double)> set;
};

void use_recipe(JobSpec& job) {
    if (job.error.reference == ErrorSpec::Reference::kNone)
        job.error = ErrorSpec::measuring();
    job.error.reference = ErrorSpec::Reference::kRecipe;
}

JobSpec with_recipe() {
    JobSpec job;
    use_recipe(job);
    return job;
}

// Seeds are unsigned: a negative value wraps, as a cast from a reader's int64 would.
std::uint64_t as_seed(double x) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(x));
}

std::vector<NumericField> numeric_fields() {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const auto elements = static_cast<double>(kMaxMeshElements);
    const auto seed = static_cast<double>(kMaxSeed);
    auto as_int = [](double x) { return static_cast<int>(x); };
    return {
        {JobField::kMaxEdge, false, 0, kInf, false,
         [](JobSpec& j, double x) { j.max_edge = x; }},
        {JobField::kTargetElements, true, 1, elements, false,
         [](JobSpec& j, double x) { j.target_elements = static_cast<std::int64_t>(x); }},
        {JobField::kDegree, true, 0, kMaxDegree, false,
         [=](JobSpec& j, double x) { j.degree = as_int(x); }},
        {JobField::kPrecision, true, kMinQuadratureDegree, kMaxQuadratureDegree, false,
         [=](JobSpec& j, double x) {
             j.method = Method::kGalerkin;
             j.precision = as_int(x);
         }},
        {JobField::kResolution, true, kMinHemicubeResolution, kMaxHemicubeResolution,
         true, [=](JobSpec& j, double x) { j.form_factors.resolution = as_int(x); }},
        {JobField::kThreads, true, 0, kMaxThreads, false,
         [=](JobSpec& j, double x) { j.form_factors.threads = as_int(x); }},
        {JobField::kSeed, true, 0, seed, false,
         [](JobSpec& j, double x) { j.seed = as_seed(x); }},
        {JobField::kTolerance, false, 0, 1, false,
         [](JobSpec& j, double x) { j.solver.tolerance = x; }},
        {JobField::kMaxIterations, true, 1, kMaxIterations, false,
         [=](JobSpec& j, double x) { j.solver.max_iterations = as_int(x); }},
        {JobField::kReferenceMaxEdge, false, 0, kInf, false,
         [](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.max_edge = x;
         }},
        {JobField::kReferenceTargetElements, true, 1, elements, false,
         [](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.target_elements = static_cast<std::int64_t>(x);
         }},
        {JobField::kReferenceDegree, true, 0, kMaxDegree, false,
         [=](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.degree = as_int(x);
         }},
        {JobField::kReferencePrecision, true, kMinQuadratureDegree, kMaxQuadratureDegree,
         false,
         [=](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.method = Method::kGalerkin;
             j.error.recipe.precision = as_int(x);
         }},
        {JobField::kReferenceResolution, true, kMinHemicubeResolution,
         kMaxHemicubeResolution, true,
         [=](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.resolution = as_int(x);
         }},
        {JobField::kReferenceSolves, true, 1, kMaxReferenceSolves, false,
         [=](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.solves = as_int(x);
         }},
        {JobField::kReferenceSeed, true, 0, seed, false,
         [](JobSpec& j, double x) {
             use_recipe(j);
             j.error.recipe.seed = as_seed(x);
         }},
        {JobField::kSampleSpacing, false, 0, kInf, false,
         [](JobSpec& j, double x) { j.error.sampling.spacing = x; }},
        {JobField::kResidualPoints, true, 0, kMaxResidualPoints, false,
         [=](JobSpec& j, double x) { j.error.residual_points = as_int(x); }},
        {JobField::kResidualResolution, true, kMinHemicubeResolution,
         kMaxHemicubeResolution, true,
         [=](JobSpec& j, double x) { j.error.residual_resolution = as_int(x); }},
    };
}

// Values inside the field's range, and values outside it.
std::vector<double> inside(const NumericField& f) {
    if (!f.integer)
        return std::isinf(f.hi) ? std::vector<double>{1e-300, 0.5, 1e300}
                                : std::vector<double>{1e-12, 0.5, 1 - 1e-12};
    return {f.lo, f.hi};
}
std::vector<double> outside(const NumericField& f) {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    if (!f.integer) {
        std::vector<double> out{-1.0, kNaN, -std::numeric_limits<double>::infinity()};
        if (std::isinf(f.hi)) {
            out.push_back(std::numeric_limits<double>::infinity());
        } else {
            out.push_back(f.hi);
            out.push_back(f.lo);
        }
        return out;
    }
    std::vector<double> out{f.lo - 1, f.hi + 1};
    if (f.even)
        out.push_back(f.lo + 1);
    return out;
}

std::optional<JobField> refused_field(const std::function<void()>& f) {
    try {
        f();
    } catch (const InputError& e) {
        EXPECT_TRUE(e.field().has_value()) << e.what();
        return e.field();
    }
    return std::nullopt;
}

TEST(Check, EveryNumericFieldIsHeldAtBothEndsOfItsRange) {
    for (const NumericField& f : numeric_fields()) {
        const std::string what(name(f.field));
        for (double x : inside(f)) {
            EXPECT_NO_THROW(check_value(f.field, x)) << what << " " << x;
            if (f.integer) {
                EXPECT_NO_THROW(check_value(f.field, static_cast<std::int64_t>(x)))
                    << what << " " << x;
            }
        }
        for (double x : outside(f)) {
            EXPECT_EQ(refused_field([&] { check_value(f.field, x); }), f.field)
                << what << " " << x;
            if (f.integer) {
                EXPECT_EQ(refused_field([&] {
                              check_value(f.field, static_cast<std::int64_t>(x));
                          }),
                          f.field)
                    << what << " " << x;
            }
        }
        if (f.integer) {  // an integer field takes only integers
            EXPECT_EQ(refused_field([&] { check_value(f.field, f.lo + 0.5); }), f.field)
                << what;
        }
    }
}

// The wording a reader shows: the value and the range.
TEST(Check, ReasonsGiveTheValueAndTheRange) {
    auto reason = [](const std::function<void()>& f) {
        try {
            f();
        } catch (const InputError& e) {
            return e.reason();
        }
        return std::string("<none>");
    };
    EXPECT_EQ(reason([] { check_value(JobField::kDegree, std::int64_t{4}); }),
              "4 is not in [0, 3]");
    EXPECT_EQ(reason([] { check_value(JobField::kResolution, std::int64_t{101}); }),
              "101 is not an even number in [2, 2048]");
    EXPECT_EQ(reason([] { check_value(JobField::kTolerance, 1.0); }),
              "1 is not in (0, 1)");
    EXPECT_EQ(reason([] { check_value(JobField::kMaxEdge, -0.5); }),
              "-0.5 is not a positive number");
    EXPECT_EQ(reason([] { check_value(JobField::kSeed, kMaxSeed + 1); }),
              "9007199254740992 is not in [0, 9007199254740991]");
}

// Every refused value of every field: check_parameters, solve() and estimate() refuse
// the job at that field, solve() before reporting any phase (nothing meshed), so a
// kernel never sees it.
TEST(Check, SolveAndEstimateRefuseEveryBadValueBeforeMeshing) {
    const Scene plates = builtin_scene("plates");
    for (const NumericField& f : numeric_fields()) {
        for (double x : outside(f)) {
            if (x == 0.0 && zero_is_unset(f.field))
                continue;
            JobSpec job;
            f.set(job, x);
            job.scene = plates;
            const std::string what = std::string(name(f.field)) + " " + std::to_string(x);
            EXPECT_EQ(refused_field([&] { check_parameters(job); }), f.field) << what;
            struct Phases : ProgressSink {
                int seen = 0;
                void phase(Phase) override { ++seen; }
            } sink;
            CancelToken cancel;
            EXPECT_EQ(refused_field([&] { (void)solve(job, sink, cancel); }), f.field)
                << what;
            EXPECT_EQ(sink.seen, 0) << what;
            EXPECT_EQ(refused_field([&] { (void)estimate(job, kMaxMeshElements); }),
                      f.field)
                << what;
        }
    }
}

// The fields that exclude each other.
TEST(Check, FieldsThatExcludeEachOther) {
    JobSpec both;
    both.max_edge = 0.1;
    both.target_elements = 100;
    EXPECT_EQ(refused_field([&] { check_parameters(both); }), JobField::kMesh);
    JobSpec collocation;
    collocation.precision = 4;  // collocation integrates nothing
    EXPECT_EQ(refused_field([&] { check_parameters(collocation); }),
              JobField::kPrecision);
    JobSpec recipe = with_recipe();
    recipe.error.recipe.max_edge = 0.1;
    recipe.error.recipe.target_elements = 100;
    EXPECT_EQ(refused_field([&] { check_parameters(recipe); }), JobField::kReference);
    recipe = with_recipe();
    recipe.error.recipe.precision = 2;  // the recipe's method is collocation
    EXPECT_EQ(refused_field([&] { check_parameters(recipe); }),
              JobField::kReferencePrecision);
    // A recipe's fields are checked only when the job has a recipe: "auto" uses the
    // default one whatever the struct holds.
    JobSpec automatic;
    automatic.error = ErrorSpec::measuring();
    automatic.error.recipe.degree = 9;
    EXPECT_NO_THROW(check_parameters(automatic));
}

// Seeded random members of the class of valid jobs pass; each with one numeric field
// moved outside its range is refused at exactly that field.
TEST(Check, RandomValidJobsPassAndOneBrokenFieldIsNamed) {
    std::mt19937_64 rng(20261219);
    const std::vector<NumericField> fields = numeric_fields();
    auto pick = [&](const std::vector<double>& xs) {
        return xs[std::uniform_int_distribution<std::size_t>(0, xs.size() - 1)(rng)];
    };
    auto coin = [&] { return std::uniform_int_distribution<int>(0, 1)(rng) == 1; };
    for (int trial = 0; trial < 400; ++trial) {
        JobSpec job;
        job.scene = builtin_scene("plates");
        // An edge or an element target, for the job and for the recipe, not both.
        const bool edge = coin(), recipe_edge = coin();
        for (const NumericField& f : fields) {
            if ((f.field == JobField::kMaxEdge && !edge) ||
                (f.field == JobField::kTargetElements && edge) ||
                (f.field == JobField::kReferenceMaxEdge && !recipe_edge) ||
                (f.field == JobField::kReferenceTargetElements && recipe_edge))
                continue;
            if (coin())
                f.set(job, pick(inside(f)));
        }
        ASSERT_NO_THROW(check_parameters(job)) << "trial " << trial;
        const NumericField& broken = fields[trial % fields.size()];
        double x = pick(outside(broken));
        if (x == 0.0 && zero_is_unset(broken.field))
            x = -1.0;
        JobSpec bad = job;
        broken.set(bad, x);
        EXPECT_EQ(refused_field([&] { check_parameters(bad); }), broken.field)
            << "trial " << trial << ": " << name(broken.field) << " = " << x;
    }
}

TEST(Check, DefaultPrecisionIsTheThesisOptimum) {
    // [TM93, §5.3]: 1, 1, 4, 4 for p = 0..3.
    EXPECT_EQ(default_precision(0), 1);
    EXPECT_EQ(default_precision(1), 1);
    EXPECT_EQ(default_precision(2), 4);
    EXPECT_EQ(default_precision(3), 4);
    JobSpec job;
    job.method = Method::kGalerkin;
    job.degree = 2;
    EXPECT_EQ(galerkin_precision(job), 4);
    job.precision = 7;
    EXPECT_EQ(galerkin_precision(job), 7);
}

// A field's error names the field in the engine's terms, and keeps it through
// with_reason (a refusal in a scaled frame adds to the reason).
TEST(Check, ErrorsNameTheirField) {
    const InputError e(JobField::kResolution, "3 is odd");
    EXPECT_EQ(std::string(e.what()), "job: form_factors.resolution: 3 is odd");
    EXPECT_EQ(e.context(), "job");
    EXPECT_EQ(e.pointer(), "");
    const InputError f = e.with_reason("more");
    EXPECT_EQ(f.field(), JobField::kResolution);
    EXPECT_EQ(f.reason(), "more");
    for (int i = 0; i < kJobFieldCount; ++i)
        EXPECT_FALSE(name(static_cast<JobField>(i)).empty()) << i;
}

}  // namespace
}  // namespace femrad
