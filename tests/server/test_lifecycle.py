"""The life of a job through the HTTP API (docs/service.md): submit, follow, fetch the
result and images, list, delete; idempotency, validation, cancellation; the service's
own documents (health, scenes, OpenAPI, schemas).

Usage: test_lifecycle.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import pathlib
import struct
import subprocess
import sys
import time
import uuid

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import (EXR_MAGIC, LONG_JOB, PHASES, PNG_MAGIC, SMALL_JOB, TINY_JOB,  # noqa: E402
                     Server, ServiceTest)

ROUTES = ["/v1/jobs", "/v1/jobs:validate", "/v1/jobs/{id}", "/v1/jobs/{id}/result",
          "/v1/jobs/{id}/render.exr", "/v1/jobs/{id}/render.png", "/v1/jobs/{id}/floor.exr",
          "/v1/jobs/{id}/model.glb", "/v1/jobs/{id}/model.ply",
          "/v1/jobs/{id}:cancel", "/v1/scenes", "/healthz", "/openapi.json",
          "/schemas/{name}.json"]
BUILTIN = {"cornell", "fig1", "furnace", "plates", "perpendicular"}
# About a second: long enough to see it run through its phases.
PROGRESS_JOB = {"scene": "cornell", "mesh": {"max_edge": 60}, "hemicube": {"resolution": 32}}
NO_CAMERA_SCENE = {"surfaces": [{"name": "lamp", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                 "emission": [1, 1, 1]}]}


def refs(node):
    """Every "$ref" value in a JSON document."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "$ref" and isinstance(v, str):
                yield v
            else:
                yield from refs(v)
    elif isinstance(node, list):
        for v in node:
            yield from refs(v)


