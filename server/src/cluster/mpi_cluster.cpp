// femrad — femrad::Cluster on MPI_COMM_WORLD (mpi_cluster.hpp): the collective
// operations are MPI_Allreduce and MPI_Allgatherv, the processes on one machine
// MPI_Comm_split_type(MPI_COMM_TYPE_SHARED), a failure MPI_Abort [MPI31].
#include "mpi_cluster.hpp"

#include <mpi.h>

#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

namespace femrad::cluster {
namespace {

// MPI's error codes become exceptions (the default handler would abort silently).
void check(int rc, const char* what) {
    if (rc == MPI_SUCCESS)
        return;
    char text[MPI_MAX_ERROR_STRING];
    int length = 0;
    MPI_Error_string(rc, text, &length);
    throw std::runtime_error(std::string(what) + ": " + std::string(text, length));
}

}  // namespace

bool launched_by_mpi() {
    // Open MPI's mpirun, PMIx launchers (Slurm's srun among them) and MPICH's Hydra.
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"})
        if (std::getenv(v) != nullptr)
            return true;
    return false;
}

std::unique_ptr<MpiCluster> MpiCluster::start_if_launched(int& argc, char**& argv) {
    if (!launched_by_mpi())
        return nullptr;
    int provided = 0;
    check(MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided),
          "MPI_Init_thread");
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    return std::unique_ptr<MpiCluster>(new MpiCluster());
}

MpiCluster::MpiCluster() {
    check(MPI_Comm_rank(MPI_COMM_WORLD, &m_rank), "MPI_Comm_rank");
    check(MPI_Comm_size(MPI_COMM_WORLD, &m_size), "MPI_Comm_size");
    MPI_Comm local;
    check(MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, m_rank, MPI_INFO_NULL,
                              &local),
          "MPI_Comm_split_type");
    check(MPI_Comm_size(local, &m_local_size), "MPI_Comm_size");
    MPI_Comm_free(&local);
}

MpiCluster::~MpiCluster() {
    MPI_Finalize();
}

void MpiCluster::sum(std::span<double> values) const {
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()),
                        MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD),
          "MPI_Allreduce");
}

void MpiCluster::max(std::span<double> values) const {
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), static_cast<int>(values.size()),
                        MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD),
          "MPI_Allreduce");
}

void MpiCluster::gather(std::span<const double> mine, std::span<double> all,
                        std::span<const int> counts) const {
    if (static_cast<int>(counts.size()) != m_size)
        throw std::logic_error("MpiCluster::gather: one count per process");
    std::vector<int> displacements(counts.size(), 0);
    for (std::size_t q = 1; q < counts.size(); ++q)
        displacements[q] = displacements[q - 1] + counts[q - 1];
    check(
        MPI_Allgatherv(mine.data(), static_cast<int>(mine.size()), MPI_DOUBLE, all.data(),
                       counts.data(), displacements.data(), MPI_DOUBLE, MPI_COMM_WORLD),
        "MPI_Allgatherv");
}

void MpiCluster::abort(int code) const {
    MPI_Abort(MPI_COMM_WORLD, code);
    std::_Exit(code);  // MPI_Abort does not return; in case it does
}

}  // namespace femrad::cluster
