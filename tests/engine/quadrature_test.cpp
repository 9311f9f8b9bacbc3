// Tests of the triangle quadrature rules (engine/src/quadrature.cpp, docs/quadrature.md).
//
// Oracle: for barycentrics L1, L2, L3 on a triangle of area A,
//   (1/A) ∫_T L1^a L2^b L3^c dA = 2 a! b! c! / (a + b + c + 2)!,
// so a rule whose weights sum to 1 must reproduce that value for a + b + c ≤ its degree.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "femrad/error.hpp"
#include "femrad/quadrature.hpp"

namespace {

using femrad::kMaxQuadratureDegree;
using femrad::kMinQuadratureDegree;
using femrad::TriangleRule;

// Dunavant 1985: number of points of his rule of each degree 1..20.
constexpr std::array<int, 20> kDunavantPoints = {1,  3,  4,  6,  7,  12, 13, 16, 19, 25,
                                                 27, 33, 37, 42, 48, 52, 61, 70, 73, 79};
// Degrees whose Dunavant rule has only positive weights and interior points.
const std::set<int> kValidDunavant = {1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 17, 19};

// Tolerance on Σ w_g L1^a L2^b L3^c, relative to the exact moment (which is ≤ 1, so it
// bounds the absolute error too). Relative, because the moments of degree ~20 are as
// small as 1e-12 and an absolute 1e-13 could not tell an exact rule from one of degree
// d − 1. Dunavant tabulates 15 decimals; his rules reproduce the moments to ≲ 5e-14
// relative, the generated degree-20 rule to ≲ 1e-15.
constexpr double kMomentRelTol = 1e-13;

long double factorial(int n) {
    long double f = 1.0L;
    for (int k = 2; k <= n; ++k)
        f *= static_cast<long double>(k);
    return f;
}

// 2 a! b! c! / (a + b + c + 2)!: the mean of L1^a L2^b L3^c over a triangle.
double exact_moment(int a, int b, int c) {
    return static_cast<double>(2.0L * factorial(a) * factorial(b) * factorial(c) /
                               factorial(a + b + c + 2));
}

long double power(long double x, int n) {
    long double p = 1.0L;
    for (int k = 0; k < n; ++k)
        p *= x;
    return p;
}

// Σ_g w_g L1^a L2^b L3^c, summed in long double so the sum adds no error of its own.
double rule_moment(const TriangleRule& rule, int a, int b, int c) {
    long double sum = 0.0L;
    for (const auto& p : rule.points) {
        sum += static_cast<long double>(p.weight) *
               power(static_cast<long double>(p.bary[0]), a) *
               power(static_cast<long double>(p.bary[1]), b) *
               power(static_cast<long double>(p.bary[2]), c);
    }
    return static_cast<double>(sum);
}

// Largest |rule − exact| / exact over the monomials of total degree exactly n.
double max_relative_moment_error(const TriangleRule& rule, int n) {
    double worst = 0.0;
    for (int a = 0; a <= n; ++a) {
        for (int b = 0; a + b <= n; ++b) {
            const int c = n - a - b;
            const double exact = exact_moment(a, b, c);
            worst =
                std::max(worst, std::fabs(rule_moment(rule, a, b, c) - exact) / exact);
        }
    }
    return worst;
}

TEST(Quadrature, MonomialsExactUpToDegree) {
    for (int d = kMinQuadratureDegree; d <= kMaxQuadratureDegree; ++d) {
        const TriangleRule& rule = femrad::triangle_rule(d);
        // Every monomial up to the rule's own degree (≥ d, so this covers a + b + c ≤ d).
        for (int a = 0; a <= rule.degree; ++a) {
            for (int b = 0; a + b <= rule.degree; ++b) {
                for (int c = 0; a + b + c <= rule.degree; ++c) {
                    const double q = rule_moment(rule, a, b, c);
                    const double exact = exact_moment(a, b, c);
                    EXPECT_NEAR(q, exact, kMomentRelTol * exact)
                        << "requested degree " << d << " (" << rule.source << "), L1^"
                        << a << " L2^" << b << " L3^" << c;
                }
            }
        }
    }
}

TEST(Quadrature, WeightsPositivePointsInterior) {
    for (int d = kMinQuadratureDegree; d <= kMaxQuadratureDegree; ++d) {
        const TriangleRule& rule = femrad::triangle_rule(d);
        EXPECT_EQ(rule.requested_degree, d);
        EXPECT_GE(rule.degree, d) << rule.source;
        EXPECT_FALSE(rule.source.empty()) << "d=" << d;
        ASSERT_FALSE(rule.points.empty()) << "d=" << d;
        EXPECT_EQ(static_cast<int>(rule.points.size()), femrad::triangle_rule_size(d))
            << "d=" << d;
        double weight_sum = 0.0;
        for (std::size_t g = 0; g < rule.points.size(); ++g) {
            const auto& p = rule.points[g];
            EXPECT_GT(p.weight, 0.0) << "d=" << d << " point " << g;
            for (int k = 0; k < 3; ++k) {
                EXPECT_GT(p.bary[static_cast<std::size_t>(k)], 0.0)
                    << "d=" << d << " point " << g << " L" << k + 1;
            }
            EXPECT_NEAR(p.bary[0] + p.bary[1] + p.bary[2], 1.0, 1e-14)
                << "d=" << d << " point " << g;
            weight_sum += p.weight;
        }
        EXPECT_NEAR(weight_sum, 1.0, 1e-14) << "d=" << d << " (" << rule.source << ")";
    }
}

TEST(Quadrature, DunavantPointCounts) {
    for (int d = kMinQuadratureDegree; d <= kMaxQuadratureDegree; ++d) {
        const TriangleRule& rule = femrad::triangle_rule(d);
        const int size = femrad::triangle_rule_size(d);
        if (kValidDunavant.count(d) != 0) {
            // Dunavant's own rule of degree d.
            EXPECT_EQ(rule.degree, d) << rule.source;
            EXPECT_EQ(rule.source, "Dunavant 1985, degree " + std::to_string(d));
            EXPECT_EQ(size, kDunavantPoints[static_cast<std::size_t>(d - 1)])
                << "d=" << d;
        } else if (rule.source.rfind("Dunavant", 0) == 0) {
            // A substitute from Dunavant: his next rule that qualifies.
            EXPECT_GT(rule.degree, d) << rule.source;
            EXPECT_EQ(kValidDunavant.count(rule.degree), 1u) << rule.source;
            EXPECT_EQ(size, kDunavantPoints[static_cast<std::size_t>(rule.degree - 1)])
                << "d=" << d;
        }
    }
    // The documented substitutes.
    EXPECT_EQ(femrad::triangle_rule(3).degree, 4);
    EXPECT_EQ(femrad::triangle_rule_size(3), 6);
    EXPECT_EQ(femrad::triangle_rule(7).source, "Gatermann 1988, degree 7");
    EXPECT_EQ(femrad::triangle_rule_size(7), 12);
    EXPECT_EQ(femrad::triangle_rule(11).degree, 12);
    EXPECT_EQ(femrad::triangle_rule(15).degree, 17);
    EXPECT_EQ(femrad::triangle_rule(16).degree, 17);
    EXPECT_EQ(femrad::triangle_rule(18).degree, 19);
    EXPECT_EQ(femrad::triangle_rule(20).degree, 21);
    EXPECT_EQ(femrad::triangle_rule_size(20), 121);
}

TEST(Quadrature, Degree4HasPaperPoints) {
    // docs/equations.md, "Triangle quadrature": permutations of two generators.
    struct Expected {
        std::array<double, 3> bary;
        double weight;
    };
    const double a1 = 0.108103018168070, b1 = 0.445948490915965, w1 = 0.223381589678011;
    const double a2 = 0.816847572980459, b2 = 0.091576213509771, w2 = 0.109951743655322;
    const std::vector<Expected> expected = {
        {{a1, b1, b1}, w1}, {{b1, a1, b1}, w1}, {{b1, b1, a1}, w1},
        {{a2, b2, b2}, w2}, {{b2, a2, b2}, w2}, {{b2, b2, a2}, w2},
    };
    const TriangleRule& rule = femrad::triangle_rule(4);
    ASSERT_EQ(rule.points.size(), 6u);
    for (const Expected& e : expected) {
        const auto match =
            std::find_if(rule.points.begin(), rule.points.end(),
                         [&](const femrad::QuadraturePoint& p) {
                             return std::fabs(p.bary[0] - e.bary[0]) < 1e-12 &&
                                    std::fabs(p.bary[1] - e.bary[1]) < 1e-12 &&
                                    std::fabs(p.bary[2] - e.bary[2]) < 1e-12;
                         });
        ASSERT_NE(match, rule.points.end())
            << "no point (" << e.bary[0] << ", " << e.bary[1] << ", " << e.bary[2] << ")";
        EXPECT_NEAR(match->weight, e.weight, 1e-12)
            << "at (" << e.bary[0] << ", " << e.bary[1] << ", " << e.bary[2] << ")";
    }
}

// A precision outside [1, 20] is a precondition: a job's is refused by
// check_parameters (check_test.cpp), so the rules only assert.
TEST(Quadrature, DegreeOutOfRangeThrows) {
    for (const int d : {0, 21, -1}) {
        EXPECT_THROW(femrad::triangle_rule(d), femrad::InternalError) << "d=" << d;
        EXPECT_THROW(femrad::triangle_rule_size(d), femrad::InternalError) << "d=" << d;
    }
}

TEST(Quadrature, DegreeIsSharp) {
    // The moment test can fail: the one-point rule gives L1² the value 1/9, not 1/6.
    const TriangleRule& centroid = femrad::triangle_rule(1);
    const double q = rule_moment(centroid, 2, 0, 0);
    EXPECT_NEAR(q, 1.0 / 9.0, 1e-15);
    EXPECT_GT(std::fabs(q - exact_moment(2, 0, 0)), 1e-3)
        << "rule " << q << " vs exact " << exact_moment(2, 0, 0);
    // And every rule's stated degree is its true degree: some monomial of degree + 1 is
    // missed by far more than the tolerance of the exactness test (the closest, the
    // degree-19 and degree-21 rules, miss by ~1.5e-6 relative).
    for (int d = kMinQuadratureDegree; d <= kMaxQuadratureDegree; ++d) {
        const TriangleRule& rule = femrad::triangle_rule(d);
        EXPECT_GT(max_relative_moment_error(rule, rule.degree + 1), 1e5 * kMomentRelTol)
            << "d=" << d << " (" << rule.source << ") is exact beyond degree "
            << rule.degree;
    }
}

TEST(Quadrature, SameRuleForEveryCallAndThread) {
    std::array<const TriangleRule*, 4> seen{};
    std::vector<std::thread> threads;
    for (std::size_t i = 0; i < seen.size(); ++i) {
        threads.emplace_back([&seen, i] { seen[i] = &femrad::triangle_rule(20); });
    }
    for (auto& t : threads)
        t.join();
    for (const TriangleRule* r : seen)
        EXPECT_EQ(r, &femrad::triangle_rule(20));
    EXPECT_EQ(&femrad::triangle_rule(5), &femrad::triangle_rule(5));
}

}  // namespace
