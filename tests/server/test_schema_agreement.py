"""The JSON Schema and the server agree on every example job (schema/examples).

For each schema/examples/job-*.json, the verdict of schema/job.schema.json and the
server's verdict (POST /v1/jobs:validate: 200 accepted, 400 or 422 rejected) must be
the same, except for job-invalid-geometry-*.json: their fault lies in the inline
scene's geometry, beyond what a JSON Schema can express, so the schema accepts them
and the server rejects them with 422 and a pointer under /scene. A rejected example's
pointer is the one `femrad solve` reports for the same file (the same reader). The
scene examples (valid-*.json, invalid-*.json) are checked the same way as the scene of
a job, {"scene": <example>}.

Usage: test_schema_agreement.py BINARY SCHEMA_DIR (see service.py).
"""
import json
import pathlib
import re
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import service  # noqa: E402
from service import Server, ServiceTest  # noqa: E402

CLI_POINTER = re.compile(r"^femrad: job: (/[^:]*):", re.M)


def cli_pointer(path):
    """The pointer `femrad solve` reports for an invalid job file ("" for the root)."""
    r = service.run_cli(["solve", str(path), "-o", "/dev/null"], timeout=60)
    if r.returncode != 2:
        return None
    m = CLI_POINTER.search(r.stderr.decode("utf-8", "replace"))
    if not m:
        return None
    return "" if m.group(1) == "/" else m.group(1)


class SchemaAgreement(ServiceTest):
    @classmethod
    def setUpClass(cls):
        cls.server = Server().start()
        cls.examples = pathlib.Path(service.SCHEMA_DIR) / "examples"

    @classmethod
    def tearDownClass(cls):
        cls.server.__exit__(None, None, None)

    def tearDown(self):
        self.server.healthy()

    def server_verdict(self, doc, where):
        r = self.server.request("POST", "/v1/jobs:validate", body=doc)
        self.assertIn(r.status, (200, 400, 422), f"{where}: {r!r}")
        if r.status == 200:
            self.schemas.validate_validation(r.body, where)
        return r

    def test_job_examples(self):
        files = sorted(p for p in self.examples.glob("job-*.json")
                       if p.name.startswith(("job-valid-", "job-invalid-")))
        self.assertGreaterEqual(len(files), 40)
        for path in files:
            name = path.name
            with self.subTest(example=name):
                doc = json.loads(path.read_text())
                by_schema = self.schemas.job_accepts(doc)
                r = self.server_verdict(doc, name)
                by_server = r.status == 200
                if name.startswith("job-valid-"):
                    self.assertTrue(by_schema, f"{name}: the schema rejects it")
                    self.assertTrue(by_server, f"{name}: the server rejects it: {r!r}")
                    # The normalised job is valid, and normalising it again changes nothing.
                    job = r.body["job"]
                    self.assertTrue(self.schemas.job_accepts(job), f"{name}: normalised")
                    again = self.server_verdict(job, name + " normalised")
                    self.assertEqual(again.status, 200, f"{name}: normalised: {again!r}")
                    self.assertEqual(again.body["job"], job, name)
                    self.assertEqual(again.body["estimate"], r.body["estimate"], name)
                    continue
                self.assertFalse(by_server, f"{name}: the server accepts it")
                geometry = name.startswith("job-invalid-geometry-")
                if geometry:
                    self.assertTrue(by_schema, f"{name}: the schema should accept it")
                    self.assertProblem(r, 422, "invalid-job", where=name)
                    self.assertTrue(r.body.get("pointer", "").startswith("/scene/"), r)
                else:
                    self.assertFalse(by_schema, f"{name}: the schema accepts it")
                    self.assertIn(r.status, (400, 422), r)
                    if r.status == 422:
                        self.assertProblem(r, 422, "invalid-job", where=name)
                self.assertEqual(r.body.get("pointer"), cli_pointer(path),
                                 f"{name}: the server's pointer is not femrad solve's")

    def test_scene_examples(self):
        files = sorted(p for p in self.examples.glob("*.json")
                       if p.name.startswith(("valid-", "invalid-")))
        self.assertGreater(len(files), 0)
        for path in files:
            name = path.name
            with self.subTest(example=name):
                doc = {"scene": json.loads(path.read_text()),
                       "mesh": {"target_elements": 50}, "hemicube": {"resolution": 16}}
                by_schema = self.schemas.job_accepts(doc)
                r = self.server_verdict(doc, name)
                if name.startswith("valid-"):
                    self.assertTrue(by_schema, name)
                    self.assertEqual(r.status, 200, f"{name}: {r!r}")
                    continue
                self.assertProblem(r, 422, "invalid-job", where=name)
                self.assertTrue(r.body.get("pointer", "").startswith("/scene"), r)
                self.assertEqual(by_schema, name.startswith("invalid-geometry-"), name)


if __name__ == "__main__":
    service.main()
