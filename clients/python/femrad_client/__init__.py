"""A client for the femrad job service (docs/service.md), standard library only.

    from femrad_client import Client, job
    c = Client()                                   # FEMRAD_URL or http://127.0.0.1:8080
    st = c.submit(job("cornell", degree=2, method="galerkin", hemicube=100, precision=4))
    st = c.wait(st["id"], progress=print)          # the final status
    result = c.result(st["id"])                    # the result document (docs/jobs.md)
    png = c.image(st["id"], "render.png")

Errors the service answers with (RFC 9457 problem+json) are raised as `ProblemError`,
which carries the HTTP status, the problem type, the JSON pointer of the offending
field and the message. A server that cannot be reached raises `ConnectionError`.
"""
from __future__ import annotations

import json
import os
import pathlib
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from typing import Any, Callable, Dict, Iterator, List, Optional, Union

__all__ = ["Client", "ProblemError", "ServiceUnavailable", "job", "monte_carlo_error",
           "DEFAULT_URL", "TERMINAL_STATES"]

DEFAULT_URL = "http://127.0.0.1:8080"
TERMINAL_STATES = ("succeeded", "failed", "cancelled")
PROBLEM_PREFIX = "urn:femrad:problem:"

Json = Dict[str, Any]


class ProblemError(Exception):
    """An error response of the service: its status and RFC 9457 problem."""

    def __init__(self, status: int, problem: Json):
        self.status = status
        self.problem = problem
        self.type = str(problem.get("type", "about:blank"))
        self.title = str(problem.get("title", ""))
        self.detail = str(problem.get("detail", ""))
        self.pointer: Optional[str] = problem.get("pointer")
        self.retry_after: Optional[float] = None
        super().__init__(self.message)

    @property
    def slug(self) -> str:
        """The problem type without its prefix: "invalid-job", "queue-full" ..."""
        return self.type[len(PROBLEM_PREFIX):] if self.type.startswith(PROBLEM_PREFIX) \
            else self.type

    @property
    def message(self) -> str:
        return f"{self.status} {self.slug}: {self.detail or self.title}"


class ServiceUnavailable(ConnectionError):
    """The server could not be reached."""


def job(scene: Union[str, os.PathLike, Json], *, degree: Optional[int] = None,
        method: Optional[str] = None, hemicube: Optional[int] = None,
        precision: Optional[int] = None, max_edge: Optional[float] = None,
        target_elements: Optional[int] = None, mesh_type: Optional[str] = None,
        seed: Optional[int] = None, error: Union[None, str, Json] = None,
        monte_carlo: Union[None, int, Json] = None,
        import_options: Optional[Json] = None, adaptive: Optional[Json] = None,
        **fields: Any) -> Json:
    """A job document (docs/jobs.md). `scene` is a built-in scene's name, the path of
    a scene JSON file (read and put inline: a job never names a file), the path of an
    OBJ model (sent as its text with the MTL files its mtllib lines name, docs/jobs.md
    "Models"; `import_options` is its "import" block), or a scene dict.
    `error` is "auto", "none" or an "error" block. `monte_carlo` adds the EQ 10 error
    against the Monte Carlo ground truth (docs/metrics.md): its number of points, or
    the whole block ({"points": 4096, "samples": 1024} or {"target_stderr": 0.02}); the
    result has it in metrics.monte_carlo (`monte_carlo_error`). Without `error` it is
    measured alone (no reference, no residual). `adaptive` makes the mesh adaptive
    (docs/jobs.md, "Adaptive meshes"): its fields, e.g. {"start": "discontinuity",
    "max_nodes": 12000}, go into the mesh block, and the result's `adaptive` reports
    every round. Other job fields pass through."""
    doc: Json = {"scene": _scene(scene, import_options)}
    mesh: Json = {}
    if mesh_type is not None:
        mesh["type"] = mesh_type
    if max_edge is not None:
        mesh["max_edge"] = max_edge
    if target_elements is not None:
        mesh["target_elements"] = target_elements
    if adaptive is not None:
        mesh.setdefault("type", "adaptive")  # another type given: the server refuses
        mesh.update(adaptive)
    if mesh:
        doc["mesh"] = mesh
    if degree is not None:
        doc["basis"] = {"degree": degree}
    if method is not None:
        doc["method"] = method
    if hemicube is not None:
        doc["hemicube"] = {"resolution": hemicube}
    if precision is not None:
        doc["precision"] = precision
    if seed is not None:
        doc["seed"] = seed
    if error is not None:
        doc["error"] = {"reference": error} if isinstance(error, str) else dict(error)
    if monte_carlo is not None:
        block = {"points": monte_carlo} if isinstance(monte_carlo, int) else monte_carlo
        doc.setdefault("error", {"reference": "none", "residual": {"points": 0}})
        doc["error"]["monte_carlo"] = block
    doc.update(fields)
    return doc


