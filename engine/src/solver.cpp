// femrad — solvers for the radiosity system (A − K) B = E [TM93, EQ 5], one colour
// channel at a time, with K = diag(ρ) F (assembly.hpp).
//
// Symbols, as in [TM93, EQ 5–9]: A the weighting matrix (the identity for collocation
// [TM93, EQ 7], the mass matrix ∫ N_i N_j dA for Galerkin [TM93, EQ 8]), F the form
// factors, ρ the reflectance of each row, b = E the emission, x = B the radiosity and
//   S = A − diag(ρ) F,   S_ij = A_ij − ρ_i F_ij,
// the system matrix. Residuals are relative: ‖b − S x‖₂ / ‖b‖₂ (solver.hpp).
//
// Solvers (docs/solver.md has the rules and measured iteration counts):
// - Gauss–Seidel, the paper's solver [TM93, §4.2]:
//     x_i ← (b_i − Σ_{j<i} S_ij x_j⁽ᵏ⁺¹⁾ − Σ_{j>i} S_ij x_j⁽ᵏ⁾) / S_ii,
//   with the rows of S formed on the fly from A and F (no copy of F).
// - Mass iteration: A x⁽ᵏ⁺¹⁾ = b + K x⁽ᵏ⁾, A factorised once (Eigen's SimplicialLDLT).
//   It converges when the spectral radius of A⁻¹K is below 1, which holds physically
//   (ρ < 1, form-factor rows summing to at most 1) even where Gauss–Seidel on the mass
//   matrix does not: the quadratic and cubic mass matrices are not diagonally dominant
//   (docs/equations.md, "Mass matrices").
// - BiCGSTAB [vdV92] (Eigen's) on S with a diagonal (Jacobi) preconditioner.
//
// Departures from the paper: the paper runs Gauss–Seidel alone; here its convergence is
// monitored (divergence, stagnation, non-finite values) and, for SolverKind::kAuto,
// replaced by the other two solvers when it fails or would exceed the iteration cap.
//
// [vdV92] H. A. van der Vorst, "Bi-CGSTAB: a fast and smoothly converging variant of
//         Bi-CG for the solution of nonsymmetric linear systems", SIAM J. Sci. Stat.
//         Comput. 13 (1992) 631–644.
#include "femrad/solver.hpp"

#include "femrad/cluster.hpp"
#include "femrad/names.hpp"

#include <tbb/parallel_for.h>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "femrad/error.hpp"

namespace femrad {
namespace {

// ---------------------------------------------------------------------------------------
// Constants of the convergence monitor (docs/solver.md, "Criteria").

// Diverged: the residual exceeds this multiple of the initial residual ...
constexpr double kDivergenceFactor = 1e6;
// ... or has grown for this many consecutive iterations, to more than this multiple
// of its best value (a rise of a few per cent over 50 iterations is a transient of
// converging Gauss–Seidel at ρ near 1, not divergence; a slow rise ends as stagnation).
constexpr int kGrowthRun = 50;
constexpr double kGrowthFactor = 2.0;
// Stagnated: the best residual did not decrease by at least this fraction over this
// many iterations, and the residual is not falling over the last kTrendWindow ones.
constexpr double kStagnationDecrease = 1e-3;
constexpr int kStagnationWindow = 200;
constexpr int kTrendWindow = 50;
// kAuto only: the contraction rate is measured over this many iterations (every this
// many iterations) and extrapolated to the tolerance.
constexpr int kPredictionWindow = 20;
// BiCGSTAB is restarted from its iterate at most this many times when Eigen's
// recurrence residual meets the tolerance but the true residual does not.
constexpr int kBiCGStabRestarts = 3;
// At most this many history entries (solver.hpp).
constexpr std::size_t kHistoryLimit = 1000;
// The cancellation flag is polled after about this many multiply-adds (2^20 ≈ 1e6).
constexpr std::int64_t kCancelInterval = std::int64_t{1} << 20;

// ---------------------------------------------------------------------------------------
// Cancellation.

class CancelPoll {
  public:
    explicit CancelPoll(const std::atomic<bool>* flag) : m_flag(flag) {}

    void check() const {
        if (m_flag != nullptr && m_flag->load(std::memory_order_relaxed))
            throw Cancelled();
    }
    // Counts `ops` multiply-adds and polls the flag every kCancelInterval of them.
    void work(std::int64_t ops) {
        m_budget -= ops;
        if (m_budget <= 0) {
            m_budget = kCancelInterval;
            check();
        }
    }

  private:
    const std::atomic<bool>* m_flag;
    std::int64_t m_budget = kCancelInterval;
};

// ---------------------------------------------------------------------------------------
// The system (A − diag(ρ) F) x = b.

struct System {
    const CsrMatrix& A;  // ignored when A_is_identity
    bool A_is_identity;
    const CsrMatrix& F;
    const std::vector<double>& rho;
    const std::vector<double>& b;
    int n;
    double b_norm;  // ‖b‖₂ > 0
};

// Σ_{k ∈ [begin, end)} M_k x_{col(k)}: part of a row of M times x (summed in double
// whichever precision M is stored in).
template <typename T>
double row_dot(const T* val, const int* col, std::int64_t begin, std::int64_t end,
               const double* x) {
    double sum = 0.0;
    for (std::int64_t k = begin; k < end; ++k)
        sum += static_cast<double>(val[k]) * x[col[k]];
    return sum;
}
double row_dot(const CsrMatrix& M, std::int64_t begin, std::int64_t end,
               const double* x) {
    return M.single() ? row_dot(M.val_single.data(), M.col.data(), begin, end, x)
                      : row_dot(M.val.data(), M.col.data(), begin, end, x);
}

// (S x)_i = (A x)_i − ρ_i (F x)_i.
double S_row_times(const System& s, int i, const double* x) {
    const double Ax =
        s.A_is_identity ? x[i] : row_dot(s.A, s.A.row_start[i], s.A.row_start[i + 1], x);
    return Ax - s.rho[i] * row_dot(s.F, s.F.row_start[i], s.F.row_start[i + 1], x);
}

std::int64_t row_nonzeros(const System& s, int i) {
    std::int64_t nnz = s.F.row_start[i + 1] - s.F.row_start[i] + 1;
    if (!s.A_is_identity)
        nnz += s.A.row_start[i + 1] - s.A.row_start[i];
    return nnz;
}

// ‖b − S x‖₂ / ‖b‖₂, computed from A and F (one product with F).
double relative_residual(const System& s, const std::vector<double>& x,
                         CancelPoll& poll) {
    double sum = 0.0;
    for (int i = 0; i < s.n; ++i) {
        const double r = s.b[i] - S_row_times(s, i, x.data());
        sum += r * r;
        poll.work(row_nonzeros(s, i));
    }
    return std::sqrt(sum) / s.b_norm;
}

// Checks that M is a well-formed n × n CSR matrix with ascending column indices.
void check_csr(const CsrMatrix& M, int n, CancelPoll& poll) {
    FEMRAD_CHECK_EQ(M.n, n);
    FEMRAD_CHECK_EQ(M.row_start.size(), static_cast<std::size_t>(n) + 1);
    FEMRAD_CHECK_EQ(M.row_start[0], std::int64_t{0});
    FEMRAD_CHECK_EQ(M.col.size(), M.single() ? M.val_single.size() : M.val.size());
    FEMRAD_CHECK(M.val.empty() || M.val_single.empty());
    FEMRAD_CHECK_EQ(static_cast<std::size_t>(M.row_start[n]), M.col.size());
    for (int i = 0; i < n; ++i) {
        const std::int64_t begin = M.row_start[i], end = M.row_start[i + 1];
        FEMRAD_CHECK_LE(begin, end);
        for (std::int64_t k = begin; k < end; ++k) {
            FEMRAD_CHECK(M.col[k] >= 0 && M.col[k] < n);
            if (k > begin)
                FEMRAD_CHECK_LT(M.col[k - 1], M.col[k]);
        }
        poll.work(end - begin + 1);
    }
}

// First position in row `row` of M whose column is ≥ `column`, and the entry there if
// its column is `column` (0 otherwise).
std::pair<std::int64_t, double> split_at_column(const CsrMatrix& M, int row, int column) {
    const int* begin = M.col.data() + M.row_start[row];
    const int* end = M.col.data() + M.row_start[row + 1];
    const std::int64_t split = std::lower_bound(begin, end, column) - M.col.data();
    const bool has = split < M.row_start[row + 1] && M.col[split] == column;
    return {split, has ? M.value(split) : 0.0};
}

// First position in row i of M whose column is ≥ i, and the diagonal entry M_ii.
std::pair<std::int64_t, double> split_at_diagonal(const CsrMatrix& M, int i) {
    return split_at_column(M, i, i);
}

std::string format(const char* fmt, double value) {
    std::array<char, 64> buffer{};
    std::snprintf(buffer.data(), buffer.size(), fmt, value);
    return buffer.data();
}

// ---------------------------------------------------------------------------------------
// Residual history, thinned on the fly: entries are kept at iterations 0, s, 2s, …; when
// 2 × kHistoryLimit are kept, every other one is dropped and s doubles. take() adds the
// last entry and picks at most kHistoryLimit evenly spaced ones (first and last kept).

class History {
  public:
    void push(double r) {
        if (m_count % m_stride == 0) {
            m_kept.push_back(r);
            if (m_kept.size() == 2 * kHistoryLimit) {
                for (std::size_t i = 0; i < kHistoryLimit; ++i)
                    m_kept[i] = m_kept[2 * i];
                m_kept.resize(kHistoryLimit);
                m_stride *= 2;
            }
        }
        m_last = r;
        ++m_count;
    }

