"""Bad requests, hostile requests and overload (docs/service.md): every one gets the
documented problem, and the server stays healthy after each.

Usage: test_hardening.py BINARY SCHEMA_DIR (see service.py).
"""
import http.client
import json
import os
import pathlib
import select
import socket
import sys
import threading
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import (  # noqa: E402
    LONG_JOB, SMALL_JOB, TINY_JOB, Server, ServiceTest, check_response, SharedServerTest)

GOOD_ID = "0123456789abcdef0123456789abcdef"


def read_http_response(sock, timeout=20):
    """Reads one HTTP/1.1 response from a raw socket: (status, headers, body bytes).
    Raises ConnectionError when the connection closes before a status line."""
    sock.settimeout(timeout)
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError(f"closed before a response: {data!r}")
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    lines = head.decode("iso-8859-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers = {}
    for line in lines[1:]:
        k, _, v = line.partition(":")
        headers[k.strip().lower()] = v.strip()
    length = int(headers.get("content-length", "0"))
    while len(rest) < length:
        chunk = sock.recv(65536)
        if not chunk:
            break
        rest += chunk
    return status, headers, rest[:length]


class Headers(dict):
    """Case-insensitive get() for the raw-socket responses."""

    def get(self, key, default=None):
        return super().get(key.lower(), default)


class Hardening(SharedServerTest):

    def post(self, raw, content_type="application/json", path="/v1/jobs", headers=None):
        h = {"Content-Type": content_type} if content_type else {}
        h.update(headers or {})
        return self.server.request("POST", path, raw=raw, headers=h)

    def raw_exchange(self, request_bytes, body_chunks=(), timeout=20):
        """Sends raw bytes, then the chunks (stopping if the server closes), and reads
        the response. Returns (status, headers, body) or None when the connection was
        reset before any response could be read."""
        sock = socket.create_connection((self.server.host, self.server.port), timeout=timeout)
        try:
            sock.sendall(request_bytes)
            response = None
            for chunk in body_chunks:
                # A server that answers before the body is complete: read it now.
                readable, _, _ = select.select([sock], [], [], 0)
                if readable:
                    break
                try:
                    sock.sendall(chunk)
                except (BrokenPipeError, ConnectionResetError):
                    break
            try:
                status, headers, body = read_http_response(sock, timeout)
                headers = Headers(headers)
                response = (status, headers,
                            check_response(status, headers, body, self.schemas, "raw request"))
            except (ConnectionError, OSError):
                response = None
            return response
        finally:
            sock.close()

    # ---- bodies that are not JSON ------------------------------------------------

    def test_malformed_json(self):
        for raw in [b'{"scene": "cornell",', b"{scene: cornell}", b"", b"   ",
                    b'{"scene": "cornell"} trailing', b"\xef\xbb\xbf\xff\xfe",
                    b'{"scene": "\xff\xfe"}', b'"\xc3"', b"\xff", b'{"scene": "cornell"}\x00',
                    b"[" * 100000]:
            with self.subTest(body=raw[:40]):
                r = self.post(raw)
                self.assertProblem(r, 400, "invalid-json", where=repr(raw[:40]))
            self.server.healthy()

    def test_nan_and_infinity(self):
        for raw in [b'{"scene": "cornell", "seed": NaN}',
                    b'{"scene": "cornell", "mesh": {"max_edge": Infinity}}',
                    b'{"scene": "cornell", "mesh": {"max_edge": -Infinity}}']:
            with self.subTest(body=raw):
                self.assertProblem(self.post(raw), 400, "invalid-json", where=raw.decode())
                self.assertProblem(self.post(raw, path="/v1/jobs:validate"), 400,
                                   "invalid-json")

    def test_number_overflow(self):
        r = self.post(b'{"scene": "cornell", "mesh": {"max_edge": 1e309}}')
        self.assertProblem(r, 422, "invalid-job", "/mesh/max_edge")
        r = self.post(b'{"scene": "cornell", "solver": {"tolerance": -1e400}}')
        self.assertProblem(r, 422, "invalid-job", "/solver/tolerance")
        r = self.post(b'{"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1e999, 0, 0], '
                      b'[0, 1, 0]], "emission": [1, 1, 1]}]}}')
        self.assertProblem(r, 422, "invalid-job", "/scene/surfaces/0/vertices/1/0")

    def test_deep_nesting(self):
        # Valid JSON nested far deeper than any job: refused, not a crash.
        raw = b"[" * 100000 + b"]" * 100000
        r = self.post(raw)
        self.assertIn(r.status, (400, 413, 422), r)
        raw = b'{"scene": ' + b'{"a": ' * 50000 + b"1" + b"}" * 50000 + b"}"
        r = self.post(raw)
        self.assertIn(r.status, (400, 413, 422), r)

    # ---- invalid jobs ------------------------------------------------------------

    def test_invalid_jobs_have_pointers(self):
        cases = [
            ({"scene": "cornell", "threads": "4"}, "/threads"),
            ({"scene": "cornell", "seed": True}, "/seed"),
            ({"scene": "cornell", "basis": []}, "/basis"),
            ({"scene": "cornell", "hemicube": {"resolution": 64.5}}, "/hemicube/resolution"),
            ({"scene": "cornell", "hemicube": {"size": 100}}, "/hemicube/size"),
            ({"scene": "cornell", "colour": "red"}, "/colour"),
            ({"scene": "cornell", "solver": {"kind": "auto", "omega": 1}}, "/solver/omega"),
            ({"scene": "cornell", "basis": {"degree": 4}}, "/basis/degree"),
            ({"scene": "cornell", "hemicube": {"resolution": 101}}, "/hemicube/resolution"),
            ({"scene": "cornell", "hemicube": {"resolution": 2050}}, "/hemicube/resolution"),
            ({"scene": "cornell", "solver": {"tolerance": 1}}, "/solver/tolerance"),
            ({"scene": "cornell", "threads": 1025}, "/threads"),
            ({"scene": "cornell", "seed": 9007199254740992}, "/seed"),
            ({"scene": "cornell", "seed": -1}, "/seed"),
            ({"scene": "cornell", "seed": 18446744073709551616}, "/seed"),
            ({"scene": "cornell", "mesh": {"max_edge": -1}}, "/mesh/max_edge"),
            ({"scene": "cornell", "mesh": {"max_edge": 1, "target_elements": 10}}, "/mesh"),
            ({"scene": "cornell", "precision": 4}, "/precision"),
            ({"scene": "no-such-scene"}, "/scene"),
            ({"scene": "../../etc/passwd"}, "/scene"),
            ({"scene": "/etc/passwd"}, "/scene"),
            ({"scene": 3}, "/scene"),
            ({"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1, 0, 0]]}]}},
             "/scene/surfaces/0/vertices"),
            ({"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                      "reflectance": [0.5, 1.0, 0.5]}]}},
             "/scene/surfaces/0/reflectance/1"),
            ({"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                      "shiny": True}]}}, "/scene/surfaces/0/shiny"),
            ({"basis": {"degree": 1}}, ""),
            ([{"scene": "cornell"}], ""),
            ("cornell", ""),
            (None, ""),
        ]
        for job, pointer in cases:
            raw = json.dumps(job).encode()
            for path in ("/v1/jobs", "/v1/jobs:validate"):
                with self.subTest(path=path, body=raw[:80]):
                    r = self.post(raw, path=path)
                    self.assertProblem(r, 422, "invalid-job", pointer,
                                       where=f"{path} {raw[:80]!r}")
                    self.assertTrue(r.body["detail"], r)
        # Nothing of it was stored.
        r = self.server.request("GET", "/v1/jobs?page_size=100")
        self.assertEqual(r.status, 200)
        self.schemas.validate_job_list(r.body)
        self.assertEqual(r.body["jobs"], [])
        self.assertEqual(os.listdir(os.path.join(self.server.data_dir, "jobs")), [])

    # ---- the HTTP envelope -------------------------------------------------------

    def test_body_too_large(self):
        size = 100 * 1024 * 1024
        head = (f"POST /v1/jobs HTTP/1.1\r\nHost: {self.server.host}\r\n"
                f"Content-Type: application/json\r\nContent-Length: {size}\r\n\r\n").encode()
        chunk = b" " * (1024 * 1024)
        response = self.raw_exchange(head, (chunk for _ in range(size // len(chunk))))
        if response is not None:
            status, headers, body = response
            self.assertEqual(status, 413, body)
            self.assertEqual(body["type"], "urn:femrad:problem:payload-too-large")
        # Else the server reset the connection while the body was still coming; the
        # tearDown checks that it is healthy.

    def test_body_over_max_body(self):
        # 16 MiB + 1 byte of valid JSON, sent whole.
        limit = 16777216
        raw = b'{"scene": "cornell"' + b" " * (limit - 19) + b"}"
        self.assertEqual(len(raw), limit + 1)
        head = (f"POST /v1/jobs:validate HTTP/1.1\r\nHost: x\r\n"
                f"Content-Type: application/json\r\nContent-Length: {len(raw)}\r\n\r\n").encode()
        response = self.raw_exchange(head, [raw[i:i + (1 << 20)] for i in range(0, len(raw), 1 << 20)])
        if response is not None:
            self.assertEqual(response[0], 413, response)
        # Exactly the limit is accepted.
        raw = b'{"scene": "cornell"' + b" " * (limit - 20) + b"}"
        self.assertEqual(len(raw), limit)
        r = self.post(raw, path="/v1/jobs:validate")
        self.assertEqual(r.status, 200, r)

    def test_chunked_body(self):
        body = json.dumps(TINY_JOB).encode()
        req = (b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
               b"Transfer-Encoding: chunked\r\n\r\n")
        chunks = [f"{len(body):x}\r\n".encode() + body + b"\r\n", b"0\r\n\r\n"]
        response = self.raw_exchange(req, chunks)
        self.assertIsNotNone(response, "no response to a chunked request")
        status, headers, problem = response
        self.assertEqual(status, 411, problem)
        self.assertEqual(problem["type"], "urn:femrad:problem:length-required")
        # Transfer-Encoding beside a Content-Length: refused all the same.
        req = (f"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
               f"Content-Length: {len(chunks[0]) + len(chunks[1])}\r\n"
               f"Transfer-Encoding: chunked\r\n\r\n").encode()
        response = self.raw_exchange(req, chunks)
        self.assertIsNotNone(response, "no response to a chunked request")
        self.assertEqual(response[0], 411, response)
        self.assertEqual(os.listdir(os.path.join(self.server.data_dir, "jobs")), [])

    def test_post_without_content_length(self):
        # As `curl -X POST URL` sends it: no Content-Length, no body. A cancel needs no
        # body and works; a job post needs one and gets 411.
        job_id = self.server.submit(service.LONG_JOB).body["id"]
        req = (f"POST /v1/jobs/{job_id}:cancel HTTP/1.1\r\nHost: x\r\n"
               f"Connection: close\r\n\r\n").encode()
        response = self.raw_exchange(req, [])
        self.assertIsNotNone(response, "no response to a POST without Content-Length")
        status, headers, body = response
        self.assertEqual(status, 200, body)
        self.assertTrue(body["cancel_requested"], body)
        self.assertIn(self.server.wait(job_id, timeout=10)["status"], ("cancelled",))
        req = b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        response = self.raw_exchange(req, [])
        self.assertIsNotNone(response)
        self.assertEqual(response[0], 411, response)
        self.server.healthy()

    def test_wrong_content_type(self):
        raw = json.dumps(TINY_JOB).encode()
        for ct in ["text/plain", "application/x-www-form-urlencoded", "application/jsonx",
                   "multipart/form-data; boundary=x", None]:
            for path in ("/v1/jobs", "/v1/jobs:validate"):
                with self.subTest(path=path, content_type=ct):
                    r = self.post(raw, content_type=ct, path=path)
                    self.assertProblem(r, 415, "unsupported-media-type", where=f"{path} {ct}")
        for ct in ["application/json; charset=utf-8", "Application/JSON"]:
            with self.subTest(content_type=ct):
                r = self.post(raw, content_type=ct, path="/v1/jobs:validate")
                self.assertEqual(r.status, 200, f"{ct}: {r!r}")

    def test_unknown_routes(self):
        for method, path in [("GET", "/v1"), ("GET", "/v1/"), ("GET", "/v2/jobs"),
                             ("GET", "/v1/nothing"), ("GET", "/healthz/x"),
                             ("GET", "/v1/jobs/" + GOOD_ID),
                             ("GET", "/v1/jobs/" + GOOD_ID + "/nothing"),
                             ("GET", "/v1/jobs/" + GOOD_ID + "/result/x"),
                             ("POST", "/v1/jobs:nothing"),
                             ("POST", "/v1/jobs/" + GOOD_ID + ":restart"),
                             ("GET", "/openapi.yaml")]:
            with self.subTest(method=method, path=path):
                r = self.server.request(method, path)
                self.assertProblem(r, 404, "not-found", where=f"{method} {path}")

    def test_wrong_methods(self):
        for method, path, allowed in [
                ("PUT", "/v1/jobs", {"GET", "POST"}),
                ("DELETE", "/v1/jobs", {"GET", "POST"}),
                ("PATCH", "/v1/jobs", {"GET", "POST"}),
                ("GET", "/v1/jobs:validate", {"POST"}),
                ("DELETE", "/v1/scenes", {"GET"}),
                ("POST", "/v1/scenes", {"GET"}),
                ("POST", "/healthz", {"GET"}),
                ("PUT", "/openapi.json", {"GET"}),
                ("POST", "/v1/jobs/" + GOOD_ID, {"GET", "DELETE"}),
                ("PUT", "/v1/jobs/" + GOOD_ID, {"GET", "DELETE"}),
                ("GET", "/v1/jobs/" + GOOD_ID + ":cancel", {"POST"}),
                ("DELETE", "/v1/jobs/" + GOOD_ID + "/result", {"GET"}),
                ("POST", "/v1/jobs/" + GOOD_ID + "/render.png", {"GET"})]:
            with self.subTest(method=method, path=path):
                r = self.server.request(method, path,
                                        raw=b"" if method in ("POST", "PUT", "PATCH") else None)
                self.assertProblem(r, 405, "method-not-allowed", where=f"{method} {path}")
                got = self.assertAllow(r, allowed)
                self.assertNotIn(method, got, f"{method} {path}: Allow {got}")
        # Without Content-Length a request has no body: PUT and PATCH are answered at
        # once (they waited for a body until the 30 s request deadline: 408).
        for method, path, status in [("PUT", "/v1/jobs", 405),
                                     ("PATCH", "/v1/jobs/" + GOOD_ID, 405),
                                     ("PUT", "/nowhere", 404)]:
            with self.subTest(method=method, path=path, body=None):
                t0 = time.monotonic()
                conn = http.client.HTTPConnection(self.server.host, self.server.port,
                                                  timeout=10)
                conn.putrequest(method, path)
                conn.endheaders()
                r = conn.getresponse()
                data = r.read()
                conn.close()
                self.assertEqual(r.status, status, data[:200])
                self.assertLess(time.monotonic() - t0, 2.0)
        r = self.server.request("OPTIONS", "/v1/jobs")
        self.assertEqual(r.status, 204, r)
        self.assertAllow(r, {"GET", "POST"})
        r = self.server.request("OPTIONS", "/v1/jobs/" + GOOD_ID)
        self.assertEqual(r.status, 204, r)
        self.assertAllow(r, {"GET", "DELETE"})

    def test_bad_ids(self):
        bad = ["..%2F..%2Fetc%2Fpasswd", "../../etc", "%2e%2e", "%2E%2E%2F%2E%2E", "..",
               "0123456789abcdef0123456789abcdef0", "0123456789abcdef0123456789abcde",
               "0123456789ABCDEF0123456789ABCDEF", "0123456789abcdef0123456789abcdeg",
               "0123456789abcdef%2F123456789abcdef", "%00123456789abcdef0123456789abcdef",
               "0123456789abcdef0123456789abcdef%00", " 0123456789abcdef0123456789abcdef",
               "0123456789abcdef0123456789abcdef%20", "~root", "%252e%252e", "LOCK", "jobs"]
        for job_id in bad:
            for method, suffix in [("GET", ""), ("DELETE", ""), ("GET", "/result"),
                                   ("GET", "/render.exr"), ("POST", ":cancel")]:
                path = "/v1/jobs/" + job_id.replace(" ", "%20") + suffix
                with self.subTest(method=method, path=path):
                    r = self.server.request(method, path, raw=b"" if method == "POST" else None)
                    self.assertProblem(r, 404, "not-found", where=f"{method} {path}")
        # The store is intact.
        self.assertTrue(os.path.isdir(self.server.data_dir))
        self.assertTrue(os.path.exists(os.path.join(self.server.data_dir, "LOCK")))

    def test_idempotency_key_ignored_elsewhere(self):
        # The key belongs to POST /v1/jobs; :validate never stores anything.
        r = self.server.request("POST", "/v1/jobs:validate", body=TINY_JOB,
                                headers={"Idempotency-Key": "validate-only"})
        self.assertEqual(r.status, 200, r)
        self.schemas.validate_validation(r.body)

    # ---- jobs that fail ----------------------------------------------------------

    def test_solver_not_converged(self):
        job = {"scene": "cornell", "mesh": {"target_elements": 50},
               "hemicube": {"resolution": 16},
               "solver": {"kind": "gauss-seidel", "tolerance": 1e-12, "max_iterations": 1}}
        job_id = self.server.submit(job).body["id"]
        st = self.server.wait(job_id, "failed", timeout=30)
        self.assertEqual(st["error"]["type"], "urn:femrad:problem:solver-not-converged", st)
        self.assertIsNotNone(st["finished"])
        result = self.server.result(job_id).body
        self.assertFalse(result["solver"]["converged"])
        self.assertEqual(result["solver"]["iterations"], 1)
        self.assertEqual(len(result["nodes"]["radiosity"]), result["counts"]["nodes"])
        self.assertEqual(self.server.request("DELETE", f"/v1/jobs/{job_id}").status, 204)


class Limits(ServiceTest):
    """Admission limits and a full queue, each on a server of its own."""

    def test_element_limit(self):
        with Server(extra_args=["--max-elements", "1000", "--max-cell-visits", "1e9"]) as s:
            for path in ("/v1/jobs", "/v1/jobs:validate"):
                r = s.request("POST", path, body={"scene": "cornell",
                                                  "mesh": {"target_elements": 5000}})
                p = self.assertProblem(r, 422, "limit-exceeded", where=path)
                self.assertIn(p.get("pointer"), ("/mesh/target_elements", "/mesh/max_edge"), p)
                for k in ("limit", "estimate", "maximum"):
                    self.assertIn(k, p, p)
                self.assertEqual(p["maximum"], 1000, p)
                self.assertGreater(p["estimate"], 1000, p)
                s.healthy()
            # Without a mesh size the default edge applies; the limit still holds.
            r = s.request("POST", "/v1/jobs", body={"scene": "fig1", "mesh": {"max_edge": 0.01}})
            self.assertProblem(r, 422, "limit-exceeded")
            # Hemicubes x cells: 2048^2 x 3 per hemicube.
            r = s.request("POST", "/v1/jobs:validate",
                          body={"scene": "furnace", "mesh": {"target_elements": 200},
                                "hemicube": {"resolution": 2048}})
            p = self.assertProblem(r, 422, "limit-exceeded")
            self.assertEqual(p["maximum"], 1e9, p)
            self.assertGreater(p["estimate"], 1e9, p)
            # Under the limits: fine.
            r = s.request("POST", "/v1/jobs:validate", body=SMALL_JOB)
            self.assertEqual(r.status, 200, r)
            r = s.request("GET", "/v1/jobs")
            self.assertEqual(r.status, 200, r)
            self.schemas.validate_job_list(r.body)
            self.assertEqual(r.body["jobs"], [], "a refused job was stored")
            s.healthy()

    def test_tiny_max_edge_is_refused_not_wrapped(self):
        # Element counts saturate instead of wrapping: down to the smallest subnormal an
        # edge length is refused at its pointer, never solved on a wrong mesh, never 500.
        with Server() as s:
            for h in (1e-3, 2.5e-7, 1e-7, 1e-8, 1e-100, 5e-324):
                for mesh_type in ("uniform", "discontinuity"):
                    body = {"scene": "cornell", "mesh": {"type": mesh_type, "max_edge": h}}
                    for path in ("/v1/jobs:validate", "/v1/jobs"):
                        r = s.request("POST", path, body=body)
                        p = self.assertProblem(r, 422, "limit-exceeded",
                                               pointer="/mesh/max_edge",
                                               where=f"{path} {mesh_type} max_edge {h}")
                        self.assertGreater(p["estimate"], p["maximum"], p)
            s.healthy()

    def test_queue_full(self):
        with Server(extra_args=["--max-queue", "16", "--workers", "1"]) as s:
            slow = s.submit(LONG_JOB).body["id"]
            s.wait_running(slow)
            body = json.dumps(TINY_JOB).encode()
            counts = {}
            failures = []
            accepted = []
            lock = threading.Lock()
            per_thread = 125

            def client():
                conn = s.connection(timeout=30)
                try:
                    for _ in range(per_thread):
                        r = conn.request("POST", "/v1/jobs", raw=body,
                                         headers={"Content-Type": "application/json"})
                        with lock:
                            counts[r.status] = counts.get(r.status, 0) + 1
                        if r.status == 202:
                            self.schemas.validate_status(r.body)
                            with lock:
                                accepted.append(r.body["id"])
                        elif r.status == 429:
                            if r.body.get("type") != "urn:femrad:problem:queue-full":
                                failures.append(f"429 of type {r.body.get('type')}")
                            if not r.headers.get("Retry-After"):
                                failures.append("429 without Retry-After")
                        else:
                            failures.append(f"unexpected {r!r}")
                except Exception as e:  # noqa: BLE001 - reported below
                    with lock:
                        failures.append(f"{type(e).__name__}: {e}")
                finally:
                    conn.close()

            t0 = time.monotonic()
            threads = [threading.Thread(target=client) for _ in range(8)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            elapsed = time.monotonic() - t0
            self.assertEqual(failures[:5], [])
            self.assertEqual(counts, {202: 16, 429: 1000 - 16}, f"in {elapsed:.1f} s")
            h = s.healthy()
            self.assertEqual(h["queued"], 16, h)
            self.assertEqual(h["running"], 1, h)
            self.assertEqual(s.status(slow)["status"], "running")
            # Validation does not queue: a full queue does not refuse it.
            r = s.request("POST", "/v1/jobs:validate", body=TINY_JOB)
            self.assertEqual(r.status, 200, r)
            self.schemas.validate_validation(r.body)
            # Free the worker: the queued jobs run, and the queue takes jobs again.
            r = s.request("POST", f"/v1/jobs/{slow}:cancel")
            self.assertEqual(r.status, 200, r)
            s.wait(slow, "cancelled", timeout=5)
            for job_id in accepted:
                s.wait(job_id, "succeeded", timeout=60)
            s.submit(TINY_JOB)
            s.healthy()


if __name__ == "__main__":
    service.main()
