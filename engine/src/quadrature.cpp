// femrad — quadrature rules on triangles, degree of precision 1..20.
//
// Rules, by requested degree d (docs/quadrature.md has the table and the reasons):
//   1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 17, 19: Dunavant's rule of degree d [Dun85];
//   3, 11, 15, 16, 18: Dunavant's next rule of higher degree that qualifies (his rules
//     of degree 3 and 18 have a negative weight; 11, 15, 16 and 18 points outside);
//   7: Gatermann's 12-point rule [Gat88] (Dunavant's degree 7 has a negative weight,
//     and this is smaller than his 16-point degree 8);
//   20: a Stroud conical product of Gauss–Jacobi and Gauss–Legendre rules [Str71, §2.7],
//     generated below (no Dunavant rule of degree ≥ 20 qualifies).
// Galerkin assembly puts a hemicube at every point of the rule [TM93, §4.2], so every
// rule here has all weights > 0 and all points strictly inside the element.
//
// [Dun85] D. A. Dunavant, "High degree efficient symmetrical Gaussian quadrature rules
//         for the triangle", IJNME 21 (1985) 1129–1148.
// [Gat88] K. Gatermann, "The construction of symmetric cubature formulas for the square
//         and the triangle", Computing 40 (1988) 229–240.
// [Str71] A. H. Stroud, "Approximate Calculation of Multiple Integrals", Prentice-Hall
//         1971.
// [Sze75] G. Szegő, "Orthogonal Polynomials", 4th ed., AMS 1975, §4.5 (Jacobi
//         recurrence and derivative), §15.3 (Christoffel numbers).
//
// Weights are normalised to the triangle's area: Σ w_g = 1, ∫_T f dA ≈ A Σ w_g f(x_g).
#include "femrad/quadrature.hpp"

#include <cmath>
#include <cstddef>
#include <limits>
#include <span>
#include <utility>

#include "femrad/error.hpp"

