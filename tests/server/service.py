"""Harness for the tests of `femrad serve` (docs/service.md).

Every test file is run as

    /usr/bin/python3 tests/server/test_X.py BINARY SCHEMA_DIR [unittest options]

where BINARY is the femrad executable and SCHEMA_DIR the repository's schema/
directory. Without the two arguments, the environment variables FEMRAD_BINARY and
FEMRAD_SCHEMA_DIR are used. A file exits 77 (CTest's SKIP_RETURN_CODE) when the
python3 module jsonschema is missing (Debian: python3-jsonschema).

What is here:

- `Server`: starts `BINARY serve --port 0 --data DIR ...` on a temporary store (or a
  given one), waits for its "listening" line, and sends requests. Every response to
  `request` is checked: a status >= 400 must carry an application/problem+json body
  that validates against problem.schema.json and repeats the HTTP status; a JSON body
  must parse and must not contain NaN or Infinity.
- `Connection`: one keep-alive connection, for many requests from one thread.
- `Schemas`: every schema/*.json, so that "$ref": "problem.schema.json" resolves, with
  one validate_* method per document the service returns.
- `main`: argument handling and the unittest runner.
"""
import http.client
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

SKIP = 77

try:
    import jsonschema
except ImportError:
    print("skipped: python3 module jsonschema is not installed (Debian: python3-jsonschema)")
    sys.exit(SKIP)

BINARY = None
SCHEMA_DIR = None

PROBLEM_PREFIX = "urn:femrad:problem:"
LISTENING = re.compile(r"^femrad: listening on http://([^:/]+):(\d+) \(store (.*)\)$")
TERMINAL = ("succeeded", "failed", "cancelled")
PHASES = ["queued", "mesh", "form_factors", "assembly", "solve", "reference", "metrics", "done"]

EXR_MAGIC = b"\x76\x2f\x31\x01"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# Small jobs that solve in well under a second.
TINY_JOB = {"scene": "furnace", "mesh": {"target_elements": 12}, "hemicube": {"resolution": 16}}
SMALL_JOB = {"scene": "cornell", "mesh": {"target_elements": 50},
             "hemicube": {"resolution": 16}}
# About 4 s alone on two cores: long enough to be caught running.
MEDIUM_JOB = {"scene": "cornell", "basis": {"degree": 2}, "mesh": {"max_edge": 60},
              "hemicube": {"resolution": 64}}
# About 20 s alone on two cores: to be cancelled or interrupted, not finished.
LONG_JOB = {"scene": "cornell", "basis": {"degree": 2}, "mesh": {"max_edge": 40},
            "hemicube": {"resolution": 100}}


def _reject_constant(name):
    raise ValueError(f"the body contains {name}, which is not JSON")


def parse_json(data):
    """Parses a response body strictly: NaN and Infinity are not JSON."""
    return json.loads(data.decode("utf-8"), parse_constant=_reject_constant)


def media_type(headers):
    value = headers.get("Content-Type") or ""
    return value.split(";")[0].strip().lower()


class ResponseError(AssertionError):
    pass


def check_response(status, headers, data, schemas=None, where=""):
    """The checks every response gets; returns the parsed body (or the bytes)."""
    mt = media_type(headers)
    body = data
    if mt in ("application/json", "application/problem+json", "application/schema+json"):
        try:
            body = parse_json(data)
        except (ValueError, UnicodeDecodeError) as e:
            raise ResponseError(f"{where}: {status} {mt} body does not parse: {e}: {data[:200]!r}")
    if status >= 400:
        if mt != "application/problem+json":
            raise ResponseError(
                f"{where}: {status} with Content-Type {headers.get('Content-Type')!r}, "
                f"expected application/problem+json: {data[:200]!r}")
        if schemas is not None:
            schemas.validate_problem(body, where)
        if body.get("status") != status:
            raise ResponseError(f"{where}: problem status {body.get('status')} != HTTP {status}")
        if not str(body.get("type", "")).startswith(PROBLEM_PREFIX):
            raise ResponseError(f"{where}: problem type {body.get('type')!r} is not a femrad URN")
    return body


