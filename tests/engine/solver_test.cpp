// Tests of the solvers for (A − diag(ρ) F) x = b [TM93, EQ 5] on small hand-built
// systems: closed "furnaces" (form-factor rows summing to 1, so x = b / (1 − ρ) exactly
// for uniform b and ρ, docs/equations.md, "Closed scenes"), the quadratic Galerkin mass
// matrix of docs/equations.md, "Mass matrices", and systems that cannot converge.
#include <femrad/error.hpp>
#include <femrad/names.hpp>
#include <femrad/solver.hpp>

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace femrad {
namespace {

const std::vector<SolverKind> kAllKinds = {SolverKind::kAuto, SolverKind::kGaussSeidel,
                                           SolverKind::kMassIteration,
                                           SolverKind::kBiCGStab};

// SplitMix64 [SLF14] with fixed seeds: the same matrices on every platform (the
// distributions of <random> are implementation-defined). Values in (0, 1].
class SplitMix64 {
  public:
    explicit SplitMix64(std::uint64_t seed) : m_state(seed) {}
    double next() {
        std::uint64_t z = (m_state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        z ^= z >> 31;
        return static_cast<double>((z >> 11) + 1) * 0x1.0p-53;
    }

  private:
    std::uint64_t m_state;
};

CsrMatrix csr_from_dense(const Eigen::MatrixXd& M) {
    CsrMatrix c;
    c.n = static_cast<int>(M.rows());
    c.row_start.push_back(0);
    for (int i = 0; i < c.n; ++i) {
        for (int j = 0; j < c.n; ++j)
            if (M(i, j) != 0.0) {
                c.col.push_back(j);
                c.val.push_back(M(i, j));
            }
        c.row_start.push_back(static_cast<std::int64_t>(c.col.size()));
    }
    return c;
}

Eigen::MatrixXd dense_from_csr(const CsrMatrix& c) {
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(c.n, c.n);
    for (int i = 0; i < c.n; ++i)
        for (std::int64_t k = c.row_start[i]; k < c.row_start[i + 1]; ++k)
            M(i, c.col[k]) = c.val[k];
    return M;
}

// Form factors of a closed scene without self-view: F_ii = 0, every other entry random
// positive, rows normalised to 1.
Eigen::MatrixXd dense_furnace(int n, std::uint64_t seed) {
    SplitMix64 rng(seed);
    Eigen::MatrixXd F = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j)
            if (j != i)
                F(i, j) = rng.next();
        F.row(i) /= F.row(i).sum();
    }
    return F;
}

// A closed ring of n patches, each seeing its 2·band nearest neighbours with weights
// u / d² (u random in (0, 1], d the distance along the ring), rows normalised to 1.
// Nearby patches couple strongly, as in a room, so the spectrum of F spreads over
// [−1, 1] instead of clustering at 0 as for dense random rows.
CsrMatrix ring_furnace(int n, int band, std::uint64_t seed) {
    SplitMix64 rng(seed);
    CsrMatrix F;
    F.n = n;
    F.row_start.push_back(0);
    for (int i = 0; i < n; ++i) {
        std::vector<std::pair<int, double>> row;
        double sum = 0.0;
        for (int d = -band; d <= band; ++d) {
            if (d == 0)
                continue;
            const double w = rng.next() / (d * d);
            row.emplace_back(((i + d) % n + n) % n, w);
            sum += w;
        }
        std::sort(row.begin(), row.end());
        for (const auto& [j, w] : row) {
            F.col.push_back(j);
            F.val.push_back(w / sum);
        }
        F.row_start.push_back(static_cast<std::int64_t>(F.col.size()));
    }
    return F;
}

// The quadratic element mass matrix of docs/equations.md, "Mass matrices" (order v1 v2
// v3 e12 e13 e23), in units of A/180.
const double kQuadraticMass[6][6] = {
    {6, -1, -1, 0, 0, -4},  {-1, 6, -1, 0, -4, 0},  {-1, -1, 6, -4, 0, 0},
    {0, 0, -4, 32, 16, 16}, {0, -4, 0, 16, 32, 16}, {-4, 0, 0, 16, 16, 32},
};

// M_ij = ∫ N_i N_j dA [TM93, EQ 8] for quadratic elements on an m × m grid of unit
// squares, each cut into two triangles of area 1/2; the (2m + 1)² nodes are the points
// of the half-integer lattice.
Eigen::MatrixXd quadratic_mass_matrix(int m) {
    const int side = 2 * m + 1;
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(side * side, side * side);
    auto node = [side](int x, int y) { return y * side + x; };
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < m; ++j) {
            const int corners[2][3][2] = {
                {{2 * i, 2 * j}, {2 * i + 2, 2 * j}, {2 * i + 2, 2 * j + 2}},
                {{2 * i, 2 * j}, {2 * i + 2, 2 * j + 2}, {2 * i, 2 * j + 2}}};
            for (const auto& t : corners) {
                auto mid = [&](int a, int b) {
                    return node((t[a][0] + t[b][0]) / 2, (t[a][1] + t[b][1]) / 2);
                };
                const int v[6] = {node(t[0][0], t[0][1]),
                                  node(t[1][0], t[1][1]),
                                  node(t[2][0], t[2][1]),
                                  mid(0, 1),
                                  mid(0, 2),
                                  mid(1, 2)};
                for (int a = 0; a < 6; ++a)
                    for (int b = 0; b < 6; ++b)
                        M(v[a], v[b]) += 0.5 * kQuadraticMass[a][b] / 180.0;
            }
        }
    return M;
}