namespace femrad {
namespace {

// ---------------------------------------------------------------------------------------
// Orbits of the triangle's symmetry group, expanded into points by expand_orbit().

enum class OrbitKind {
    kCentroid,  // (1/3, 1/3, 1/3): 1 point
    kS21,       // (a, b, b) and its distinct permutations: 3 points
    kS111,      // (a, b, c) and all its permutations: 6 points
    kRot3,      // (a, b, c), (b, c, a), (c, a, b): 3 points (rotations only, no mirrors)
};

struct Orbit {
    OrbitKind kind;
    double a, b, c;  // barycentric generator (unused components 0)
    double w;        // weight of each point of the orbit
};

constexpr Orbit centroid(double w) {
    return {OrbitKind::kCentroid, 0.0, 0.0, 0.0, w};
}
constexpr Orbit s21(double a, double b, double w) {
    return {OrbitKind::kS21, a, b, b, w};
}
constexpr Orbit s111(double a, double b, double c, double w) {
    return {OrbitKind::kS111, a, b, c, w};
}
// Gatermann's generators are given by two barycentrics; the third is 1 − a − b.
constexpr Orbit rot3(double a, double b, double w) {
    return {OrbitKind::kRot3, a, b, 1.0 - a - b, w};
}

void expand_orbit(const Orbit& o, std::vector<QuadraturePoint>& out) {
    const double a = o.a, b = o.b, c = o.c, w = o.w;
    switch (o.kind) {
        case OrbitKind::kCentroid:
            out.push_back({{1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0}, w});
            break;
        case OrbitKind::kS21:
            out.push_back({{a, b, b}, w});
            out.push_back({{b, a, b}, w});
            out.push_back({{b, b, a}, w});
            break;
        case OrbitKind::kS111:
            out.push_back({{a, b, c}, w});
            out.push_back({{a, c, b}, w});
            out.push_back({{b, a, c}, w});
            out.push_back({{b, c, a}, w});
            out.push_back({{c, a, b}, w});
            out.push_back({{c, b, a}, w});
            break;
        case OrbitKind::kRot3:
            out.push_back({{a, b, c}, w});
            out.push_back({{b, c, a}, w});
            out.push_back({{c, a, b}, w});
            break;
    }
}

// ---------------------------------------------------------------------------------------
// Dunavant's rules that qualify, as orbit generators and per-point weights.
// Numbers: [Dun85, Table I], to the 15 decimals printed there, as reproduced in
// J. Burkardt's TRIANGLE_DUNAVANT_RULE tables (2006). Dunavant's centroid
// 0.333333333333333 is entered as the exact 1/3 (the kCentroid orbit). His weights
// sum to 1 to the printed digits; they are not rescaled.

// [Dun85] degree 1, 1 point.
constexpr Orbit kDunavant1[] = {
    centroid(1.000000000000000),
};

// [Dun85] degree 2, 3 points.
constexpr Orbit kDunavant2[] = {
    s21(0.666666666666667, 0.166666666666667, 0.333333333333333),
};

// [Dun85] degree 4, 6 points.
constexpr Orbit kDunavant4[] = {
    s21(0.108103018168070, 0.445948490915965, 0.223381589678011),
    s21(0.816847572980459, 0.091576213509771, 0.109951743655322),
};

// [Dun85] degree 5, 7 points.
constexpr Orbit kDunavant5[] = {
    centroid(0.225000000000000),
    s21(0.059715871789770, 0.470142064105115, 0.132394152788506),
    s21(0.797426985353087, 0.101286507323456, 0.125939180544827),
};

// [Dun85] degree 6, 12 points.
constexpr Orbit kDunavant6[] = {
    s21(0.501426509658179, 0.249286745170910, 0.116786275726379),
    s21(0.873821971016996, 0.063089014491502, 0.050844906370207),
    s111(0.053145049844817, 0.310352451033784, 0.636502499121399, 0.082851075618374),
};

// [Dun85] degree 8, 16 points.
constexpr Orbit kDunavant8[] = {
    centroid(0.144315607677787),
    s21(0.081414823414554, 0.459292588292723, 0.095091634267285),
    s21(0.658861384496480, 0.170569307751760, 0.103217370534718),
    s21(0.898905543365938, 0.050547228317031, 0.032458497623198),
    s111(0.008394777409958, 0.263112829634638, 0.728492392955404, 0.027230314174435),
};

// [Dun85] degree 9, 19 points.
constexpr Orbit kDunavant9[] = {
    centroid(0.097135796282799),
    s21(0.020634961602525, 0.489682519198738, 0.031334700227139),
    s21(0.125820817014127, 0.437089591492937, 0.077827541004774),
    s21(0.623592928761935, 0.188203535619033, 0.079647738927210),
    s21(0.910540973211095, 0.044729513394453, 0.025577675658698),
    s111(0.036838412054736, 0.221962989160766, 0.741198598784498, 0.043283539377289),
};

// [Dun85] degree 10, 25 points.
constexpr Orbit kDunavant10[] = {
    centroid(0.090817990382754),
    s21(0.028844733232685, 0.485577633383657, 0.036725957756467),
    s21(0.781036849029926, 0.109481575485037, 0.045321059435528),
    s111(0.141707219414880, 0.307939838764121, 0.550352941820999, 0.072757916845420),
    s111(0.025003534762686, 0.246672560639903, 0.728323904597411, 0.028327242531057),
    s111(0.009540815400299, 0.066803251012200, 0.923655933587500, 0.009421666963733),
};

// [Dun85] degree 12, 33 points.
constexpr Orbit kDunavant12[] = {
    s21(0.023565220452390, 0.488217389773805, 0.025731066440455),
    s21(0.120551215411079, 0.439724392294460, 0.043692544538038),
    s21(0.457579229975768, 0.271210385012116, 0.062858224217885),
    s21(0.744847708916828, 0.127576145541586, 0.034796112930709),
    s21(0.957365299093579, 0.021317350453210, 0.006166261051559),
    s111(0.115343494534698, 0.275713269685514, 0.608943235779788, 0.040371557766381),
    s111(0.022838332222257, 0.281325580989940, 0.695836086787803, 0.022356773202303),
    s111(0.025734050548330, 0.116251915907597, 0.858014033544073, 0.017316231108659),
};

// [Dun85] degree 13, 37 points.
constexpr Orbit kDunavant13[] = {
    centroid(0.052520923400802),
    s21(0.009903630120591, 0.495048184939705, 0.011280145209330),
    s21(0.062566729780852, 0.468716635109574, 0.031423518362454),
    s21(0.170957326397447, 0.414521336801277, 0.047072502504194),
    s21(0.541200855914337, 0.229399572042831, 0.047363586536355),
    s21(0.771151009607340, 0.114424495196330, 0.031167529045794),
    s21(0.950377217273082, 0.024811391363459, 0.007975771465074),
    s111(0.094853828379579, 0.268794997058761, 0.636351174561660, 0.036848402728732),
    s111(0.018100773278807, 0.291730066734288, 0.690169159986905, 0.017401463303822),
    s111(0.022233076674090, 0.126357385491669, 0.851409537834241, 0.015521786839045),
};

// [Dun85] degree 14, 42 points.
constexpr Orbit kDunavant14[] = {
    s21(0.022072179275643, 0.488963910362179, 0.021883581369429),
    s21(0.164710561319092, 0.417644719340454, 0.032788353544125),
    s21(0.453044943382323, 0.273477528308839, 0.051774104507292),
    s21(0.645588935174913, 0.177205532412543, 0.042162588736993),
    s21(0.876400233818255, 0.061799883090873, 0.014433699669777),
    s21(0.961218077502598, 0.019390961248701, 0.004923403602400),
    s111(0.057124757403648, 0.172266687821356, 0.770608554774996, 0.024665753212564),
    s111(0.092916249356972, 0.336861459796345, 0.570222290846683, 0.038571510787061),
    s111(0.014646950055654, 0.298372882136258, 0.686980167808088, 0.014436308113534),
    s111(0.001268330932872, 0.118974497696957, 0.879757171370171, 0.005010228838501),
};

// [Dun85] degree 17, 61 points.
constexpr Orbit kDunavant17[] = {
    centroid(0.033437199290803),
    s21(0.005658918886452, 0.497170540556774, 0.005093415440507),
    s21(0.035647354750751, 0.482176322624625, 0.014670864527638),
    s21(0.099520061958437, 0.450239969020782, 0.024350878353672),
    s21(0.199467521245206, 0.400266239377397, 0.031107550868969),
    s21(0.495717464058095, 0.252141267970953, 0.031257111218620),
    s21(0.675905990683077, 0.162047004658461, 0.024815654339665),
    s21(0.848248235478508, 0.075875882260746, 0.014056073070557),
    s21(0.968690546064356, 0.015654726967822, 0.003194676173779),
    s111(0.010186928826919, 0.334319867363658, 0.655493203809423, 0.008119655318993),
    s111(0.135440871671036, 0.292221537796944, 0.572337590532020, 0.026805742283163),
    s111(0.054423924290583, 0.319574885423190, 0.626001190286228, 0.018459993210822),
    s111(0.012868560833637, 0.190704224192292, 0.796427214974071, 0.008476868534328),
    s111(0.067165782413524, 0.180483211648746, 0.752351005937729, 0.018292796770025),
    s111(0.014663182224828, 0.080711313679564, 0.904625504095608, 0.006665632004165),
};

// [Dun85] degree 19, 73 points.
constexpr Orbit kDunavant19[] = {
    centroid(0.032906331388919),
    s21(0.020780025853987, 0.489609987073006, 0.010330731891272),
    s21(0.090926214604215, 0.454536892697893, 0.022387247263016),
    s21(0.197166638701138, 0.401416680649431, 0.030266125869468),
    s21(0.488896691193805, 0.255551654403098, 0.030490967802198),
    s21(0.645844115695741, 0.177077942152130, 0.024159212741641),
    s21(0.779877893544096, 0.110061053227952, 0.016050803586801),
    s21(0.888942751496321, 0.055528624251840, 0.008084580261784),
    s21(0.974756272445543, 0.012621863777229, 0.002079362027485),
    s111(0.003611417848412, 0.395754787356943, 0.600633794794645, 0.003884876904981),
    s111(0.134466754530780, 0.307929983880436, 0.557603261588784, 0.025574160612022),
    s111(0.014446025776115, 0.264566948406520, 0.720987025817365, 0.008880903573338),
    s111(0.046933578838178, 0.358539352205951, 0.594527068955871, 0.016124546761731),
    s111(0.002861120350567, 0.157807405968595, 0.839331473680839, 0.002491941817491),
    s111(0.223861424097916, 0.075050596975911, 0.701087978926173, 0.018242840118951),
    s111(0.034647074816760, 0.142421601113383, 0.822931324069857, 0.010258563736199),
    s111(0.010161119296278, 0.065494628082938, 0.924344252620784, 0.003799928855302),
};

// [Gat88] degree 7, 12 points, invariant under the rotations of the triangle (not its
// reflections); numbers as reproduced, to 16 digits, in quadpy (N. Schlömer). The
// weights are those for the reference triangle of area 1/2 (they sum to 1/2); they are
// doubled (exactly, in binary) when the rule is built, so that they sum to 1 here.
constexpr double kGatermannWeightScale = 2.0;
constexpr Orbit kGatermann7[] = {
    rot3(0.6238226509439084e-01, 0.6751786707392436e-01, 0.2651702815743450e-01),
    rot3(0.5522545665692000e-01, 0.3215024938520156e+00, 0.4388140871444811e-01),
    rot3(0.3432430294509488e-01, 0.6609491961867980e+00, 0.2877504278497528e-01),
    rot3(0.5158423343536001e+00, 0.2777161669764050e+00, 0.6749318700980879e-01),
};

TriangleRule rule_from_orbits(int requested, int degree, std::string source,
                              std::span<const Orbit> orbits, double weight_scale = 1.0) {
    TriangleRule rule{requested, degree, std::move(source), {}};
    for (const Orbit& o : orbits) {
        Orbit scaled = o;
        scaled.w *= weight_scale;
        expand_orbit(scaled, rule.points);
    }
    return rule;
}

// ---------------------------------------------------------------------------------------
// Gauss–Jacobi rules on [−1, 1] for the weight (1 − x)^α (1 + x)^β, computed in long
// double: nodes by Newton's method on the three-term recurrence, weights by the
// Christoffel numbers [Sze75, §15.3]. α = β = 0 is Gauss–Legendre.

struct Gauss1d {
    std::vector<long double> x;
    std::vector<long double> w;
};

struct JacobiValue {
    long double p;   // P_n^{(α,β)}(x)
    long double dp;  // d/dx P_n^{(α,β)}(x)
};

JacobiValue jacobi(int n, long double alpha, long double beta, long double x) {
    if (n == 0)
        return {1.0L, 0.0L};
    const long double ab = alpha + beta;
    long double p_prev = 1.0L;                                  // P_0
    long double p = ((ab + 2.0L) * x + (alpha - beta)) / 2.0L;  // P_1
    // [Sze75, (4.5.1)], with c = 2k + α + β:
    //   2k (k+α+β) (c−2) P_k = (c−1) [c (c−2) x + α² − β²] P_{k−1}
    //                          − 2 (k+α−1) (k+β−1) c P_{k−2}
    for (int k = 2; k <= n; ++k) {
        const long double kk = static_cast<long double>(k);
        const long double c = 2.0L * kk + ab;
        const long double next =
            ((c - 1.0L) * (c * (c - 2.0L) * x + alpha * alpha - beta * beta) * p -
             2.0L * (kk + alpha - 1.0L) * (kk + beta - 1.0L) * c * p_prev) /
            (2.0L * kk * (kk + ab) * (c - 2.0L));
        p_prev = p;
        p = next;
    }
    // [Sze75, (4.5.7)], with c = 2n + α + β:
    //   c (1 − x²) P_n' = n [(α − β) − c x] P_n + 2 (n+α) (n+β) P_{n−1}
    const long double nn = static_cast<long double>(n);
    const long double c = 2.0L * nn + ab;
    const long double dp =
        (nn * ((alpha - beta) - c * x) * p + 2.0L * (nn + alpha) * (nn + beta) * p_prev) /
        (c * (1.0L - x * x));
    return {p, dp};
}

Gauss1d gauss_jacobi(int n, long double alpha, long double beta) {
    FEMRAD_CHECK_GE(n, 1);
    Gauss1d g;
    // Bracket the n simple roots of P_n, all in (−1, 1), on a grid fine enough to
    // separate them (their spacing is ≳ 1/n² near ±1); the odd cell count keeps x = 0
    // (a root for odd n when α = β) off the grid.
    const int cells = 40 * n * n + 1;
    const auto grid = [&](int i) {
        return -1.0L +
               2.0L * static_cast<long double>(i) / static_cast<long double>(cells);
    };
    long double lo = grid(1);
    long double f_lo = jacobi(n, alpha, beta, lo).p;
    for (int i = 2; i < cells; ++i) {
        const long double hi = grid(i);
        const long double f_hi = jacobi(n, alpha, beta, hi).p;
        if ((f_lo < 0.0L) != (f_hi < 0.0L)) {
            // Newton's method, kept inside the bracket by bisection.
            long double a = lo, b = hi, fa = f_lo;
            long double x = 0.5L * (a + b);
            for (int it = 0; it < 200; ++it) {
                const JacobiValue v = jacobi(n, alpha, beta, x);
                if (v.p == 0.0L)
                    break;
                if ((v.p < 0.0L) == (fa < 0.0L)) {
                    a = x;
                    fa = v.p;
                } else {
                    b = x;
                }
                long double next = x - v.p / v.dp;
                if (!(next > a && next < b))
                    next = 0.5L * (a + b);
                const long double step = std::fabs(next - x);
                x = next;
                if (step <= 4.0L * std::numeric_limits<long double>::epsilon())
                    break;
            }
            g.x.push_back(x);
        }
        lo = hi;
        f_lo = f_hi;
    }
    FEMRAD_CHECK_EQ(static_cast<int>(g.x.size()), n);
    // [Sze75, §15.3] w_i = 2^{α+β+1} Γ(n+α+1) Γ(n+β+1) / (Γ(n+α+β+1) n!) /
    //                         ((1 − x_i²) P_n'(x_i)²)
    const long double nn = static_cast<long double>(n);
    const long double scale =
        std::exp((alpha + beta + 1.0L) * std::log(2.0L) + std::lgamma(nn + alpha + 1.0L) +
                 std::lgamma(nn + beta + 1.0L) - std::lgamma(nn + alpha + beta + 1.0L) -
                 std::lgamma(nn + 1.0L));
    for (const long double x : g.x) {
        const long double dp = jacobi(n, alpha, beta, x).dp;
        g.w.push_back(scale / ((1.0L - x * x) * dp * dp));
    }
    return g;
}

// Stroud's conical product [Str71, §2.7]: the square (s, t) ∈ (0, 1)² maps onto the
// triangle by L2 = s, L3 = (1 − s) t, L1 = (1 − s)(1 − t), with Jacobian (1 − s) times
// the triangle's area ratio 2. An n-point Gauss–Jacobi(α = 1, β = 0) rule in s (the
// Jacobian is its weight function) times an n-point Gauss–Legendre rule in t integrates
// L2^a L3^b L1^c exactly when a + b + c ≤ 2n − 1, so the rule has degree 2n − 1 and n²
// points, all interior (Gauss nodes lie strictly inside their interval) with positive
// weights. Not symmetric under the triangle's permutations.
TriangleRule conical_product_rule(int requested, int n) {
    const Gauss1d gs = gauss_jacobi(n, 1.0L, 0.0L);  // weight (1 − x) on [−1, 1]
    const Gauss1d gt = gauss_jacobi(n, 0.0L, 0.0L);  // Gauss–Legendre
    TriangleRule rule{requested,
                      2 * n - 1,
                      "Stroud conical product, Gauss-Jacobi(1,0) x Gauss-Legendre, " +
                          std::to_string(n) + "x" + std::to_string(n) + ", degree " +
                          std::to_string(2 * n - 1),
                      {}};
    for (std::size_t i = 0; i < gs.x.size(); ++i) {
        const long double s = 0.5L * (1.0L + gs.x[i]);
        for (std::size_t j = 0; j < gt.x.size(); ++j) {
            const long double t = 0.5L * (1.0L + gt.x[j]);
            // Both 1-D rules' weights sum to 2 (∫(1−x)dx = ∫dx = 2 on [−1, 1]).
            const long double w = gs.w[i] * gt.w[j] / 4.0L;
            rule.points.push_back(
                {{static_cast<double>((1.0L - s) * (1.0L - t)), static_cast<double>(s),
                  static_cast<double>((1.0L - s) * t)},
                 static_cast<double>(w)});
        }
    }
    return rule;
}

// ---------------------------------------------------------------------------------------

// Dunavant's rules that qualify, by degree.
struct DunavantRule {
    int degree;
    std::span<const Orbit> orbits;
};
constexpr DunavantRule kDunavantRules[] = {
    {1, kDunavant1},   {2, kDunavant2},   {4, kDunavant4},   {5, kDunavant5},
    {6, kDunavant6},   {8, kDunavant8},   {9, kDunavant9},   {10, kDunavant10},
    {12, kDunavant12}, {13, kDunavant13}, {14, kDunavant14}, {17, kDunavant17},
    {19, kDunavant19},
};

// The degree of the Dunavant rule that serves each requested degree 1..20 (0: none).
// His own rule where it qualifies; else his next rule that does: 3 → 4 (his degree-3
// rule has a negative weight), 11 → 12, 15 and 16 → 17 (points outside the triangle),
// 18 → 19 (a negative weight and a point outside).
constexpr int kDunavantDegreeFor[] = {1,  2,  4,  4,  5,  6,  0,  8,  9,  10,
                                      12, 12, 13, 14, 17, 17, 17, 19, 19, 0};

TriangleRule build_rule(int d) {
    if (d == 7) {
        // Dunavant's degree-7 rule has a negative centroid weight; Gatermann's positive
        // interior rule of degree 7 has 12 points against the 16 of Dunavant's degree 8.
        return rule_from_orbits(d, 7, "Gatermann 1988, degree 7", kGatermann7,
                                kGatermannWeightScale);
    }
    if (d == 20) {
        // Dunavant's degree-20 rule has a negative weight and points outside, and he has
        // none of higher degree: an 11 × 11 conical product, degree 21.
        return conical_product_rule(d, 11);
    }
    const int degree = kDunavantDegreeFor[d - 1];
    for (const DunavantRule& r : kDunavantRules) {
        if (r.degree == degree) {
            return rule_from_orbits(
                d, degree, "Dunavant 1985, degree " + std::to_string(degree), r.orbits);
        }
    }
    throw InternalError("quadrature: no rule for degree " + std::to_string(d));
}

}  // namespace

const TriangleRule& triangle_rule(int degree) {
    // check_parameters (femrad/job.hpp) refuses a job's bad precision.
    FEMRAD_CHECK(degree >= kMinQuadratureDegree && degree <= kMaxQuadratureDegree);
    // Built once, on first use; C++11 guarantees the initialisation is thread-safe.
    static const std::vector<TriangleRule> rules = [] {
        std::vector<TriangleRule> r;
        for (int d = kMinQuadratureDegree; d <= kMaxQuadratureDegree; ++d) {
            r.push_back(build_rule(d));
        }
        return r;
    }();
    return rules[static_cast<std::size_t>(degree - kMinQuadratureDegree)];
}

int triangle_rule_size(int degree) {
    return static_cast<int>(triangle_rule(degree).points.size());
}

}  // namespace femrad