    std::vector<double> take() {
        std::vector<double> all = std::move(m_kept);
        if (m_count > 0 && (m_count - 1) % m_stride != 0)
            all.push_back(m_last);
        if (all.size() <= kHistoryLimit)
            return all;
        const std::size_t m = all.size(), last = kHistoryLimit - 1;
        std::vector<double> out(kHistoryLimit);
        for (std::size_t k = 0; k < kHistoryLimit; ++k)
            out[k] = all[(k * (m - 1) + last / 2) / last];  // round(k (m − 1) / last)
        return out;
    }

  private:
    std::vector<double> m_kept;
    std::int64_t m_stride = 1;
    std::int64_t m_count = 0;
    double m_last = 0.0;
};

// ---------------------------------------------------------------------------------------
// Convergence monitor of the stationary iterations (docs/solver.md, "Criteria").

enum class Verdict {
    kContinue,
    kConverged,
    kDiverged,
    kStagnated,
    kNotFinite,
    kTooSlow,
    kIterationCap,
    kBreakdown,
};

std::string reason_of(Verdict v) {
    switch (v) {
        case Verdict::kContinue:
            return "running";
        case Verdict::kConverged:
            return "converged";
        case Verdict::kDiverged:
            return "diverged";
        case Verdict::kStagnated:
            return "stagnated";
        case Verdict::kNotFinite:
            return "not finite";
        case Verdict::kTooSlow:
            return "too slow";
        case Verdict::kIterationCap:
            return "iteration cap reached";
        case Verdict::kBreakdown:
            return "breakdown";
    }
    return "unknown";
}

class Monitor {
  public:
    // r0: relative residual of the initial guess (> tolerance).
    Monitor(double r0, double tolerance, int max_iterations, bool predict)
        : m_r0(r0),
          m_tolerance(tolerance),
          m_max_iterations(max_iterations),
          m_predict(predict),
          m_previous(r0),
          m_best(r0) {
        m_window[0] = r0;
    }

    // The relative residual r of iterate m (m = 1, 2, … in order), above the tolerance.
    Verdict observe(int m, double r) {
        m_window[m % m_window.size()] = r;
        if (r > kDivergenceFactor * m_r0) {
            m_detail = "residual above 1e6 × the initial residual";
            return Verdict::kDiverged;
        }
        // The best residual so far, renewed only by a decrease of at least 0.1 %.
        if (r <= (1.0 - kStagnationDecrease) * m_best) {
            m_best = r;
            m_best_iteration = m;
        }
        const bool stale = m - m_best_iteration >= kStagnationWindow;
        m_growth = r > m_previous ? m_growth + 1 : 0;
        m_previous = r;
        if (m_growth >= kGrowthRun && r >= kGrowthFactor * m_best) {
            m_detail =
                "residual grew for 50 consecutive iterations, to over twice its best";
            return Verdict::kDiverged;
        }
        if (stale && !falling(m)) {
            m_detail = "residual fell by less than 0.1 % over 200 iterations";
            return Verdict::kStagnated;
        }
        if (m_predict && m % kPredictionWindow == 0) {
            // Contraction per iteration q over the window; the tolerance is reached
            // after log(tol / r) / log(q) more iterations if q holds.
            const double before = m_window[(m - kPredictionWindow) % m_window.size()];
            if (r < before) {
                const double q = std::pow(r / before, 1.0 / kPredictionWindow);
                const double predicted = m + std::log(m_tolerance / r) / std::log(q);
                if (predicted > m_max_iterations) {
                    m_detail = "predicted " + format("%.3g", predicted) +
                               " iterations > cap " + std::to_string(m_max_iterations) +
                               " (contraction " + format("%.6f", q) + " per iteration)";
                    return Verdict::kTooSlow;
                }
            }
        }
        return Verdict::kContinue;
    }

    const std::string& detail() const { return m_detail; }

  private:
    // Whether ln r still falls, over the last kTrendWindow iterations (least-squares
    // slope), at least at the rate that takes 0.1 % off in 200 iterations. A residual
    // that first rises a few per cent and then falls slowly (Gauss–Seidel from x = 0
    // at ρ ≥ 0.9999) has not beaten its initial value after 200 iterations, yet
    // converges; a residual at its rounding floor has no such trend.
    bool falling(int m) const {
        if (m < kTrendWindow)
            return false;
        double sum_t = 0.0, sum_y = 0.0, sum_tt = 0.0, sum_ty = 0.0;
        for (int k = 0; k < kTrendWindow; ++k) {
            const double t = k, y = std::log(m_window[(m - k) % m_window.size()]);
            sum_t += t;
            sum_y += y;
            sum_tt += t * t;
            sum_ty += t * y;
        }
        // t counts backwards in time, so a falling residual has a positive slope in t.
        const double slope = (kTrendWindow * sum_ty - sum_t * sum_y) /
                             (kTrendWindow * sum_tt - sum_t * sum_t);
        return slope > -std::log(1.0 - kStagnationDecrease) / kStagnationWindow;
    }