// A row-stochastic P with zero diagonal and heavy-tailed weights u⁴.
Eigen::MatrixXd heavy_tailed_stochastic(int n, std::uint64_t seed) {
    SplitMix64 rng(seed);
    Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            const double u = rng.next();
            P(i, j) = i == j ? 0.0 : u * u * u * u;
        }
        P.row(i) /= P.row(i).sum();
    }
    return P;
}

double spectral_radius(const Eigen::MatrixXd& M) {
    return M.eigenvalues().cwiseAbs().maxCoeff();
}

// Spectral radius of the Gauss–Seidel iteration matrix −(L + D)⁻¹ U of S.
double gauss_seidel_spectral_radius(const Eigen::MatrixXd& S) {
    const Eigen::MatrixXd LD = S.triangularView<Eigen::Lower>();
    const Eigen::MatrixXd U = S - LD;
    return spectral_radius(LD.partialPivLu().solve(U));
}

struct Problem {
    CsrMatrix A;  // empty for collocation
    bool A_is_identity = true;
    CsrMatrix F;
    std::vector<double> rho;
    std::vector<double> b;
};

ChannelReport run(const Problem& p, SolverKind kind, double tolerance, int max_iterations,
                  std::vector<double>& x, const std::atomic<bool>* cancel = nullptr) {
    SolverOptions options;
    options.kind = kind;
    options.tolerance = tolerance;
    options.max_iterations = max_iterations;
    if (x.empty())
        x.assign(p.b.size(), 0.0);
    return solve_channel(p.A, p.A_is_identity, p.F, p.rho, p.b, x, options, cancel);
}

Problem collocation(CsrMatrix F, double rho, double emission = 1.0) {
    Problem p;
    const auto n = static_cast<std::size_t>(F.n);
    p.F = std::move(F);
    p.rho.assign(n, rho);
    p.b.assign(n, emission);
    return p;
}

// Galerkin-like: A the quadratic mass matrix, F = A P with P row-stochastic (then
// A⁻¹K = ρP, as for exact Galerkin form factors in a closed scene: Σ_j K_ij = ρ ∫ N_i),
// E uniform, b = A·1 [TM93, EQ 8].
Problem galerkin(const Eigen::MatrixXd& A, const Eigen::MatrixXd& F, double rho) {
    Problem p;
    p.A = csr_from_dense(A);
    p.A_is_identity = false;
    p.F = csr_from_dense(F);
    const auto n = static_cast<std::size_t>(A.rows());
    p.rho.assign(n, rho);
    const Eigen::VectorXd b = A * Eigen::VectorXd::Ones(A.rows());
    p.b.assign(b.data(), b.data() + b.size());
    return p;
}

