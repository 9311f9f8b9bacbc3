"""Probes: radiosity at given points (docs/metrics.md), from `femrad probe` (the job's
finite-element solution there, or with --monte-carlo the Monte Carlo estimate without a
solve) and from a job's "probes" block run by the service: the documented output, the
estimates' determinism for a seed and any thread count, the solution agreeing with the
estimate at open floor points, the target standard error, and the refusals (a point on
no surface at its pointer, bad option values naming their flag).

Usage: test_probe.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import pathlib
import shutil
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import ServiceTest, SharedServerTest  # noqa: E402

# fig1 on a coarse mesh: 389 nodes, a tenth of a second.
FIG1_JOB = {"scene": "fig1", "mesh": {"max_edge": 0.25}, "basis": {"degree": 1},
            "hemicube": {"resolution": 16}, "threads": 1}
# fig1's floor is y = 0 facing +y; its box stands on x in [0.25, 0.5], z in [0.3, 0.55],
# 0.3 high, under a light on x, z in [0.35, 0.65] at the ceiling. These floor points
# see all of the light.
OPEN_FLOOR = [[0.75, 0, 0.75], [0.8, 0, 0.2], [0.5, 0, 0.8], [0.2, 0, 0.8]]
UP = [0, 1, 0]
BOX_TOP = [0.375, 0.3, 0.425]

FE_KEYS = {"source", "points", "radiosity", "standard_error", "job"}
MC_KEYS = {"source", "points", "radiosity", "standard_error", "standard_error_luminance",
           "samples", "stats"}
POINT_KEYS = {"position", "normal", "surface", "on_surface"}
STATS_KEYS = {"paths", "rays", "mean_path_vertices", "seconds"}


def points_doc(positions, normal=UP):
    return {"points": [{"position": list(p), "normal": list(normal)} for p in positions]}


def luminance(rgb):
    return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]


def without_seconds(doc):
    """The output without its timings, which differ from run to run."""
    doc = json.loads(json.dumps(doc))
    doc.get("stats", {}).pop("seconds", None)
    doc.get("job", {}).pop("total_s", None)
    return doc


def fig1_surfaces():
    r = service.run_cli(["scenes", "--export", "fig1"], timeout=30)
    assert r.returncode == 0, r.stderr
    return [s["name"] for s in json.loads(r.stdout)["surfaces"]]


class ProbeTest(ServiceTest):
    def assertClose(self, got, want, msg=""):
        """Positions equal but for the rounding of a projection onto the plane."""
        self.assertEqual(len(got), len(want), msg)
        for a, b in zip(got, want):
            self.assertAlmostEqual(a, b, delta=1e-12, msg=f"{got} != {want}: {msg}")


class ProbeCommand(ProbeTest):
    @classmethod
    def setUpClass(cls):
        cls.dir = pathlib.Path(tempfile.mkdtemp(prefix="femrad-probe-"))
        cls.job = cls.dir / "job.json"
        cls.job.write_text(json.dumps(FIG1_JOB))
        cls.points = cls.write_points("points.json",
                                      points_doc(OPEN_FLOOR + [BOX_TOP]))
        names = fig1_surfaces()
        cls.floor, cls.box_top = names.index("floor"), names.index("box-top")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.dir, ignore_errors=True)

    @classmethod
    def write_points(cls, name, doc):
        path = cls.dir / name
        path.write_text(json.dumps(doc))
        return path

    def run_probe(self, *args, points=None, job=True):
        cmd = ["probe"] + ([str(self.job)] if job else [])
        cmd += ["--points", str(points or self.points)] + list(args)
        return service.run_cli(cmd, timeout=60)

    def probe(self, *args, **kw):
        r = self.run_probe(*args, **kw)
        self.assertEqual(r.returncode, 0, r.stderr.decode("utf-8", "replace"))
        return service.parse_json(r.stdout)

    def refused(self, *args, **kw):
        """The probe exits 2 and writes nothing on stdout; returns its stderr."""
        r = self.run_probe(*args, **kw)
        err = r.stderr.decode("utf-8", "replace")
        self.assertEqual(r.returncode, 2, f"{args}: {err}")
        self.assertEqual(r.stdout, b"", args)
        return err

    def check_points(self, doc, n):
        self.assertEqual(len(doc["points"]), n)
        given = json.loads(self.points.read_text())["points"]
        for i, p in enumerate(doc["points"]):
            self.assertEqual(set(p), POINT_KEYS, p)
            self.assertEqual(p["position"], given[i]["position"])
            self.assertEqual(p["normal"], given[i]["normal"])
            self.assertClose(p["on_surface"], given[i]["position"], "on the plane already")
        self.assertEqual([p["surface"] for p in doc["points"]],
                         [self.floor] * len(OPEN_FLOOR) + [self.box_top])

    def test_finite_element_output(self):
        doc = self.probe()
        self.assertEqual(set(doc), FE_KEYS, doc)
        self.assertEqual(doc["source"], "finite-element")
        n = len(OPEN_FLOOR) + 1
        self.check_points(doc, n)
        self.assertEqual(len(doc["radiosity"]), n)
        for b in doc["radiosity"]:
            self.assertEqual(len(b), 3)
            self.assertTrue(all(isinstance(x, float) and x > 0 for x in b), b)
        self.assertEqual(doc["standard_error"], [None] * n)
        self.assertEqual(set(doc["job"]), {"nodes", "elements", "total_s"})
        self.assertGreater(doc["job"]["nodes"], 0)
        self.assertGreater(doc["job"]["elements"], 0)
        self.assertGreater(doc["job"]["total_s"], 0)
        # -o writes the same document; the solve is deterministic.
        out = self.dir / "fe.json"
        r = self.run_probe("-o", str(out))
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout, b"")
        self.assertEqual(without_seconds(service.parse_json(out.read_bytes())),
                         without_seconds(doc))

    def test_monte_carlo_output(self):
        doc = self.probe("--monte-carlo", "--samples", "32", "--seed", "4")
        self.assertEqual(set(doc), MC_KEYS, doc)
        self.assertEqual(doc["source"], "monte-carlo")
        n = len(OPEN_FLOOR) + 1
        self.check_points(doc, n)
        self.assertEqual(doc["samples"], [32] * n)
        for key in ("radiosity", "standard_error"):
            self.assertEqual(len(doc[key]), n, key)
            for v in doc[key]:
                self.assertEqual(len(v), 3, key)
                self.assertTrue(all(x > 0 for x in v), (key, v))
        self.assertEqual(len(doc["standard_error_luminance"]), n)
        for b, se, se_lum in zip(doc["radiosity"], doc["standard_error"],
                                 doc["standard_error_luminance"]):
            self.assertGreater(se_lum, 0)
            self.assertLess(se_lum, luminance(b), "32 paths: well under 100 %")
            # fig1 is grey: every channel is the luminance.
            self.assertAlmostEqual(se_lum, se[0], delta=1e-12)
        st = doc["stats"]
        self.assertEqual(set(st), STATS_KEYS)
        self.assertEqual(st["paths"], 32 * n)
        self.assertGreaterEqual(st["rays"], st["paths"])
        self.assertGreaterEqual(st["mean_path_vertices"], 1)
        self.assertGreaterEqual(st["seconds"], 0)
        # Without a job: the scene alone serves.
        alone = self.probe("--scene", "fig1", "--monte-carlo", "--samples", "32", "--seed",
                           "4", job=False)
        self.assertEqual(without_seconds(alone), without_seconds(doc))

    def test_monte_carlo_is_deterministic(self):
        args = ["--monte-carlo", "--samples", "64", "--seed", "9"]
        a = self.probe(*args, "--threads", "1")
        b = self.probe(*args, "--threads", "1")
        c = self.probe(*args, "--threads", "2")
        self.assertEqual(without_seconds(a), without_seconds(b), "the same seed")
        self.assertEqual(without_seconds(a), without_seconds(c), "1 and 2 threads")
        d = self.probe("--monte-carlo", "--samples", "64", "--seed", "10")
        self.assertEqual(d["samples"], a["samples"])
        for i in range(len(a["radiosity"])):
            self.assertNotEqual(d["radiosity"][i], a["radiosity"][i], f"point {i}")

    def test_solution_agrees_with_the_estimate(self):
        fe = self.probe()
        mc = self.probe("--monte-carlo", "--samples", "4096", "--seed", "2")
        for i in range(len(OPEN_FLOOR)):
            b_fe = luminance(fe["radiosity"][i])
            b_mc = luminance(mc["radiosity"][i])
            se = mc["standard_error_luminance"][i]
            self.assertLess(se, 0.03 * b_mc, f"point {i}")
            # This coarse solution is up to 11 % from the converged B at these points.
            self.assertLess(abs(b_fe - b_mc), 0.2 * b_mc + 3 * se,
                            f"point {i}: finite-element {b_fe}, Monte Carlo {b_mc} ± {se}")

    def test_target_standard_error(self):
        doc = self.probe("--monte-carlo", "--target-stderr", "0.05", "--seed", "3")
        max_samples = 65536
        for i, (b, se, n) in enumerate(zip(doc["radiosity"],
                                           doc["standard_error_luminance"],
                                           doc["samples"])):
            self.assertGreaterEqual(n, 128, f"point {i}")
            self.assertEqual(n % 64, 0, f"point {i}: whole rounds")
            if n < max_samples:
                self.assertLessEqual(se, 0.05 * luminance(b), f"point {i}: {n} paths")
        self.assertEqual(doc["stats"]["paths"], sum(doc["samples"]))
        # max_samples caps a target out of reach.
        capped = self.probe("--monte-carlo", "--target-stderr", "0.001", "--max-samples",
                            "192", "--seed", "3")
        self.assertEqual(capped["samples"], [192] * len(capped["points"]))
        for b, se in zip(capped["radiosity"], capped["standard_error_luminance"]):
            self.assertGreater(se, 0.001 * luminance(b))

    def test_time_budget(self):
        # A budget becomes whole rounds of 64 paths a point, reported, so that
        # --samples with that count reproduces the estimates exactly.
        doc = self.probe("--monte-carlo", "--time-budget", "0.2", "--seed", "3")
        chosen = doc["stats"]["time_budget"]
        self.assertEqual(chosen["seconds"], 0.2)
        n = chosen["samples"]
        self.assertGreaterEqual(n, 64)
        self.assertEqual(n % 64, 0)
        self.assertEqual(doc["samples"], [n] * len(doc["radiosity"]))
        again = self.probe("--monte-carlo", "--samples", str(n), "--seed", "3")
        self.assertEqual(again["radiosity"], doc["radiosity"])
        self.assertEqual(again["standard_error"], doc["standard_error"])
        # A larger budget buys more paths, up to --max-samples.
        capped = self.probe("--monte-carlo", "--time-budget", "5", "--max-samples", "128")
        self.assertEqual(capped["stats"]["time_budget"]["samples"], 128)
        below = self.probe("--monte-carlo", "--time-budget", "1", "--max-samples", "10")
        self.assertEqual(below["stats"]["time_budget"]["samples"], 10)
        self.assertEqual(below["samples"], [10] * len(below["radiosity"]))
        for bad in (["--time-budget", "0"], ["--time-budget", "-1"],
                    ["--time-budget", "1", "--samples", "64"],
                    ["--time-budget", "1", "--target-stderr", "0.1"]):
            self.assertIn("--", self.refused("--monte-carlo", *bad))
        self.assertIn("--time-budget", self.refused("--time-budget", "1"))

    def test_point_on_no_surface(self):
        off = self.write_points("off.json", points_doc(
            [OPEN_FLOOR[0], [0.5, 1.0, 0.5], OPEN_FLOOR[1]]))  # 1 m above the floor
        away = self.write_points("away.json", points_doc([OPEN_FLOOR[0]], [0, -1, 0]))
        for args in ([], ["--monte-carlo", "--samples", "16"]):
            err = self.refused(*args, points=off)
            self.assertIn("points: /points/1", err, args)
            self.assertIn("no surface", err, args)
            err = self.refused(*args, points=away)
            self.assertIn("/points/0", err, args)

    def test_bad_points_documents(self):
        cases = [({"points": 5}, "/points"),
                 ({"points": [], "units": "m"}, "/units"),
                 ({"points": [{"position": [0.5, 0], "normal": UP}]}, "/points/0/position"),
                 ({"points": [{"position": [0.5, 0, 0.5]}]}, "/points/0")]
        for k, (doc, pointer) in enumerate(cases):
            path = self.write_points(f"bad-{k}.json", doc)
            err = self.refused("--monte-carlo", points=path)
            self.assertIn(f"points: {pointer}:", err, doc)
        empty = self.write_points("empty.json", {"points": []})
        self.assertIn("--points", self.refused("--monte-carlo", points=empty))
        broken = self.dir / "broken.json"
        broken.write_text("{\"points\": [")
        self.assertIn("not valid JSON", self.refused("--monte-carlo", points=broken))

    def test_bad_options_name_their_flag(self):
        cases = [
            (["--samples", "5"], "--samples"),  # without --monte-carlo
            (["--seed", "5"], "--seed"),
            (["--monte-carlo", "--samples", "5", "--target-stderr", "0.1"], "--samples"),
            (["--monte-carlo", "--samples", "5", "--target-stderr", "0.1"],
             "--target-stderr"),
            (["--monte-carlo", "--samples", "0"], "--samples"),
            (["--monte-carlo", "--samples", "-3"], "--samples"),
            (["--monte-carlo", "--samples", "many"], "--samples"),
            (["--monte-carlo", "--target-stderr", "0"], "--target-stderr"),
            (["--monte-carlo", "--target-stderr", "1"], "--target-stderr"),
            (["--monte-carlo", "--max-samples", "0"], "--max-samples"),
            (["--monte-carlo", "--seed", "-1"], "--seed"),
            (["--monte-carlo", "--seed", "9007199254740992"], "--seed"),
            (["--monte-carlo", "--threads", "-1"], "--threads"),
            (["--threads", "2000"], "--threads"),
        ]
        for args, flag in cases:
            with self.subTest(args=args):
                self.assertIn(flag, self.refused(*args))
        r = service.run_cli(["probe", str(self.job)], timeout=30)
        self.assertEqual(r.returncode, 2)
        self.assertIn(b"--points", r.stderr)
        r = service.run_cli(["probe", "--points", str(self.points), "--monte-carlo"],
                            timeout=30)
        self.assertEqual(r.returncode, 2, "neither a job nor a scene")


class ProbeJobs(SharedServerTest, ProbeTest):
    """A job's "probes" block through the service."""

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.dir = pathlib.Path(tempfile.mkdtemp(prefix="femrad-probe-"))

    @classmethod
    def tearDownClass(cls):
        super().tearDownClass()
        shutil.rmtree(cls.dir, ignore_errors=True)

    def probe_job(self, positions, monte_carlo=None):
        doc = dict(FIG1_JOB, probes=points_doc(positions))
        if monte_carlo is not None:
            doc["probes"]["monte_carlo"] = monte_carlo
        return doc

    def cli(self, doc, *args):
        job, points = self.dir / "job.json", self.dir / "points.json"
        job.write_text(json.dumps({k: v for k, v in doc.items() if k != "probes"}))
        points.write_text(json.dumps({"points": doc["probes"]["points"]}))
        r = service.run_cli(["probe", str(job), "--points", str(points)] + list(args),
                            timeout=60)
        self.assertEqual(r.returncode, 0, r.stderr)
        return service.parse_json(r.stdout)

    def test_result_probes(self):
        positions = OPEN_FLOOR + [BOX_TOP]
        doc = self.probe_job(positions, {"samples": 64, "seed": 7})
        self.assertTrue(self.schemas.job_accepts(doc))
        r = self.server.request("POST", "/v1/jobs:validate", body=doc)
        self.assertEqual(r.status, 200, r)
        self.schemas.validate_validation(r.body)
        normalised = r.body["job"]["probes"]
        self.assertEqual(normalised["monte_carlo"],
                         {"samples": 64, "max_samples": 65536, "seed": 7})
        self.assertEqual(normalised["points"], [{"position": [float(x) for x in p],
                                                 "normal": [float(x) for x in UP]}
                                                for p in positions])

        job_id = self.server.submit(doc).body["id"]
        self.server.wait(job_id, "succeeded", timeout=60)
        result = self.server.result(job_id, mesh=False).body  # against result.schema.json
        self.assertIn("probes", result)
        p = result["probes"]
        self.schemas.validate("result.schema.json#/properties/probes", p, "probes")
        n = len(positions)
        for key in ("surface", "position", "radiosity"):
            self.assertEqual(len(p[key]), n, key)
        names = fig1_surfaces()
        self.assertEqual(p["surface"], [names.index("floor")] * len(OPEN_FLOOR)
                         + [names.index("box-top")])
        for got, want in zip(p["position"], positions):
            self.assertClose(got, want, "on the plane already")
        mc = p["monte_carlo"]
        self.assertIsInstance(mc, dict)
        for key in ("radiosity", "standard_error", "standard_error_luminance", "samples"):
            self.assertEqual(len(mc[key]), n, key)
        self.assertEqual(mc["samples"], [64] * n)
        self.assertEqual(mc["paths"], 64 * n)

        # The same estimates as `femrad probe --monte-carlo`, bit for bit, and the same
        # solution as `femrad probe`.
        alone = self.cli(doc, "--monte-carlo", "--samples", "64", "--seed", "7")
        self.assertEqual(mc["radiosity"], alone["radiosity"])
        self.assertEqual(mc["standard_error"], alone["standard_error"])
        self.assertEqual(mc["standard_error_luminance"], alone["standard_error_luminance"])
        self.assertEqual(mc["rays"], alone["stats"]["rays"])
        fe = self.cli(doc)
        self.assertEqual(p["radiosity"], fe["radiosity"])

        # Without monte_carlo: the solution alone.
        job_id = self.server.submit(self.probe_job(OPEN_FLOOR)).body["id"]
        self.server.wait(job_id, "succeeded", timeout=60)
        plain = self.server.result(job_id, mesh=False).body["probes"]
        self.assertIsNone(plain["monte_carlo"])
        self.assertEqual(plain["radiosity"], p["radiosity"][:len(OPEN_FLOOR)])

    def test_refusals_at_their_pointers(self):
        off = self.probe_job([OPEN_FLOOR[0], OPEN_FLOOR[1], [0.5, 1.0, 0.5]],
                             {"samples": 16})
        self.assertTrue(self.schemas.job_accepts(off), "beyond what a schema can tell")
        for path in ("/v1/jobs:validate", "/v1/jobs"):
            r = self.server.request("POST", path, body=off)
            self.assertProblem(r, 422, "invalid-job", "/probes/points/2", where=path)
        good = self.probe_job(OPEN_FLOOR[:1], {"samples": 16})
        cases = [
            ({"points": good["probes"]["points"],
              "monte_carlo": {"samples": 5, "target_stderr": 0.1}}, "/probes/monte_carlo"),
            ({"points": good["probes"]["points"], "monte_carlo": {"samples": 0}},
             "/probes/monte_carlo/samples"),
            ({"points": good["probes"]["points"], "monte_carlo": {"target_stderr": 1}},
             "/probes/monte_carlo/target_stderr"),
            ({"points": [{"position": [0.5, 0], "normal": UP}]},
             "/probes/points/0/position"),
            ({"points": [{"position": [0.5, 0, 0.5]}]}, "/probes/points/0"),
            ({}, "/probes"),
        ]
        for probes, pointer in cases:
            doc = dict(FIG1_JOB, probes=probes)
            self.assertFalse(self.schemas.job_accepts(doc), pointer)
            r = self.server.request("POST", "/v1/jobs:validate", body=doc)
            self.assertProblem(r, 422, "invalid-job", pointer, where=json.dumps(probes))


if __name__ == "__main__":
    service.main()