    double m_r0, m_tolerance;
    int m_max_iterations;
    bool m_predict;
    double m_previous;
    int m_growth = 0;
    double m_best;
    int m_best_iteration = 0;
    // The last residuals, indexed by iteration modulo the size (prediction and trend).
    std::array<double, std::max(kPredictionWindow, kTrendWindow) + 1> m_window{};
    std::string m_detail;
};

// ---------------------------------------------------------------------------------------
// One solver run from the initial guess.

struct Attempt {
    SolverKind kind = SolverKind::kAuto;
    Verdict verdict = Verdict::kContinue;
    int iterations = 0;
    double residual = 0.0;  // true relative residual of x
    std::vector<double> history;
    std::vector<double> x;
    std::string detail;  // extra words for the attempts list
};

// Sets the final residual and whether the attempt converged: only a finite residual at
// or below the tolerance counts, whatever the solver's own verdict.
void finish(Attempt& at, double residual, double tolerance, History& history) {
    at.residual = residual;
    at.history = history.take();
    if (std::isfinite(residual) && residual <= tolerance)
        at.verdict = Verdict::kConverged;
    else if (at.verdict == Verdict::kConverged || at.verdict == Verdict::kContinue)
        at.verdict =
            std::isfinite(residual) ? Verdict::kIterationCap : Verdict::kNotFinite;
}

// Gauss–Seidel [TM93, §4.2] on S = A − diag(ρ) F, rows formed from A and F on the fly.
//
// The residual costs nothing extra: splitting row i's product at the diagonal into
// lower_i = Σ_{j<i} S_ij x_j and upper_i = Σ_{j>i} S_ij x_j, sweep k + 1 computes
// upper_i(x⁽ᵏ⁾) and sweep k computed lower_i(x⁽ᵏ⁾), so sweep k + 1 yields the exact
// residual of x⁽ᵏ⁾, r_i = b_i − lower_i − S_ii x_i − upper_i, one sweep late. When that
// residual meets the tolerance, the newer iterate x⁽ᵏ⁺¹⁾ is checked by one explicit
// product and returned if it meets it too.
Attempt gauss_seidel(const System& s, const std::vector<double>& x0, double r0,
                     const SolverOptions& options, bool predict, CancelPoll& poll) {
    const int n = s.n;
    const double tolerance = options.tolerance;
    Attempt at;
    at.kind = SolverKind::kGaussSeidel;
    at.x = x0;
    History history;
    history.push(r0);

    if (!std::isfinite(r0) || r0 <= tolerance) {
        finish(at, r0, tolerance, history);
        return at;
    }

    // Diagonal S_ii = A_ii − ρ_i F_ii and the split of each row at it.
    std::vector<double> diagonal(n);
    std::vector<std::int64_t> f_split(n), a_split(s.A_is_identity ? 0 : n);
    for (int i = 0; i < n; ++i) {
        const auto [fs, f_ii] = split_at_diagonal(s.F, i);
        f_split[i] = fs;
        double a_ii = 1.0;
        if (!s.A_is_identity)
            std::tie(a_split[i], a_ii) = split_at_diagonal(s.A, i);
        diagonal[i] = a_ii - s.rho[i] * f_ii;
        if (diagonal[i] == 0.0 || !std::isfinite(diagonal[i])) {
            at.verdict = Verdict::kBreakdown;
            at.detail =
                "S_ii = " + format("%g", diagonal[i]) + " at row " + std::to_string(i);
            finish(at, r0, tolerance, history);
            return at;
        }
    }

    Monitor monitor(r0, tolerance, options.max_iterations, predict);
    // Pushes the residual r of iterate m and judges it.
    auto consider = [&](int m, double r) {
        history.push(r);
        if (!std::isfinite(r))
            return Verdict::kNotFinite;
        if (r <= tolerance)
            return Verdict::kConverged;
        return monitor.observe(m, r);
    };

    std::vector<double> lower(n);
    double* x = at.x.data();
    int k = 0;          // x holds x⁽ᵏ⁾
    bool known = true;  // the residual of x⁽ᵏ⁾ is in the history
    double last_residual = r0;
    Verdict verdict = Verdict::kContinue;
    while (verdict == Verdict::kContinue) {
        if (k == options.max_iterations) {
            verdict = Verdict::kIterationCap;
            break;
        }
        const bool measure = !known;  // this sweep measures the residual of x⁽ᵏ⁾
        double r_squared = 0.0;
        for (int i = 0; i < n; ++i) {
            const std::int64_t f_begin = s.F.row_start[i], f_end = s.F.row_start[i + 1];
            std::int64_t f_upper = f_split[i];
            if (f_upper < f_end && s.F.col[f_upper] == i)
                ++f_upper;
            double lo = -s.rho[i] * row_dot(s.F, f_begin, f_split[i], x);
            double up = -s.rho[i] * row_dot(s.F, f_upper, f_end, x);
            if (!s.A_is_identity) {
                const std::int64_t a_begin = s.A.row_start[i],
                                   a_end = s.A.row_start[i + 1];
                std::int64_t a_upper = a_split[i];
                if (a_upper < a_end && s.A.col[a_upper] == i)
                    ++a_upper;
                lo += row_dot(s.A, a_begin, a_split[i], x);
                up += row_dot(s.A, a_upper, a_end, x);
            }
            if (measure) {
                const double r = s.b[i] - lower[i] - diagonal[i] * x[i] - up;
                r_squared += r * r;
            }
            // [TM93, §4.2] x_i ← (b_i − Σ_{j≠i} S_ij x_j) / S_ii
            x[i] = (s.b[i] - lo - up) / diagonal[i];
            lower[i] = lo;
            poll.work(row_nonzeros(s, i));
        }
        poll.check();
        ++k;
        known = false;
        if (measure) {
            last_residual = std::sqrt(r_squared) / s.b_norm;
            verdict = consider(k - 1, last_residual);
            if (verdict == Verdict::kConverged) {
                // x⁽ᵏ⁻¹⁾ met the tolerance; check the newer x⁽ᵏ⁾ itself.
                last_residual = relative_residual(s, at.x, poll);
                known = true;
                verdict = consider(k, last_residual);
            }
        }
    }
    if (!known) {
        last_residual = relative_residual(s, at.x, poll);
        history.push(last_residual);
    }
    at.iterations = k;
    at.verdict = verdict;
    at.detail = monitor.detail();
    finish(at, last_residual, tolerance, history);
    return at;
}

// Mass iteration A x⁽ᵏ⁺¹⁾ = b + K x⁽ᵏ⁾, in correction form
//   x⁽ᵏ⁺¹⁾ = x⁽ᵏ⁾ + A⁻¹ r⁽ᵏ⁾,   r⁽ᵏ⁾ = b − (A − K) x⁽ᵏ⁾,
// which is the same iteration in exact arithmetic and whose fixed point solves EQ 5
// exactly even though SimplicialLDLT reads only A's lower triangle. A = I
// (collocation) makes it the Jacobi iteration x⁽ᵏ⁺¹⁾ = b + K x⁽ᵏ⁾.
Attempt mass_iteration(const System& s, const std::vector<double>& x0,
                       const SolverOptions& options, bool predict, CancelPoll& poll) {
    using SparseColumnMajor = Eigen::SparseMatrix<double>;
    const int n = s.n;
    const double tolerance = options.tolerance;
    Attempt at;
    at.kind = SolverKind::kMassIteration;
    at.x = x0;
    History history;

    // A is symmetric, so its rows are its columns: A's CSR arrays read as CSC are A.
    Eigen::SimplicialLDLT<SparseColumnMajor> ldlt;
    if (!s.A_is_identity) {
        SparseColumnMajor A(n, n);
        A.reserve(static_cast<Eigen::Index>(s.A.val.size()));
        for (int i = 0; i < n; ++i) {
            A.startVec(i);
            for (std::int64_t k = s.A.row_start[i]; k < s.A.row_start[i + 1]; ++k)
                A.insertBack(s.A.col[k], i) = s.A.val[k];
        }
        A.finalize();
        ldlt.compute(A);
        if (ldlt.info() != Eigen::Success) {
            at.verdict = Verdict::kBreakdown;
            at.detail = "the factorisation of A failed";
            const double r = relative_residual(s, at.x, poll);
            history.push(r);
            finish(at, r, tolerance, history);
            return at;
        }
    }

    std::optional<Monitor> monitor;
    Eigen::VectorXd r(n);
    double residual = 0.0;
    int k = 0;
    Verdict verdict = Verdict::kContinue;
    while (true) {
        // r⁽ᵏ⁾ = b − A x⁽ᵏ⁾ + ρ ∘ (F x⁽ᵏ⁾)  [TM93, EQ 5]
        double r_squared = 0.0;
        for (int i = 0; i < n; ++i) {
            r[i] = s.b[i] - S_row_times(s, i, at.x.data());
            r_squared += r[i] * r[i];
            poll.work(row_nonzeros(s, i));
        }
        poll.check();
        residual = std::sqrt(r_squared) / s.b_norm;
        history.push(residual);
        if (!std::isfinite(residual)) {
            verdict = Verdict::kNotFinite;
            break;
        }
        if (residual <= tolerance)
            break;
        if (k == 0)
            monitor.emplace(residual, tolerance, options.max_iterations, predict);
        else if ((verdict = monitor->observe(k, residual)) != Verdict::kContinue)
            break;
        if (k == options.max_iterations) {
            verdict = Verdict::kIterationCap;
            break;
        }
        // x⁽ᵏ⁺¹⁾ = x⁽ᵏ⁾ + A⁻¹ r⁽ᵏ⁾
        if (!s.A_is_identity)
            r = ldlt.solve(r);
        for (int i = 0; i < n; ++i)
            at.x[i] += r[i];
        ++k;
    }
    at.iterations = k;
    at.verdict = verdict;
    if (monitor)
        at.detail = monitor->detail();
    finish(at, residual, tolerance, history);
    return at;
}

// Eigen's diagonal preconditioner, polling the cancellation flag each time BiCGSTAB
// applies it (twice per iteration).
class CancellableDiagonalPreconditioner : public Eigen::DiagonalPreconditioner<double> {
  public:
    void set_cancel(const CancelPoll* poll) { m_poll = poll; }

