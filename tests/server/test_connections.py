"""Connections that stall, flood or misbehave (docs/service.md, 'Connections'): health
and job status stay answerable, deadlines close what stalls, the connection cap answers
503, SIGTERM finishes whatever the clients do, one server per port and per store, kill
-9 under stalled clients loses no acknowledged job, and the HTTP edge cases of the
request head (pipelining, header count, Content-Length, encoded separators, ranges).

Usage: test_connections.py BINARY SCHEMA_DIR (see service.py).
"""
import http.client
import json
import pathlib
import shutil
import socket
import subprocess
import sys
import threading
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import (  # noqa: E402
    TINY_JOB, Server, ServiceTest, check_response, free_store, SharedServerTest)

# How long one answer may take while the server is under a stall attack. A request on a
# free loopback server takes a few milliseconds; a dropped SYN costs 1 s.
FAST = 0.9


def timed_get(server, path="/healthz", timeout=5.0, headers=None):
    """One GET on a new connection: (seconds, status or the exception's name)."""
    t0 = time.monotonic()
    conn = http.client.HTTPConnection(server.host, server.port, timeout=timeout)
    try:
        conn.request("GET", path, headers=headers or {})
        r = conn.getresponse()
        r.read()
        return time.monotonic() - t0, r.status
    except (OSError, http.client.HTTPException) as e:
        return time.monotonic() - t0, type(e).__name__
    finally:
        conn.close()


class Headers(dict):
    """Header fields by lower-case name; get() takes any case."""

    def get(self, key, default=None):
        return super().get(key.lower(), default)


def read_response(sock, timeout=10.0):
    """One response from a raw socket: (status, headers, body bytes, rest); None when
    the connection closes first."""
    return read_response_from(sock, b"", timeout)