// The answer by a dense LU with full pivoting.
Eigen::VectorXd dense_solution(const Problem& p) {
    const int n = p.F.n;
    const Eigen::MatrixXd A =
        p.A_is_identity ? Eigen::MatrixXd::Identity(n, n) : dense_from_csr(p.A);
    const Eigen::VectorXd rho = Eigen::Map<const Eigen::VectorXd>(p.rho.data(), n);
    const Eigen::MatrixXd S = A - rho.asDiagonal() * dense_from_csr(p.F);
    return S.fullPivLu().solve(Eigen::Map<const Eigen::VectorXd>(p.b.data(), n));
}

double max_relative_error(const std::vector<double>& x,
                          const Eigen::VectorXd& reference) {
    const double scale = reference.cwiseAbs().maxCoeff();
    double worst = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i)
        worst = std::max(worst, std::abs(x[i] - reference[static_cast<Eigen::Index>(i)]));
    return worst / scale;
}

std::string attempts_of(const ChannelReport& r) {
    std::string s;
    for (const auto& a : r.attempts)
        s += "\n  " + a;
    return s;
}

// The rounding floor of the relative residual is about ε ‖S‖ ‖x‖ / ‖b‖ ≈ 2.2e-16 · 2 /
// (1 − ρ) for a furnace (4.4e-13 at ρ = 0.999): a tolerance of 1e-13 is out of reach
// there, 1e-12 is not.
double furnace_tolerance(double rho) {
    return rho > 0.995 ? 1e-12 : 1e-13;
}

TEST(Solver, ToString) {
    EXPECT_EQ(to_string(SolverKind::kAuto), "auto");
    EXPECT_EQ(to_string(SolverKind::kGaussSeidel), "gauss-seidel");
    EXPECT_EQ(to_string(SolverKind::kMassIteration), "mass-iteration");
    EXPECT_EQ(to_string(SolverKind::kBiCGStab), "bicgstab");
}

// Closed scene, uniform E and ρ: B = E / (1 − ρ) (docs/equations.md, "Closed scenes").
TEST(Solver, FurnaceHalfReflectanceGivesTwo) {
    const Problem p = collocation(csr_from_dense(dense_furnace(50, 1)), 0.5);
    for (SolverKind kind : kAllKinds) {
        std::vector<double> x;
        const ChannelReport r = run(p, kind, 1e-12, 10000, x);
        EXPECT_TRUE(r.converged) << to_string(kind) << ": " << r.reason << attempts_of(r);
        EXPECT_LE(r.residual, 1e-12) << to_string(kind);
        for (double xi : x)
            EXPECT_NEAR(xi, 2.0, 2.0 * 1e-10) << to_string(kind);
    }
}

// Every kind on the ring furnace for ρ up to 0.999: x = 1 / (1 − ρ) to 1e-9. Stationary
// iterations need O(1 / (1 − ρ)) iterations; for this b (an eigenvector of S) BiCGSTAB
// needs one.
TEST(Solver, FurnaceEveryKindEveryReflectance) {
    const int n = 1000;
    const CsrMatrix F = ring_furnace(n, 4, 1);
    std::ostringstream table;
    table << "ring furnace n = " << n << ", 8 neighbours, b = 1, x0 = 0\n"
          << "   rho   tolerance          auto (solver)  gauss-seidel  mass-iteration"
          << "  bicgstab\n";
    std::vector<int> gs_iterations;
    for (double rho : {0.0, 0.5, 0.9, 0.99, 0.999}) {
        const Problem p = collocation(F, rho);
        const double tolerance = furnace_tolerance(rho);
        table << std::setw(6) << rho << std::setw(12) << tolerance;
        for (SolverKind kind : kAllKinds) {
            // The default cap for kAuto (it switches solvers); a large one for the
            // others.
            const int cap = kind == SolverKind::kAuto ? 10000 : 1000000;
            std::vector<double> x;
            const ChannelReport r = run(p, kind, tolerance, cap, x);
            EXPECT_TRUE(r.converged) << "rho=" << rho << " " << to_string(kind) << ": "
                                     << r.reason << attempts_of(r);
            const double expected = 1.0 / (1.0 - rho);
            for (double xi : x)
                EXPECT_NEAR(xi, expected, 1e-9 * expected)
                    << "rho=" << rho << " " << to_string(kind);
            if (kind == SolverKind::kAuto)
                table << std::setw(22)
                      << std::to_string(r.iterations) + " (" + r.solver + ")";
            else
                table << std::setw(14) << r.iterations;
            if (kind == SolverKind::kGaussSeidel)
                gs_iterations.push_back(r.iterations);
            RecordProperty("furnace_" + to_string(kind) + "_rho_" + std::to_string(rho),
                           r.iterations);
        }
        table << "\n";
    }
    std::cout << table.str();
    // Gauss–Seidel iterations grow like 1 / (1 − ρ): ×10 per step from 0.9 on.
    for (std::size_t k = 3; k < gs_iterations.size(); ++k)
        EXPECT_GT(gs_iterations[k], 5 * gs_iterations[k - 1]) << "step " << k;
}

