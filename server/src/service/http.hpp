// femrad service — `femrad serve`: the HTTP routes around the job manager
// (docs/service.md).
#pragma once

#include <cstddef>
#include <string>

#include "jobs.hpp"

namespace femrad::service {

struct ServeOptions {
    std::string host = "127.0.0.1";
    int port = 8080;  // 0: any free port
    std::string data = "var";
    int http_threads = 16;
    std::size_t max_body = std::size_t{16} << 20;
    // The browser viewer: DIR/public is served at /, and three.js from
    // DIR/node_modules/three at /vendor/three (clients/web/README.md). Empty: no viewer.
    std::string web;
    ManagerOptions manager;
};

// Exit codes of `femrad serve` (docs/service.md).
constexpr int kServeOk = 0;
constexpr int kServeInternal = 3;
constexpr int kServeStoreLocked = 4;
constexpr int kServeCannotBind = 5;

// Opens the store, starts the workers, serves until SIGTERM or SIGINT, then shuts
// down cleanly. Returns the exit code.
int serve(const ServeOptions& options);

}  // namespace femrad::service
