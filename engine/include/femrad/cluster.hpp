// femrad — one job solved by several processes (an MPI job: docs/cluster.md).
//
// The engine never calls MPI: it sees a Cluster, the few collective operations a
// distributed solve needs, and the program that launched it (the `femrad` command under
// mpirun) supplies them. Every process runs the same solve() on the same job: each builds
// the same mesh, computes the form-factor rows of its own contiguous range of nodes
// (split by partition_rows) and keeps them; the solver exchanges the nodal radiosity
// once per iteration (distributed_solve, solver.hpp). Everything after the solve that
// needs no rows (the error against a reference, probes, images) is done by process 0.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace femrad {

// The collective operations of a group of processes. Every process of the group calls
// each operation in the same order with arguments of the same sizes; a process that
// fails makes the others' calls fail (the launcher ends the group), never wait forever.
class Cluster {
  public:
    virtual ~Cluster() = default;
    virtual int rank() const = 0;  // this process, in [0, size())
    virtual int size() const = 0;  // the processes of the group, ≥ 1
    // values ← the element-wise sum of every process's values.
    virtual void sum(std::span<double> values) const = 0;
    // values ← the element-wise maximum of every process's values.
    virtual void max(std::span<double> values) const = 0;
    // all ← every process's `mine`, concatenated in rank order; counts[r] is the size of
    // process r's part (counts.size() == size(), Σ counts == all.size()).
    virtual void gather(std::span<const double> mine, std::span<double> all,
                        std::span<const int> counts) const = 0;
};

// Process 0's value of `value`, on every process (a decision that depends on time, such
// as an adaptive job's time budget, must be the same everywhere).
double agree(const Cluster& cluster, double value);

// The rows one process assembles and keeps: every row, or the ascending global rows
// listed (local row r is global row rows[r]).
struct RowSet {
    bool all = true;
    std::vector<int> rows;
    int size(int n) const { return all ? n : static_cast<int>(rows.size()); }
    int global(int r) const { return all ? r : rows[static_cast<std::size_t>(r)]; }
};

// Deals rows 0 … cost.size() − 1 to `parts` processes (cost[i] ≥ 0: what row i costs to
// compute and to keep): cut into parts × blocks_per_part blocks of consecutive rows and
// nearly equal cost, each block in order to the process whose blocks cost least so far
// (ties to the lowest rank). Interleaving the blocks spreads rows of every kind (every
// surface, what they see) over every process: the cost a row model does not know is
// shared out too. No process's cost exceeds the mean by more than one block's. With one
// block a process the parts are contiguous, in rank order. Returns the process of
// every row.
std::vector<int> partition_rows(std::span<const double> cost, int parts,
                                int blocks_per_part = 8);

// The blocks a process gets of a collocation system's rows, and of a Galerkin one's:
// more blocks balance better; a Galerkin block's edge makes the elements across it
// computed by both processes (measured in docs/cluster.md).
constexpr int kCollocationBlocks = 16;
constexpr int kGalerkinBlocks = 2;

// The rows of each process, ascending, from partition_rows's owners.
std::vector<std::vector<int>> rows_of_each(std::span<const int> owner, int parts);

}  // namespace femrad