// A spot emitter (the first tenth of the ring) excites every mode of S: here BiCGSTAB's
// advantage is real, about 1 / √(1 − ρ) iterations against 1 / (1 − ρ). Reference:
// a dense LU solve.
TEST(Solver, SpotEmitterKrylovNeedsFarFewerIterations) {
    const int n = 400;
    const CsrMatrix F = ring_furnace(n, 4, 2);
    std::ostringstream table;
    table << "ring n = " << n << ", 8 neighbours, b = 1 on the first 40 patches, x0 = 0\n"
          << "   rho   tolerance          auto (solver)  gauss-seidel  mass-iteration"
          << "  bicgstab\n";
    for (double rho : {0.5, 0.9, 0.99, 0.999}) {
        Problem p = collocation(F, rho, 0.0);
        std::fill(p.b.begin(), p.b.begin() + n / 10, 1.0);
        const Eigen::VectorXd reference = dense_solution(p);
        const double tolerance = furnace_tolerance(rho);
        table << std::setw(6) << rho << std::setw(12) << tolerance;
        int gs = 0, krylov = 0;
        for (SolverKind kind : kAllKinds) {
            // The default cap for kAuto (it switches solvers); a large one for the
            // others.
            const int cap = kind == SolverKind::kAuto ? 10000 : 1000000;
            std::vector<double> x;
            const ChannelReport r = run(p, kind, tolerance, cap, x);
            EXPECT_TRUE(r.converged) << "rho=" << rho << " " << to_string(kind) << ": "
                                     << r.reason << attempts_of(r);
            EXPECT_LE(max_relative_error(x, reference), 1e-9)
                << "rho=" << rho << " " << to_string(kind);
            if (kind == SolverKind::kAuto)
                table << std::setw(22)
                      << std::to_string(r.iterations) + " (" + r.solver + ")";
            else
                table << std::setw(14) << r.iterations;
            if (kind == SolverKind::kGaussSeidel)
                gs = r.iterations;
            if (kind == SolverKind::kBiCGStab)
                krylov = r.iterations;
            RecordProperty("spot_" + to_string(kind) + "_rho_" + std::to_string(rho),
                           r.iterations);
        }
        table << "\n";
        if (rho >= 0.99) {
            EXPECT_LT(5 * krylov, gs) << "rho=" << rho;
        }
    }
    std::cout << table.str();
}

// Galerkin with the quadratic mass matrix, which is not diagonally dominant: Gauss–Seidel
// either converges or says it failed; kAuto always converges; all agree with a dense
// solve.
TEST(Solver, GalerkinQuadraticMassMatrixAgreesWithDenseSolve) {
    const Eigen::MatrixXd A = quadratic_mass_matrix(2);  // 25 nodes, 8 elements
    const int n = static_cast<int>(A.rows());
    // The premise: some row is not diagonally dominant (an edge node: 32 < 4 + 16 + 16
    // in units of A/180 on one element).
    bool dominant = true;
    for (int i = 0; i < n; ++i)
        dominant = dominant && A(i, i) >= A.row(i).cwiseAbs().sum() - std::abs(A(i, i));
    EXPECT_FALSE(dominant);

    const Eigen::MatrixXd P = heavy_tailed_stochastic(n, 7);
    // Two kinds of F: A P (A⁻¹K = ρP, the physical case) and entrywise positive rows
    // with the row sums of A.
    Eigen::MatrixXd positive = dense_furnace(n, 3);
    for (int i = 0; i < n; ++i)
        positive.row(i) *= A.row(i).sum();
    for (const auto& [name, F] :
         {std::pair<std::string, Eigen::MatrixXd>{"A P", A * P},
          std::pair<std::string, Eigen::MatrixXd>{"positive", positive}}) {
        for (double rho : {0.5, 0.9, 0.99}) {
            const Problem p = galerkin(A, F, rho);
            const Eigen::VectorXd reference = dense_solution(p);
            for (SolverKind kind : kAllKinds) {
                std::vector<double> x;
                const ChannelReport r = run(p, kind, 1e-12, 100000, x);
                const std::string what = "F = " + name + " rho=" + std::to_string(rho) +
                                         " " + to_string(kind) + ": " + r.reason +
                                         attempts_of(r);
                ASSERT_FALSE(r.attempts.empty()) << what;
                if (kind == SolverKind::kGaussSeidel && !r.converged) {
                    EXPECT_NE(r.reason, "converged") << what;
                    continue;
                }
                EXPECT_TRUE(r.converged) << what;
                EXPECT_LE(r.residual, 1e-12) << what;
                EXPECT_LE(max_relative_error(x, reference), 1e-9) << what;
            }
        }
    }
}