def monte_carlo_error(result: Json) -> Optional[Json]:
    """A result's EQ 10 error against the Monte Carlo ground truth, or None when the
    job did not ask for it. Its rms_rel_luminance is below uncertainty_rel_luminance
    (the 95 % half-width) when the solution cannot be told from the ground truth;
    cache is "hit" when the estimates came from the server's reference cache."""
    return (result.get("metrics") or {}).get("monte_carlo")


def _read_text(path: pathlib.Path, what: str) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise ValueError(f"cannot read {what} {path}: {e.strerror}") from None


def _model(path: pathlib.Path, import_options: Optional[Json]) -> Json:
    """An OBJ model as a job carries it: its text and its MTL files' texts, each
    looked for at the mtllib path relative to the OBJ and then by its file name beside
    it (as the server's importer does); one that is not there is left out, and the
    server warns."""
    obj = _read_text(path, "model file")
    mtl: Json = {}
    for line in obj.splitlines():
        words = line.split()
        if len(words) < 2 or words[0] != "mtllib":
            continue
        for name in words[1:]:
            for candidate in (path.parent / name, path.parent / pathlib.Path(name).name):
                if candidate.is_file():
                    mtl[name] = _read_text(candidate, "MTL file")
                    break
    model: Json = {"obj": obj, "name": path.name, "mtl": mtl}
    if import_options is not None:
        model["import"] = import_options
    return model


def _scene(scene: Union[str, os.PathLike, Json],
           import_options: Optional[Json] = None) -> Union[str, Json]:
    if isinstance(scene, dict):
        return scene
    text = os.fspath(scene)
    path = pathlib.Path(text)
    if path.suffix.lower() == ".obj":
        return _model(path, import_options)
    if path.suffix.lower() == ".json" or path.is_file():
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except OSError as e:
            raise ValueError(f"cannot read scene file {text}: {e.strerror}") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{text}: not a JSON scene document: {e}") from None
    return text


