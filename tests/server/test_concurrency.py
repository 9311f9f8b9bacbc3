"""Many clients at once (docs/service.md): concurrent submissions all run, and each
job's result is, to the bit, what `femrad solve` gives for the same job alone.

Usage: test_concurrency.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import pathlib
import struct
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import Server, ServiceTest  # noqa: E402

N_JOBS = 50


def distinct_jobs(n):
    """n small, different jobs over the built-in scenes, degrees, methods and seeds."""
    scenes = [("cornell", {"target_elements": 40}), ("fig1", {"target_elements": 40}),
              ("furnace", {"target_elements": 12}), ("plates", {"target_elements": 8}),
              ("cornell", {"max_edge": 400}), ("fig1", {"max_edge": 0.6})]
    jobs = []
    for i in range(n):
        scene, mesh = scenes[i % len(scenes)]
        job = {"scene": scene, "mesh": mesh, "basis": {"degree": i % 4},
               "hemicube": {"resolution": 8 + 4 * (i % 5),
                            "rotation": "none" if i % 7 == 0 else "random"},
               "seed": 1000 + i, "threads": i % 3}
        if i % 5 == 1:
            job["method"] = "galerkin"
            job["precision"] = 1 + i % 6
        if i % 6 == 2:
            job["solver"] = {"kind": ["gauss-seidel", "bicgstab", "mass-iteration", "auto"][i % 4]}
        if i % 9 == 4:
            job["hemicube"]["cells"] = "midpoint"
        jobs.append(job)
    return jobs


def bits(x):
    """A JSON number's exact identity: the bits of the double (or None)."""
    if x is None:
        return None
    if isinstance(x, int):
        x = float(x)
    return struct.pack("<d", x)


def deep_bits(v):
    if isinstance(v, list):
        return [deep_bits(x) for x in v]
    if isinstance(v, dict):
        return {k: deep_bits(x) for k, x in v.items()}
    if isinstance(v, float) or (isinstance(v, int) and not isinstance(v, bool)):
        return bits(v)
    return v


def without_timings(result):
    r = dict(result)
    r.pop("timings", None)
    return r


