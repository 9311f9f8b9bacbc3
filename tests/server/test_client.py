"""The Python client and its command line against the real server
(clients/python/README.md): the API, its exceptions, and the CLI's exit codes.

    /usr/bin/python3 tests/server/test_client.py BINARY SCHEMA_DIR
"""
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import service

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "clients" / "python"))

import femrad_client  # noqa: E402
from femrad_client import Client, ProblemError, ServiceUnavailable, job  # noqa: E402

CLI = str(ROOT / "clients" / "python" / "femrad-client")
SMALL = dict(hemicube=16, target_elements=50)


class ClientTest(service.ServiceTest):
    @classmethod
    def setUpClass(cls):
        cls.server = service.Server(extra_args=["--workers", "1"])
        cls.server.start()
        cls.client = Client(cls.server.url)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()

    def cli(self, *args, timeout=120, env=None):
        e = dict(os.environ, FEMRAD_URL=self.server.url)
        e.update(env or {})
        return subprocess.run([sys.executable, CLI] + list(args), capture_output=True,
                              text=True, timeout=timeout, env=e)

    # ---- the API --------------------------------------------------------------------

    def test_submit_wait_result_image(self):
        seen = []
        st = self.client.submit(job("cornell", degree=2, **SMALL))
        final = self.client.wait(st["id"], poll=0.02, progress=seen.append)
        self.assertEqual(final["status"], "succeeded")
        fractions = [s["progress"]["fraction"] for s in seen]
        self.assertEqual(fractions, sorted(fractions), "progress went backwards")
        for s in seen:
            self.schemas.validate_status(s)
        r = self.client.result(st["id"])
        self.schemas.validate_result(r)
        self.assertEqual(r["degree"], 2)
        self.assertIn("elements", r)
        self.assertNotIn("elements", self.client.result(st["id"], mesh=False))
        self.assertTrue(self.client.image(st["id"], "render.png").startswith(service.PNG_MAGIC))
        self.assertTrue(self.client.image(st["id"], "floor.exr").startswith(service.EXR_MAGIC))
        self.assertEqual(self.client.job(st["id"])["basis"]["degree"], 2)
        with self.assertRaises(ValueError):
            self.client.image(st["id"], "../etc/passwd")

    def test_adaptive_job_reports_its_rounds(self):
        doc = job("fig1", degree=1, adaptive={"start": "uniform", "max_rounds": 2}, **SMALL)
        self.assertEqual(doc["mesh"], {"type": "adaptive", "start": "uniform",
                                       "max_rounds": 2, "target_elements": 50})
        st = self.client.submit(doc)
        self.assertEqual(self.client.wait(st["id"], poll=0.02)["status"], "succeeded")
        r = self.client.result(st["id"])
        self.schemas.validate_result(r)
        rounds = r["adaptive"]["rounds"]
        self.assertEqual(len(rounds), 2)
        self.assertGreater(rounds[1]["nodes"], rounds[0]["nodes"])
        self.assertEqual(len(r["adaptive"]["indicator"]), len(r["elements"]["nodes"]))
        # Another mesh type with the refinement's fields: refused at the field.
        with self.assertRaises(ProblemError) as e:
            self.client.submit(job("fig1", mesh_type="uniform", adaptive={"max_nodes": 99},
                                   **SMALL))
        self.assertIn("/mesh/max_nodes", str(e.exception))

    def test_scene_as_name_file_or_dict(self):
        scene = {"surfaces": [
            {"name": "light", "vertices": [[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]],
             "emission": [1, 1, 1], "reflectance": [0, 0, 0]},
            {"name": "floor", "vertices": [[0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 0, 0]],
             "reflectance": [0.5, 0.5, 0.5]}]}
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump(scene, f)
        self.addCleanup(os.unlink, f.name)
        self.assertEqual(job("fig1")["scene"], "fig1")
        self.assertEqual(job(f.name)["scene"], scene)
        self.assertEqual(job(pathlib.Path(f.name))["scene"], scene)
        self.assertEqual(job(scene)["scene"], scene)
        st = self.client.submit(job(f.name, hemicube=16, target_elements=8))
        self.assertEqual(self.client.wait(st["id"], poll=0.02)["status"], "succeeded")
        with self.assertRaises(ValueError):
            job("/no/such/scene.json")

    def test_scene_as_obj_model(self):
        """A real OBJ export (../shared/data/obj, as it is) sent as its texts: solved,
        with the import's warnings in the result, the power balance within 2 % and no
        negative radiosity; with the import refusing non-planar faces, a problem at the
        face."""
        model = ROOT.parent / "shared" / "data" / "obj" / "CornellBox-Original.obj"
        if not model.is_file():
            self.skipTest(f"no OBJ models at {model.parent}")
        doc = job(model, degree=0, hemicube=100)
        self.assertEqual(sorted(doc["scene"]["mtl"]), ["obj/CornellBox-Original.mtl"])
        st = self.client.submit(doc)
        self.assertEqual(self.client.wait(st["id"], poll=0.05)["status"], "succeeded")
        r = self.client.result(st["id"])
        self.assertTrue(any("split into 2 triangles" in w for w in r["warnings"]),
                        r["warnings"])
        self.assertTrue(all(x < 0.02 for x in r["energy"]["imbalance"]), r["energy"])
        self.assertGreaterEqual(min(min(b) for b in r["nodes"]["radiosity"]), 0.0)
        self.assertGreater(max(max(b) for b in r["nodes"]["radiosity"]), 0.0)
        # The other two real models, as they are: Embree's box (its light given as Ka)
        # and the Blender sphere box (no emitter at all).
        for name, options, quirk, lit in [
                ("cornell_box.obj", {"ambient_as_emission": True},
                 "Ka is taken as its emission", True),
                ("CornellBox-Sphere.obj", None, "no surface emits light", False)]:
            st = self.client.submit(job(model.parent / name, degree=0, hemicube=60,
                                        import_options=options))
            self.assertEqual(self.client.wait(st["id"], poll=0.05)["status"], "succeeded",
                             name)
            other = self.client.result(st["id"], mesh=False)
            self.assertTrue(any(quirk in w for w in other["warnings"]), other["warnings"])
            brightest = max(max(b) for b in other["nodes"]["radiosity"])
            self.assertGreaterEqual(min(min(b) for b in other["nodes"]["radiosity"]), 0.0)
            if lit:
                self.assertGreater(brightest, 0.0, name)
                self.assertTrue(all(x < 0.02 for x in other["energy"]["imbalance"]),
                                (name, other["energy"]))
            else:
                self.assertEqual(brightest, 0.0, name)
        with self.assertRaises(ProblemError) as refused:
            self.client.submit(job(model, import_options={"planarity": "refuse"}))
        self.assertTrue(refused.exception.problem.get("pointer", "").startswith(
            "/scene/surfaces/4/vertices/"), refused.exception.problem)

    def test_problems_are_exceptions(self):
        with self.assertRaises(ProblemError) as cm:
            self.client.submit(job("cornell", hemicube=3))
        e = cm.exception
        self.assertEqual(e.status, 422)
        self.assertEqual(e.slug, "invalid-job")
        self.assertEqual(e.pointer, "/hemicube/resolution")
        self.assertIn("even", e.detail)
        with self.assertRaises(ProblemError) as cm:
            self.client.status("0" * 32)
        self.assertEqual(cm.exception.status, 404)
        with self.assertRaises(ServiceUnavailable):
            Client("http://127.0.0.1:1").health()
        v = self.client.validate(job("fig1", degree=3, **SMALL))
        self.assertTrue(v["valid"])
        self.assertGreater(v["estimate"]["nodes"], 0)

    def test_list_cancel_and_idempotency(self):
        long_job = dict(service.LONG_JOB)
        st = self.client.submit(long_job, idempotency_key="client-test-long")
        again = self.client.submit(long_job, idempotency_key="client-test-long")
        self.assertEqual(again["id"], st["id"])
        ids = [j["id"] for j in self.client.jobs(page_size=1)]
        self.assertIn(st["id"], ids)
        self.assertEqual(len(ids), len(set(ids)))
        self.assertEqual(ids[0], st["id"], "newest first")
        self.client.cancel(st["id"])
        final = self.client.wait(st["id"], poll=0.05, timeout=10)
        self.assertEqual(final["status"], "cancelled")
        with self.assertRaises(ProblemError) as cm:
            self.client.cancel(st["id"])
        self.assertEqual(cm.exception.status, 409)
        self.client.delete(st["id"])
        with self.assertRaises(ProblemError):
            self.client.status(st["id"])

    # ---- the command line -----------------------------------------------------------

    def test_cli_submit_wait_fetch(self):
        out = tempfile.mkdtemp()
        r = self.cli("submit", "--scene", "cornell", "--degree", "2", "--method", "galerkin",
                     "--hemicube", "16", "--precision", "4", "--target-elements", "50",
                     "--wait")
        self.assertEqual(r.returncode, 0, r.stderr)
        job_id = r.stdout.strip()
        self.assertRegex(job_id, r"^[0-9a-f]{32}$")
        self.assertIn("succeeded", r.stderr)  # plain progress lines off a terminal
        r = self.cli("result", job_id, "-o", out + "/r.json", "--no-mesh")
        self.assertEqual(r.returncode, 0, r.stderr)
        doc = json.loads(pathlib.Path(out, "r.json").read_text())
        self.assertEqual((doc["method"], doc["precision"]), ("galerkin", 4))
        r = self.cli("render", job_id, "-o", out + "/c.png")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue(pathlib.Path(out, "c.png").read_bytes().startswith(service.PNG_MAGIC))
        # The output's extension picks the file: an .exr is the EXR (it was a PNG), a
        # .glb the solved model; a format that contradicts the extension is refused.
        r = self.cli("render", job_id, "-o", out + "/c.exr")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue(pathlib.Path(out, "c.exr").read_bytes().startswith(service.EXR_MAGIC))
        r = self.cli("render", job_id, "-o", out + "/m.glb")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(pathlib.Path(out, "m.glb").read_bytes()[:4], b"glTF")
        r = self.cli("render", job_id, "-o", out + "/x.exr", "--format", "png")
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("writes a .png file", r.stderr)
        r = self.cli("status", job_id)
        self.assertEqual(json.loads(r.stdout)["status"], "succeeded")
        r = self.cli("list", "--all")
        self.assertEqual(r.returncode, 0)
        self.assertIn(job_id, r.stdout)

    def test_cli_exit_codes(self):
        r = self.cli("submit", "--scene", "cornell", "--hemicube", "3")
        self.assertEqual(r.returncode, 2)
        self.assertIn("/hemicube/resolution", r.stderr)
        r = self.cli("submit", "--scene", "cornell", env={"FEMRAD_URL": "http://127.0.0.1:1"})
        self.assertEqual(r.returncode, 3)
        self.assertIn("cannot reach", r.stderr)
        r = self.cli("--url", "http://127.0.0.1:1", "list")
        self.assertEqual(r.returncode, 3)
        r = self.cli("status", "not-an-id")
        self.assertEqual(r.returncode, 2)
        r = self.cli("frobnicate")
        self.assertEqual(r.returncode, 2)
        # A job that fails inside the engine: 1.
        bad = tempfile.NamedTemporaryFile("w", suffix=".json", delete=False)
        json.dump({"scene": "cornell", "mesh": {"target_elements": 50},
                   "hemicube": {"resolution": 16},
                   "solver": {"kind": "gauss-seidel", "tolerance": 1e-12,
                              "max_iterations": 1}}, bad)
        bad.close()
        self.addCleanup(os.unlink, bad.name)
        r = self.cli("submit", "--job", bad.name, "--wait", "-q")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("did not reach the tolerance", r.stderr)
        # Waiting too long: 4; then cancel it.
        r = self.cli("submit", "--scene", "cornell", "--degree", "2", "--max-edge", "40",
                     "--hemicube", "100")
        job_id = r.stdout.strip()
        r = self.cli("status", job_id, "--wait", "--timeout", "0.3", "-q")
        self.assertEqual(r.returncode, 4, r.stderr)
        r = self.cli("cancel", job_id)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(self.client.wait(job_id, poll=0.05, timeout=10)["status"],
                         "cancelled")

    def test_cli_sweep(self):
        out = pathlib.Path(tempfile.mkdtemp(), "sweep.csv")
        r = self.cli("sweep", "--scene", "plates", "--degrees", "0,1", "--methods",
                     "collocation,galerkin", "--hemicube", "16", "--max-edge", "0.5,0.25",
                     "--error", "none", "-o", str(out))
        self.assertEqual(r.returncode, 0, r.stderr)
        lines = out.read_text().strip().splitlines()
        self.assertEqual(len(lines), 1 + 2 * 2 * 2)
        header = lines[0].split(",")
        rows = [dict(zip(header, l.split(","))) for l in lines[1:]]
        self.assertTrue(all(row["status"] == "succeeded" for row in rows))
        self.assertTrue(all(row["log10_rel_residual"] for row in rows))
        self.assertIn("log10_rel_error", r.stdout)


if __name__ == "__main__":
    service.main()
