// femrad service — a job run by another program (launch.hpp).
#include "launch.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <exception>
#include <stdexcept>
#include <system_error>

namespace femrad::service {
namespace {

constexpr std::size_t kStderrTail = 4096;
constexpr std::size_t kLongestLine = std::size_t{1} << 20;

[[noreturn]] void fail(const char* what) {
    throw std::system_error(errno, std::generic_category(), what);
}

}  // namespace

std::string shell_quote(const std::string& s) {
    std::string q = "'";
    for (char c : s) {
        if (c == '\'')
            q += "'\\''";
        else
            q += c;
    }
    return q + "'";
}

std::filesystem::path own_executable() {
    std::error_code ec;
    std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec)
        throw std::system_error(ec, "cannot find this program's path (/proc/self/exe)");
    return p;
}

LaunchOutcome run_command(const std::string& command,
                          const std::function<void(const std::string&)>& on_line,
                          const CancelToken& cancel, double grace) {
    int out[2], err[2];
    if (::pipe2(out, O_CLOEXEC) != 0)
        fail("pipe");
    if (::pipe2(err, O_CLOEXEC) != 0) {
        ::close(out[0]);
        ::close(out[1]);
        fail("pipe");
    }
    const pid_t pid = ::fork();
    if (pid < 0) {
        for (int fd : {out[0], out[1], err[0], err[1]})
            ::close(fd);
        fail("fork");
    }
    if (pid == 0) {
        // The child: its own process group (so that the whole launch can be ended),
        // stdout and stderr to the pipes, stdin from /dev/null.
        ::setpgid(0, 0);
        const int null = ::open("/dev/null", O_RDONLY);
        if (null >= 0)
            ::dup2(null, 0);
        ::dup2(out[1], 1);
        ::dup2(err[1], 2);
        // Nothing else of the server's: not its listening socket, not the store's lock.
        ::close_range(3, ~0U, 0);
        ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
        ::_exit(127);
    }
    ::setpgid(pid, pid);  // also here: the group exists before either side uses it
    ::close(out[1]);
    ::close(err[1]);

    LaunchOutcome outcome;
    std::string line_buffer;
    std::exception_ptr error;
    bool ending = false;
    auto end_at = std::chrono::steady_clock::time_point::max();
    auto end_group = [&] {
        if (ending)
            return;
        ending = true;
        ::kill(-pid, SIGTERM);
        end_at = std::chrono::steady_clock::now() +
                 std::chrono::milliseconds(static_cast<int>(grace * 1000));
    };
    bool out_open = true, err_open = true;
    char buffer[8192];
    while (out_open || err_open) {
        pollfd fds[2];
        int n = 0;
        if (out_open)
            fds[n++] = {out[0], POLLIN, 0};
        if (err_open)
            fds[n++] = {err[0], POLLIN, 0};
        const int ready = ::poll(fds, n, 100);
        if (ready < 0 && errno != EINTR)
            break;
        for (int k = 0; k < n && ready > 0; ++k) {
            if (!(fds[k].revents & (POLLIN | POLLHUP | POLLERR)))
                continue;
            const ssize_t got = ::read(fds[k].fd, buffer, sizeof buffer);
            const bool is_out = fds[k].fd == out[0];
            if (got <= 0) {
                (is_out ? out_open : err_open) = false;
                continue;
            }
            if (!is_out) {
                outcome.stderr_tail.append(buffer, static_cast<std::size_t>(got));
                if (outcome.stderr_tail.size() > 2 * kStderrTail)
                    outcome.stderr_tail.erase(0,
                                              outcome.stderr_tail.size() - kStderrTail);
                continue;
            }
            line_buffer.append(buffer, static_cast<std::size_t>(got));
            if (line_buffer.size() > kLongestLine &&
                line_buffer.find('\n') == std::string::npos)
                line_buffer.clear();  // not a progress line of ours
            std::size_t at;
            while ((at = line_buffer.find('\n')) != std::string::npos) {
                const std::string line = line_buffer.substr(0, at);
                line_buffer.erase(0, at + 1);
                if (error || ending)
                    continue;
                try {
                    on_line(line);
                } catch (...) {
                    error = std::current_exception();
                    end_group();
                }
            }
        }
        if (cancel.cancelled() && !ending) {
            outcome.cancelled = true;
            end_group();
        }
        if (ending && std::chrono::steady_clock::now() >= end_at) {
            ::kill(-pid, SIGKILL);
            end_at = std::chrono::steady_clock::time_point::max();
        }
    }
    ::close(out[0]);
    ::close(err[0]);
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    // Whatever of the group outlived the shell (a launcher's orphans) goes with it.
    ::kill(-pid, SIGKILL);
    if (WIFEXITED(status))
        outcome.exit_code = WEXITSTATUS(status);
    else if (WIFSIGNALED(status))
        outcome.signal = WTERMSIG(status);
    if (outcome.stderr_tail.size() > kStderrTail)
        outcome.stderr_tail.erase(0, outcome.stderr_tail.size() - kStderrTail);
    if (error)
        std::rethrow_exception(error);
    return outcome;
}

}  // namespace femrad::service