class Concurrency(ServiceTest):
    @classmethod
    def setUpClass(cls):
        cls.server = Server(extra_args=["--max-queue", "64", "--workers", "2"]).start()

    @classmethod
    def tearDownClass(cls):
        cls.server.__exit__(None, None, None)

    def tearDown(self):
        self.server.healthy()

    def test_concurrent_submissions_match_the_cli(self):
        s = self.server
        jobs = distinct_jobs(N_JOBS)
        ids = [None] * N_JOBS
        errors = []
        lock = threading.Lock()
        next_job = iter(range(N_JOBS))

        def client():
            conn = s.connection()
            try:
                while True:
                    with lock:
                        i = next(next_job, None)
                    if i is None:
                        return
                    r = conn.request("POST", "/v1/jobs", body=jobs[i])
                    if r.status != 202:
                        with lock:
                            errors.append(f"job {i}: {r!r}")
                        continue
                    self.schemas.validate_status(r.body)
                    ids[i] = r.body["id"]
                    # Read while others write.
                    g = conn.request("GET", "/v1/jobs?page_size=5")
                    if g.status != 200:
                        errors.append(f"list: {g!r}")
                    else:
                        self.schemas.validate_job_list(g.body)
            except Exception as e:  # noqa: BLE001 - reported below
                with lock:
                    errors.append(f"{type(e).__name__}: {e}")
            finally:
                conn.close()

        threads = [threading.Thread(target=client) for _ in range(10)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(errors, [])
        self.assertEqual(len(set(ids)), N_JOBS, "ids are not distinct")

        # Poll them from several threads too.
        finals = {}

        def poller(chunk):
            try:
                for job_id in chunk:
                    finals[job_id] = s.wait(job_id, "succeeded", timeout=240, interval=0.05)
            except Exception as e:  # noqa: BLE001
                with lock:
                    errors.append(f"{type(e).__name__}: {e}")

        chunks = [ids[k::5] for k in range(5)]
        threads = [threading.Thread(target=poller, args=(c,)) for c in chunks]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(errors, [])

        with tempfile.TemporaryDirectory(prefix="femrad-cli-") as tmp:
            for i, (job, job_id) in enumerate(zip(jobs, ids)):
                with self.subTest(job=i):
                    served = s.result(job_id, mesh=False).body
                    path = pathlib.Path(tmp) / f"job-{i}.json"
                    out = pathlib.Path(tmp) / f"result-{i}.json"
                    path.write_text(json.dumps(job))
                    cli = service.run_cli(["solve", str(path), "-o", str(out), "--no-mesh"])
                    self.assertIn(cli.returncode, (0, 1), cli.stderr.decode())
                    alone = json.loads(out.read_text())
                    self.assertEqual(len(served["nodes"]["radiosity"]),
                                     len(alone["nodes"]["radiosity"]))
                    self.assertTrue(deep_bits(served["nodes"]) == deep_bits(alone["nodes"]),
                                    f"job {i} {json.dumps(job)}: the radiosity differs from "
                                    "femrad solve")
                    self.assertEqual(deep_bits(without_timings(served)),
                                     deep_bits(without_timings(alone)), f"job {i}")
                    est = finals[job_id]["estimate"]
                    self.assertEqual(est["nodes"], alone["counts"]["nodes"])
                    self.assertEqual(est["elements"], alone["counts"]["elements"])

        for job_id in ids:
            self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)

    def test_concurrent_idempotent_submissions(self):
        # One key, one body, many clients at the same moment: one job.
        s = self.server
        job = {"scene": "furnace", "mesh": {"target_elements": 12},
               "hemicube": {"resolution": 16}, "seed": 4242}
        key = "concurrent-%d" % time.monotonic_ns()
        results = []
        lock = threading.Lock()
        start = threading.Barrier(12)

        def client():
            start.wait()
            r = s.request("POST", "/v1/jobs", body=job, headers={"Idempotency-Key": key})
            with lock:
                results.append(r)

        threads = [threading.Thread(target=client) for _ in range(12)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        statuses = sorted(r.status for r in results)
        self.assertEqual(statuses, [200] * 11 + [202], [repr(r) for r in results])
        for r in results:
            self.schemas.validate_status(r.body)
        self.assertEqual(len({r.body["id"] for r in results}), 1)
        job_id = results[0].body["id"]
        s.wait(job_id, "succeeded")
        self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)

    def test_concurrent_cancel_and_delete(self):
        # Cancels and deletes racing on the same jobs: each request gets one of its
        # documented answers, and the jobs end consistently.
        s = self.server
        ids = [s.submit({"scene": "cornell", "mesh": {"target_elements": 400},
                         "hemicube": {"resolution": 64}, "seed": i}).body["id"]
               for i in range(6)]
        answers = []
        lock = threading.Lock()

        def hammer(job_id):
            for _ in range(5):
                for method, path in [("POST", f"/v1/jobs/{job_id}:cancel"),
                                     ("DELETE", f"/v1/jobs/{job_id}"),
                                     ("GET", f"/v1/jobs/{job_id}")]:
                    r = s.request(method, path, raw=b"" if method == "POST" else None)
                    with lock:
                        answers.append((method, r.status))
                    if r.status == 200 and method != "DELETE":
                        self.schemas.validate_status(r.body)

        threads = [threading.Thread(target=hammer, args=(j,)) for j in ids for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        allowed = {"POST": {200, 404, 409}, "DELETE": {204, 404, 409}, "GET": {200, 404}}
        for method, status in answers:
            self.assertIn(status, allowed[method], method)
        for job_id in ids:
            r = s.request("GET", f"/v1/jobs/{job_id}")
            if r.status == 200:
                st = s.wait(job_id, timeout=60)
                self.assertIn(st["status"], ("cancelled", "succeeded"))
                self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)
            else:
                self.assertProblem(r, 404, "not-found")


if __name__ == "__main__":
    service.main()
