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
    // Bytes that the job bodies being read may claim at once, each claiming its size ×
    // kJsonExpansion (the parsed document and the job made from it); one that does not
    // fit is answered 503 (413 when it could never fit).
    std::size_t max_request_memory = std::size_t{1} << 30;
    // Open connections; one more first closes the longest-idle one, else it is
    // answered 503 with Retry-After and closed.
    int max_connections = 512;
    // Seconds: a connection with no request in progress is closed after
    // idle_timeout; a request's headers must arrive within header_timeout of its
    // first byte, the whole request (headers and body) within request_timeout; a
    // response must be written within write_timeout. On SIGTERM requests in flight
    // get stop_grace to finish, then the server exits regardless.
    double idle_timeout = 5;
    double header_timeout = 10;
    double request_timeout = 30;
    double write_timeout = 30;
    double stop_grace = 2;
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