class Lifecycle(ServiceTest):
    @classmethod
    def setUpClass(cls):
        cls.server = Server(extra_args=["--workers", "2"]).start()

    @classmethod
    def tearDownClass(cls):
        cls.server.__exit__(None, None, None)

    def tearDown(self):
        self.server.healthy()

    # ---- the service's own documents ---------------------------------------------

    def test_healthz(self):
        h = self.server.healthy()
        self.assertEqual(h["status"], "ok")
        self.assertEqual(h["workers"], 2)
        self.assertGreaterEqual(h["uptime_seconds"], 0)

    def test_one_version(self):
        # The binary, the health document and the OpenAPI document agree.
        binary = subprocess.run([self.server.binary, "--version"], capture_output=True,
                                text=True, check=True).stdout.split()[-1]
        self.assertEqual(self.server.healthy()["version"], binary)
        self.assertEqual(self.server.request("GET", "/openapi.json").body["info"]["version"],
                         binary)

    def test_help_after_a_command(self):
        # --help or -h after any command prints the usage and succeeds; an unknown
        # option is still a usage error.
        for command in ("mesh", "solve", "serve", "scenes"):
            for flag in ("--help", "-h"):
                r = subprocess.run([self.server.binary, command, flag], capture_output=True,
                                   text=True)
                self.assertEqual(r.returncode, 0, f"{command} {flag}: {r.stderr}")
                self.assertIn("usage: femrad", r.stdout)
        r = subprocess.run([self.server.binary, "mesh", "--bogus"], capture_output=True,
                           text=True)
        self.assertEqual(r.returncode, 2)
        self.assertIn("unknown option '--bogus'", r.stderr)

    def test_scenes(self):
        r = self.server.request("GET", "/v1/scenes")
        self.assertEqual(r.status, 200, r)
        self.assertEqual(service.media_type(r.headers), "application/json")
        self.schemas.validate_scene_list(r.body)
        names = {s["name"]: s for s in r.body["scenes"]}
        self.assertEqual(set(names), BUILTIN)
        self.assertEqual(names["cornell"]["units"], "millimetres")
        self.assertEqual(names["fig1"]["units"], "metres")

    def test_openapi(self):
        r = self.server.request("GET", "/openapi.json")
        self.assertEqual(r.status, 200, r)
        self.assertEqual(service.media_type(r.headers), "application/json")
        doc = r.body
        self.assertEqual(doc["openapi"], "3.1.0")
        self.assertEqual(doc["info"]["version"], "0.1.0")
        for route in ROUTES:
            self.assertIn(route, doc["paths"], route)
        local = json.loads((pathlib.Path(service.SCHEMA_DIR) / "openapi.json").read_text())
        # The file's references resolve beside it in the repository; served, they point
        # under /schemas/.
        for ref in refs(local):
            self.assertTrue(ref.startswith("#") or
                            (pathlib.Path(service.SCHEMA_DIR) / ref.split("#")[0]).is_file(),
                            f"schema/openapi.json: {ref} does not resolve in the repository")

        def prefixed(node):
            if isinstance(node, dict):
                return {k: ("schemas/" + v if k == "$ref" and isinstance(v, str) and
                            not v.startswith("#") else prefixed(v)) for k, v in node.items()}
            if isinstance(node, list):
                return [prefixed(v) for v in node]
            return node
        self.assertEqual(doc, prefixed(local),
                         "the served OpenAPI document is not schema/openapi.json")
        operations = [op["operationId"] for item in doc["paths"].values()
                      for op in item.values() if isinstance(op, dict) and "operationId" in op]
        self.assertEqual(len(operations), len(set(operations)), "an operationId repeats")
        # Every schema the document refers to is served next to it.
        served = set()
        for ref in refs(doc):
            if ref.startswith("#"):
                continue
            target = ref.split("#")[0]
            self.assertTrue(target.startswith("schemas/"), ref)
            if target in served:
                continue
            served.add(target)
            s = self.server.request("GET", "/" + target)
            self.assertEqual(s.status, 200, f"{target}: {s!r}")
            name = target[len("schemas/"):]
            self.assertEqual(s.body, self.schemas.docs[name], target)
        self.assertIn("schemas/job.schema.json", served)
        self.assertIn("schemas/problem.schema.json", served)

    def test_schemas_served(self):
        for name, doc in self.schemas.docs.items():
            if not name.endswith(".schema.json"):
                continue
            r = self.server.request("GET", "/schemas/" + name)
            self.assertEqual(r.status, 200, f"{name}: {r!r}")
            self.assertIn(service.media_type(r.headers),
                          ("application/json", "application/schema+json"))
            self.assertEqual(r.body, doc, name)
        for path in ["/schemas/nope.schema.json", "/schemas/openapi.json.json",
                     "/schemas/..%2Fdocs%2Fservice.md", "/schemas/../CMakeLists.txt",
                     "/schemas/examples%2Fjob-valid-minimal.json"]:
            r = self.server.request("GET", path)
            self.assertProblem(r, 404, "not-found", where=path)

    # ---- a job from start to end -------------------------------------------------

    def test_adaptive_progress_counts_its_rounds(self):
        """An adaptive job's status shows its round of at most max_rounds; the phases and
        hemicube counts start again each round while the fraction keeps growing, a round
        k at least k / rounds of it."""
        s = self.server
        job = {"scene": "cornell",
               "mesh": {"type": "adaptive", "start": "uniform", "max_edge": 90,
                        "max_rounds": 3, "target_error": 1e-6, "fraction": 0.5},
               "hemicube": {"resolution": 32}}
        jid = s.submit(job).body["id"]
        seen = []
        final = s.wait(jid, "succeeded", timeout=120, interval=0.01, on_status=seen.append)
        result = s.result(jid, mesh=False).body
        rounds_run = len(result["adaptive"]["rounds"])
        self.assertEqual(rounds_run, 3, result["adaptive"]["stop"])
        running = [x["progress"] for x in seen if x["status"] == "running"]
        for a, b in zip(seen, seen[1:]):
            self.assertLessEqual(a["progress"]["fraction"], b["progress"]["fraction"])
        with_round = [p for p in running if p["round"] is not None]
        self.assertTrue(with_round, running)
        for p in with_round:
            self.assertEqual(p["rounds"], 3)
            self.assertGreaterEqual(p["fraction"], p["round"] / 3 - 1e-12, p)
            self.assertLess(p["round"], 3)
        rounds = [p["round"] for p in with_round]
        self.assertEqual(rounds, sorted(rounds))
        self.assertGreaterEqual(max(rounds), 1, "no later round was seen")
        self.assertEqual(final["progress"]["fraction"], 1)
        self.assertEqual(final["progress"]["round"], 2)
        self.assertEqual(final["progress"]["rounds"], 3)

    def test_full_lifecycle(self):
        s = self.server
        r = s.submit(PROGRESS_JOB)
        st = r.body
        job_id = st["id"]
        self.assertEqual(r.headers.get("Location"), f"/v1/jobs/{job_id}")
        self.assertEqual(r.headers.get("Retry-After"), "1")
        self.assertIn(st["status"], ("queued", "running"))
        self.assertEqual(st["links"]["self"], f"/v1/jobs/{job_id}")
        self.assertFalse(st["cancel_requested"])
        self.assertIsNone(st["error"])

        seen = [st]
        final = s.wait(job_id, "succeeded", timeout=60, interval=0.01, on_status=seen.append)
        order = {"queued": 0, "running": 1, "succeeded": 2}
        for a, b in zip(seen, seen[1:]):
            self.assertLessEqual(order[a["status"]], order[b["status"]],
                                 f"{a['status']} then {b['status']}")
            pa, pb = a["progress"], b["progress"]
            self.assertLessEqual(pa["fraction"], pb["fraction"], f"{pa} then {pb}")
            self.assertLessEqual(PHASES.index(pa["phase"]), PHASES.index(pb["phase"]),
                                 f"{pa} then {pb}")
            self.assertLessEqual(pa["hemicubes_done"], pb["hemicubes_done"], f"{pa} then {pb}")
            self.assertEqual(a["created"], b["created"])
        for x in seen:
            p = x["progress"]
            self.assertLessEqual(p["hemicubes_done"], p["hemicubes_total"], p)
        self.assertTrue(any(x["status"] == "running" and 0 < x["progress"]["fraction"] < 1
                            for x in seen), "no progress was seen while the job ran")
        self.assertEqual(final["progress"]["phase"], "done")
        self.assertEqual(final["progress"]["fraction"], 1)
        self.assertIsNone(final["progress"]["round"])
        self.assertIsNone(final["progress"]["rounds"])
        self.assertIsNotNone(final["started"])
        self.assertIsNotNone(final["finished"])
        self.assertLessEqual(final["created"], final["started"])
        self.assertLessEqual(final["started"], final["finished"])
        self.assertIn("result", final["links"])

        result = s.result(job_id).body
        n = result["counts"]["nodes"]
        self.assertGreater(n, 0)
        self.assertEqual(len(result["nodes"]["radiosity"]), n)
        self.assertEqual(len(result["nodes"]["position"]), n)
        self.assertIn("elements", result)
        self.assertEqual(result["scene"], "cornell")
        self.assertTrue(result["solver"]["converged"])
        est = final["estimate"]
        self.assertEqual(est["elements"], result["counts"]["elements"])
        self.assertEqual(est["nodes"], result["counts"]["nodes"])
        self.assertEqual(est["hemicubes"], result["counts"]["hemicubes"])
        self.assertEqual(est["cells_per_hemicube"], 3 * 32 * 32)
        self.assertEqual(final["progress"]["hemicubes_total"], result["counts"]["hemicubes"])
        self.assertEqual(final["progress"]["hemicubes_done"], result["counts"]["hemicubes"])

        bare = s.result(job_id, mesh=False).body
        self.assertNotIn("elements", bare)
        self.assertNotIn("position", bare["nodes"])
        self.assertNotIn("surface", bare["nodes"])
        self.assertEqual(bare["nodes"]["radiosity"], result["nodes"]["radiosity"])
        self.assertEqual(bare["counts"], result["counts"])
        same = s.request("GET", f"/v1/jobs/{job_id}/result?mesh=true")
        self.assertEqual(same.status, 200, same)
        self.assertEqual(same.body, result)
        bad = s.request("GET", f"/v1/jobs/{job_id}/result?mesh=perhaps")
        self.assertProblem(bad, 400, "invalid-parameter")
        self.assertEqual(bad.body.get("parameter"), "mesh", bad)

        for image, media, magic in [("render.exr", "image/x-exr", EXR_MAGIC),
                                    ("render.png", "image/png", PNG_MAGIC),
                                    ("floor.exr", "image/x-exr", EXR_MAGIC)]:
            img = s.request("GET", f"/v1/jobs/{job_id}/{image}")
            self.assertEqual(img.status, 200, f"{image}: {img!r}")
            self.assertEqual(service.media_type(img.headers), media, image)
            self.assertTrue(img.raw.startswith(magic), f"{image}: {img.raw[:8]!r}")
            self.assertGreater(len(img.raw), 100, image)
        # The floor's image says where its pixels are (docs/images.md), the camera's not.
        floor = s.request("GET", f"/v1/jobs/{job_id}/floor.exr").raw
        for attribute in (b"femradOrigin\0v3d\0", b"femradStepX\0v3d\0", b"femradStepY\0v3d\0"):
            self.assertIn(attribute, floor[:4096])
        self.assertNotIn(b"femradOrigin", s.request("GET", f"/v1/jobs/{job_id}/render.exr").raw[:4096])

        # The solved model: glTF binary with one vertex per node (degree >= 1) and the
        # nodal radiosity as _RADIOSITY; PLY with the same vertices.
        self.assertEqual(final["links"].get("model.glb"), f"/v1/jobs/{job_id}/model.glb")
        glb = s.request("GET", f"/v1/jobs/{job_id}/model.glb")
        self.assertEqual(glb.status, 200, glb)
        self.assertEqual(service.media_type(glb.headers), "model/gltf-binary")
        raw = glb.raw
        self.assertEqual(raw[:4], b"glTF")
        self.assertEqual(struct.unpack_from("<II", raw, 4), (2, len(raw)))
        (json_length,) = struct.unpack_from("<I", raw, 12)
        gltf = json.loads(raw[20:20 + json_length])
        prim = gltf["meshes"][0]["primitives"][0]
        count = gltf["accessors"][prim["attributes"]["_RADIOSITY"]]["count"]
        self.assertEqual(count, n)
        view = gltf["bufferViews"][gltf["accessors"][prim["attributes"]["_RADIOSITY"]]["bufferView"]]
        bin_at = 20 + json_length + 8
        first = struct.unpack_from("<3f", raw, bin_at + view["byteOffset"])
        for got, want in zip(first, result["nodes"]["radiosity"][0]):
            self.assertAlmostEqual(got, want, delta=1e-6 * max(1.0, abs(want)))
        ply = s.request("GET", f"/v1/jobs/{job_id}/model.ply")
        self.assertEqual(ply.status, 200, ply)
        self.assertTrue(ply.raw.startswith(b"ply\nformat binary_little_endian 1.0\n"))
        self.assertIn(f"element vertex {n}\n".encode(), ply.raw[:1000])

        # A finished job cannot be cancelled.
        c = s.request("POST", f"/v1/jobs/{job_id}:cancel")
        self.assertProblem(c, 409, "conflict")
        self.assertEqual(s.status(job_id)["status"], "succeeded")

        d = s.request("DELETE", f"/v1/jobs/{job_id}")
        self.assertEqual(d.status, 204, d)
        self.assertEqual(d.raw, b"")
        for path in [f"/v1/jobs/{job_id}", f"/v1/jobs/{job_id}/result",
                     f"/v1/jobs/{job_id}/render.png"]:
            self.assertProblem(s.request("GET", path), 404, "not-found", where=path)
        self.assertProblem(s.request("DELETE", f"/v1/jobs/{job_id}"), 404, "not-found")
        self.assertProblem(s.request("POST", f"/v1/jobs/{job_id}:cancel"), 404, "not-found")
        listed = [j["id"] for j in self.list_all()]
        self.assertNotIn(job_id, listed)

    def test_images_missing(self):
        # No camera and no surface named "floor": every image is 404, the result is there.
        s = self.server
        job_id = s.submit({"scene": NO_CAMERA_SCENE, "mesh": {"target_elements": 1},
                           "hemicube": {"resolution": 16}}).body["id"]
        s.wait(job_id, "succeeded")
        s.result(job_id)
        for image in ("render.exr", "render.png", "floor.exr"):
            r = s.request("GET", f"/v1/jobs/{job_id}/{image}")
            self.assertProblem(r, 404, "not-found", where=image)
        self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)

    # ---- listing -----------------------------------------------------------------

    def list_all(self, page_size=None):
        jobs, token, pages = [], None, 0
        while True:
            q = []
            if page_size is not None:
                q.append(f"page_size={page_size}")
            if token is not None:
                q.append(f"page_token={token}")
            path = "/v1/jobs" + ("?" + "&".join(q) if q else "")
            r = self.server.request("GET", path)
            self.assertEqual(r.status, 200, f"{path}: {r!r}")
            self.schemas.validate_job_list(r.body, "GET " + path)
            self.assertLessEqual(len(r.body["jobs"]), page_size or 20, path)
            jobs += r.body["jobs"]
            token = r.body.get("next_page_token")
            pages += 1
            self.assertLess(pages, 1000, "paging does not end")
            if not token:
                return jobs

    def test_list_newest_first_with_paging(self):
        s = self.server
        ids = []
        for i in range(5):
            ids.append(s.submit(dict(TINY_JOB, seed=100 + i)).body["id"])
        for job_id in ids:
            s.wait(job_id, "succeeded")
        for size in (1, 2, 3, 100, None):
            jobs = self.list_all(size)
            listed = [j["id"] for j in jobs]
            self.assertEqual(len(listed), len(set(listed)), f"page_size {size}: duplicates")
            mine = [x for x in listed if x in ids]
            self.assertEqual(mine, list(reversed(ids)), f"page_size {size}")
            created = [j["created"] for j in jobs]
            self.assertEqual(created, sorted(created, reverse=True), f"page_size {size}")
        r = s.request("GET", "/v1/jobs?page_size=2")
        self.assertEqual(len(r.body["jobs"]), 2)
        self.assertIn("next_page_token", r.body)
        for bad in ["page_size=0", "page_size=101", "page_size=abc", "page_size=-1",
                    "page_size=2.5", "page_size="]:
            r = s.request("GET", "/v1/jobs?" + bad)
            self.assertProblem(r, 400, "invalid-parameter", where=bad)
            self.assertEqual(r.body.get("parameter"), "page_size", bad)
        r = s.request("GET", "/v1/jobs?page_token=not-a-token-%21%21")
        self.assertProblem(r, 400, "invalid-parameter")
        self.assertEqual(r.body.get("parameter"), "page_token")
        for job_id in ids:
            self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)

    # ---- idempotency -------------------------------------------------------------

    def test_idempotency(self):
        s = self.server
        key = "test-" + uuid.uuid4().hex
        job = dict(TINY_JOB, seed=7)
        first = s.submit(job, headers={"Idempotency-Key": key})
        job_id = first.body["id"]
        # The same document with other key order and spacing.
        raw = json.dumps(dict(reversed(list(job.items()))), indent=3).encode()
        again = s.request("POST", "/v1/jobs", raw=raw,
                          headers={"Content-Type": "application/json", "Idempotency-Key": key})
        self.assertEqual(again.status, 200, again)
        self.schemas.validate_status(again.body)
        self.assertEqual(again.body["id"], job_id)
        self.assertEqual(again.headers.get("Location"), f"/v1/jobs/{job_id}")
        # Another key is another job.
        other = s.submit(job, headers={"Idempotency-Key": key + "-2"})
        self.assertNotEqual(other.body["id"], job_id)
        # The same key with another document.
        reused = s.request("POST", "/v1/jobs", body=dict(job, seed=8),
                           headers={"Idempotency-Key": key})
        self.assertProblem(reused, 422, "idempotency-key-reused")
        s.wait(job_id, "succeeded")
        s.wait(other.body["id"], "succeeded")
        finished = s.request("POST", "/v1/jobs", body=job, headers={"Idempotency-Key": key})
        self.assertEqual(finished.status, 200, finished)
        self.assertEqual(finished.body["id"], job_id)
        self.assertEqual(finished.body["status"], "succeeded")
        # The key is forgotten with its job.
        self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)
        new = s.submit(dict(job, seed=8), headers={"Idempotency-Key": key})
        self.assertNotEqual(new.body["id"], job_id)
        s.wait(new.body["id"], "succeeded")
        for x in (new.body["id"], other.body["id"]):
            self.assertEqual(s.request("DELETE", f"/v1/jobs/{x}").status, 204)

    # ---- validation --------------------------------------------------------------

    def test_validate(self):
        s = self.server
        before = len(self.list_all())
        r = s.request("POST", "/v1/jobs:validate", body=SMALL_JOB)
        self.assertEqual(r.status, 200, r)
        self.schemas.validate_validation(r.body)
        job = r.body["job"]
        self.assertIsInstance(job["scene"], dict, "the normalised scene is inline")
        self.assertEqual(job["scene"].get("name"), "cornell")
        for field in ("mesh", "basis", "method", "hemicube", "form_factors", "solver",
                      "threads", "seed"):
            self.assertIn(field, job)
        self.assertEqual(job["mesh"], {"type": "uniform", "target_elements": 50})
        self.assertEqual(job["hemicube"], {"resolution": 16, "rotation": "random",
                                           "cells": "exact", "kernel": "auto"})
        self.assertEqual(job["basis"], {"degree": 1})
        self.assertNotIn("precision", job)
        est = r.body["estimate"]
        self.assertEqual(est["cells_per_hemicube"], 3 * 16 * 16)
        self.assertGreater(est["elements"], 0)
        # Normalising twice gives the same document.
        again = s.request("POST", "/v1/jobs:validate", body=job)
        self.assertEqual(again.status, 200, again)
        self.assertEqual(again.body["job"], job)
        self.assertEqual(again.body["estimate"], est)
        # Warnings: a scene where nothing emits.
        dark = {"scene": {"surfaces": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                        "reflectance": [0.5, 0.5, 0.5]}]}}
        w = s.request("POST", "/v1/jobs:validate", body=dark)
        self.assertEqual(w.status, 200, w)
        self.schemas.validate_validation(w.body)
        self.assertTrue(any(x.startswith("/scene/surfaces") for x in w.body["warnings"]),
                        w.body["warnings"])
        # An invalid job is the same problem as from POST /v1/jobs.
        bad = {"scene": "cornell", "basis": {"degree": 4}}
        v = s.request("POST", "/v1/jobs:validate", body=bad)
        self.assertProblem(v, 422, "invalid-job", "/basis/degree")
        p = s.request("POST", "/v1/jobs", body=bad)
        self.assertProblem(p, 422, "invalid-job", "/basis/degree")
        # Nothing was stored.
        self.assertEqual(len(self.list_all()), before)

    # ---- cancellation ------------------------------------------------------------

    def test_cancel(self):
        s = self.server
        a = s.submit(LONG_JOB).body["id"]
        b = s.submit(dict(LONG_JOB, seed=2)).body["id"]
        c = s.submit(TINY_JOB).body["id"]
        try:
            s.wait_running(a)
            s.wait_running(b)
            # Two workers are busy: c waits.
            st = s.status(c)
            self.assertEqual(st["status"], "queued", st)
            self.assertEqual(st["progress"]["phase"], "queued")

            # Not finished: no result, no images, no delete.
            self.assertProblem(s.request("GET", f"/v1/jobs/{a}/result"), 409, "not-ready")
            self.assertProblem(s.request("GET", f"/v1/jobs/{a}/render.exr"), 409, "not-ready")
            self.assertProblem(s.request("GET", f"/v1/jobs/{c}/result"), 409, "not-ready")
            self.assertProblem(s.request("DELETE", f"/v1/jobs/{a}"), 409, "conflict")
            self.assertProblem(s.request("DELETE", f"/v1/jobs/{c}"), 409, "conflict")

            # A queued job is cancelled at once.
            r = s.request("POST", f"/v1/jobs/{c}:cancel")
            self.assertEqual(r.status, 200, r)
            self.schemas.validate_status(r.body)
            self.assertEqual(r.body["status"], "cancelled")
            self.assertIsNotNone(r.body["finished"])
            self.assertIsNone(r.body["started"])

            # A running job stops within a second.
            for job_id in (a, b):
                t0 = time.monotonic()
                r = s.request("POST", f"/v1/jobs/{job_id}:cancel")
                self.assertEqual(r.status, 200, r)
                self.schemas.validate_status(r.body)
                self.assertIn(r.body["status"], ("running", "cancelled"))
                if r.body["status"] == "running":
                    self.assertTrue(r.body["cancel_requested"], r.body)
                st = s.wait(job_id, "cancelled", timeout=5, interval=0.01)
                elapsed = time.monotonic() - t0
                self.assertLess(elapsed, 1.0, f"cancelled after {elapsed:.2f} s")
                self.assertTrue(st["cancel_requested"])
                self.assertIsNone(st["error"])
        finally:
            for job_id in (a, b, c):
                s.request("POST", f"/v1/jobs/{job_id}:cancel")
        for job_id in (a, b, c):
            self.assertProblem(s.request("POST", f"/v1/jobs/{job_id}:cancel"), 409, "conflict")
            # A cancelled job has no result.
            self.assertProblem(s.request("GET", f"/v1/jobs/{job_id}/result"), 409)
        # The workers are free again.
        d = s.submit(TINY_JOB).body["id"]
        s.wait(d, "succeeded", timeout=30)
        for job_id in (a, b, c, d):
            self.assertEqual(s.request("DELETE", f"/v1/jobs/{job_id}").status, 204)


if __name__ == "__main__":
    service.main()
