// femrad — Lagrange triangle elements of degree 0..3.
// Troutman & Max 1993, §2 (basis functions) and §4.2 (reference constants V and M);
// the element constants are restated in
// docs/equations.md, "Lagrange triangle elements".
//
// Every shape function is written in the product form
//   N_(i,j,l)(L) = P_i(L1) · P_j(L2) · P_l(L3),   P_m(t) = Π_{a<m} (p t − a) / (a + 1),
// which is the classic Lagrange polynomial of node (i, j, l)/p: it is 1 there and 0 at
// every other lattice node (docs/equations.md, "Shape functions", writes them out).
#include <femrad/basis.hpp>

#include <femrad/error.hpp>

#include <array>
#include <cstdint>
#include <numeric>
#include <vector>

namespace femrad {
namespace {

using Index = std::array<int, 3>;

// Local node order: vertices, edge nodes, interior (docs/equations.md, "Mass matrices").
constexpr std::array<Index, 1> kLattice0{{{0, 0, 0}}};
constexpr std::array<Index, 3> kLattice1{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
constexpr std::array<Index, 6> kLattice2{
    {{2, 0, 0}, {0, 2, 0}, {0, 0, 2}, {1, 1, 0}, {1, 0, 1}, {0, 1, 1}}};
constexpr std::array<Index, 10> kLattice3{{{3, 0, 0},
                                           {0, 3, 0},
                                           {0, 0, 3},
                                           {2, 1, 0},
                                           {2, 0, 1},
                                           {1, 2, 0},
                                           {1, 0, 2},
                                           {0, 2, 1},
                                           {0, 1, 2},
                                           {1, 1, 1}}};

// check_parameters (femrad/job.hpp) refuses a job's bad degree.
void check_degree(int p) {
    FEMRAD_CHECK(p >= 0 && p <= kMaxDegree);
}

// P_m(t) and its derivative for m = 0..p.
void univariate(int p, double t, std::array<double, kMaxDegree + 1>& P,
                std::array<double, kMaxDegree + 1>& dP) {
    P[0] = 1.0;
    dP[0] = 0.0;
    for (int m = 1; m <= p; ++m) {
        // P_m = P_{m-1} · (p t − (m−1)) / m
        const double f = (p * t - (m - 1)) / m;
        const double df = static_cast<double>(p) / m;
        P[m] = P[m - 1] * f;
        dP[m] = dP[m - 1] * f + P[m - 1] * df;
    }
}

// Exact rational arithmetic for the reference constants.
struct Rational {
    std::int64_t num = 0;
    std::int64_t den = 1;

    static Rational make(std::int64_t n, std::int64_t d) {
        if (d < 0) {
            n = -n;
            d = -d;
        }
        const std::int64_t g = std::gcd(n < 0 ? -n : n, d);
        return g > 1 ? Rational{n / g, d / g} : Rational{n, d};
    }
    friend Rational operator+(Rational a, Rational b) {
        const std::int64_t g = std::gcd(a.den, b.den);
        return make(a.num * (b.den / g) + b.num * (a.den / g), a.den / g * b.den);
    }
    friend Rational operator*(Rational a, Rational b) {
        const Rational x = make(a.num, b.den);
        const Rational y = make(b.num, a.den);
        return make(x.num * y.num, x.den * y.den);
    }
    double value() const { return static_cast<double>(num) / static_cast<double>(den); }
};

using Poly = std::vector<Rational>;  // coefficients of t^0, t^1, ...

Poly univariate_poly(int p, int m) {
    Poly P{Rational{1, 1}};
    for (int a = 0; a < m; ++a) {
        // multiply by (p t − a) / (a + 1)
        Poly next(P.size() + 1);
        for (size_t k = 0; k < P.size(); ++k) {
            next[k] = next[k] + P[k] * Rational::make(-a, a + 1);
            next[k + 1] = next[k + 1] + P[k] * Rational::make(p, a + 1);
        }
        P = std::move(next);
    }
    return P;
}

Poly multiply(const Poly& a, const Poly& b) {
    Poly c(a.size() + b.size() - 1);
    for (size_t i = 0; i < a.size(); ++i)
        for (size_t j = 0; j < b.size(); ++j)
            c[i + j] = c[i + j] + a[i] * b[j];
    return c;
}

std::int64_t factorial(int n) {
    std::int64_t f = 1;
    for (int k = 2; k <= n; ++k)
        f *= k;
    return f;
}

// (1/A) ∫_T L1^a L2^b L3^c dA = 2 a! b! c! / (a+b+c+2)!
// [docs/equations.md, "Exact integration rule"]
Rational monomial_integral(int a, int b, int c) {
    return Rational::make(2 * factorial(a) * factorial(b) * factorial(c),
                          factorial(a + b + c + 2));
}

// (1/A) ∫ f1(L1) f2(L2) f3(L3) dA for univariate polynomials f1, f2, f3.
Rational separable_integral(const Poly& f1, const Poly& f2, const Poly& f3) {
    Rational sum;
    for (size_t a = 0; a < f1.size(); ++a)
        for (size_t b = 0; b < f2.size(); ++b)
            for (size_t c = 0; c < f3.size(); ++c)
                sum =
                    sum + f1[a] * f2[b] * f3[c] *
                              monomial_integral(static_cast<int>(a), static_cast<int>(b),
                                                static_cast<int>(c));
    return sum;
}

struct ReferenceConstants {
    std::vector<double> V;
    std::vector<double> M;
    std::vector<double> C;  // shape_monomial_coefficients
};

// Bivariate polynomial in (ξ, η), coefficient [a][b] of ξ^a η^b.
using Poly2 = std::array<std::array<Rational, kMaxDegree + 1>, kMaxDegree + 1>;

// The coefficients of N_(i,j,l) = P_i(1 − ξ − η) P_j(ξ) P_l(η).
Poly2 monomial_expansion(const Poly& Pi, const Poly& Pj, const Poly& Pl) {
    // P_i(1 − ξ − η) = Σ_m c_m (1 − ξ − η)^m, expanded by the trinomial theorem.
    Poly2 first{};
    for (size_t m = 0; m < Pi.size(); ++m) {
        const int mm = static_cast<int>(m);
        for (int a = 0; a <= mm; ++a)
            for (int b = 0; a + b <= mm; ++b) {
                // m! / (a! b! (m−a−b)!) (−ξ)^a (−η)^b
                const std::int64_t multinomial =
                    factorial(mm) / (factorial(a) * factorial(b) * factorial(mm - a - b));
                const std::int64_t sign = (a + b) % 2 == 0 ? 1 : -1;
                first[a][b] = first[a][b] + Pi[m] * Rational::make(sign * multinomial, 1);
            }
    }
    Poly2 out{};
    for (int a = 0; a <= kMaxDegree; ++a)
        for (int b = 0; b <= kMaxDegree; ++b) {
            if (first[a][b].num == 0)
                continue;
            for (size_t x = 0; x < Pj.size(); ++x)
                for (size_t y = 0; y < Pl.size(); ++y)
                    if (a + x <= kMaxDegree && b + y <= kMaxDegree)
                        out[a + x][b + y] =
                            out[a + x][b + y] + first[a][b] * Pj[x] * Pl[y];
        }
    return out;
}

ReferenceConstants compute_reference_constants(int p) {
    const auto nodes = lattice(p);
    const int n = static_cast<int>(nodes.size());
    std::vector<Poly> P(p + 1);
    for (int m = 0; m <= p; ++m)
        P[m] = univariate_poly(p, m);
    ReferenceConstants rc;
    rc.V.resize(n);
    rc.M.resize(static_cast<size_t>(n) * n);
    rc.C.resize(static_cast<size_t>(n) * n);
    for (int k = 0; k < n; ++k) {
        const Index& a = nodes[k];
        const Poly2 c = monomial_expansion(P[a[0]], P[a[1]], P[a[2]]);
        int m = 0;
        for (int x = 0; x <= p; ++x)
            for (int y = 0; x + y <= p; ++y)
                rc.C[static_cast<size_t>(k) * n + m++] = c[x][y].value();
        // [TM93, §4.2] V_k = ∫ N_k dA / A
        rc.V[k] = separable_integral(P[a[0]], P[a[1]], P[a[2]]).value();
        for (int l = 0; l < n; ++l) {
            const Index& b = nodes[l];
            // [TM93, EQ 8] M_kl = ∫ N_k N_l dA / A
            rc.M[static_cast<size_t>(k) * n + l] =
                separable_integral(multiply(P[a[0]], P[b[0]]), multiply(P[a[1]], P[b[1]]),
                                   multiply(P[a[2]], P[b[2]]))
                    .value();
        }
    }
    return rc;
}

const ReferenceConstants& reference_constants(int p) {
    check_degree(p);
    static const std::array<ReferenceConstants, kMaxDegree + 1> table = [] {
        std::array<ReferenceConstants, kMaxDegree + 1> t;
        for (int q = 0; q <= kMaxDegree; ++q)
            t[q] = compute_reference_constants(q);
        return t;
    }();
    return table[p];
}

}  // namespace

std::span<const std::array<int, 3>> lattice(int p) {
    check_degree(p);
    switch (p) {
        case 0:
            return kLattice0;
        case 1:
            return kLattice1;
        case 2:
            return kLattice2;
        default:
            return kLattice3;
    }
}

std::array<double, 3> node_barycentric(int p, int k) {
    const auto nodes = lattice(p);
    FEMRAD_CHECK(k >= 0 && k < static_cast<int>(nodes.size()));
    if (p == 0)
        return {1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0};
    return {static_cast<double>(nodes[k][0]) / p, static_cast<double>(nodes[k][1]) / p,
            static_cast<double>(nodes[k][2]) / p};
}

void shape_functions(int p, const std::array<double, 3>& L, std::span<double> N) {
    const auto nodes = lattice(p);
    FEMRAD_CHECK_GE(N.size(), nodes.size());
    std::array<std::array<double, kMaxDegree + 1>, 3> P, dP;
    for (int c = 0; c < 3; ++c)
        univariate(p, L[c], P[c], dP[c]);
    for (size_t k = 0; k < nodes.size(); ++k)
        N[k] = P[0][nodes[k][0]] * P[1][nodes[k][1]] * P[2][nodes[k][2]];
}

void shape_gradients(int p, const std::array<double, 3>& L, std::span<double> dN_dxi,
                     std::span<double> dN_deta) {
    const auto nodes = lattice(p);
    FEMRAD_CHECK_GE(dN_dxi.size(), nodes.size());
    FEMRAD_CHECK_GE(dN_deta.size(), nodes.size());
    std::array<std::array<double, kMaxDegree + 1>, 3> P, dP;
    for (int c = 0; c < 3; ++c)
        univariate(p, L[c], P[c], dP[c]);
    for (size_t k = 0; k < nodes.size(); ++k) {
        const auto [i, j, l] = nodes[k];
        // Chain rule with L1 = 1 − ξ − η, L2 = ξ, L3 = η.
        const double d1 = dP[0][i] * P[1][j] * P[2][l];
        const double d2 = P[0][i] * dP[1][j] * P[2][l];
        const double d3 = P[0][i] * P[1][j] * dP[2][l];
        dN_dxi[k] = d2 - d1;
        dN_deta[k] = d3 - d1;
    }
}

std::span<const double> shape_monomial_coefficients(int p) {
    return reference_constants(p).C;
}

void monomials(int p, double xi, double eta, std::span<double> out) {
    FEMRAD_CHECK_GE(out.size(), static_cast<size_t>(nodes_per_element(p)));
    double xa = 1.0;
    int m = 0;
    for (int a = 0; a <= p; ++a) {
        double yb = xa;
        for (int b = 0; a + b <= p; ++b) {
            out[m++] = yb;
            yb *= eta;
        }
        xa *= xi;
    }
}

std::span<const double> reference_V(int p) {
    return reference_constants(p).V;
}
std::span<const double> reference_M(int p) {
    return reference_constants(p).M;
}

}  // namespace femrad