    template <typename Rhs>
    auto solve(const Eigen::MatrixBase<Rhs>& b) const {
        if (m_poll != nullptr)
            m_poll->check();
        return Eigen::DiagonalPreconditioner<double>::solve(b);
    }

  private:
    const CancelPoll* m_poll = nullptr;
};

// BiCGSTAB [vdV92] (Eigen::BiCGSTAB) on S, assembled once as a row-major Eigen matrix
// by merging the rows of A (or I) and −ρ_i F. Eigen's tolerance is the relative
// residual of its recurrence, ‖r‖ / ‖b‖; the true residual is recomputed from A and F
// after each solve, and the solve restarted from its iterate (at most
// kBiCGStabRestarts times) if the recurrence drifted below the tolerance alone.
Attempt bicgstab(const System& s, const std::vector<double>& x0, double r0,
                 const SolverOptions& options, CancelPoll& poll) {
    using SparseRowMajor = Eigen::SparseMatrix<double, Eigen::RowMajor>;
    const int n = s.n;
    const double tolerance = options.tolerance;
    Attempt at;
    at.kind = SolverKind::kBiCGStab;
    at.x = x0;
    History history;
    history.push(r0);
    if (!std::isfinite(r0) || r0 <= tolerance || options.max_iterations == 0) {
        finish(at, r0, tolerance, history);
        return at;
    }

    // S = A − diag(ρ) F, row by row, merging the two sorted rows.
    const std::int64_t nnz_bound =
        static_cast<std::int64_t>(s.F.nonzeros()) +
        (s.A_is_identity ? n : static_cast<std::int64_t>(s.A.val.size()));
    if (nnz_bound > std::numeric_limits<int>::max()) {
        at.verdict = Verdict::kBreakdown;
        at.detail = "S has more nonzeros than Eigen's 32-bit indices can hold";
        finish(at, r0, tolerance, history);
        return at;
    }
    SparseRowMajor S(n, n);
    S.reserve(static_cast<Eigen::Index>(nnz_bound));
    for (int i = 0; i < n; ++i) {
        S.startVec(i);
        std::int64_t f = s.F.row_start[i];
        const std::int64_t f_end = s.F.row_start[i + 1];
        std::int64_t a = s.A_is_identity ? 0 : s.A.row_start[i];
        const std::int64_t a_end = s.A_is_identity ? 1 : s.A.row_start[i + 1];
        auto a_col = [&](std::int64_t k) { return s.A_is_identity ? i : s.A.col[k]; };
        auto a_val = [&](std::int64_t k) { return s.A_is_identity ? 1.0 : s.A.val[k]; };
        while (f < f_end || a < a_end) {
            const int fc = f < f_end ? s.F.col[f] : n;
            const int ac = a < a_end ? a_col(a) : n;
            const int j = std::min(fc, ac);
            double value = 0.0;
            if (ac == j)
                value += a_val(a++);
            if (fc == j)
                value -= s.rho[i] * s.F.value(f++);
            S.insertBack(i, j) = value;
        }
        poll.work(row_nonzeros(s, i));
    }
    S.finalize();

    Eigen::BiCGSTAB<SparseRowMajor, CancellableDiagonalPreconditioner> solver;
    solver.preconditioner().set_cancel(&poll);
    solver.setTolerance(tolerance);
    solver.compute(S);

    const Eigen::Map<const Eigen::VectorXd> b(s.b.data(), n);
    Eigen::VectorXd guess = Eigen::Map<const Eigen::VectorXd>(x0.data(), n);
    double residual = r0;
    double eigen_error = 0.0;
    int restarts = 0;
    Verdict verdict = Verdict::kContinue;
    while (verdict == Verdict::kContinue) {
        if (at.iterations >= options.max_iterations) {
            verdict = Verdict::kIterationCap;
            break;
        }
        solver.setMaxIterations(options.max_iterations - at.iterations);
        Eigen::VectorXd next = solver.solveWithGuess(b, guess);
        poll.check();
        at.iterations += static_cast<int>(solver.iterations());
        eigen_error = solver.error();
        if (!next.allFinite()) {
            // A breakdown of the recurrence (e.g. r̂₀ · v = 0): keep the last finite
            // iterate.
            verdict = Verdict::kBreakdown;
            at.detail = "non-finite iterate";
            break;
        }
        std::copy(next.data(), next.data() + n, at.x.begin());
        guess = std::move(next);
        residual = relative_residual(s, at.x, poll);
        history.push(residual);
        if (!std::isfinite(residual))
            verdict = Verdict::kNotFinite;
        else if (residual <= tolerance)
            verdict = Verdict::kConverged;
        else if (solver.info() != Eigen::Success)
            verdict = Verdict::kIterationCap;
        else if (restarts++ == kBiCGStabRestarts)
            verdict = Verdict::kStagnated;
    }
    at.verdict = verdict;
    if (at.detail.empty())
        at.detail = "Eigen error " + format("%.2e", eigen_error);
    finish(at, residual, tolerance, history);
    return at;
}

// One line of ChannelReport::attempts, e.g.
// "gauss-seidel: diverged after 37 iterations (residual 2.1e+06; residual grew for 50
// consecutive iterations)".
std::string describe(const Attempt& at) {
    std::string line = to_string(at.kind) + ": " + reason_of(at.verdict);
    line += at.verdict == Verdict::kConverged ? " in " : " after ";
    line += std::to_string(at.iterations) +
            (at.iterations == 1 ? " iteration" : " iterations");
    line += " (residual " + format("%.3g", at.residual);
    if (!at.detail.empty())
        line += "; " + at.detail;
    return line + ")";
}

// Whether attempt a left a better iterate than b: a smaller finite residual.
bool better(const Attempt& a, const Attempt& b) {
    if (!std::isfinite(a.residual))
        return false;
    return !std::isfinite(b.residual) || a.residual < b.residual;
}

// solve_channel without the scaling: b exactly as it is given.
ChannelReport solve_as_given(const CsrMatrix& A, bool A_is_identity, const CsrMatrix& F,
                             const std::vector<double>& rho, const std::vector<double>& b,
                             std::vector<double>& x, const SolverOptions& options,
                             const std::atomic<bool>* cancel) {
    CancelPoll poll(cancel);
    poll.check();
    const int n = F.n;
    FEMRAD_CHECK_GE(n, 0);
    FEMRAD_CHECK_EQ(rho.size(), static_cast<std::size_t>(n));
    FEMRAD_CHECK_EQ(b.size(), static_cast<std::size_t>(n));
    FEMRAD_CHECK_EQ(x.size(), static_cast<std::size_t>(n));
    FEMRAD_CHECK(options.tolerance > 0.0 && std::isfinite(options.tolerance));
    FEMRAD_CHECK_GE(options.max_iterations, 0);
    check_csr(F, n, poll);
    if (!A_is_identity)
        check_csr(A, n, poll);

    // The solvers to try, in order (docs/solver.md, "kAuto").
    std::vector<SolverKind> chain;
    switch (options.kind) {
        case SolverKind::kAuto:
            if (A_is_identity)
                chain = {SolverKind::kGaussSeidel, SolverKind::kBiCGStab};
            else
                chain = {SolverKind::kGaussSeidel, SolverKind::kMassIteration,
                         SolverKind::kBiCGStab};
            break;
        case SolverKind::kGaussSeidel:
        case SolverKind::kMassIteration:
        case SolverKind::kBiCGStab:
            chain = {options.kind};
            break;
    }
    FEMRAD_CHECK(!chain.empty());

    ChannelReport report;
    double b_squared = 0.0;
    for (double v : b)
        b_squared += v * v;
    const double b_norm = std::sqrt(b_squared);
    if (!std::isfinite(b_norm)) {
        // Nothing to iterate on: x is left as it is.
        report.solver = to_string(chain.front());
        report.reason = reason_of(Verdict::kNotFinite);
        report.residual = std::numeric_limits<double>::quiet_NaN();
        report.attempts = {report.solver + ": not finite after 0 iterations (‖b‖ = " +
                           format("%g", b_norm) + ")"};
        return report;
    }
    if (b_norm == 0.0) {
        // b = 0: x = 0 solves EQ 5 exactly (the residual is 0 for any S).
        std::fill(x.begin(), x.end(), 0.0);
        report.solver = to_string(chain.front());
        report.converged = true;
        report.reason = "converged";
        report.history = {0.0};
        report.attempts = {report.solver +
                           ": converged in 0 iterations (b = 0, so x = 0)"};
        return report;
    }

    const System s{A, A_is_identity, F, rho, b, n, b_norm};
    const double r0 = relative_residual(s, x, poll);
    std::optional<Attempt> best;
    for (std::size_t c = 0; c < chain.size(); ++c) {
        // kAuto predicts the iteration count of every solver but the last of its chain.
        const bool predict = options.kind == SolverKind::kAuto && c + 1 < chain.size();
        Attempt at;
        switch (chain[c]) {
            case SolverKind::kGaussSeidel:
                at = gauss_seidel(s, x, r0, options, predict, poll);
                break;
            case SolverKind::kMassIteration:
                at = mass_iteration(s, x, options, predict, poll);
                break;
            case SolverKind::kBiCGStab:
            case SolverKind::kAuto:
                at = bicgstab(s, x, r0, options, poll);
                break;
        }
        report.attempts.push_back(describe(at));
        const bool converged = at.verdict == Verdict::kConverged;
        if (!best || converged || better(at, *best))
            best = std::move(at);
        if (converged)
            break;
    }

    Attempt& answer = *best;
    x = std::move(answer.x);
    report.solver = to_string(answer.kind);
    report.converged = answer.verdict == Verdict::kConverged;
    report.reason = reason_of(answer.verdict);
    report.iterations = answer.iterations;
    report.residual = answer.residual;
    report.history = std::move(answer.history);
    return report;
}

}  // namespace

// The system is linear, so it is solved for b scaled by a power of two that brings its
// largest entry to [1, 2), and x is scaled back: exact in binary floating point, and
// it keeps ‖b‖₂ and every product inside the double range whatever the scene's units
// (an emission of 1e-170 squared underflows to 0, one of 1e154 squared overflows).
ChannelReport solve_channel(const CsrMatrix& A, bool A_is_identity, const CsrMatrix& F,
                            const std::vector<double>& rho, const std::vector<double>& b,
                            std::vector<double>& x, const SolverOptions& options,
                            const std::atomic<bool>* cancel) {
    double largest = 0.0;
    for (double v : b)
        largest = std::max(largest, std::abs(v));
    if (!(largest > 0.0) || !std::isfinite(largest))
        return solve_as_given(A, A_is_identity, F, rho, b, x, options, cancel);
    const int k = std::ilogb(largest);
    std::vector<double> bs(b.size());
    for (size_t i = 0; i < b.size(); ++i)
        bs[i] = std::ldexp(b[i], -k);
    for (double& v : x)
        v = std::ldexp(v, -k);
    ChannelReport report =
        solve_as_given(A, A_is_identity, F, rho, bs, x, options, cancel);
    bool finite = true;
    for (double& v : x) {
        v = std::ldexp(v, k);
        finite = finite && std::isfinite(v);
    }
    if (!finite && report.converged) {
        report.converged = false;
        report.reason =
            "the radiosity overflows the double range (above 1.8e308): "
            "express the emission in larger units";
    }
    return report;
}

// ---------------------------------------------------------------------------------------
// The distributed solve (docs/cluster.md): process q holds rows parts[q] (ascending)
// of A, F, ρ and b; x is whole on every process.

namespace {

using Parts = std::vector<std::vector<int>>;

struct LocalSystem {
    const CsrMatrix& A;  // local rows, global columns; ignored when A_is_identity
    bool A_is_identity;
    const CsrMatrix& F;              // local rows, global columns
    const std::vector<double>& rho;  // local rows
    const std::vector<double>& b;    // local rows, scaled (distributed_solve)
    const int* global;               // global index of each local row
    int rows;                        // local rows
    double b_norm;                   // global ‖b‖₂ > 0
    std::size_t b_whole_size;        // every process's rows
};

// (S x)_i of local row r, i = global[r].
double local_S_row_times(const LocalSystem& s, int r, const double* x) {
    const double Ax = s.A_is_identity
                          ? x[s.global[r]]
                          : row_dot(s.A, s.A.row_start[r], s.A.row_start[r + 1], x);
    return Ax - s.rho[r] * row_dot(s.F, s.F.row_start[r], s.F.row_start[r + 1], x);
}

// S_ii = A_ii − ρ_i F_ii of local row r, i = global[r].
double local_diagonal(const LocalSystem& s, int r) {
    const int i = s.global[r];
    const double f_ii = split_at_column(s.F, r, i).second;
    const double a_ii = s.A_is_identity ? 1.0 : split_at_column(s.A, r, i).second;
    return a_ii - s.rho[r] * f_ii;
}

std::int64_t local_row_nonzeros(const LocalSystem& s, int r) {
    std::int64_t nnz = s.F.row_start[r + 1] - s.F.row_start[r] + 1;
    if (!s.A_is_identity)
        nnz += s.A.row_start[r + 1] - s.A.row_start[r];
    return nnz;
}

// Σ over local rows of (b − S x)², x whole.
double local_residual_squared(const LocalSystem& s, const double* x, CancelPoll& poll) {
    double sum = 0.0;
    for (int r = 0; r < s.rows; ++r) {
        const double d = s.b[r] - local_S_row_times(s, r, x);
        sum += d * d;
        poll.work(local_row_nonzeros(s, r));
    }
    return sum;
}

// Every process's rows of `x.size()` vectors at once: each sends its own rows' values,
// every process writes everyone's into place.
void exchange(const Cluster& cluster, const Parts& parts,
              std::span<std::vector<double>* const> x) {
    const int per = static_cast<int>(x.size());
    if (per == 0)
        return;
    const std::vector<int>& own = parts[static_cast<std::size_t>(cluster.rank())];
    const std::size_t rows = own.size();
    std::vector<double> mine(static_cast<std::size_t>(per) * rows);
    for (int a = 0; a < per; ++a)
        for (std::size_t r = 0; r < rows; ++r)
            mine[static_cast<std::size_t>(a) * rows + r] = (*x[a])[own[r]];
    std::vector<int> counts(parts.size());
    std::size_t total = 0;
    for (std::size_t q = 0; q < parts.size(); ++q) {
        counts[q] = per * static_cast<int>(parts[q].size());
        total += static_cast<std::size_t>(counts[q]);
    }
    std::vector<double> all(total);
    cluster.gather(mine, all, counts);
    std::size_t at = 0;
    for (const std::vector<int>& rows_q : parts)
        for (int a = 0; a < per; ++a)
            for (int i : rows_q)
                (*x[a])[i] = all[at++];
}

// Gauss–Seidel within each process's rows, Jacobi between processes [Saa03, §12.4]:
// every process sweeps its rows once in order [TM93, §4.2] with the other processes'
// values of the last exchange, then all values are exchanged and the global residual
// ‖b − S x‖₂ of the exchanged x is summed. The channels still running share the
// exchange. Departure from the single-process Gauss–Seidel: the rows of the other
// processes lag one sweep, so it takes a few more iterations (measured in
// docs/cluster.md), and the residual costs one more product per sweep (the one-sweep-late
// residual of gauss_seidel() needs every row's newest values).
void block_gauss_seidel(const std::array<LocalSystem*, 3>& sys, const Parts& parts,
                        const Cluster& cluster, const SolverOptions& options,
                        const std::array<double, 3>& r0, bool predict,
                        std::array<std::vector<double>, 3>& x,
                        std::array<std::optional<Attempt>, 3>& out, CancelPoll& poll,
                        const std::atomic<bool>* cancel) {
    const double tolerance = options.tolerance;
    std::array<History, 3> history;
    std::array<std::optional<Monitor>, 3> monitor;
    std::array<std::vector<double>, 3> diagonal;
    std::array<Attempt, 3> at;
    std::vector<int> running;
    for (int c = 0; c < 3; ++c) {
        if (!sys[c])
            continue;
        at[c].kind = SolverKind::kGaussSeidel;
        history[c].push(r0[c]);
        if (!std::isfinite(r0[c]) || r0[c] <= tolerance) {
            at[c].x = x[c];
            finish(at[c], r0[c], tolerance, history[c]);
            out[c] = std::move(at[c]);
            continue;
        }
        const LocalSystem& s = *sys[c];
        diagonal[c].resize(s.rows);
        for (int r = 0; r < s.rows; ++r)
            diagonal[c][r] = local_diagonal(s, r);
        monitor[c].emplace(r0[c], tolerance, options.max_iterations, predict);
        running.push_back(c);
    }
    // A zero diagonal anywhere ends Gauss–Seidel everywhere (the same verdict on every
    // process): one maximum over the group for every channel.
    std::array<double, 3> zero{0.0, 0.0, 0.0};
    for (int c : running)
        for (double d : diagonal[c])
            if (d == 0.0 || !std::isfinite(d))
                zero[c] = 1.0;
    cluster.max(zero);
    std::erase_if(running, [&](int c) {
        if (zero[c] == 0.0)
            return false;
        at[c].verdict = Verdict::kBreakdown;
        at[c].detail = "a diagonal entry S_ii is 0 or not finite";
        at[c].x = x[c];
        finish(at[c], r0[c], tolerance, history[c]);
        out[c] = std::move(at[c]);
        return true;
    });

    int k = 0;
    while (!running.empty()) {
        if (k == options.max_iterations) {
            for (int c : running)
                at[c].verdict = Verdict::kIterationCap;
            break;
        }
        // One sweep of every running channel over this process's rows, the channels on
        // threads of their own (no collective operation inside).
        tbb::parallel_for(std::size_t{0}, running.size(), [&](std::size_t a) {
            const int c = running[a];
            const LocalSystem& s = *sys[c];
            CancelPoll channel_poll(cancel);
            double* xc = x[c].data();
            for (int r = 0; r < s.rows; ++r) {
                const int i = s.global[r];
                // [TM93, §4.2] x_i ← (b_i − Σ_{j≠i} S_ij x_j) / S_ii
                const double off = local_S_row_times(s, r, xc) - diagonal[c][r] * xc[i];
                xc[i] = (s.b[r] - off) / diagonal[c][r];
                channel_poll.work(local_row_nonzeros(s, r));
            }
        });
        poll.check();
        ++k;
        std::vector<std::vector<double>*> moving;
        for (int c : running)
            moving.push_back(&x[c]);
        exchange(cluster, parts, moving);
        std::vector<double> r2(running.size());
        tbb::parallel_for(std::size_t{0}, running.size(), [&](std::size_t a) {
            CancelPoll channel_poll(cancel);
            r2[a] = local_residual_squared(*sys[running[a]], x[running[a]].data(),
                                           channel_poll);
        });
        cluster.sum(r2);
        std::vector<int> still;
        for (std::size_t a = 0; a < running.size(); ++a) {
            const int c = running[a];
            const double r = std::sqrt(r2[a]) / sys[c]->b_norm;
            history[c].push(r);
            at[c].residual = r;
            Verdict v = Verdict::kContinue;
            if (!std::isfinite(r))
                v = Verdict::kNotFinite;
            else if (r <= tolerance)
                v = Verdict::kConverged;
            else
                v = monitor[c]->observe(k, r);
            at[c].iterations = k;
            if (v == Verdict::kContinue) {
                still.push_back(c);
                continue;
            }
            at[c].verdict = v;
        }
        running = std::move(still);
    }
    for (int c = 0; c < 3; ++c) {
        if (!sys[c] || out[c])
            continue;
        at[c].x = x[c];
        at[c].detail = monitor[c]->detail();
        finish(at[c], at[c].residual, tolerance, history[c]);
        out[c] = std::move(at[c]);
    }
}

// BiCGSTAB [vdV92] with the diagonal (Jacobi) preconditioner, distributed: vectors of
// rows are local, the two preconditioned directions are exchanged before each product
// with S, and the inner products are summed over the processes. The recurrence residual
// is confirmed by the true residual of the exchanged x (restarted from x, at most
// kBiCGStabRestarts times, when they disagree).
Attempt distributed_bicgstab(const LocalSystem& s, const Parts& parts,
                             const Cluster& cluster, const SolverOptions& options,
                             const std::vector<double>& x0, double r0, CancelPoll& poll) {
    const double tolerance = options.tolerance;
    const int rows = s.rows;
    const int n = static_cast<int>(s.b_whole_size);
    Attempt at;
    at.kind = SolverKind::kBiCGStab;
    at.x = x0;
    History history;
    history.push(r0);
    if (!std::isfinite(r0) || r0 <= tolerance) {
        finish(at, r0, tolerance, history);
        return at;
    }
    std::vector<double> inv_diagonal(rows);
    for (int r = 0; r < rows; ++r) {
        const double d = local_diagonal(s, r);
        inv_diagonal[r] = d != 0.0 && std::isfinite(d) ? 1.0 / d : 1.0;
    }
    auto dot = [&](std::span<const double> u, std::span<const double> v, double& out1,
                   std::span<const double> u2 = {}, std::span<const double> v2 = {},
                   double* out2 = nullptr) {
        std::array<double, 2> d{0.0, 0.0};
        for (int r = 0; r < rows; ++r)
            d[0] += u[r] * v[r];
        if (out2)
            for (int r = 0; r < rows; ++r)
                d[1] += u2[r] * v2[r];
        cluster.sum(std::span<double>(d.data(), out2 ? 2 : 1));
        out1 = d[0];
        if (out2)
            *out2 = d[1];
    };
    // out ← S (D⁻¹ v) for local v; `whole` holds D⁻¹ v for every row afterwards.
    std::vector<double> whole(n, 0.0);
    auto S_times_preconditioned = [&](const std::vector<double>& v,
                                      std::vector<double>& out,
                                      std::vector<double>& y_local) {
        for (int r = 0; r < rows; ++r) {
            y_local[r] = inv_diagonal[r] * v[r];
            whole[s.global[r]] = y_local[r];
        }
        std::vector<double>* w = &whole;
        exchange(cluster, parts, std::span<std::vector<double>* const>(&w, 1));
        for (int r = 0; r < rows; ++r) {
            out[r] = local_S_row_times(s, r, whole.data());
            poll.work(local_row_nonzeros(s, r));
        }
    };
    std::vector<double> r_(rows), rhat(rows), p(rows, 0.0), v(rows, 0.0), sv(rows),
        t(rows), y(rows), z(rows);
    std::vector<double>& x = at.x;
    int k = 0;
    Verdict verdict = Verdict::kContinue;
    double last = r0;
    for (int restart = 0; restart <= kBiCGStabRestarts && verdict == Verdict::kContinue;
         ++restart) {
        for (int r = 0; r < rows; ++r)
            r_[r] = s.b[r] - local_S_row_times(s, r, x.data());
        rhat = r_;
        std::fill(p.begin(), p.end(), 0.0);
        std::fill(v.begin(), v.end(), 0.0);
        double rho_old = 1.0, alpha = 1.0, omega = 1.0;
        while (true) {
            if (k == options.max_iterations) {
                verdict = Verdict::kIterationCap;
                break;
            }
            double rho_k = 0.0;
            dot(rhat, r_, rho_k);
            if (rho_k == 0.0 || !std::isfinite(rho_k)) {
                verdict = Verdict::kBreakdown;
                at.detail = "(r̂, r) = 0";
                break;
            }
            const double beta = (rho_k / rho_old) * (alpha / omega);
            for (int r = 0; r < rows; ++r)
                p[r] = r_[r] + beta * (p[r] - omega * v[r]);
            S_times_preconditioned(p, v, y);
            double rv = 0.0;
            dot(rhat, v, rv);
            if (rv == 0.0 || !std::isfinite(rv)) {
                verdict = Verdict::kBreakdown;
                at.detail = "(r̂, S p) = 0";
                break;
            }
            alpha = rho_k / rv;
            for (int r = 0; r < rows; ++r) {
                x[s.global[r]] += alpha * y[r];
                sv[r] = r_[r] - alpha * v[r];
            }
            S_times_preconditioned(sv, t, z);
            double ts = 0.0, tt = 0.0;
            dot(t, sv, ts, t, t, &tt);
            omega = tt > 0.0 ? ts / tt : 0.0;
            double rr = 0.0;
            for (int r = 0; r < rows; ++r) {
                x[s.global[r]] += omega * z[r];
                r_[r] = sv[r] - omega * t[r];
            }
            dot(r_, r_, rr);
            ++k;
            poll.check();
            last = std::sqrt(rr) / s.b_norm;
            history.push(last);
            if (!std::isfinite(last)) {
                verdict = Verdict::kNotFinite;
                break;
            }
            if (last <= tolerance)
                break;  // confirmed below by the true residual
            if (omega == 0.0) {
                verdict = Verdict::kBreakdown;
                at.detail = "ω = 0";
                break;
            }
            rho_old = rho_k;
        }
        // The true residual of the exchanged x.
        std::vector<double>* xs = &x;
        exchange(cluster, parts, std::span<std::vector<double>* const>(&xs, 1));
        std::array<double, 1> r2{local_residual_squared(s, x.data(), poll)};
        cluster.sum(r2);
        last = std::sqrt(r2[0]) / s.b_norm;
        if (std::isfinite(last) && last <= tolerance)
            verdict = Verdict::kConverged;
    }
    at.iterations = k;
    at.verdict = verdict;
    finish(at, last, tolerance, history);
    return at;
}

}  // namespace

std::array<ChannelReport, 3> distributed_solve(
    const CsrMatrix& A, bool A_is_identity, const CsrMatrix& F,
    const std::array<std::vector<double>, 3>& rho,
    const std::array<std::vector<double>, 3>& b, const Parts& parts,
    std::array<std::vector<double>, 3>& x, const SolverOptions& options,
    const Cluster& cluster, const std::atomic<bool>* cancel) {
    CancelPoll poll(cancel);
    const int me = cluster.rank();
    FEMRAD_CHECK_EQ(parts.size(), static_cast<std::size_t>(cluster.size()));
    std::size_t whole = 0;
    for (const std::vector<int>& p : parts)
        whole += p.size();
    const int n = static_cast<int>(whole);
    const std::vector<int>& own = parts[static_cast<std::size_t>(me)];
    const int rows = static_cast<int>(own.size());
    FEMRAD_CHECK_EQ(F.n, rows);
    FEMRAD_CHECK(options.kind != SolverKind::kMassIteration);
    FEMRAD_CHECK(options.tolerance > 0.0 && std::isfinite(options.tolerance));
    for (int c = 0; c < 3; ++c) {
        FEMRAD_CHECK_EQ(x[c].size(), static_cast<std::size_t>(n));
        FEMRAD_CHECK_EQ(b[c].size(), static_cast<std::size_t>(rows));
    }

    // b scaled per channel by the power of two that brings its largest entry over all
    // processes to [1, 2), as solve_channel does.
    std::array<double, 3> largest{0.0, 0.0, 0.0};
    for (int c = 0; c < 3; ++c)
        for (double v : b[c])
            largest[c] = std::max(largest[c], std::abs(v));
    cluster.max(largest);
    std::array<int, 3> scale{0, 0, 0};
    std::array<std::vector<double>, 3> bs;
    std::array<double, 3> b2{0.0, 0.0, 0.0};
    for (int c = 0; c < 3; ++c) {
        if (largest[c] > 0.0 && std::isfinite(largest[c]))
            scale[c] = std::ilogb(largest[c]);
        bs[c].resize(rows);
        for (int r = 0; r < rows; ++r) {
            bs[c][r] = std::ldexp(b[c][r], -scale[c]);
            b2[c] += bs[c][r] * bs[c][r];
        }
        for (double& v : x[c])
            v = std::ldexp(v, -scale[c]);
    }
    cluster.sum(b2);

    std::array<ChannelReport, 3> reports;
    std::array<std::optional<LocalSystem>, 3> systems;
    std::array<LocalSystem*, 3> live{nullptr, nullptr, nullptr};
    std::array<double, 3> r0{0.0, 0.0, 0.0};
    const std::string first =
        to_string(options.kind == SolverKind::kBiCGStab ? SolverKind::kBiCGStab
                                                        : SolverKind::kGaussSeidel);
    for (int c = 0; c < 3; ++c) {
        const double b_norm = std::sqrt(b2[c]);
        if (!std::isfinite(b_norm)) {
            reports[c].solver = first;
            reports[c].reason = reason_of(Verdict::kNotFinite);
            reports[c].residual = std::numeric_limits<double>::quiet_NaN();
            reports[c].attempts = {first + ": not finite after 0 iterations"};
            continue;
        }
        if (b_norm == 0.0) {
            std::fill(x[c].begin(), x[c].end(), 0.0);
            reports[c].solver = first;
            reports[c].converged = true;
            reports[c].reason = "converged";
            reports[c].history = {0.0};
            reports[c].attempts = {first +
                                   ": converged in 0 iterations (b = 0, so x = 0)"};
            continue;
        }
        systems[c].emplace(LocalSystem{A, A_is_identity, F, rho[c], bs[c], own.data(),
                                       rows, b_norm, whole});
        live[c] = &*systems[c];
    }
    {
        std::array<double, 3> r2{0.0, 0.0, 0.0};
        for (int c = 0; c < 3; ++c)
            if (live[c])
                r2[c] = local_residual_squared(*live[c], x[c].data(), poll);
        cluster.sum(r2);
        for (int c = 0; c < 3; ++c)
            if (live[c])
                r0[c] = std::sqrt(r2[c]) / live[c]->b_norm;
    }

    // Gauss–Seidel first (kAuto, kGaussSeidel), then BiCGSTAB where it failed (kAuto)
    // or alone (kBiCGStab); the best attempt is the answer (docs/cluster.md).
    const std::array<std::vector<double>, 3> x0 = x;
    std::array<std::optional<Attempt>, 3> best;
    std::array<std::vector<std::string>, 3> attempts;
    if (options.kind != SolverKind::kBiCGStab) {
        std::array<std::optional<Attempt>, 3> gs;
        block_gauss_seidel(live, parts, cluster, options, r0,
                           options.kind == SolverKind::kAuto, x, gs, poll, cancel);
        for (int c = 0; c < 3; ++c)
            if (live[c]) {
                attempts[c].push_back(describe(*gs[c]));
                best[c] = std::move(gs[c]);
            }
    }
    for (int c = 0; c < 3; ++c) {
        if (!live[c])
            continue;
        const bool failed = !best[c] || best[c]->verdict != Verdict::kConverged;
        if (failed && options.kind != SolverKind::kGaussSeidel) {
            Attempt at = distributed_bicgstab(*live[c], parts, cluster, options, x0[c],
                                              r0[c], poll);
            attempts[c].push_back(describe(at));
            if (!best[c] || at.verdict == Verdict::kConverged || better(at, *best[c]))
                best[c] = std::move(at);
        }
        Attempt& answer = *best[c];
        x[c] = std::move(answer.x);
        ChannelReport& rep = reports[c];
        rep.solver = to_string(answer.kind);
        rep.converged = answer.verdict == Verdict::kConverged;
        rep.reason = reason_of(answer.verdict);
        rep.iterations = answer.iterations;
        rep.residual = answer.residual;
        rep.history = std::move(answer.history);
        rep.attempts = std::move(attempts[c]);
    }
    for (int c = 0; c < 3; ++c) {
        bool finite = true;
        for (double& v : x[c]) {
            v = std::ldexp(v, scale[c]);
            finite = finite && std::isfinite(v);
        }
        if (!finite && reports[c].converged) {
            reports[c].converged = false;
            reports[c].reason =
                "the radiosity overflows the double range (above 1.8e308): "
                "express the emission in larger units";
        }
    }
    return reports;
}

}  // namespace femrad
