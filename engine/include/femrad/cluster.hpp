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

// The rows [begin, end) one process assembles and keeps.
struct RowRange {
    int begin = 0;
    int end = -1;  // −1: every row
    bool all() const { return end < 0; }
    int size(int n) const { return all() ? n : end - begin; }
};

// Splits rows 0 … cost.size() − 1 into `parts` contiguous ranges of nearly equal total
// cost (cost[i] ≥ 0: what row i costs to compute and to keep). Greedy on the prefix
// sums: range r ends at the first row whose prefix passes (r + 1)/parts of the total, so
// no range exceeds its share by more than one row's cost. Returns parts + 1 boundaries,
// ascending, from 0 to cost.size(); a range may be empty.
std::vector<int> partition_rows(std::span<const double> cost, int parts);

}  // namespace femrad