// One quadratic element, K = ρ A P with a heavy-tailed stochastic P: A⁻¹K = ρP has
// spectral radius ρ < 1, yet Gauss–Seidel on A − K diverges — the warning of
// docs/equations.md ("Mass matrices"). kAuto falls back to the mass iteration.
TEST(Solver, GaussSeidelDivergesOnMassMatrixAutoFallsBack) {
    Eigen::MatrixXd A(6, 6);
    for (int i = 0; i < 6; ++i)
        for (int j = 0; j < 6; ++j)
            A(i, j) = kQuadraticMass[i][j] / 180.0;  // element of area 1
    const double rho = 0.9;
    const Eigen::MatrixXd P = heavy_tailed_stochastic(6, 4055);  // seed: GS diverges
    const Problem p = galerkin(A, A * P, rho);
    const Eigen::MatrixXd S = A - rho * A * P;
    const double gs_radius = gauss_seidel_spectral_radius(S);
    const double mass_radius = spectral_radius(A.inverse() * (rho * A * P));
    ASSERT_GT(gs_radius, 1.0) << "the premise: Gauss–Seidel's iteration matrix";
    EXPECT_NEAR(mass_radius, rho, 1e-9);
    const Eigen::VectorXd reference = dense_solution(p);

    std::vector<double> x;
    const ChannelReport gs = run(p, SolverKind::kGaussSeidel, 1e-12, 10000, x);
    EXPECT_FALSE(gs.converged);
    EXPECT_EQ(gs.reason, "diverged") << attempts_of(gs);
    for (double xi : x)
        EXPECT_TRUE(std::isfinite(xi)) << "the last iterate is returned";

    x.clear();
    const ChannelReport a = run(p, SolverKind::kAuto, 1e-12, 10000, x);
    ASSERT_TRUE(a.converged) << a.reason << attempts_of(a);
    EXPECT_EQ(a.solver, "mass-iteration");
    ASSERT_EQ(a.attempts.size(), 2u) << attempts_of(a);
    EXPECT_EQ(a.attempts[0].rfind("gauss-seidel: diverged after ", 0), 0u)
        << a.attempts[0];
    EXPECT_EQ(a.attempts[1].rfind("mass-iteration: converged in ", 0), 0u)
        << a.attempts[1];
    EXPECT_LE(max_relative_error(x, reference), 1e-9);
    std::cout << "Gauss–Seidel spectral radius " << gs_radius << ", A⁻¹K " << mass_radius
              << attempts_of(a) << "\n";
}

// ρ = 0.999 with the default cap: Gauss–Seidel and the mass iteration are predicted to
// need more than 10000 iterations, so kAuto ends with BiCGSTAB.
TEST(Solver, GalerkinNearOneFallsBackToBiCGStab) {
    const Eigen::MatrixXd A = quadratic_mass_matrix(2);
    const Problem p =
        galerkin(A, A * heavy_tailed_stochastic(static_cast<int>(A.rows()), 7), 0.999);
    std::vector<double> x;
    const ChannelReport r = run(p, SolverKind::kAuto, 1e-10, 10000, x);
    ASSERT_TRUE(r.converged) << r.reason << attempts_of(r);
    EXPECT_EQ(r.solver, "bicgstab");
    ASSERT_EQ(r.attempts.size(), 3u) << attempts_of(r);
    EXPECT_EQ(r.attempts[0].rfind("gauss-seidel: too slow after ", 0), 0u)
        << r.attempts[0];
    EXPECT_EQ(r.attempts[1].rfind("mass-iteration: too slow after ", 0), 0u)
        << r.attempts[1];
    EXPECT_EQ(r.attempts[2].rfind("bicgstab: converged in ", 0), 0u) << r.attempts[2];
    EXPECT_LE(max_relative_error(x, dense_solution(p)), 1e-7);
    std::cout << "Galerkin, quadratic, 25 nodes, rho = 0.999:" << attempts_of(r) << "\n";
}

