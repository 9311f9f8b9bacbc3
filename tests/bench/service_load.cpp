// femrad service benchmark: the overhead of the service over `femrad solve` for the same
// job, and a bounded load test of GET /v1/jobs/{id} while a solve runs (docs/service.md,
// "Benchmarks"). Starts the real binary on a free loopback port with a fresh store.
//
//   femrad_service_load FEMRAD_BINARY [--seconds S] [--clients C]
//
// Prints the figures; it has no pass/fail verdict (targets: ≥ 2,000 req/s, p99 < 50 ms,
// overhead < 5 %).
#include <httplib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

// The server as a child process; its first line of output gives the port.
class ServerProcess {
  public:
    ServerProcess(const std::string& binary, const std::string& data) {
        int out[2];
        if (pipe(out) != 0)
            throw std::runtime_error("pipe failed");
        m_pid = fork();
        if (m_pid == 0) {
            dup2(out[1], STDOUT_FILENO);
            close(out[0]);
            close(out[1]);
            execl(binary.c_str(), binary.c_str(), "serve", "--port", "0", "--data",
                  data.c_str(), "--http-threads", "16", static_cast<char*>(nullptr));
            _exit(127);
        }
        close(out[1]);
        std::string line;
        char c;
        while (read(out[0], &c, 1) == 1 && c != '\n')
            line += c;
        close(out[0]);
        const auto colon = line.rfind(':');
        if (line.find("listening on") == std::string::npos || colon == std::string::npos)
            throw std::runtime_error("the server did not start: '" + line + "'");
        m_port = std::stoi(line.substr(colon + 1));
    }
    ~ServerProcess() {
        kill(m_pid, SIGTERM);
        int status = 0;
        waitpid(m_pid, &status, 0);
    }
    int port() const { return m_port; }

  private:
    pid_t m_pid = -1;
    int m_port = 0;
};

json post_job(httplib::Client& cli, const json& job) {
    auto res = cli.Post("/v1/jobs", job.dump(), "application/json");
    if (!res || res->status != 202)
        throw std::runtime_error("POST /v1/jobs failed: " +
                                 (res ? res->body : std::string("no response")));
    return json::parse(res->body);
}

std::string wait_until_finished(httplib::Client& cli, const std::string& id,
                                double poll_seconds) {
    for (;;) {
        auto res = cli.Get("/v1/jobs/" + id);
        if (!res || res->status != 200)
            throw std::runtime_error("GET status failed");
        const std::string st = json::parse(res->body)["status"];
        if (st != "queued" && st != "running")
            return st;
        std::this_thread::sleep_for(std::chrono::duration<double>(poll_seconds));
    }
}

