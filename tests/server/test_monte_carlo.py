"""Jobs measured against the Monte Carlo ground truth (docs/metrics.md, docs/service.md):
the result's metrics.monte_carlo, the estimates kept in the store's reference cache, the
error block's refusals at their fields, the --max-monte-carlo-paths limit (not charged
for cached estimates), and the Python client's helpers for it.

Usage: test_monte_carlo.py BINARY SCHEMA_DIR (see service.py).
"""
import csv
import os
import pathlib
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import Server, ServiceTest, SharedServerTest  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "clients" / "python"))
from femrad_client import Client, job, monte_carlo_error  # noqa: E402

# 256 points x 64 paths: a few milliseconds of tracing; a coarse mesh (142 elements).
MONTE_CARLO = {"points": 256, "samples": 64}
PATHS = 256 * 64


def fig1_job(monte_carlo=None, seed=1):
    return {"scene": "fig1", "mesh": {"max_edge": 0.5}, "hemicube": {"resolution": 16},
            "error": {"reference": "none", "residual": {"points": 0},
                      "monte_carlo": dict(monte_carlo or MONTE_CARLO, seed=seed)}}


class MonteCarlo(SharedServerTest):
    def validate(self, job_doc, server=None):
        return (server or self.server).request("POST", "/v1/jobs:validate", body=job_doc)

    def run_job(self, job_doc, server=None):
        s = server or self.server
        job_id = s.submit(job_doc).body["id"]
        status = s.wait(job_id, "succeeded", timeout=120)
        return status, s.result(job_id, mesh=False).body  # validated by the harness

    def test_result_is_cached_for_the_next_job(self):
        job_doc = fig1_job(seed=11)
        r = self.validate(job_doc)
        self.assertEqual(r.status, 200, r)
        self.schemas.validate_validation(r.body)
        est = r.body["estimate"]
        self.assertEqual(est["monte_carlo_paths"], PATHS)
        self.assertFalse(est["monte_carlo_cached"])
        self.assertIsNone(est["reference"])
        mc = r.body["job"]["error"]["monte_carlo"]
        self.assertEqual((mc["points"], mc["samples"], mc["seed"]), (256, 64, 11))

        status, first = self.run_job(job_doc)
        self.assertFalse(status["estimate"]["monte_carlo_cached"])
        self.assertEqual(status["estimate"]["monte_carlo_paths"], PATHS)
        m = first["metrics"]
        self.assertNotIn("reference", m)
        self.assertNotIn("residual", m)
        a = m["monte_carlo"]
        self.schemas.validate("result.schema.json#/properties/metrics/properties/monte_carlo",
                              a, "metrics.monte_carlo")
        self.assertEqual(a["cache"], "computed")
        self.assertEqual(a["points"], 256)
        self.assertEqual(a["skipped"], 0)
        self.assertEqual(a["paths"], PATHS)
        self.assertEqual(a["mean_samples"], 64)
        self.assertGreater(a["seconds"], 0)
        self.assertGreater(a["rms_ref_luminance"], 0)
        self.assertGreaterEqual(a["rms_rel_luminance"], 0)
        self.assertGreater(a["uncertainty_rel_luminance"], 0)
        self.assertGreater(a["noise_luminance"], 0)
        # The entry is in the store's reference cache, and the next admission sees it.
        files = os.listdir(os.path.join(self.server.data_dir, "references"))
        self.assertTrue(any(f.endswith(".json") for f in files), files)
        est = self.validate(job_doc).body["estimate"]
        self.assertTrue(est["monte_carlo_cached"])
        self.assertEqual(est["monte_carlo_paths"], PATHS, "shown, though not charged")

        # An identical job reads the estimates: the same figures, bit for bit, and no
        # time spent tracing.
        status, second = self.run_job(job_doc)
        self.assertTrue(status["estimate"]["monte_carlo_cached"])
        b = second["metrics"]["monte_carlo"]
        self.assertEqual(b["cache"], "hit")
        self.assertEqual(b["seconds"], 0)
        for key in ("points", "paths", "mean_samples", "rms_abs", "rms_abs_luminance",
                    "rms_ref", "rms_rel_luminance", "uncertainty_rel_luminance",
                    "squared_abs_luminance", "noise", "max_abs"):
            self.assertEqual(a[key], b[key], key)
        # Another seed is another entry.
        _, third = self.run_job(fig1_job(seed=12))
        self.assertEqual(third["metrics"]["monte_carlo"]["cache"], "computed")

    def test_bad_blocks_are_refused_at_their_fields(self):
        cases = [
            ({"points": 256, "samples": 10, "target_stderr": 0.1}, "/error/monte_carlo"),
            ({"points": 0, "samples": 64}, "/error/monte_carlo/points"),
        ]
        for block, pointer in cases:
            job_doc = fig1_job()
            job_doc["error"]["monte_carlo"] = block
            for path in ("/v1/jobs:validate", "/v1/jobs"):
                r = self.server.request("POST", path, body=job_doc)
                self.assertProblem(r, 422, "invalid-job", pointer, where=f"{path} {block}")

    def test_no_monte_carlo_no_paths(self):
        job_doc = fig1_job()
        del job_doc["error"]["monte_carlo"]
        est = self.validate(job_doc).body["estimate"]
        self.assertEqual(est["monte_carlo_paths"], 0)
        self.assertFalse(est["monte_carlo_cached"])

    def test_client_asks_and_reads(self):
        c = Client(self.server.url)
        doc = job("fig1", max_edge=0.5, hemicube=16, monte_carlo=dict(MONTE_CARLO, seed=21))
        self.assertEqual(doc["error"], {"reference": "none", "residual": {"points": 0},
                                        "monte_carlo": dict(MONTE_CARLO, seed=21)})
        self.assertTrue(self.schemas.job_accepts(doc))
        self.assertEqual(c.validate(doc)["estimate"]["monte_carlo_paths"], PATHS)
        st = c.wait(c.submit(doc)["id"], poll=0.05, timeout=120)
        self.assertEqual(st["status"], "succeeded")
        e = monte_carlo_error(c.result(st["id"], mesh=False))
        self.assertEqual((e["points"], e["cache"]), (256, "computed"))
        plain = c.result(c.wait(c.submit(job("fig1", max_edge=0.5, hemicube=16))["id"],
                                poll=0.05, timeout=120)["id"], mesh=False)
        self.assertIsNone(monte_carlo_error(plain))
        # Beside a reference: the block is added to the error block given.
        both = job("fig1", error="auto", monte_carlo=512)
        self.assertEqual(both["error"], {"reference": "auto",
                                         "monte_carlo": {"points": 512}})

    def test_command_line(self):
        cli = str(ROOT / "clients" / "python" / "femrad-client")
        env = dict(os.environ, FEMRAD_URL=self.server.url)

        def run(*args):
            return subprocess.run([sys.executable, cli] + list(args), capture_output=True,
                                  text=True, timeout=120, env=env)

        mc = ["--monte-carlo", "64", "--monte-carlo-samples", "16"]
        r = run("submit", "--scene", "fig1", "--max-edge", "0.5", "--hemicube", "16",
                "--wait", "-q", *mc)
        self.assertEqual(r.returncode, 0, r.stderr)
        job_id = r.stdout.split()[-1]
        result = self.server.result(job_id, mesh=False).body
        self.assertEqual(result["metrics"]["monte_carlo"]["paths"], 64 * 16)
        self.assertNotIn("residual", result["metrics"])
        r = run("submit", "--scene", "fig1", "--monte-carlo-samples", "16")
        self.assertEqual(r.returncode, 2, "samples without points")

        with tempfile.TemporaryDirectory() as d:
            out = pathlib.Path(d, "sweep.csv")
            r = run("sweep", "--scene", "fig1", "--degrees", "0,1", "--methods",
                    "collocation", "--hemicube", "16", "--max-edge", "0.5", "--error",
                    "off", *mc, "-o", str(out))
            self.assertEqual(r.returncode, 0, r.stderr)
            with out.open(encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
        self.assertEqual(len(rows), 2)
        for row in rows:
            self.assertEqual(row["status"], "succeeded")
            self.assertNotEqual(row["rel_monte_carlo_uncertainty"], "", row)
            self.assertEqual(row["log10_rel_residual"], "", "--error off: no residual")


class PathLimit(ServiceTest):
    """--max-monte-carlo-paths refuses a job whose ground truth traces more, at
    /error/monte_carlo, unless the store's cache has its estimates."""

    def test_limit_and_cached_estimates(self):
        small = ["--workers", "1", "--max-monte-carlo-paths", str(PATHS - 1)]
        with Server(extra_args=small) as s:
            for path in ("/v1/jobs:validate", "/v1/jobs"):
                r = s.request("POST", path, body=fig1_job())
                body = self.assertProblem(r, 422, "limit-exceeded", "/error/monte_carlo",
                                          where=path)
                self.assertEqual(body["limit"], "max-monte-carlo-paths")
                self.assertEqual(body["estimate"], PATHS)
                self.assertEqual(body["maximum"], PATHS - 1)
            # At the limit it is admitted.
            s.restart(extra_args=["--workers", "1", "--max-monte-carlo-paths", str(PATHS)])
            job_id = s.submit(fig1_job()).body["id"]
            s.wait(job_id, "succeeded", timeout=120)
            # Below it again, the cached estimates are admitted; another seed is not.
            s.restart(extra_args=small)
            r = s.request("POST", "/v1/jobs:validate", body=fig1_job())
            self.assertEqual(r.status, 200, r)
            self.assertTrue(r.body["estimate"]["monte_carlo_cached"])
            job_id = s.submit(fig1_job()).body["id"]
            status = s.wait(job_id, "succeeded", timeout=120)
            self.assertTrue(status["estimate"]["monte_carlo_cached"])
            result = s.result(job_id, mesh=False).body
            self.assertEqual(result["metrics"]["monte_carlo"]["cache"], "hit")
            r = s.request("POST", "/v1/jobs:validate", body=fig1_job(seed=2))
            self.assertProblem(r, 422, "limit-exceeded", "/error/monte_carlo")
            # The job restored from the store keeps what admission found.
            s.restart()
            self.assertTrue(s.status(job_id)["estimate"]["monte_carlo_cached"])

    def test_bad_limit_is_a_usage_error(self):
        for value in ("0", "-5", "many"):
            with tempfile.TemporaryDirectory(prefix="femrad-store-") as store:
                r = service.run_cli(["serve", "--port", "0", "--data", store,
                                     "--max-monte-carlo-paths", value], timeout=20)
            self.assertEqual(r.returncode, 2, (value, r.stderr))
        r = service.run_cli(["serve", "--help"], timeout=20)
        self.assertIn(b"--max-monte-carlo-paths", r.stdout)


if __name__ == "__main__":
    service.main()
