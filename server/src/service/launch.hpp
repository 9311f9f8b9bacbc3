// femrad service — a job run by another program: `femrad solve` under an MPI launcher
// (ManagerOptions::mpi, docs/cluster.md).
#pragma once

#include <femrad/job.hpp>

#include <filesystem>
#include <functional>
#include <string>

namespace femrad::service {

struct LaunchOutcome {
    bool cancelled = false;   // `cancel` was set and the group was ended
    int exit_code = -1;       // the command's exit status, or −1 when a signal ended it
    int signal = 0;           // the signal that ended it, or 0
    std::string stderr_tail;  // the last lines it wrote on standard error (a few KB)
};

// Runs `command` with /bin/sh in a process group of its own, handing each line it
// writes on standard output to `on_line` (on this thread) and keeping the tail of its
// standard error. When `cancel` is set, or `on_line` throws, the group is ended
// (SIGTERM, then SIGKILL after `grace` seconds); an exception from on_line is rethrown
// once the group is gone. Returns when the command and its group have ended.
LaunchOutcome run_command(const std::string& command,
                          const std::function<void(const std::string&)>& on_line,
                          const CancelToken& cancel, double grace = 5.0);

// `s` quoted for /bin/sh.
std::string shell_quote(const std::string& s);

// This program's own path (/proc/self/exe).
std::filesystem::path own_executable();

}  // namespace femrad::service
