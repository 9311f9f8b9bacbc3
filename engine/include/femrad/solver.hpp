// femrad — solvers for the radiosity system (A − K) B = E [TM93, EQ 5], one colour
// channel at a time.
#pragma once

#include <atomic>
#include <femrad/pod_array.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace femrad {

// A square sparse matrix in compressed rows, indices ascending within a row.
struct CsrMatrix {
    int n = 0;
    std::vector<std::int64_t> row_start;  // n + 1 entries
    PodArray<int> col;  // PodArray: appended row by row without a second copy
    // The values: in `val`, or in `val_single` when the matrix is stored in single
    // precision (single() — K of a large job, KValues); the other one is empty.
    PodArray<double> val;
    PodArray<float> val_single;

    bool single() const { return !val_single.empty(); }
    std::size_t nonzeros() const { return col.size(); }
    double value(std::int64_t k) const {
        return single() ? static_cast<double>(val_single[static_cast<std::size_t>(k)])
                        : val[static_cast<std::size_t>(k)];
    }
    std::size_t bytes() const {
        return row_start.size() * sizeof(std::int64_t) + col.size() * sizeof(int) +
               val.size() * sizeof(double) + val_single.size() * sizeof(float);
    }
};

// How K's values are stored. A float keeps 24 bits: each entry is rounded by at most
// 6e-8 of itself, far below the hemicube's sampling error of any row (docs/solver.md,
// "K in single precision", measures the change of the solution).
enum class KValues {
    kAuto,    // double, and float once K in double would pass kSingleKBytes
    kFloat,   // single precision (8 bytes an entry with its column, not 12)
    kDouble,  // double precision
};
// The size of K in double precision above which kAuto stores it in single precision.
// Low, because the switch holds K in double and its float copy at once (1.5× this).
constexpr std::size_t kSingleKBytes = std::size_t{256} << 20;

enum class SolverKind {
    kAuto,         // Gauss–Seidel; for Galerkin p ≥ 2 or when it fails, the fallbacks
    kGaussSeidel,  // plain Gauss–Seidel on (A − K) B = E [TM93, §4.2]
    kMassIteration,  // A B⁽ᵏ⁺¹⁾ = E + K B⁽ᵏ⁾, A factorised once (sparse Cholesky)
    kBiCGStab,  // Krylov (Eigen's BiCGSTAB, diagonal preconditioner), for ρ near 1
};

struct SolverOptions {
    SolverKind kind = SolverKind::kAuto;
    double tolerance = 1e-6;  // relative residual ‖E − (A − K) B‖₂ / ‖E‖₂
    int max_iterations = 10000;         // per channel
    KValues k_values = KValues::kAuto;  // K's storage, chosen by the assembly
};

// What happened in one channel's solve.
struct ChannelReport {
    std::string solver;  // the solver that produced the answer
    bool converged = false;
    std::string reason;  // "converged", "diverged", "stagnated",
                         // "iteration cap reached", "not finite", ...
    int iterations = 0;
    double residual = 0.0;              // final relative residual
    std::vector<double> history;        // relative residual per iteration (at most 1000
                                        // entries: evenly thinned beyond that)
    std::vector<std::string> attempts;  // solvers tried, in order, with their outcome
};

// Solves (A − diag(rho) F) x = b: K = diag(rho) F, so that one F serves the three
// colour channels (rho is the reflectance of each row's surface in this channel).
// `A` is the identity when `A_is_identity` (collocation; A is then ignored), else the
// Galerkin mass matrix (symmetric positive definite). `x` holds the initial guess on
// entry (size n) and the answer on exit. A system that does not converge is not an
// exception: the report says so (converged = false, with the reason) and x holds the
// last iterate. Throws Cancelled (error.hpp) when *cancel becomes true.
ChannelReport solve_channel(const CsrMatrix& A, bool A_is_identity, const CsrMatrix& F,
                            const std::vector<double>& rho, const std::vector<double>& b,
                            std::vector<double>& x, const SolverOptions& options,
                            const std::atomic<bool>* cancel = nullptr);

class Cluster;

// The three channels of (A − diag(ρ_c) F) x_c = b_c solved by a group of processes
// (cluster.hpp, docs/cluster.md). Process q holds rows parts[q] (ascending; every row
// is one process's) of A, F, ρ_c and b_c (local row r is global row parts[q][r]; the
// columns are global);
// x_c holds every row's initial guess on entry and the answer on exit, the same on
// every process. Gauss–Seidel within a process's rows and Jacobi between processes,
// the values exchanged once per iteration and the convergence test on the global
// relative residual; kAuto falls back to a distributed BiCGSTAB where Gauss–Seidel
// fails, as solve_channel does. Mass iteration needs all of A in one place and is not
// offered (options.kind must not be kMassIteration).
std::array<ChannelReport, 3> distributed_solve(
    const CsrMatrix& A, bool A_is_identity, const CsrMatrix& F,
    const std::array<std::vector<double>, 3>& rho,
    const std::array<std::vector<double>, 3>& b,
    const std::vector<std::vector<int>>& parts, std::array<std::vector<double>, 3>& x,
    const SolverOptions& options, const Cluster& cluster,
    const std::atomic<bool>* cancel = nullptr);

}  // namespace femrad