// ρ = 1 in a closed scene: S = A (I − P) is singular and b is not in its range, so no
// solver may claim convergence.
TEST(Solver, SingularFurnaceNeverConverges) {
    const Problem col = collocation(csr_from_dense(dense_furnace(40, 5)), 1.0);
    const Eigen::MatrixXd A = quadratic_mass_matrix(2);
    const Problem gal =
        galerkin(A, A * heavy_tailed_stochastic(static_cast<int>(A.rows()), 7), 1.0);
    for (const Problem* p : {&col, &gal})
        for (SolverKind kind : kAllKinds) {
            std::vector<double> x;
            const ChannelReport r = run(*p, kind, 1e-10, 5000, x);
            const std::string what =
                std::string(p->A_is_identity ? "collocation " : "galerkin ") +
                to_string(kind) + ": " + r.reason + attempts_of(r);
            EXPECT_FALSE(r.converged) << what;
            EXPECT_FALSE(r.reason.empty()) << what;
            EXPECT_NE(r.reason, "converged") << what;
            EXPECT_GT(r.residual, 1e-10) << what;
            const std::size_t tries =
                kind != SolverKind::kAuto ? 1u : (p->A_is_identity ? 2u : 3u);
            EXPECT_EQ(r.attempts.size(), tries) << what;
        }
}

// ρ = 1.5: the stationary iterations diverge. The system itself is not singular, so
// BiCGSTAB (and kAuto after it) solve it: x = b / (1 − ρ) = −2, unphysical. Keeping ρ
// below 1 is the scene's business (scene validation), not the solver's.
TEST(Solver, ReflectanceAboveOneDivergesForStationarySolvers) {
    const Problem p = collocation(csr_from_dense(dense_furnace(40, 6)), 1.5);
    for (SolverKind kind : {SolverKind::kGaussSeidel, SolverKind::kMassIteration}) {
        std::vector<double> x;
        const ChannelReport r = run(p, kind, 1e-10, 10000, x);
        EXPECT_FALSE(r.converged) << to_string(kind);
        EXPECT_EQ(r.reason, "diverged") << to_string(kind) << attempts_of(r);
        EXPECT_TRUE(std::isfinite(r.residual)) << to_string(kind);
    }
    std::vector<double> x;
    const ChannelReport r = run(p, SolverKind::kBiCGStab, 1e-12, 10000, x);
    EXPECT_TRUE(r.converged) << r.reason;
    for (double xi : x)
        EXPECT_NEAR(xi, -2.0, 1e-9);
}

// b = 0: x = 0 exactly, whatever the initial guess, in 0 iterations.
TEST(Solver, ZeroEmissionGivesZero) {
    Problem p = collocation(csr_from_dense(dense_furnace(20, 8)), 0.7, 0.0);
    for (SolverKind kind : kAllKinds) {
        std::vector<double> x(20, 3.0);
        const ChannelReport r = run(p, kind, 1e-10, 100, x);
        EXPECT_TRUE(r.converged) << to_string(kind);
        EXPECT_EQ(r.reason, "converged");
        EXPECT_EQ(r.iterations, 0);
        EXPECT_EQ(r.residual, 0.0);
        EXPECT_EQ(r.attempts.size(), 1u);
        for (double xi : x)
            EXPECT_EQ(xi, 0.0) << to_string(kind);
    }
}