def closed_within(sock, seconds):
    """True when the server closes the connection (EOF or reset, after any response)
    within `seconds`."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        sock.settimeout(max(0.05, deadline - time.monotonic()))
        try:
            if not sock.recv(65536):
                return True
        except socket.timeout:
            return False
        except OSError:
            return True
    return False


class Trickler:
    """Sockets that each send their first bytes, then one more byte every `interval`
    seconds from a background thread (a slow-loris header or a slow body)."""

    def __init__(self, server, first, n, interval=1.0, byte=b"a"):
        self.socks = []
        for _ in range(n):
            s = socket.create_connection((server.host, server.port), timeout=5)
            if first:
                s.sendall(first)
            self.socks.append(s)
        self.interval = interval
        self.byte = byte
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while not self.stopped.wait(self.interval):
            for s in self.socks:
                try:
                    s.send(self.byte)
                except OSError:
                    pass

    def close(self):
        self.stopped.set()
        self.thread.join()
        for s in self.socks:
            s.close()


def slow_loris_head():
    return b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: "


def slow_body_head(length):
    return (f"POST /v1/jobs:validate HTTP/1.1\r\nHost: x\r\nContent-Type: application/json"
            f"\r\nContent-Length: {length}\r\n\r\n").encode() + b'{"scene": "cornell", "x": "'


class Connections(ServiceTest):
    def assertFast(self, server, what, n=5, path="/healthz"):
        """`n` requests on new connections, each answered 200 within FAST."""
        times = []
        for _ in range(n):
            t, status = timed_get(server, path, timeout=5)
            self.assertEqual(status, 200, f"{what}: {path} gave {status} after {t:.2f} s")
            times.append(t)
        self.assertLess(max(times), FAST, f"{what}: {path} took {max(times):.2f} s")
        return max(times)

    # ---- stalls ------------------------------------------------------------------

    def test_slow_loris_headers(self):
        # 20 clients sending a header byte every second: more than the 16 request
        # threads. Health and status stay fast; each stalled request is answered 408
        # and closed at the header deadline.
        with Server(extra_args=["--header-timeout", "3"]) as s:
            job_id = s.submit(TINY_JOB).body["id"]
            t0 = time.monotonic()
            loris = Trickler(s, slow_loris_head(), 20, interval=1.0)
            try:
                time.sleep(0.5)
                self.assertFast(s, "20 slow-loris clients")
                self.assertFast(s, "20 slow-loris clients", path=f"/v1/jobs/{job_id}")
                for sock in loris.socks:
                    left = 3.0 + 2.0 - (time.monotonic() - t0)
                    r = read_response(sock, timeout=max(0.1, left))
                    self.assertIsNotNone(r, "closed without a 408")
                    self.assertEqual(r[0], 408, r)
                    check_response(r[0], r[1], r[2], self.schemas, "408")
                    self.assertTrue(closed_within(sock, 2.0), "not closed after the 408")
            finally:
                loris.close()
            s.healthy()

    def test_slow_bodies(self):
        # 20 small bodies (read by the server without a thread) and 12 large ones (over
        # the buffered size: they take threads, at most half of them), each a byte a
        # second: health stays fast, and the request deadline answers 408.
        with Server(extra_args=["--request-timeout", "4", "--header-timeout", "2"]) as s:
            t0 = time.monotonic()
            small = Trickler(s, slow_body_head(100000), 20)
            large = Trickler(s, slow_body_head(2 << 20), 12)
            try:
                time.sleep(0.5)
                self.assertFast(s, "32 slow bodies")
                for sock in small.socks + large.socks:
                    left = 4.0 + 2.0 - (time.monotonic() - t0)
                    r = read_response(sock, timeout=max(0.1, left))
                    self.assertIsNotNone(r, "closed without a 408")
                    self.assertEqual(r[0], 408, r[:3])
                    check_response(r[0], r[1], r[2], self.schemas, "408")
            finally:
                small.close()
                large.close()
            s.healthy()

    def test_clients_that_do_not_read(self):
        # 24 clients, more than the 16 request threads, each pipelining 300 requests for
        # the OpenAPI document (8.6 MB of responses) into a 4 KiB receive buffer and
        # reading none of it. A response the socket does not take is written by the
        # reactor, so no request thread waits for them: health and status stay fast.
        # Each is cut (reset) at the write deadline.
        with Server(extra_args=["--write-timeout", "3"]) as s:
            job_id = s.submit(TINY_JOB).body["id"]
            doc = len(s.request("GET", "/openapi.json").raw)
            raw = b"GET /openapi.json HTTP/1.1\r\nHost: x\r\n\r\n" * 300
            t0 = time.monotonic()
            socks = []
            try:
                for _ in range(24):
                    k = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                    k.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                    k.settimeout(5)
                    k.connect((s.host, s.port))
                    k.sendall(raw)
                    socks.append(k)
                time.sleep(0.5)
                self.assertFast(s, "24 clients not reading")
                self.assertFast(s, "24 clients not reading", path=f"/v1/jobs/{job_id}")
                time.sleep(max(0.0, 3.0 + 1.0 - (time.monotonic() - t0)))
                for k in socks:
                    got, ended = 0, False
                    deadline = time.monotonic() + 3.0
                    while time.monotonic() < deadline:
                        k.settimeout(max(0.05, deadline - time.monotonic()))
                        try:
                            data = k.recv(1 << 20)
                        except socket.timeout:
                            break
                        except OSError:
                            ended = True
                            break
                        if not data:
                            ended = True
                            break
                        got += len(data)
                    self.assertTrue(ended, f"still open 4 s after the write deadline "
                                           f"({got} bytes read)")
                    self.assertLess(got, 300 * doc, "every response was written")
            finally:
                for k in socks:
                    k.close()
            s.healthy()

    def test_idle_connections(self):
        # 200 connections that never send a byte, then the idle deadline closes them.
        with Server(extra_args=["--idle-timeout", "2"]) as s:
            socks = [socket.create_connection((s.host, s.port), timeout=5) for _ in range(200)]
            try:
                time.sleep(0.3)
                self.assertFast(s, "200 idle connections")
                deadline = time.monotonic() + 2.0 + 2.0
                still_open = [k for k in socks
                              if not closed_within(k, max(0.05, deadline - time.monotonic()))]
                self.assertEqual(len(still_open), 0,
                                 f"{len(still_open)} idle connections still open")
            finally:
                for k in socks:
                    k.close()
            s.healthy()

    def test_connection_cap(self):
        with Server(extra_args=["--max-connections", "30", "--header-timeout", "5"]) as s:
            # Idle connections at the cap: the longest-idle one makes room.
            idle = [socket.create_connection((s.host, s.port), timeout=5) for _ in range(30)]
            time.sleep(0.3)
            self.assertFast(s, "30 idle connections at the cap", n=3)
            self.assertTrue(closed_within(idle[0], 1.0), "the oldest idle one was not closed")
            for k in idle:
                k.close()
            time.sleep(0.3)
            # Requests in progress at the cap: a newcomer gets a fast 503.
            loris = Trickler(s, slow_loris_head(), 30)
            try:
                time.sleep(0.3)
                t0 = time.monotonic()
                sock = socket.create_connection((s.host, s.port), timeout=5)
                sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
                r = read_response(sock, timeout=5)
                elapsed = time.monotonic() - t0
                sock.close()
                self.assertIsNotNone(r, "closed without an answer")
                status, headers, body, _ = r
                self.assertEqual(status, 503, body)
                self.assertLess(elapsed, FAST)
                self.assertTrue(headers.get("retry-after"), headers)
                problem = check_response(status, headers, body, self.schemas, "503")
                self.assertEqual(problem["type"], "urn:femrad:problem:too-many-connections")
            finally:
                loris.close()
            time.sleep(0.3)
            self.assertFast(s, "after the cap", n=2)

    def test_connection_burst(self):
        # 200 clients connecting at once, one request each: no SYN is dropped (a
        # dropped one costs a 1 s retransmission; the backlog of 5 did that).
        with Server() as s:
            n = 200
            barrier = threading.Barrier(n)
            times = [None] * n

            def client(i):
                barrier.wait()
                times[i] = timed_get(s, timeout=10, headers={"Connection": "close"})

            threads = [threading.Thread(target=client, args=(i,)) for i in range(n)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            bad = [t for t in times if t[1] != 200]
            self.assertEqual(bad, [])
            slowest = max(t[0] for t in times)
            self.assertLess(slowest, FAST, f"slowest of {n}: {slowest:.2f} s")

    def test_keep_alive_pollers(self):
        # 64 clients polling on kept-alive connections (more than the 16 threads): each
        # gets its first answer at once, not when another poller lets go.
        with Server() as s:
            n, polls = 64, 10
            first = [None] * n
            errors = []
            start = threading.Barrier(n)

            def poller(i):
                conn = http.client.HTTPConnection(s.host, s.port, timeout=10)
                try:
                    start.wait()
                    for k in range(polls):
                        t0 = time.monotonic()
                        conn.request("GET", "/healthz")
                        r = conn.getresponse()
                        r.read()
                        if r.status != 200:
                            errors.append(r.status)
                        if k == 0:
                            first[i] = time.monotonic() - t0
                        time.sleep(0.05)
                except (OSError, http.client.HTTPException) as e:
                    errors.append(f"{type(e).__name__}: {e}")
                finally:
                    conn.close()

            threads = [threading.Thread(target=poller, args=(i,)) for i in range(n)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            self.assertEqual(errors[:5], [])
            slow = [t for t in first if t is None or t > FAST]
            self.assertEqual(len(slow), 0, f"{len(slow)} of {n} waited over {FAST} s")

    # ---- stopping ----------------------------------------------------------------

    def test_sigterm_with_stalled_clients(self):
        s = Server(extra_args=["--header-timeout", "30", "--request-timeout", "60",
                               "--idle-timeout", "60"])
        with s:
            loris = Trickler(s, slow_loris_head(), 3, interval=0.5)
            bodies = Trickler(s, slow_body_head(2 << 20), 3, interval=0.5)
            idle = [socket.create_connection((s.host, s.port)) for _ in range(5)]
            try:
                time.sleep(1.0)
                t0 = time.monotonic()
                code = s.terminate(timeout=10)
                elapsed = time.monotonic() - t0
                self.assertEqual(code, 0, f"exit code {code}; stderr:\n{s.stderr()}")
                # docs/service.md: within 3 s (a 2 s grace for requests in flight).
                self.assertLess(elapsed, 3.0, f"exited after {elapsed:.1f} s")
            finally:
                loris.close()
                bodies.close()
                for k in idle:
                    k.close()

    # ---- one server per port, one per store --------------------------------------

    def test_second_server_on_port_in_use(self):
        store = free_store()
        self.addCleanup(shutil.rmtree, store, True)
        with Server() as first:
            second = subprocess.run(
                [service.BINARY, "serve", "--port", str(first.port), "--data", store],
                stdin=subprocess.DEVNULL, capture_output=True, timeout=20)
            self.assertEqual(second.returncode, 5, second)
            self.assertNotIn(b"listening", second.stdout)
            self.assertTrue(second.stderr.strip())
            # Every request still reaches the first server's store.
            job_id = first.submit(TINY_JOB).body["id"]
            for _ in range(20):
                self.assertEqual(first.request("GET", f"/v1/jobs/{job_id}").status, 200)

    def test_second_server_on_store_in_use(self):
        with Server() as first:
            for port in ("0", str(first.port)):
                with self.subTest(port=port):
                    second = subprocess.run(
                        [service.BINARY, "serve", "--port", port, "--data", first.data_dir],
                        stdin=subprocess.DEVNULL, capture_output=True, timeout=20)
                    self.assertEqual(second.returncode, 4, second)
                    self.assertNotIn(b"listening", second.stdout)
            first.healthy()

    # ---- durability --------------------------------------------------------------

    def test_kill9_with_stalled_clients(self):
        store = free_store()
        self.addCleanup(shutil.rmtree, store, True)
        s = Server(extra_args=["--workers", "1"], data_dir=store)
        with s:
            acked = [s.submit(dict(TINY_JOB, seed=100 + i)).body["id"] for i in range(4)]
            loris = Trickler(s, slow_loris_head(), 20)
            bodies = Trickler(s, slow_body_head(100000), 20)
            idle = [socket.create_connection((s.host, s.port)) for _ in range(50)]
            try:
                time.sleep(0.3)
                # Accepted while the clients stall, and acknowledged.
                for i in range(6):
                    r = s.request("POST", "/v1/jobs", body=dict(TINY_JOB, seed=200 + i),
                                  timeout=FAST * 3)
                    self.assertEqual(r.status, 202, r)
                    acked.append(r.body["id"])
                self.assertEqual(s.kill9(), -9)
            finally:
                loris.close()
                bodies.close()
                for k in idle:
                    k.close()
            s.restart()
            for job_id in acked:
                st = s.wait(job_id, "succeeded", timeout=60)
                self.assertIsNone(st["error"])
                s.result(job_id)
            r = s.request("GET", "/v1/jobs?page_size=100")
            self.assertEqual({j["id"] for j in r.body["jobs"]}, set(acked))


class EdgeCases(SharedServerTest):
    """The request head: pipelining, header count, Content-Length, paths, ranges."""

    SERVER_ARGS = ()

    def exchange(self, raw, timeout=10):
        sock = socket.create_connection((self.server.host, self.server.port), timeout=timeout)
        try:
            sock.sendall(raw)
            return read_response(sock, timeout)
        finally:
            sock.close()

    def test_pipelined_requests_answered_in_order(self):
        paths = ["/healthz", "/v1/scenes", "/v1/jobs/" + "0" * 32, "/openapi.json",
                 "/healthz"]
        raw = b"".join(f"GET {p} HTTP/1.1\r\nHost: x\r\n\r\n".encode() for p in paths)
        body = json.dumps(TINY_JOB).encode()
        raw += (b"POST /v1/jobs:validate HTTP/1.1\r\nHost: x\r\nContent-Type: "
                b"application/json\r\nContent-Length: " + str(len(body)).encode() +
                b"\r\n\r\n" + body)
        raw += b"GET /v1/scenes HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        sock = socket.create_connection((self.server.host, self.server.port), timeout=10)
        try:
            sock.sendall(raw)
            statuses, pending = [], b""
            for _ in range(len(paths) + 2):
                r = read_response_from(sock, pending)
                self.assertIsNotNone(r, f"closed after {statuses}")
                status, headers, data, pending = r
                check_response(status, headers, data, self.schemas, "pipelined")
                statuses.append((status, headers.get("content-type", "").split(";")[0]))
            self.assertEqual([st for st, _ in statuses], [200, 200, 404, 200, 200, 200, 200])
            self.assertTrue(closed_within(sock, 2.0))
        finally:
            sock.close()

    def test_half_closed_client_answered(self):
        # A client that sends its request and shuts its side (as `nc -N` does) still
        # gets the response.
        sock = socket.create_connection((self.server.host, self.server.port), timeout=10)
        try:
            sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            sock.shutdown(socket.SHUT_WR)
            r = read_response(sock)
            self.assertIsNotNone(r)
            self.assertEqual(r[0], 200, r[:3])
            self.assertTrue(closed_within(sock, 2.0))
        finally:
            sock.close()

    def test_header_count_capped(self):
        head = b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"".join(
            f"X-H{i}: {i}\r\n".encode() for i in range(5000)) + b"\r\n"
        r = self.exchange(head)
        self.assertIsNotNone(r)
        self.assertEqual(r[0], 431, r[:3])
        check_response(r[0], r[1], r[2], self.schemas, "431")
        # A head over 64 KiB without an end.
        r = self.exchange(b"GET /healthz HTTP/1.1\r\nX-Long: " + b"a" * 70000)
        self.assertIsNotNone(r)
        self.assertEqual(r[0], 431, r[:3])
        # 90 fields are fine.
        head = b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"".join(
            f"X-H{i}: {i}\r\n".encode() for i in range(90)) + b"\r\n"
        self.assertEqual(self.exchange(head)[0], 200)

    def test_conflicting_content_length(self):
        body = json.dumps(TINY_JOB).encode()
        for lengths in [(len(body), len(body) + 5), (len(body), 0), ("5, 5",), ("-1",),
                        ("12abc",)]:
            with self.subTest(lengths=lengths):
                head = b"POST /v1/jobs:validate HTTP/1.1\r\nHost: x\r\n" \
                       b"Content-Type: application/json\r\n"
                for n in lengths:
                    head += f"Content-Length: {n}\r\n".encode()
                r = self.exchange(head + b"\r\n" + body)
                self.assertIsNotNone(r)
                self.assertEqual(r[0], 400, r[:3])
                check_response(r[0], r[1], r[2], self.schemas, "400")
        # The same length twice is one length.
        head = (f"POST /v1/jobs:validate HTTP/1.1\r\nHost: x\r\nContent-Type: "
                f"application/json\r\nContent-Length: {len(body)}\r\n"
                f"Content-Length: {len(body)}\r\n\r\n").encode()
        self.assertEqual(self.exchange(head + body)[0], 200)
        self.assertEqual(list((pathlib.Path(self.server.data_dir) / "jobs").iterdir()), [])

    def test_encoded_separators_in_paths(self):
        for path in ["/index.html%00.json", "/healthz%00", "/v1%2Fjobs", "/v1/jobs%2f",
                     "/%5c..%5cLOCK", "/schemas/job.schema.json%00.html"]:
            with self.subTest(path=path):
                r = self.server.request("GET", path)
                self.assertProblem(r, 404, "not-found", where=path)
        r = self.exchange(b"GET /healthz\x00.json HTTP/1.1\r\nHost: x\r\n\r\n")
        self.assertIsNotNone(r)
        self.assertIn(r[0], (400, 404), r[:3])
        # Encoded separators in a query are data, not path.
        r = self.server.request("GET", "/v1/jobs?page_token=%2F%00")
        self.assertIn(r.status, (200, 400), r)

    def get_range(self, path, header):
        """GET `path` with a Range header on a connection of its own: (response, body)."""
        conn = http.client.HTTPConnection(self.server.host, self.server.port, timeout=10)
        conn.request("GET", path, headers={"Range": header})
        r = conn.getresponse()
        data = r.read()
        conn.close()
        return r, data

    def test_ranges_capped(self):
        job_id = self.server.submit(TINY_JOB).body["id"]
        self.server.wait(job_id, "succeeded")
        whole = self.server.request("GET", f"/v1/jobs/{job_id}/result").raw
        for header in ["bytes=" + ",".join(["0-"] * 300),
                       "bytes=" + ",".join(f"{i}-{i + 10}" for i in range(0, 3000, 5)),
                       "bytes=" + ",".join(f"{2 * i}-{2 * i}" for i in range(300)),
                       "bytes=" + ",".join(["-100"] * 50)]:
            with self.subTest(range=header[:40]):
                r, data = self.get_range(f"/v1/jobs/{job_id}/result", header)
                self.assertIn(r.status, (200, 206, 416), data[:200])
                self.assertLessEqual(len(data), len(whole) + 8 * 200,
                                     f"{len(data)} bytes for a {len(whole)}-byte result")
                if r.status == 200:
                    self.assertEqual(data, whole)
        # A part is 206 with its Content-Range, never 200 (which says it is the whole).
        for header, length in [("bytes=0-9", 10), ("bytes=-10", 10)]:
            with self.subTest(range=header):
                r, data = self.get_range(f"/v1/jobs/{job_id}/result", header)
                self.assertEqual(r.status, 206, data[:100])
                self.assertEqual(len(data), length)
                self.assertTrue(r.getheader("Content-Range", "").startswith("bytes "))
        r, _ = self.get_range(f"/v1/jobs/{job_id}/result", "bytes=0-9,20-29")
        self.assertEqual(r.status, 206)
        self.assertTrue(r.getheader("Content-Type").startswith("multipart/byteranges"))

    def test_unsatisfiable_range_is_a_problem(self):
        # A range past the end, an empty suffix and a malformed one: 416 with the problem
        # document (not an empty body) and, where the size is known, "bytes */size".
        job_id = self.server.submit(TINY_JOB).body["id"]
        self.server.wait(job_id, "succeeded")
        size = len(self.server.request("GET", f"/v1/jobs/{job_id}/result").raw)
        for header, sized in [(f"bytes={size + 100}-", True), ("bytes=-0", True),
                              ("bytes=abc", False), ("bytes=9-2", False)]:
            with self.subTest(range=header):
                r, data = self.get_range(f"/v1/jobs/{job_id}/result", header)
                self.assertEqual(r.status, 416, data[:200])
                self.assertEqual(r.getheader("Content-Type"), "application/problem+json")
                problem = json.loads(data)
                self.assertEqual(problem["status"], 416)
                self.assertEqual(problem["type"], "urn:femrad:problem:range-not-satisfiable")
                if sized:
                    self.assertEqual(r.getheader("Content-Range"), f"bytes */{size}")

    # ---- JSON documents ----------------------------------------------------------

    def test_duplicate_keys_refused(self):
        cases = [
            (b'{"scene": "cornell", "basis": {"degree": 9, "degree": 1}}', "/basis/degree"),
            (b'{"scene": "cornell", "scene": "furnace"}', "/scene"),
            (b'{"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], '
             b'"emission": [1, 1, 1], "emission": [0, 0, 0]}]}}',
             "/scene/surfaces/0/emission"),
            (b'{"scene": "cornell", "a/b~": 1, "a/b~": 2}', "/a~1b~0"),
        ]
        for raw, pointer in cases:
            for path in ("/v1/jobs", "/v1/jobs:validate"):
                with self.subTest(path=path, body=raw[:60]):
                    r = self.server.request("POST", path, raw=raw,
                                            headers={"Content-Type": "application/json"})
                    self.assertProblem(r, 400, "invalid-json", pointer, where=f"{path} {raw!r}")
        # The same key in two objects is two keys.
        r = self.server.request("POST", "/v1/jobs:validate",
                                raw=b'{"scene": "furnace", "mesh": {"target_elements": 12}, '
                                    b'"hemicube": {"resolution": 16}, "basis": {"degree": 1}}',
                                headers={"Content-Type": "application/json"})
        self.assertEqual(r.status, 200, r)
        self.assertEqual(list((pathlib.Path(self.server.data_dir) / "jobs").iterdir()), [])
        # A job file on the command line.
        job = pathlib.Path(self.server.data_dir).parent / (
            pathlib.Path(self.server.data_dir).name + "-dup.json")
        job.write_bytes(cases[0][0])
        self.addCleanup(job.unlink)
        r = service.run_cli(["solve", str(job)], timeout=30)
        self.assertEqual(r.returncode, 2, r)
        self.assertIn(b"/basis/degree", r.stderr)

    def test_echoed_keys_truncated(self):
        key = "k" * (10 << 20)
        raw = json.dumps({"scene": "cornell", key: 1}).encode()
        for path in ("/v1/jobs:validate", "/v1/jobs"):
            with self.subTest(path=path):
                r = self.server.request("POST", path, raw=raw,
                                        headers={"Content-Type": "application/json"})
                self.assertProblem(r, 422, "invalid-job", where=path)
                self.assertLess(len(r.raw), 8192, f"a {len(r.raw)}-byte problem")
                self.assertTrue(r.body["pointer"].startswith("/kkkk"), r.body["pointer"][:20])


def read_response_from(sock, pending, timeout=10.0):
    """One response from a raw socket, starting with the bytes already received:
    (status, headers, body bytes, the bytes after it); None when the connection closes
    before a response."""
    sock.settimeout(timeout)
    data = pending
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return None
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    lines = head.decode("iso-8859-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers = Headers()
    for line in lines[1:]:
        k, _, v = line.partition(":")
        headers[k.strip().lower()] = v.strip()
    length = int(headers.get("content-length", "0"))
    while len(rest) < length:
        chunk = sock.recv(65536)
        if not chunk:
            break
        rest += chunk
    return status, headers, rest[:length], rest[length:]


if __name__ == "__main__":
    service.main()
