// femrad — the `femrad` program's side of a distributed solve: MPI (docs/cluster.md).
//
// The engine sees only femrad::Cluster; this is the one implementation, on
// MPI_COMM_WORLD. MPI is started only when a launcher (mpirun, mpiexec) started the
// process, so that `femrad` run on its own is exactly the program it is without MPI.
#pragma once

#include <femrad/cluster.hpp>

#include <memory>

namespace femrad::cluster {

class MpiCluster final : public Cluster {
  public:
    // MPI started (MPI_Init_thread, the calls made from the main thread only) if a
    // launcher started this process, else none. The group ends with the object
    // (MPI_Finalize).
    static std::unique_ptr<MpiCluster> start_if_launched(int& argc, char**& argv);
    ~MpiCluster() override;
    MpiCluster(const MpiCluster&) = delete;
    MpiCluster& operator=(const MpiCluster&) = delete;

    int rank() const override { return m_rank; }
    int size() const override { return m_size; }
    // The processes of the group on this machine (MPI_COMM_TYPE_SHARED), this one
    // included: they share its cores.
    int local_size() const { return m_local_size; }
    void sum(std::span<double> values) const override;
    void max(std::span<double> values) const override;
    void gather(std::span<const double> mine, std::span<double> all,
                std::span<const int> counts) const override;

    // Ends every process of the group with `code` (a failure on one process must not
    // leave the others waiting in a collective operation).
    [[noreturn]] void abort(int code) const;

  private:
    MpiCluster();
    int m_rank = 0, m_size = 1, m_local_size = 1;
};

// Whether this process was started by an MPI launcher (its environment says so).
bool launched_by_mpi();

}  // namespace femrad::cluster
