// femrad — symmetric quadrature rules on triangles, degree of precision 1..20.
//
// Dunavant, "High degree efficient symmetrical Gaussian quadrature rules for the
// triangle", IJNME 21 (1985) 1129–1148, where his rule has positive weights and interior
// points; documented substitutes where it does not (see quadrature.cpp and
// docs/quadrature.md). Galerkin assembly places one hemicube at every point of the rule
// [TM93, §4.2], so a rule with a point outside the element or a negative weight is
// unusable there.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace femrad {

constexpr int kMinQuadratureDegree = 1;
constexpr int kMaxQuadratureDegree = 20;

struct QuadraturePoint {
    std::array<double, 3> bary;  // barycentric (L1, L2, L3), all > 0, sum 1
    double weight;               // > 0; the weights of a rule sum to 1
};

// ∫_T f dA ≈ area(T) · Σ_g w_g f(x_g), exact for polynomials of degree ≤ `degree`.
struct TriangleRule {
    int requested_degree;  // the degree asked for
    int degree;            // the degree of the rule actually used (≥ requested)
    std::string source;    // e.g. "Dunavant 1985, degree 4" or the substitute's name
    std::vector<QuadraturePoint> points;
};

// The rule for a degree of precision in [1, 20] (InternalError outside it: a job's
// precision is refused by check_parameters). The returned reference lives for the
// program's lifetime.
const TriangleRule& triangle_rule(int degree);

// Number of points of triangle_rule(degree): the number of hemicubes per element that
// Galerkin assembly needs at that precision.
int triangle_rule_size(int degree);

}  // namespace femrad