class Client:
    """The femrad job service at `url` (default: $FEMRAD_URL or DEFAULT_URL)."""

    def __init__(self, url: Optional[str] = None, timeout: float = 60.0):
        self.url = (url or os.environ.get("FEMRAD_URL") or DEFAULT_URL).rstrip("/")
        self.timeout = timeout

    # -- requests ---------------------------------------------------------------------

    def _request(self, method: str, path: str, body: Optional[Json] = None,
                 headers: Optional[Dict[str, str]] = None,
                 query: Optional[Dict[str, Any]] = None) -> tuple:
        url = self.url + path
        if query:
            url += "?" + urllib.parse.urlencode(
                {k: v for k, v in query.items() if v is not None})
        data = None
        hdrs = {"Accept": "application/json"}
        if body is not None:
            data = json.dumps(body, allow_nan=False).encode("utf-8")
            hdrs["Content-Type"] = "application/json"
        hdrs.update(headers or {})
        req = urllib.request.Request(url, data=data, headers=hdrs, method=method)
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                return resp.status, dict(resp.headers.items()), resp.read()
        except urllib.error.HTTPError as e:
            raw = e.read()
            try:
                problem = json.loads(raw.decode("utf-8"))
                if not isinstance(problem, dict):
                    raise ValueError
            except ValueError:
                problem = {"title": e.reason, "detail": raw.decode("utf-8", "replace")}
            err = ProblemError(e.code, problem)
            retry = e.headers.get("Retry-After")
            if retry:
                try:
                    err.retry_after = float(retry)
                except ValueError:
                    pass
            raise err from None
        except (urllib.error.URLError, socket.timeout, ConnectionError) as e:
            reason = getattr(e, "reason", e)
            raise ServiceUnavailable(f"cannot reach the femrad service at {self.url}: "
                                     f"{reason}") from None

    def _json(self, method: str, path: str, **kw: Any) -> Any:
        _, _, raw = self._request(method, path, **kw)
        return json.loads(raw.decode("utf-8")) if raw else None

    # -- the API ----------------------------------------------------------------------

    def health(self) -> Json:
        return self._json("GET", "/healthz")

    def scenes(self) -> List[Json]:
        return self._json("GET", "/v1/scenes")["scenes"]

    def validate(self, job_doc: Json) -> Json:
        """The normalised job and its cost estimate; raises ProblemError if invalid."""
        return self._json("POST", "/v1/jobs:validate", body=job_doc)

    def submit(self, job_doc: Json, idempotency_key: Optional[str] = None) -> Json:
        """Queues a job; returns its status document (with its "id")."""
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else None
        return self._json("POST", "/v1/jobs", body=job_doc, headers=headers)

    def status(self, job_id: str) -> Json:
        return self._json("GET", f"/v1/jobs/{_id(job_id)}")

    def job(self, job_id: str) -> Json:
        """The normalised job as the server accepted it."""
        return self._json("GET", f"/v1/jobs/{_id(job_id)}/job")

    def wait(self, job_id: str, poll: float = 0.5, timeout: Optional[float] = None,
             progress: Optional[Callable[[Json], None]] = None) -> Json:
        """Polls until the job has finished; returns the final status. `progress` is
        called with every status seen. Raises TimeoutError after `timeout` seconds."""
        start = time.monotonic()
        while True:
            st = self.status(job_id)
            if progress:
                progress(st)
            if st["status"] in TERMINAL_STATES:
                return st
            if timeout is not None and time.monotonic() - start > timeout:
                raise TimeoutError(f"job {job_id} is still {st['status']} after "
                                   f"{timeout:g} s")
            time.sleep(poll)

    def result(self, job_id: str, mesh: bool = True) -> Json:
        return self._json("GET", f"/v1/jobs/{_id(job_id)}/result",
                          query={"mesh": "true" if mesh else "false"})

    def result_bytes(self, job_id: str, mesh: bool = True) -> bytes:
        _, _, raw = self._request("GET", f"/v1/jobs/{_id(job_id)}/result",
                                  query={"mesh": "true" if mesh else "false"})
        return raw

    def image(self, job_id: str, name: str = "render.png") -> bytes:
        """"render.png", "render.exr", "floor.exr", or the solved model "model.glb" or
        "model.ply" (docs/jobs.md, "Exported models")."""
        if name not in ("render.png", "render.exr", "floor.exr", "model.glb", "model.ply"):
            raise ValueError(f"no image or model named {name!r}")
        _, _, raw = self._request("GET", f"/v1/jobs/{_id(job_id)}/{name}")
        return raw

    def list(self, page_size: int = 20, page_token: Optional[str] = None) -> Json:
        """One page, newest first: {"jobs": [...], "next_page_token": ...}."""
        return self._json("GET", "/v1/jobs",
                          query={"page_size": page_size, "page_token": page_token})

    def jobs(self, page_size: int = 100) -> Iterator[Json]:
        """Every job, newest first, page by page."""
        token = None
        while True:
            page = self.list(page_size, token)
            yield from page["jobs"]
            token = page.get("next_page_token")
            if not token:
                return

    def cancel(self, job_id: str) -> Json:
        return self._json("POST", f"/v1/jobs/{_id(job_id)}:cancel")

    def delete(self, job_id: str) -> None:
        self._request("DELETE", f"/v1/jobs/{_id(job_id)}")


def _id(job_id: str) -> str:
    return urllib.parse.quote(job_id, safe="")
