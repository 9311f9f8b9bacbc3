"""Admission does no work proportional to the mesh on a request thread, counts
everything a job does, and no request can take the server out of memory
(docs/service.md, "Admission" and "Request memory").

Usage: test_admission.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import math
import pathlib
import sys
import threading
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import Server, ServiceTest, SharedServerTest  # noqa: E402


def polygon_scene(n):
    """A floor with n vertices (a star-shaped, concave polygon) under a square lamp."""
    floor = []
    for i in range(n):
        a = 2 * math.pi * i / n
        r = 1.0 if i % 2 == 0 else 0.8
        floor.append([r * math.cos(a), 0.0, -r * math.sin(a)])
    lamp = [[-0.2, 1.0, -0.2], [-0.2, 1.0, 0.2], [0.2, 1.0, 0.2], [0.2, 1.0, -0.2]]
    return {"surfaces": [
        {"name": "floor", "vertices": floor, "reflectance": [0.5, 0.5, 0.5]},
        {"name": "lamp", "vertices": lamp, "emission": [1, 1, 1]}]}


class Admission(SharedServerTest):

    def timed(self, job, path="/v1/jobs:validate"):
        t0 = time.monotonic()
        r = self.server.request("POST", path, body=job, timeout=120)
        return r, time.monotonic() - t0

    def test_large_polygon_validates_quickly(self):
        # 2,000 vertices (a 90 KB body) took 39-72 s to triangulate (O(n^3)).
        job = {"scene": polygon_scene(2000), "mesh": {"target_elements": 4000},
               "hemicube": {"resolution": 16}}
        r, s = self.timed(job)
        self.assertEqual(r.status, 200, r)
        self.assertLess(s, 3.0, "validate of a 2,000-vertex polygon")
        self.assertGreaterEqual(r.body["estimate"]["elements"], 1998)

    def test_high_resolution_builds_no_table(self):
        # N = 2048 built a 50 MB cell table (2 s) on the request thread, and kept it.
        for cells in ("exact", "midpoint"):
            job = {"scene": "cornell", "mesh": {"target_elements": 50},
                   "hemicube": {"resolution": 2044 if cells == "exact" else 2046,
                                "cells": cells}}
            r, s = self.timed(job)
            self.assertEqual(r.status, 200, r)
            self.assertLess(s, 1.0, f"validate at N = 2048 with {cells} cells")

    def test_midpoint_refusal_is_kept(self):
        # 0.9999999 × (1 + 0.542/N²) > 1 for N = 2048: no physical solution.
        scene = polygon_scene(4)
        scene["surfaces"][0]["reflectance"] = [0.9999999, 0.5, 0.5]
        job = {"scene": scene, "hemicube": {"resolution": 2048, "cells": "midpoint"}}
        r, s = self.timed(job)
        self.assertProblem(r, 422, "invalid-job", "/hemicube/cells")
        self.assertLess(s, 2.0)

    def test_whole_job_is_counted(self):
        small = {"scene": "cornell", "mesh": {"target_elements": 50},
                 "hemicube": {"resolution": 16}}
        cases = [
            # A residual of 1e6 points at N = 2048: 1.3e13 cell visits.
            (dict(small, error={"residual": {"points": 1000000, "resolution": 2048}}),
             "max-cell-visits", "/error/residual/points"),
            # A reference of 20 M elements.
            (dict(small, error={"reference": {"mesh": "uniform",
                                              "target_elements": 20000000}}),
             "max-elements", "/error/reference"),
            # 64 reference solves of 30,000 quadratic elements: 1e12 cell visits.
            (dict(small, error={"reference": {"target_elements": 30000, "solves": 64}}),
             "max-cell-visits", "/error/reference"),
        ]
        camera_scene = polygon_scene(4)
        camera_scene["camera"] = {"position": [0, 0.5, 3], "look_at": [0, 0, 0],
                                  "width": 16384, "height": 16384}
        cases.append(({"scene": camera_scene, "hemicube": {"resolution": 16}},
                      "max-image-pixels", "/scene/camera"))
        for job, limit, pointer in cases:
            for path in ("/v1/jobs:validate", "/v1/jobs"):
                r, s = self.timed(job, path)
                self.assertProblem(r, 422, "limit-exceeded", pointer, where=limit)
                self.assertEqual(r.body["limit"], limit, r)
                self.assertLess(s, 2.0, limit)

    def test_k_estimate_fits_large_closed_scenes(self):
        # Above ~26,750 nodes a job was refused: K was taken as nodes^2 x 12 bytes, over
        # 8 GiB; a Cornell box row cannot see its own wall (28,392 nodes: 7.9 GB).
        job = {"scene": "cornell", "mesh": {"target_elements": 54000},
               "hemicube": {"resolution": 100}}
        r, _ = self.timed(job)
        self.assertEqual(r.status, 200, r)
        est = r.body["estimate"]
        self.assertGreater(est["nodes"], 27000)
        self.assertLess(est["k_bytes"], 12 * est["nodes"] ** 2)


class CachedReferences(ServiceTest):
    """A reference the store's cache holds is not charged at admission: the estimate
    says so (estimate.reference.cached) and counts the job's own work only."""

    REFERENCE = {"mesh": "uniform", "degree": 1, "target_elements": 400,
                 "resolution": 64, "solves": 2}

    def job(self, seed=1):
        return {"scene": "cornell", "mesh": {"target_elements": 50},
                "hemicube": {"resolution": 16},
                "error": {"reference": dict(self.REFERENCE, seed=seed),
                          "residual": {"points": 0}}}

    def validate(self, server, job):
        r = server.request("POST", "/v1/jobs:validate", body=job, timeout=60)
        return r

    def test_cached_reference_is_not_charged(self):
        with Server(extra_args=["--workers", "1"]) as s:
            r = self.validate(s, self.job())
            self.assertEqual(r.status, 200, r)
            before = r.body["estimate"]
            ref = before["reference"]
            self.assertEqual(ref["solves"], 2)
            self.assertFalse(ref["cached"])
            self.assertGreater(ref["elements"], 0)
            self.assertGreater(before["memory_bytes"], 0)
            # Without an error block there is no reference.
            plain = self.validate(s, {k: v for k, v in self.job().items() if k != "error"})
            self.assertIsNone(plain.body["estimate"]["reference"])
            own = plain.body["estimate"]["cell_visits"]
            self.assertEqual(before["residual_cell_visits"], 0)
            self.assertGreater(before["cell_visits"], 100 * own)

            job_id = s.submit(self.job()).body["id"]
            s.wait(job_id, "succeeded", timeout=300)
            after = self.validate(s, self.job()).body["estimate"]
            self.assertTrue(after["reference"]["cached"])
            self.assertEqual(after["reference"]["elements"], ref["elements"])
            self.assertEqual(after["cell_visits"], own)
            status = s.request("GET", f"/v1/jobs/{job_id}").body
            self.assertFalse(status["estimate"]["reference"]["cached"],
                             "charged when it was admitted")

            # A limit between the job's own cells and the reference's: the cached
            # reference is admitted, the same job with another reference is refused.
            limit = (own + before["cell_visits"]) / 2
            s.restart(extra_args=["--workers", "1", "--max-cell-visits", str(int(limit))])
            r = self.validate(s, self.job())
            self.assertEqual(r.status, 200, r)
            self.assertTrue(r.body["estimate"]["reference"]["cached"])
            r = self.validate(s, self.job(seed=7))
            self.assertProblem(r, 422, "limit-exceeded", "/error/reference",
                               where="max-cell-visits")


