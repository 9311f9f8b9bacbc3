// femrad service — the store (docs/service.md): atomic files, the lock, recovery.
#include "store.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

namespace femrad::service {
namespace fs = std::filesystem;
namespace {

constexpr const char* kTempPrefix = ".tmp";

std::string errno_text() {
    return std::strerror(errno);
}

// A name no other writer in this process or another uses at the same time.
std::string temp_name(const std::string& base) {
    static std::atomic<unsigned long> counter{0};
    thread_local std::mt19937_64 rng(std::random_device{}());
    std::ostringstream s;
    s << kTempPrefix << "." << getpid() << "." << counter++ << "." << (rng() & 0xffffff)
      << "." << base;
    return s.str();
}

void fsync_path(const fs::path& path, int flags) {
    const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
    if (fd < 0)
        throw std::runtime_error("store: cannot open " + path.string() + ": " +
                                 errno_text());
    const int rc = ::fsync(fd);
    const int saved = errno;
    ::close(fd);
    if (rc != 0) {
        errno = saved;
        throw std::runtime_error("store: fsync " + path.string() + ": " + errno_text());
    }
}

void fsync_dir(const fs::path& dir) {
    fsync_path(dir, O_RDONLY | O_DIRECTORY);
}

void write_all(int fd, std::string_view bytes, const fs::path& path) {
    while (!bytes.empty()) {
        const ssize_t n = ::write(fd, bytes.data(), bytes.size());
        if (n < 0) {
            if (errno == EINTR)
                continue;
            throw std::runtime_error("store: write " + path.string() + ": " +
                                     errno_text());
        }
        bytes.remove_prefix(static_cast<size_t>(n));
    }
}

bool is_job_id(const std::string& s) {
    if (s.size() != 32)
        return false;
    for (char c : s)
        if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f')))
            return false;
    return true;
}

// Renames a complete, synced file over `path` and syncs the directory; on failure the
// temporary is removed and `path` stays as it was.
void rename_into_place(const fs::path& tmp, const fs::path& path) {
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        const std::string why = errno_text();
        ::unlink(tmp.c_str());
        throw std::runtime_error("store: rename to " + path.string() + ": " + why);
    }
    fsync_dir(path.parent_path());
}

}  // namespace

void write_file_atomic(const fs::path& path, std::string_view bytes) {
    const fs::path tmp = path.parent_path() / temp_name(path.filename().string());
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0)
        throw std::runtime_error("store: cannot create " + tmp.string() + ": " +
                                 errno_text());
    try {
        write_all(fd, bytes, tmp);
        if (::fsync(fd) != 0)
            throw std::runtime_error("store: fsync " + tmp.string() + ": " +
                                     errno_text());
    } catch (...) {
        ::close(fd);
        ::unlink(tmp.c_str());
        throw;
    }
    ::close(fd);
    rename_into_place(tmp, path);
}

std::optional<std::string> read_file(const fs::path& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return std::nullopt;
    std::ostringstream s;
    s << f.rdbuf();
    if (f.bad())
        return std::nullopt;
    return s.str();
}

Store::Store(fs::path dir) : m_dir(std::move(dir)) {
    std::error_code ec;
    fs::create_directories(m_dir / "jobs", ec);
    if (ec)
        throw std::runtime_error("store: cannot create " + (m_dir / "jobs").string() +
                                 ": " + ec.message());
    const fs::path lock = m_dir / "LOCK";
    m_lock_fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (m_lock_fd < 0)
        throw std::runtime_error("store: cannot open " + lock.string() + ": " +
                                 errno_text());
    if (::flock(m_lock_fd, LOCK_EX | LOCK_NB) != 0) {
        const int saved = errno;
        ::close(m_lock_fd);
        m_lock_fd = -1;
        if (saved == EWOULDBLOCK)
            throw StoreLocked("store " + m_dir.string() +
                              " is in use by another femrad server (" + lock.string() +
                              " is locked)");
        errno = saved;
        throw std::runtime_error("store: cannot lock " + lock.string() + ": " +
                                 errno_text());
    }
    // Record who holds the lock, for a person looking at the directory.
    const std::string pid = std::to_string(getpid()) + "\n";
    if (::ftruncate(m_lock_fd, 0) == 0)
        (void)!::pwrite(m_lock_fd, pid.data(), pid.size(), 0);
}

Store::~Store() {
    if (m_lock_fd >= 0)
        ::close(m_lock_fd);  // releases the flock
}

fs::path Store::job_dir(const std::string& id) const {
    if (!is_job_id(id))
        throw std::logic_error("store: not a job id: " + id);
    return m_dir / "jobs" / id;
}

std::vector<std::string> Store::recover() {
    std::vector<std::string> ids;
    const fs::path jobs = m_dir / "jobs";
    for (const auto& entry : fs::directory_iterator(jobs)) {
        const std::string name = entry.path().filename().string();
        if (name.rfind(kTempPrefix, 0) == 0) {
            fs::remove_all(entry.path());
            continue;
        }
        if (!entry.is_directory() || !is_job_id(name))
            continue;  // not ours: left alone
        for (const auto& f : fs::directory_iterator(entry.path()))
            if (f.path().filename().string().rfind(kTempPrefix, 0) == 0)
                fs::remove_all(f.path());
        ids.push_back(name);
    }
    fsync_dir(jobs);
    return ids;
}

void Store::create_job(const std::string& id,
                       const std::vector<std::pair<std::string, std::string>>& files) {
    const fs::path final_dir = job_dir(id);
    const fs::path tmp = m_dir / "jobs" / temp_name(id);
    fs::create_directory(tmp);
    try {
        for (const auto& [name, bytes] : files)
            write_file_atomic(tmp / name, bytes);
        if (::rename(tmp.c_str(), final_dir.c_str()) != 0)
            throw std::runtime_error("store: rename to " + final_dir.string() + ": " +
                                     errno_text());
    } catch (...) {
        std::error_code ec;
        fs::remove_all(tmp, ec);
        throw;
    }
    fsync_dir(m_dir / "jobs");
}

void Store::write(const std::string& id, const std::string& name,
                  std::string_view bytes) {
    write_file_atomic(job_dir(id) / name, bytes);
}

void Store::commit(const std::string& id, const std::string& name,
                   const fs::path& written) {
    fsync_path(written, O_RDONLY);
    rename_into_place(written, job_dir(id) / name);
}

std::optional<std::string> Store::read(const std::string& id,
                                       const std::string& name) const {
    return read_file(job_dir(id) / name);
}

bool Store::exists(const std::string& id, const std::string& name) const {
    std::error_code ec;
    return fs::exists(job_dir(id) / name, ec);
}

void Store::remove(const std::string& id, const std::string& name) {
    std::error_code ec;
    fs::remove(job_dir(id) / name, ec);
}

void Store::remove_job(const std::string& id) {
    const fs::path dir = job_dir(id);
    // Rename first so that a crash mid-removal leaves a temporary, not a broken job.
    const fs::path tmp = m_dir / "jobs" / temp_name(id);
    if (::rename(dir.c_str(), tmp.c_str()) != 0)
        throw std::runtime_error("store: cannot remove " + dir.string() + ": " +
                                 errno_text());
    fsync_dir(m_dir / "jobs");
    std::error_code ec;
    fs::remove_all(tmp, ec);
}

}  // namespace femrad::service