double percentile(std::vector<double> v, double p) {
    if (v.empty())
        return 0.0;
    std::sort(v.begin(), v.end());
    const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * v.size()));
    return v[k];
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr,
                     "usage: femrad_service_load FEMRAD_BINARY [--seconds S] "
                     "[--clients C]\n");
        return 2;
    }
    const std::string binary = argv[1];
    double seconds = 5.0;
    int clients = 4;
    for (int i = 2; i + 1 < argc; i += 2) {
        const std::string a = argv[i];
        if (a == "--seconds")
            seconds = std::atof(argv[i + 1]);
        else if (a == "--clients")
            clients = std::atoi(argv[i + 1]);
    }
    const std::filesystem::path tmp = std::filesystem::temp_directory_path() /
                                      ("femrad-load-" + std::to_string(getpid()));
    std::filesystem::create_directories(tmp);

    // The job: cornell, quadratic collocation, about 2,000 nodes, N = 100.
    const json job = {{"scene", "cornell"},
                      {"mesh", {{"max_edge", 60}}},
                      {"basis", {{"degree", 2}}},
                      {"hemicube", {{"resolution", 100}}}};
    {
        std::ofstream f(tmp / "job.json");
        f << job.dump();
    }

    int rc = 0;
    try {
        // 1. The same job through `femrad solve` (writing the result as the service
        // does) and through the service, neither under load; best of 3 each.
        double cli_best = 1e300, service_best = 1e300;
        for (int rep = 0; rep < 3; ++rep) {
            const Clock::time_point t = Clock::now();
            const std::string cmd = "'" + binary + "' solve '" +
                                    (tmp / "job.json").string() + "' -o '" +
                                    (tmp / "result.json").string() + "' 2>/dev/null";
            if (std::system(cmd.c_str()) != 0)
                throw std::runtime_error("femrad solve failed");
            cli_best = std::min(cli_best, seconds_since(t));
        }
        {
            ServerProcess server(binary, (tmp / "store-overhead").string());
            httplib::Client cli("127.0.0.1", server.port());
            for (int rep = 0; rep < 3; ++rep) {
                const Clock::time_point t = Clock::now();
                const json st = post_job(cli, job);
                if (wait_until_finished(cli, st["id"], 0.01) != "succeeded")
                    throw std::runtime_error("the service job did not succeed");
                service_best = std::min(service_best, seconds_since(t));
            }
        }
        std::printf("job: cornell, degree 2, max_edge 60, N = 100 (best of 3)\n");
        std::printf("  femrad solve          %.3f s (process start to result written)\n",
                    cli_best);
        std::printf(
            "  service               %.3f s (POST to succeeded, polled every 10 ms)\n",
            service_best);
        std::printf("  overhead              %+.1f %%\n",
                    100.0 * (service_best - cli_best) / cli_best);

        // 2. GET /v1/jobs/{id} from `clients` keep-alive connections while a solve runs.
        ServerProcess server(binary, (tmp / "store-load").string());
        httplib::Client cli("127.0.0.1", server.port());
        json big = job;
        big["mesh"]["max_edge"] = 30;  // long enough to outlast the load
        const std::string id = post_job(cli, big)["id"];
        std::atomic<bool> stop{false};
        std::atomic<long> errors{0};
        std::vector<std::vector<double>> latencies(clients);
        std::vector<std::thread> threads;
        const Clock::time_point t0 = Clock::now();
        for (int c = 0; c < clients; ++c)
            threads.emplace_back([&, c] {
                httplib::Client client("127.0.0.1", server.port());
                client.set_keep_alive(true);
                client.set_tcp_nodelay(true);
                while (!stop.load(std::memory_order_relaxed)) {
                    const Clock::time_point t = Clock::now();
                    auto res = client.Get("/v1/jobs/" + id);
                    if (!res || res->status != 200)
                        ++errors;
                    latencies[c].push_back(seconds_since(t) * 1e3);
                }
            });
        std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
        stop = true;
        for (auto& t : threads)
            t.join();
        const double elapsed = seconds_since(t0);
        std::vector<double> all;
        for (const auto& l : latencies)
            all.insert(all.end(), l.begin(), l.end());
        auto st = cli.Get("/v1/jobs/" + id);
        const json status = json::parse(st->body);
        std::printf(
            "load: GET /v1/jobs/{id}, %d keep-alive clients, %.1f s, while a solve "
            "runs (%s, %.0f%% done at the end)\n",
            clients, elapsed, status["status"].get<std::string>().c_str(),
            100.0 * status["progress"]["fraction"].get<double>());
        std::printf("  requests              %zu (%ld errors)\n", all.size(),
                    errors.load());
        std::printf("  throughput            %.0f req/s\n",
                    static_cast<double>(all.size()) / elapsed);
        std::printf("  latency p50 / p99     %.3f / %.3f ms (max %.3f ms)\n",
                    percentile(all, 0.5), percentile(all, 0.99), percentile(all, 1.0));
        cli.Post("/v1/jobs/" + id + ":cancel", "", "application/json");
    } catch (const std::exception& e) {
        std::fprintf(stderr, "femrad_service_load: %s\n", e.what());
        rc = 1;
    }
    std::error_code ec;
    std::filesystem::remove_all(tmp, ec);
    return rc;
}
