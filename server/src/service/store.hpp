// femrad service — the store: one directory that holds every job's files, written so
// that a crash at any instant leaves each file either old or new, never half-written
// (docs/service.md, "The store").
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace femrad::service {

// Thrown when another running server holds the store.
class StoreLocked : public std::runtime_error {
  public:
    using std::runtime_error::runtime_error;
};

// Writes `bytes` to `path` atomically: a temporary file in the same directory, fsync,
// rename over `path`, fsync of the directory. Throws std::runtime_error on failure
// (and leaves `path` as it was).
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

// The whole file, or nothing when it does not exist or cannot be read.
std::optional<std::string> read_file(const std::filesystem::path& path);

class Store {
  public:
    // Opens (creating when missing) the store at `dir` and takes its lock for the life
    // of this object. Throws StoreLocked when another process holds it.
    explicit Store(std::filesystem::path dir);
    ~Store();
    Store(const Store&) = delete;
    Store& operator=(const Store&) = delete;

    const std::filesystem::path& dir() const { return m_dir; }

    // The ids of the job directories, after removing the temporaries that a crash can
    // leave behind (files and directories whose names start with ".tmp").
    std::vector<std::string> recover();

    // Creates a job's directory with its first files, all at once: the directory is
    // built under a temporary name and renamed into place.
    void create_job(const std::string& id,
                    const std::vector<std::pair<std::string, std::string>>& files);
    void write(const std::string& id, const std::string& name, std::string_view bytes);
    // Makes a file written elsewhere in the job's directory (under a name starting with
    // ".tmp") the job's `name`, with the same guarantees as write(): fsync, rename,
    // fsync of the directory.
    void commit(const std::string& id, const std::string& name,
                const std::filesystem::path& written);
    std::optional<std::string> read(const std::string& id, const std::string& name) const;
    bool exists(const std::string& id, const std::string& name) const;
    void remove(const std::string& id, const std::string& name);
    // Removes a job's directory and everything in it.
    void remove_job(const std::string& id);

  private:
    std::filesystem::path job_dir(const std::string& id) const;

    std::filesystem::path m_dir;
    int m_lock_fd = -1;
};

}  // namespace femrad::service