class Response:
    """status, headers (case-insensitive), body (parsed JSON or bytes), raw bytes."""

    def __init__(self, status, headers, body, raw):
        self.status = status
        self.headers = headers
        self.body = body
        self.raw = raw

    def __iter__(self):  # status, headers, body = server.request(...)
        return iter((self.status, self.headers, self.body))

    def __repr__(self):
        text = self.raw[:300] if isinstance(self.raw, bytes) else self.raw
        return f"<{self.status} {self.headers.get('Content-Type')} {text!r}>"


def _encode(body, raw, headers):
    headers = dict(headers or {})
    if raw is not None:
        payload = raw if isinstance(raw, bytes) else raw.encode("utf-8")
    elif body is not None:
        payload = json.dumps(body).encode("utf-8")
        headers.setdefault("Content-Type", "application/json")
    else:
        payload = None
    return payload, headers


class Connection:
    """A keep-alive HTTP/1.1 connection that reconnects when the server closes it."""

    def __init__(self, server, timeout=60):
        self.server = server
        self.timeout = timeout
        self.conn = None

    def _connect(self):
        self.conn = http.client.HTTPConnection(self.server.host, self.server.port,
                                               timeout=self.timeout)

    def request(self, method, path, body=None, headers=None, raw=None):
        payload, headers = _encode(body, raw, headers)
        for attempt in (0, 1):
            if self.conn is None:
                self._connect()
            try:
                self.conn.request(method, path, body=payload, headers=headers)
                resp = self.conn.getresponse()
                data = resp.read()
                break
            except (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError,
                    http.client.CannotSendRequest, http.client.BadStatusLine):
                # A kept-alive connection the server had closed: try once on a new one.
                self.close()
                if attempt:
                    raise
        if resp.will_close:
            self.close()
        if method == "HEAD" or resp.status in (204, 304):
            body = data
        else:
            body = check_response(resp.status, resp.headers, data, self.server.schemas,
                                  f"{method} {path}")
        return Response(resp.status, resp.headers, body, data)

    def close(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None


class Server:
    """`femrad serve` on a store of its own, as a context manager.

        with Server(binary, ["--workers", "2"]) as s:
            status, headers, body = s.request("GET", "/healthz")
    """

    def __init__(self, binary=None, extra_args=(), data_dir=None, schemas=None,
                 start_timeout=20):
        self.binary = binary or BINARY
        self.extra_args = list(extra_args)
        self.own_dir = data_dir is None
        self.data_dir = str(data_dir) if data_dir else tempfile.mkdtemp(prefix="femrad-store-")
        self.schemas = schemas if schemas is not None else default_schemas()
        self.start_timeout = start_timeout
        self.proc = None
        self.host = None
        self.port = None
        self.url = None
        self.stdout_lines = []
        self._stderr = None
        self._drain = None

    # ---- process -------------------------------------------------------------------

    def command(self):
        return [self.binary, "serve", "--port", "0", "--data", self.data_dir] + self.extra_args

    def start(self):
        if self._stderr is not None:
            self._stderr.close()
        self._stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(self.command(), stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=self._stderr)
        first = []
        done = threading.Event()
        proc = self.proc

        def drain():
            # The first line says where the server listens; later lines are kept so
            # that the pipe never fills and blocks the server.
            for raw in proc.stdout:
                line = raw.decode("utf-8", "replace").rstrip("\n")
                if not done.is_set():
                    first.append(line)
                    done.set()
                else:
                    self.stdout_lines.append(line)
            proc.stdout.close()
            done.set()

        self._drain = threading.Thread(target=drain, daemon=True)
        self._drain.start()
        if not done.wait(self.start_timeout) or not first:
            rc = self.proc.poll()
            if rc is None:
                self.proc.kill()
                self.proc.wait()
            raise RuntimeError(f"{' '.join(self.command())}: no 'listening' line within "
                               f"{self.start_timeout} s (exit code {self.proc.returncode}); "
                               f"stderr:\n{self.stderr()}")
        m = LISTENING.match(first[0])
        if not m:
            self.proc.kill()
            self.proc.wait()
            raise RuntimeError(f"unexpected first line {first[0]!r}; stderr:\n{self.stderr()}")
        self.host, self.port = m.group(1), int(m.group(2))
        self.url = f"http://{self.host}:{self.port}"
        self.store_line = m.group(3)
        return self

    def stderr(self):
        if self._stderr is None:
            return ""
        self._stderr.flush()
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")

    def running(self):
        return self.proc is not None and self.proc.poll() is None

    def _join_drain(self):
        if self._drain is not None and self.proc is not None and self.proc.poll() is not None:
            self._drain.join(5)

    def kill9(self):
        """SIGKILL: the server gets no chance to clean up."""
        if self.running():
            self.proc.send_signal(signal.SIGKILL)
        code = self.proc.wait()
        self._join_drain()
        return code

    def terminate(self, timeout=10):
        """SIGTERM and wait; returns the exit code (None if it did not exit in time)."""
        if not self.running():
            return self.proc.returncode
        self.proc.send_signal(signal.SIGTERM)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None
        self._join_drain()
        return code

    def restart(self, extra_args=None):
        """Stops the server if it still runs (SIGKILL) and starts it on the same store."""
        if self.running():
            self.kill9()
        if extra_args is not None:
            self.extra_args = list(extra_args)
        return self.start()

    def stop(self):
        if self.proc is not None and self.running():
            if self.terminate(10) is None:
                self.kill9()
        self._join_drain()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        if self.own_dir:
            shutil.rmtree(self.data_dir, ignore_errors=True)
        return False

    # ---- requests ------------------------------------------------------------------

    def connection(self, timeout=60):
        return Connection(self, timeout)

    def request(self, method, path, body=None, headers=None, raw=None, timeout=60):
        """One request on a fresh connection. body: a JSON value, sent as
        application/json; raw: bytes sent as they are (give the Content-Type in
        headers). Returns a Response, which unpacks as (status, headers, body)."""
        conn = Connection(self, timeout)
        try:
            return conn.request(method, path, body=body, headers=headers, raw=raw)
        finally:
            conn.close()

    # ---- helpers for jobs ----------------------------------------------------------

    def submit(self, job, headers=None, expect=202):
        r = self.request("POST", "/v1/jobs", body=job, headers=headers)
        if r.status != expect:
            raise ResponseError(f"POST /v1/jobs {json.dumps(job)[:200]}: expected {expect}, "
                                f"got {r!r}")
        if r.status in (200, 202):
            self.schemas.validate_status(r.body, "POST /v1/jobs")
        return r

    def status(self, job_id):
        r = self.request("GET", f"/v1/jobs/{job_id}")
        if r.status != 200:
            raise ResponseError(f"GET /v1/jobs/{job_id}: {r!r}")
        self.schemas.validate_status(r.body, f"GET /v1/jobs/{job_id}")
        return r.body

    def wait(self, job_id, until=TERMINAL, timeout=60, interval=0.02, on_status=None):
        """Polls a job until its status is one of `until`; returns the last status."""
        if isinstance(until, str):
            until = (until,)
        deadline = time.monotonic() + timeout
        while True:
            st = self.status(job_id)
            if on_status is not None:
                on_status(st)
            if st["status"] in until:
                return st
            if st["status"] in TERMINAL:
                raise ResponseError(f"job {job_id} ended {st['status']} while waiting for "
                                    f"{until}: {json.dumps(st)}")
            if time.monotonic() > deadline:
                raise ResponseError(f"job {job_id} not {until} within {timeout} s: "
                                    f"{json.dumps(st)}")
            time.sleep(interval)

    def wait_running(self, job_id, hemicubes=1, timeout=60):
        """Waits until the job runs and has computed at least `hemicubes` rows."""
        deadline = time.monotonic() + timeout
        while True:
            st = self.status(job_id)
            if st["status"] == "running" and st["progress"]["hemicubes_done"] >= hemicubes:
                return st
            if st["status"] in TERMINAL:
                raise ResponseError(f"job {job_id} ended {st['status']} before running: "
                                    f"{json.dumps(st)}")
            if time.monotonic() > deadline:
                raise ResponseError(f"job {job_id} not running within {timeout} s")
            time.sleep(0.01)

    def result(self, job_id, mesh=True):
        path = f"/v1/jobs/{job_id}/result" + ("" if mesh else "?mesh=false")
        r = self.request("GET", path)
        if r.status != 200:
            raise ResponseError(f"GET {path}: {r!r}")
        self.schemas.validate_result(r.body, "GET " + path)
        return r

    def healthy(self):
        r = self.request("GET", "/healthz", timeout=10)
        if r.status != 200:
            raise ResponseError(f"GET /healthz: {r!r}")
        self.schemas.validate_health(r.body)
        return r.body


# ---- schemas ---------------------------------------------------------------------


class Schemas:
    """Every schema/*.json, keyed by file name, so that relative references between
    them resolve."""

    def __init__(self, schema_dir):
        self.dir = pathlib.Path(schema_dir)
        self.docs = {}
        for path in sorted(self.dir.glob("*.json")):
            self.docs[path.name] = json.loads(path.read_text())
        for name, doc in self.docs.items():
            if name.endswith(".schema.json"):
                jsonschema.Draft202012Validator.check_schema(doc)
        self._validators = {}
        self._lock = threading.RLock()
        try:
            from referencing import Registry, Resource
            from referencing.jsonschema import DRAFT202012
        except ImportError:  # jsonschema before 4.18
            self._registry = None
        else:
            registry = Registry()
            for name, doc in self.docs.items():
                registry = registry.with_resource(
                    name, Resource.from_contents(doc, default_specification=DRAFT202012))
            self._registry = registry

    def validator(self, ref):
        """A validator for a reference such as "status.schema.json" or
        "service.schema.json#/$defs/health"."""
        with self._lock:
            v = self._validators.get(ref)
            if v is None:
                wrapper = {"$schema": "https://json-schema.org/draft/2020-12/schema",
                           "$ref": ref}
                if self._registry is not None:
                    v = jsonschema.Draft202012Validator(wrapper, registry=self._registry)
                else:
                    resolver = jsonschema.RefResolver("", wrapper, store=dict(self.docs))
                    v = jsonschema.Draft202012Validator(wrapper, resolver=resolver)
                self._validators[ref] = v
            return v

    def errors(self, ref, doc):
        # RefResolver keeps a scope stack: one validation at a time.
        with self._lock:
            return sorted(self.validator(ref).iter_errors(doc),
                          key=lambda e: [str(p) for p in e.path])

    def validate(self, ref, doc, where=""):
        errs = self.errors(ref, doc)
        if errs:
            e = errs[0]
            raise ResponseError(f"{where}: does not match {ref}: {e.json_path}: {e.message}\n"
                                f"{json.dumps(doc)[:600]}")
        return doc

    def validate_status(self, doc, where="status"):
        return self.validate("status.schema.json", doc, where)

    def validate_problem(self, doc, where="problem"):
        return self.validate("problem.schema.json", doc, where)

    def validate_result(self, doc, where="result"):
        return self.validate("result.schema.json", doc, where)

    def validate_job(self, doc, where="job"):
        return self.validate("job.schema.json", doc, where)

    def validate_job_list(self, doc, where="GET /v1/jobs"):
        return self.validate("service.schema.json#/$defs/job_list", doc, where)

    def validate_validation(self, doc, where="POST /v1/jobs:validate"):
        return self.validate("service.schema.json#/$defs/validation", doc, where)

    def validate_scene_list(self, doc, where="GET /v1/scenes"):
        return self.validate("service.schema.json#/$defs/scene_list", doc, where)

    def validate_health(self, doc, where="GET /healthz"):
        return self.validate("service.schema.json#/$defs/health", doc, where)

    def job_accepts(self, doc):
        return not self.errors("job.schema.json", doc)


_SCHEMAS = None


def default_schemas():
    global _SCHEMAS
    if _SCHEMAS is None:
        _SCHEMAS = Schemas(SCHEMA_DIR)
    return _SCHEMAS


# ---- test support ----------------------------------------------------------------


class ServiceTest(unittest.TestCase):
    """Base class: helpers for the checks that recur."""

    maxDiff = 4000

    @property
    def schemas(self):
        return default_schemas()

    def assertProblem(self, response, status, slug=None, pointer=None, where=""):
        """The response is a problem with this HTTP status, type and pointer (the body
        was already validated against problem.schema.json by the harness)."""
        where = where or repr(response)
        self.assertEqual(response.status, status, f"{where}: {response!r}")
        self.assertEqual(media_type(response.headers), "application/problem+json", where)
        if slug is not None:
            self.assertEqual(response.body.get("type"), PROBLEM_PREFIX + slug,
                             f"{where}: {response!r}")
        if pointer is not None:
            self.assertEqual(response.body.get("pointer"), pointer, f"{where}: {response!r}")
        return response.body

    def assertAllow(self, response, methods):
        allow = response.headers.get("Allow")
        self.assertIsNotNone(allow, f"no Allow header: {response!r}")
        got = {m.strip().upper() for m in allow.split(",") if m.strip()}
        for m in methods:
            self.assertIn(m, got, f"Allow: {allow}")
        return got


class SharedServerTest(ServiceTest):
    """A class of tests sharing one server (one worker unless SERVER_ARGS says
    otherwise), checked alive and healthy after every test."""

    SERVER_ARGS = ("--workers", "1")

    @classmethod
    def setUpClass(cls):
        cls.server = Server(extra_args=list(cls.SERVER_ARGS)).start()

    @classmethod
    def tearDownClass(cls):
        cls.server.__exit__(None, None, None)

    def tearDown(self):
        self.assertTrue(self.server.running(), "the server died:\n" + self.server.stderr())
        self.server.healthy()


def run_cli(args, timeout=120):
    return subprocess.run([BINARY] + list(args), capture_output=True, timeout=timeout)


def free_store():
    return tempfile.mkdtemp(prefix="femrad-store-")


def main():
    """Takes BINARY and SCHEMA_DIR from argv (or the environment) and runs unittest on
    the calling module with the remaining arguments."""
    global BINARY, SCHEMA_DIR
    args = sys.argv[1:]
    positional = [a for a in args if not a.startswith("-")]
    if len(positional) >= 2 and os.path.exists(positional[0]):
        BINARY, SCHEMA_DIR = positional[0], positional[1]
        args.remove(BINARY)
        args.remove(SCHEMA_DIR)
    else:
        BINARY = os.environ.get("FEMRAD_BINARY")
        SCHEMA_DIR = os.environ.get("FEMRAD_SCHEMA_DIR")
    if not BINARY or not SCHEMA_DIR:
        print(f"usage: {sys.argv[0]} BINARY SCHEMA_DIR [unittest options]\n"
              "   or: FEMRAD_BINARY=... FEMRAD_SCHEMA_DIR=... "
              f"{sys.argv[0]} [unittest options]", file=sys.stderr)
        sys.exit(2)
    BINARY = os.path.abspath(BINARY)
    SCHEMA_DIR = os.path.abspath(SCHEMA_DIR)
    if not os.access(BINARY, os.X_OK):
        print(f"{BINARY}: not an executable", file=sys.stderr)
        sys.exit(2)
    default_schemas()
    unittest.main(module="__main__", argv=[sys.argv[0]] + args, verbosity=2)