// An initial guess that already meets the tolerance is returned after 0 iterations.
TEST(Solver, ConvergedInitialGuessIsKept) {
    const Problem p = collocation(ring_furnace(100, 4, 3), 0.5);
    for (SolverKind kind : kAllKinds) {
        std::vector<double> x(100, 2.0);
        const ChannelReport r = run(p, kind, 1e-10, 100, x);
        EXPECT_TRUE(r.converged) << to_string(kind);
        EXPECT_EQ(r.iterations, 0) << to_string(kind);
        EXPECT_EQ(r.history.size(), 1u) << to_string(kind);
        for (double xi : x)
            EXPECT_NEAR(xi, 2.0, 1e-12) << to_string(kind);
    }
}

// The history holds iterates 0 … iterations, evenly thinned to at most 1000 entries;
// the first is the initial residual, the last the final one.
TEST(Solver, HistoryIsThinnedTo1000Entries) {
    const Problem p = collocation(ring_furnace(200, 4, 4), 0.999);
    std::vector<double> x;
    const ChannelReport r = run(p, SolverKind::kGaussSeidel, 1e-12, 1000000, x);
    ASSERT_TRUE(r.converged) << r.reason;
    EXPECT_GT(r.iterations, 10000);
    EXPECT_EQ(r.history.size(), 1000u);
    EXPECT_EQ(r.history.front(), 1.0);  // x0 = 0: ‖b‖ / ‖b‖
    EXPECT_EQ(r.history.back(), r.residual);

    const Problem short_run = collocation(ring_furnace(200, 4, 4), 0.5);
    for (SolverKind kind : {SolverKind::kGaussSeidel, SolverKind::kMassIteration}) {
        x.clear();
        const ChannelReport s = run(short_run, kind, 1e-10, 1000, x);
        ASSERT_TRUE(s.converged);
        EXPECT_EQ(s.history.size(), static_cast<std::size_t>(s.iterations) + 1)
            << to_string(kind);
        EXPECT_EQ(s.history.back(), s.residual) << to_string(kind);
    }
}

// kAuto records every solver it tried; a run that hits the cap says so.
TEST(Solver, AttemptsRecordEveryTry) {
    const Problem p = collocation(ring_furnace(200, 4, 5), 0.999);
    std::vector<double> x;
    const ChannelReport r = run(p, SolverKind::kAuto, 1e-12, 10000, x);
    ASSERT_TRUE(r.converged) << r.reason << attempts_of(r);
    EXPECT_EQ(r.solver, "bicgstab");
    ASSERT_EQ(r.attempts.size(), 2u);
    EXPECT_EQ(r.attempts[0].rfind("gauss-seidel: too slow after ", 0), 0u)
        << r.attempts[0];
    EXPECT_EQ(r.attempts[1].rfind("bicgstab: converged in ", 0), 0u) << r.attempts[1];

    x.clear();
    const ChannelReport capped = run(p, SolverKind::kGaussSeidel, 1e-12, 100, x);
    EXPECT_FALSE(capped.converged);
    EXPECT_EQ(capped.reason, "iteration cap reached");
    EXPECT_EQ(capped.iterations, 100);
    ASSERT_EQ(capped.attempts.size(), 1u);
    EXPECT_EQ(
        capped.attempts[0].rfind("gauss-seidel: iteration cap reached after 100 ", 0), 0u)
        << capped.attempts[0];
}

TEST(Solver, CancelFlagThrows) {
    const Problem col = collocation(ring_furnace(100, 4, 6), 0.5);
    const Eigen::MatrixXd A = quadratic_mass_matrix(1);
    const Problem gal =
        galerkin(A, A * heavy_tailed_stochastic(static_cast<int>(A.rows()), 7), 0.5);
    const std::atomic<bool> set{true};
    for (const Problem* p : {&col, &gal})
        for (SolverKind kind : kAllKinds) {
            std::vector<double> x;
            EXPECT_THROW(run(*p, kind, 1e-10, 1000, x, &set), Cancelled)
                << to_string(kind);
        }

    // Set while iterating: ρ = 0.9999 needs about 1e5 sweeps of 8000 multiply-adds.
    const Problem slow = collocation(ring_furnace(1000, 4, 7), 0.9999);
    for (SolverKind kind : {SolverKind::kGaussSeidel, SolverKind::kMassIteration}) {
        std::atomic<bool> flag{false};
        std::thread canceller([&flag] {
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
            flag.store(true);
        });
        std::vector<double> x;
        EXPECT_THROW(run(slow, kind, 1e-8, 100000000, x, &flag), Cancelled)
            << to_string(kind);
        canceller.join();
    }
    // Inside Eigen's BiCGSTAB: ρ = 1 with a spot emitter runs for about 3e4 iterations
    // before it breaks down.
    Problem singular = collocation(ring_furnace(1000, 4, 7), 1.0, 0.0);
    std::fill(singular.b.begin(), singular.b.begin() + 100, 1.0);
    std::atomic<bool> flag{false};
    std::thread canceller([&flag] {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        flag.store(true);
    });
    std::vector<double> x;
    EXPECT_THROW(run(singular, SolverKind::kBiCGStab, 1e-14, 100000000, x, &flag),
                 Cancelled);
    canceller.join();
}