class RequestMemory(ServiceTest):
    """8 concurrent 15.6 MB bodies under a 4 GiB address-space limit aborted the
    server (exit -6): parsing takes about 35 x the body."""

    LIMIT = 4 << 30

    def test_concurrent_large_bodies_under_a_memory_limit(self):
        server = Server(extra_args=["--workers", "1"])
        command = server.command

        def limited():
            return ["prlimit", f"--as={self.LIMIT}", "--"] + command()

        server.command = limited
        server.start()
        try:
            # An unknown key holding 15.6 MB of small arrays: parsed in full, then
            # refused.
            item = "[0,0,0],"
            count = (15_600_000 - 40) // len(item)
            body = ('{"scene": "cornell", "junk": [' + item * count + '[0,0,0]]}').encode()
            statuses = []
            lock = threading.Lock()

            def post():
                try:
                    r = server.request("POST", "/v1/jobs:validate", raw=body,
                                       headers={"Content-Type": "application/json"},
                                       timeout=120)
                    with lock:
                        statuses.append(r.status)
                except Exception as e:  # a dropped connection is a failure below
                    with lock:
                        statuses.append(repr(e))

            threads = [threading.Thread(target=post) for _ in range(8)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(180)
            self.assertTrue(server.running(), "the server died:\n" + server.stderr())
            self.assertEqual(len(statuses), 8, statuses)
            for s in statuses:
                self.assertIn(s, (413, 422, 503), statuses)
            self.assertIn(422, statuses, "at least one body is read and refused")
            server.healthy()
        finally:
            server.__exit__(None, None, None)


if __name__ == "__main__":
    service.main()