// Non-finite input is reported, not thrown, and never converges.
TEST(Solver, NonFiniteValuesAreReported) {
    Problem bad_f = collocation(ring_furnace(50, 4, 11), 0.5);
    bad_f.F.val[17] = std::nan("");
    Problem bad_b = collocation(ring_furnace(50, 4, 11), 0.5);
    bad_b.b[3] = std::numeric_limits<double>::infinity();
    for (const Problem* p : {&bad_f, &bad_b})
        for (SolverKind kind : kAllKinds) {
            std::vector<double> x;
            const ChannelReport r = run(*p, kind, 1e-10, 1000, x);
            EXPECT_FALSE(r.converged) << to_string(kind);
            EXPECT_EQ(r.reason, "not finite") << to_string(kind) << attempts_of(r);
            EXPECT_FALSE(r.attempts.empty()) << to_string(kind);
        }
}

// Same input, same bits: answer, history and report.
TEST(Solver, TwoRunsAreBitIdentical) {
    const Eigen::MatrixXd A = quadratic_mass_matrix(2);
    Problem col = collocation(ring_furnace(300, 4, 9), 0.95, 0.0);
    for (std::size_t i = 0; i < col.b.size(); i += 7)
        col.b[i] = 1.0;
    const Problem gal =
        galerkin(A, A * heavy_tailed_stochastic(static_cast<int>(A.rows()), 7), 0.9);
    for (const Problem* p : {static_cast<const Problem*>(&col), &gal})
        for (SolverKind kind : kAllKinds) {
            std::vector<double> x1, x2;
            const ChannelReport r1 = run(*p, kind, 1e-11, 10000, x1);
            const ChannelReport r2 = run(*p, kind, 1e-11, 10000, x2);
            ASSERT_EQ(x1.size(), x2.size());
            EXPECT_EQ(std::memcmp(x1.data(), x2.data(), x1.size() * sizeof(double)), 0)
                << to_string(kind);
            ASSERT_EQ(r1.history.size(), r2.history.size());
            EXPECT_EQ(std::memcmp(r1.history.data(), r2.history.data(),
                                  r1.history.size() * sizeof(double)),
                      0)
                << to_string(kind);
            EXPECT_EQ(r1.iterations, r2.iterations);
            EXPECT_EQ(r1.attempts, r2.attempts);
            EXPECT_EQ(r1.solver, r2.solver);
        }
}

TEST(Solver, RejectsInconsistentInput) {
    const Problem p = collocation(ring_furnace(50, 4, 10), 0.5);
    SolverOptions options;
    std::vector<double> x(49, 0.0);
    EXPECT_THROW(solve_channel(p.A, true, p.F, p.rho, p.b, x, options), InternalError);
    x.assign(50, 0.0);
    const std::vector<double> short_rho(10, 0.5);
    EXPECT_THROW(solve_channel(p.A, true, p.F, short_rho, p.b, x, options),
                 InternalError);
    // Galerkin with an A of the wrong size.
    EXPECT_THROW(solve_channel(p.A, false, p.F, p.rho, p.b, x, options), InternalError);
    options.tolerance = 0.0;
    EXPECT_THROW(solve_channel(p.A, true, p.F, p.rho, p.b, x, options), InternalError);
    CsrMatrix unsorted = p.F;
    std::swap(unsorted.col[0], unsorted.col[1]);
    options.tolerance = 1e-6;
    EXPECT_THROW(solve_channel(p.A, true, unsorted, p.rho, p.b, x, options),
                 InternalError);
}

}  // namespace
}  // namespace femrad
