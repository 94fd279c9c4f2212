"""``pairgrasp serve``: the planner as a resident HTTP service (FastAPI on uvicorn).

A robot cell asks for grasps many times a minute; a one-shot command pays the imports and the
compiled kernels' loading every time. The service loads them once, plans a built-in scene at
start (so the first request is as fast as the others) and then answers:

- ``POST /plan`` (multipart/form-data): ``depth`` (a 16-bit PNG or a 2-D ``.npy``) with
  ``intrinsics`` and optionally ``extrinsic`` (files or text, the formats ``pairgrasp plan``
  reads; ``camera`` stands for both when one JSON holds the intrinsics and T_world_camera), or
  ``cloud`` (``.ply .pcd .xyz .npy``); optional ``params`` (JSON, the TOML layout: ``{"gripper":
  {"max_opening": 0.085}, "scene": {"target": "largest"}}``), ``segmented``, ``all_objects``,
  ``include_boundary`` (true/false), ``depth_unit`` or ``depth_scale``; more calibrated cameras
  of the same scene as ``depth_2`` with ``camera_2`` (or ``intrinsics_2`` and ``extrinsic_2``),
  ``depth_3`` ... (``pairgrasp plan --view``). The answer is the
  ``pairgrasp.plan/1`` document of ``pairgrasp plan --json`` (docs/schema.md).
- ``GET /health``: ``{"status": "ok", ...}``; ``GET /config``: the parameters every request starts
  from; ``GET /docs``: the OpenAPI page.

Errors answer with ``{"schema": ..., "error": "<the CLI's one-line message>", "grasps": []}``:
400 bad input (a file that cannot be read, an invalid camera, an unknown parameter or field), 413
a body over the size limit, 415 not multipart/form-data, 422 a valid input without a grasp (no
object, none graspable), 504 planning over the time limit, 500 (one line, no traceback) for a
fault of ours. Each worker process plans one request at a time (Open3D's thread count is set per
process while planning); ``--workers N`` runs N processes.
"""

import asyncio
import json
import logging
import os
import tempfile
import threading
import time
from pathlib import Path

from .. import __version__
from .batch import MAX_VIEWS          # cameras per request: depth, then depth_2 .. depth_8
from ..config import PlanParams, load_params, params_from_dict
from ..errors import InvalidParameter, NoGraspFound, PairgraspError, SegmentationError

log = logging.getLogger("pairgrasp.service")

MAX_BODY_BYTES = 64 * 1024 * 1024     # default request size limit
TIMEOUT_S = 30.0                      # default planning time limit per request
FILE_FIELDS = ("depth", "cloud", "intrinsics", "extrinsic", "camera")
FLAG_FIELDS = ("segmented", "all_objects", "include_boundary")
NUMBER_FIELDS = ("depth_unit", "depth_scale")
# more cameras of the same scene: field_K for K = 2 .. MAX_VIEWS, as the first camera's fields
VIEW_FIELDS = tuple(f"{f}_{k}" for k in range(2, MAX_VIEWS + 1)
                    for f in ("depth", "intrinsics", "extrinsic", "camera"))
FIELDS = (*FILE_FIELDS, "params", *FLAG_FIELDS, *NUMBER_FIELDS)
SUFFIXES = {"depth": (".png", ".npy"), "cloud": (".ply", ".pcd", ".xyz", ".npy")}
# environment variables that carry `pairgrasp serve`'s options to worker processes
ENV = {"config": "PAIRGRASP_SERVE_CONFIG", "models": "PAIRGRASP_SERVE_MODELS",
       "timeout": "PAIRGRASP_SERVE_TIMEOUT", "max_bytes": "PAIRGRASP_SERVE_MAX_BYTES",
       "queue": "PAIRGRASP_SERVE_QUEUE"}


class RequestError(PairgraspError):
    """A request the service cannot take: ``status`` is its HTTP status."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def status_of(exc: Exception) -> int:
    """The HTTP status of a planning error: no grasp in a valid input is 422, bad input 400."""
    if isinstance(exc, RequestError):
        return exc.status
    if isinstance(exc, (NoGraspFound, SegmentationError)):
        return 422
    return 400


class Planner:
    """What every request shares in one worker: the base parameters, the model database, and a
    lock (one plan at a time per process)."""

    def __init__(self, params: PlanParams | None = None, models_dir: str | None = None):
        self.params = params or PlanParams()
        self.models = None
        if models_dir:
            from ..recognition import build_database

            self.models, _ = build_database(models_dir, params=self.params.recognition,
                                            seed=self.params.scene.seed)
        self.lock = threading.Lock()
        self.served = 0
        self.warm_ms = None
        self.abandoned = self.waiting = self.restarts = 0   # what IsolatedPlanner counts too

    @property
    def n_models(self) -> int:
        return 0 if self.models is None else len(self.models)

    @property
    def pid(self) -> int:
        """The process that plans: this one."""
        return os.getpid()

    def ready(self) -> bool:
        return self.warm_ms is not None

    def close(self) -> None:
        """Nothing to stop: it plans in this process."""

    def warm_up(self) -> None:
        """Plan a built-in three-object depth scene: imports, compiled kernels and caches loaded."""
        import numpy as np

        from ..kernels import prepare
        from ..perception.camera import KINECT_V1
        from ..perception.scene_input import scene_from_depth
        from ..method.scene import plan_scene
        from ..synthetic.scenes import camera_on_sphere, tabletop_scene
        from ..synthetic.shapes import box, revolving_body

        prepare()       # the compiled kernels loaded (the first start after install builds them)
        t0 = time.perf_counter()
        scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55),
                                   box((0.03, 0.07, 0.06))], seed=7)
        T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3)
        frame = scene_from_depth(scene.render(T, KINECT_V1, seed=7), KINECT_V1, T)
        with self.lock:
            plan_scene(frame, self.params)
        self.warm_ms = 1000.0 * (time.perf_counter() - t0)

    def plan(self, form: dict) -> dict:
        """The plan document for one request's fields (``form``: name -> bytes or str)."""
        from .batch import Frame, plan_document, plan_file

        unknown = sorted(set(form) - set(FIELDS) - set(VIEW_FIELDS))
        if unknown:
            raise RequestError(f"unknown field {unknown[0]!r}; known: {', '.join(FIELDS)}, and "
                               f"depth_K, camera_K (or intrinsics_K, extrinsic_K) for more "
                               f"cameras, K = 2 .. {MAX_VIEWS}")
        params = self._params(form.get("params"))
        flags = {k: _flag(k, form[k]) for k in FLAG_FIELDS if k in form}
        numbers = {k: _number(k, form[k]) for k in NUMBER_FIELDS if k in form}
        if ("depth" in form) == ("cloud" in form):
            raise RequestError("a request needs a depth image (field depth) or a cloud (field "
                               "cloud), one of them")
        if "depth" in form and not ("intrinsics" in form or "camera" in form):
            raise RequestError("a depth image needs its camera's intrinsics: field intrinsics "
                               "(or camera: one JSON with the intrinsics and T_world_camera)")
        all_objects = flags.get("all_objects", False)
        source = "depth" if "depth" in form else "cloud"
        with tempfile.TemporaryDirectory(prefix="pairgrasp-serve-") as tmp:
            paths = _write_fields(Path(tmp), form)
            frame = Frame(source, paths[source], paths.get("intrinsics"), paths.get("extrinsic"),
                          views=_views(paths), **numbers)
            try:
                with self.lock:
                    scene, sp = plan_file(frame, params, segmented=flags.get("segmented", False),
                                          all_objects=all_objects, models=self.models)
                    self.served += 1
            except PairgraspError as exc:
                # the message names the request's fields, not the files they were written to
                message = str(exc)
                for field, path in paths.items():
                    message = message.replace(path, f"field {field}")
                raise type(exc)(message) from None
        return plan_document(scene, sp, source=source,
                             include_boundary=flags.get("include_boundary", False),
                             all_objects=all_objects)

    def _params(self, text) -> PlanParams:
        if text is None:
            return self.params
        if isinstance(text, bytes):
            text = text.decode("utf-8", errors="replace")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RequestError(f"params must be JSON (the TOML layout, e.g. "
                               f'{{"gripper": {{"max_opening": 0.085}}}}): {exc}') from None
        except RecursionError:
            raise RequestError("params is nested too deeply: parameter groups hold values "
                               "(the TOML layout)") from None
        except ValueError:          # Python's limit on an integer's digits
            raise RequestError("params holds a number of thousands of digits") from None
        if not isinstance(data, dict):
            raise RequestError(f"params must be a JSON object of parameter groups, got {text[:60]!r}")
        return params_from_dict(data, self.params)


class PlanTimeout(RequestError):
    """A request not answered within the time limit (504): its work was stopped."""

    def __init__(self, message: str):
        super().__init__(message, 504)


QUEUE = 4                 # requests waiting behind the one being planned, per worker: 503 beyond
START_S = 300.0           # the planning process's start (imports, kernels, warm-up), at most


def _child_main(conn, params: PlanParams, models_dir: str | None) -> None:
    """The planning process: a warm Planner answering one form at a time over ``conn``."""
    try:
        planner = Planner(params, models_dir)
        planner.warm_up()
    except Exception as exc:           # a model database that cannot be built, ...
        conn.send(("failed", f"{type(exc).__name__}: {exc}".splitlines()[0]))
        return
    conn.send(("ready", planner.warm_ms, planner.n_models))
    while True:
        try:
            form = conn.recv()
        except (EOFError, OSError):    # the service is gone
            return
        try:
            conn.send(("ok", planner.plan(form)))
        except PairgraspError as exc:
            conn.send(("error", status_of(exc), str(exc)))
        except Exception as exc:       # a fault of ours: one line; the process goes on
            conn.send(("error", 500, f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]))


class IsolatedPlanner:
    """The service's planner: a Planner in a child process, so that a request past its time
    limit is stopped, not finished in the background (the process is killed and a fresh one
    started), and a bounded queue (``queue`` requests waiting; 503 beyond). A request's limit
    runs from its arrival: one that waits past it is answered 504 without being planned."""

    def __init__(self, params: PlanParams | None = None, models_dir: str | None = None, *,
                 queue: int = QUEUE):
        import multiprocessing

        self.params, self.models_dir, self.queue = params or PlanParams(), models_dir, queue
        self._ctx = multiprocessing.get_context("spawn")
        self.lock = threading.Lock()            # one request in the child at a time
        self._count = threading.Lock()
        self._starting = threading.Lock()       # one reader of the process's ready message
        self.waiting = self.served = self.abandoned = self.restarts = 0
        self.warm_ms, self.n_models = None, 0
        self._proc = self._conn = None
        self._ready = False
        self._start()

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_child_main, name="pairgrasp-plan",
                                       args=(child, self.params, self.models_dir))
        self._proc.start()
        child.close()
        self._conn, self._ready = parent, False

    def _restart(self) -> None:
        self._proc.kill()
        self._proc.join(5)
        self._conn.close()
        self.restarts += 1
        self._start()

    def warm_up(self, wait: float = START_S) -> None:
        """Wait until the planning process is warm (RuntimeError naming why it is not)."""
        with self._starting:
            self._wait_ready(wait)

    def ready(self) -> bool:
        """Whether the planning process is warm now (never waits)."""
        try:
            self.warm_up(0.0)
        except (PlanTimeout, RuntimeError):
            return False
        return True

    def _wait_ready(self, wait: float) -> None:
        if not self._ready:
            if not self._conn.poll(wait):
                raise PlanTimeout("no answer within the time limit: the planning process was "
                                  "still starting (as after a request stopped at its limit)")
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                raise RuntimeError(f"the planning process exited (code {self._proc.exitcode}) "
                                   "while starting") from None
            if msg[0] != "ready":
                raise RuntimeError(f"the planning process could not start: {msg[1]}")
            _, self.warm_ms, self.n_models = msg
            self._ready = True

    def plan(self, form: dict, deadline: float | None = None) -> dict:
        """The plan document for one request (see the class docstring); ``deadline`` a
        time.monotonic() by which it must be answered (None: no limit)."""
        with self._count:
            if self.waiting > self.queue:
                raise RequestError(f"busy: {self.waiting} requests are waiting; try again "
                                   f"(pairgrasp serve --queue {self.queue})", 503)
            self.waiting += 1
        try:
            left = lambda: None if deadline is None else max(0.0, deadline - time.monotonic())  # noqa: E731
            if not self.lock.acquire(timeout=-1 if deadline is None else left()):
                raise PlanTimeout("no answer within the time limit: the request waited behind "
                                  "others and was not planned (pairgrasp serve --timeout)")
            try:
                return self._plan_now(form, left)
            finally:
                self.lock.release()
        finally:
            with self._count:
                self.waiting -= 1

    def _plan_now(self, form: dict, left) -> dict:
        if not self._proc.is_alive():
            self._restart()
        self.warm_up(START_S if left() is None else left())
        self._conn.send(form)
        if not self._conn.poll(left()):
            self._restart()           # the work is stopped with its process
            self.abandoned += 1
            raise PlanTimeout("planning took longer than the time limit and was stopped "
                              "(pairgrasp serve --timeout)")
        try:
            msg = self._conn.recv()
        except (EOFError, OSError):
            code = self._proc.exitcode
            self._restart()
            raise RequestError(f"internal error: the planning process died (exit code {code}) "
                               "on this request", 500) from None
        if msg[0] == "ok":
            self.served += 1
            return msg[1]
        raise RequestError(msg[2], msg[1])

    @property
    def pid(self) -> int:
        """The process that plans: the child."""
        return self._proc.pid

    def close(self) -> None:
        self._proc.kill()
        self._proc.join(5)


def _flag(name: str, value) -> bool:
    text = (value.decode() if isinstance(value, bytes) else str(value)).strip().lower()
    if text in ("1", "true", "yes", "on"):
        return True
    if text in ("0", "false", "no", "off", ""):
        return False
    raise RequestError(f"{name} must be true or false, got {text[:40]!r}")


def _number(name: str, value) -> float:
    import math

    text = value.decode() if isinstance(value, bytes) else str(value)
    try:
        x = float(text)
    except ValueError:
        raise RequestError(f"{name} must be a number, got {text[:40]!r}") from None
    if not math.isfinite(x) or x <= 0:
        raise RequestError(f"{name} must be a positive number, got {text[:40]!r}")
    return x


def _suffix(field: str, filename: str | None, data: bytes) -> str:
    """The file ending a field's content is read by: the upload's own, else told by its bytes."""
    suffix = Path(filename or "").suffix.lower()
    if field in SUFFIXES:
        if suffix in SUFFIXES[field]:
            return suffix
        if data[:8] == b"\x89PNG\r\n\x1a\n":
            return ".png"
        if data[:6] == b"\x93NUMPY":
            return ".npy"
        if data[:3] == b"ply":
            return ".ply"
        raise RequestError(f"{field}: cannot tell the file type of {filename or 'the upload'}; "
                           f"send it as {' or '.join(SUFFIXES[field])}")
    if suffix in (".json", ".yaml", ".yml", ".npy", ".txt"):
        return suffix
    head = data.lstrip()[:1]
    if head in (b"{", b"["):
        return ".json"
    if data[:6] == b"\x93NUMPY":
        return ".npy"
    return ".yaml" if field in ("intrinsics", "camera") else ".txt"


def _write_fields(folder: Path, form: dict) -> dict:
    """Each file field written to ``folder`` under a name its loader reads: field -> path (a
    ``camera`` field stands for the intrinsics, and the extrinsic when it holds one)."""
    paths = {}
    for field in (*FILE_FIELDS, *VIEW_FIELDS):
        if field not in form:
            continue
        value = form[field]
        filename = None
        if isinstance(value, tuple):
            filename, value = value
        data = value.encode() if isinstance(value, str) else value
        if not data:
            raise RequestError(f"{field} is empty")
        path = folder / f"{field}{_suffix(field.split('_')[0], filename, data)}"
        path.write_bytes(data)
        paths[field] = str(path)
    for k in ("", *(f"_{k}" for k in range(2, MAX_VIEWS + 1))):
        camera = paths.pop("camera" + k, None)
        if camera:
            paths.setdefault("intrinsics" + k, camera)
            text = Path(camera).read_bytes()
            if b"T_world_camera" in text or b"translation" in text:
                paths.setdefault("extrinsic" + k, camera)
    return paths


def _views(paths: dict) -> tuple:
    """The request's more cameras: (depth, intrinsics, extrinsic) paths of each depth_K."""
    views = []
    for k in range(2, MAX_VIEWS + 1):
        fields = [f"depth_{k}", f"intrinsics_{k}", f"extrinsic_{k}"]
        given = [f for f in fields if f in paths]
        if not given:
            continue
        if "depth" not in paths:
            raise RequestError(f"{given[0]}: more cameras go with a depth image (field depth)")
        if len(given) < 3:
            raise RequestError(f"camera {k} needs {', '.join(f for f in fields if f not in paths)}"
                               f" (or camera_{k}: one JSON with the intrinsics and T_world_camera)")
        views.append(tuple(paths[f] for f in fields))
    return tuple(views)


def _health(planner) -> dict:
    """GET /health's answer (docs/serve.md); ``planner`` a Planner or an IsolatedPlanner."""
    return {"status": "ok", "version": __version__, "pid": os.getpid(),
            "warm": planner.warm_ms is not None, "warm_up_ms": planner.warm_ms,
            "models": planner.n_models, "served": planner.served,
            "abandoned": planner.abandoned, "waiting": planner.waiting,
            "restarts": planner.restarts, "ready": planner.ready(), "planner_pid": planner.pid}


def create_app(planner: Planner | None = None, *, timeout: float = TIMEOUT_S,
               max_bytes: int = MAX_BODY_BYTES, warm: bool = True):
    """The FastAPI application around ``planner`` (default: the default parameters)."""
    from contextlib import asynccontextmanager

    from fastapi import FastAPI, Request
    from fastapi.responses import JSONResponse, Response
    from starlette.concurrency import run_in_threadpool

    from ..output.report import SCHEMA, json_line

    planner = planner or Planner()

    def error(status: int, message: str) -> JSONResponse:
        return JSONResponse({"schema": SCHEMA, "error": message, "grasps": []}, status_code=status)

    @asynccontextmanager
    async def lifespan(app):
        if warm:
            await run_in_threadpool(planner.warm_up)
            log.info("pairgrasp serve: warm in %.0f ms", planner.warm_ms)
        yield
        planner.close()

    app = FastAPI(title="pairgrasp", version=__version__, lifespan=lifespan,
                  description="Parallel-gripper grasps from a depth image or a cloud: POST /plan "
                              "answers with the pairgrasp.plan/1 document of `pairgrasp plan --json`.")

    @app.middleware("http")
    async def limit_size(request: Request, call_next):
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > max_bytes:
            return error(413, f"request body of {int(length)} bytes is over the limit of "
                              f"{max_bytes} bytes (pairgrasp serve --max-body-mb)")
        return await call_next(request)

    @app.get("/health")
    async def health():
        return _health(planner)

    @app.get("/config")
    async def config():
        return planner.params.to_dict()

    @app.post("/plan", responses={400: {"description": "bad input"},
                                  413: {"description": "request too large"},
                                  415: {"description": "not multipart/form-data"},
                                  422: {"description": "no grasp in a valid input"},
                                  504: {"description": "planning took too long"}})
    async def plan(request: Request):
        """Plan grasps on the depth image (with its camera) or the cloud in the form's fields."""
        kind = request.headers.get("content-type", "")
        if not kind.startswith("multipart/form-data"):
            return error(415, f"POST /plan takes multipart/form-data (fields {', '.join(FIELDS)}), "
                              f"got {kind or 'no content type'}")
        t0 = time.perf_counter()
        deadline = time.monotonic() + timeout
        try:
            body = await _read_limited(request, max_bytes)
            form = await _parse_form(request, body)
            if isinstance(planner, IsolatedPlanner):       # it stops the work at the deadline
                doc = await run_in_threadpool(planner.plan, form, deadline)
            else:                                          # in-process: the answer is abandoned
                doc = await asyncio.wait_for(run_in_threadpool(planner.plan, form), timeout)
        except asyncio.TimeoutError:
            return error(504, f"planning took longer than {timeout:g} s (pairgrasp serve --timeout)")
        except PairgraspError as exc:
            return error(status_of(exc), str(exc))
        except Exception as exc:    # a fault of ours: one line, logged, the service goes on
            log.exception("pairgrasp serve: internal error")
            return error(500, f"internal error: {type(exc).__name__}: {exc}".splitlines()[0])
        doc.setdefault("timing_ms", {})["served"] = 1000.0 * (time.perf_counter() - t0)
        return Response(json_line(doc), media_type="application/json")

    return app


async def _read_limited(request, max_bytes: int) -> bytes:
    """The body, refused (413) as soon as it grows over ``max_bytes`` (a chunked upload has no
    Content-Length to check first)."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > max_bytes:
            raise RequestError(f"request body is over the limit of {max_bytes} bytes "
                               "(pairgrasp serve --max-body-mb)", 413)
        chunks.append(chunk)
    return b"".join(chunks)


async def _parse_form(request, body: bytes) -> dict:
    """The multipart form's fields: name -> str, or (filename, bytes) for a file."""
    from starlette.datastructures import UploadFile
    from starlette.requests import Request

    async def receive():
        return {"type": "http.request", "body": body, "more_body": False}

    try:
        form = await Request(request.scope, receive).form(
            max_files=len(FILE_FIELDS) + len(VIEW_FIELDS), max_fields=len(FIELDS) + len(VIEW_FIELDS))
    except Exception as exc:
        raise RequestError(f"the multipart body cannot be read: {exc}".splitlines()[0]) from None
    out = {}
    for name, value in form.multi_items():
        if name in out:
            raise RequestError(f"field {name!r} given twice")
        if isinstance(value, UploadFile):
            data = await value.read()
            # a file field keeps its name (its ending tells the format); the others are text
            out[name] = (value.filename, data) if name in FILE_FIELDS or name in VIEW_FIELDS else \
                data.decode("utf-8", errors="replace")
        else:
            out[name] = value
    return out


def app_from_env():
    """The application of one uvicorn worker process, configured by ``pairgrasp serve`` through
    the environment (ENV)."""
    config = os.environ.get(ENV["config"])
    params = load_params(config) if config else PlanParams()
    planner = IsolatedPlanner(params, os.environ.get(ENV["models"]) or None,
                              queue=int(os.environ.get(ENV["queue"], QUEUE)))
    return create_app(planner, timeout=float(os.environ.get(ENV["timeout"], TIMEOUT_S)),
                      max_bytes=int(os.environ.get(ENV["max_bytes"], MAX_BODY_BYTES)))


def serve(*, host: str, port: int, workers: int, config: str | None, models: str | None,
          timeout: float, max_bytes: int, queue: int = QUEUE) -> None:
    """Run the service until interrupted (uvicorn; ``workers`` processes)."""
    try:
        import fastapi  # noqa: F401
        import multipart  # noqa: F401
        import uvicorn
    except ImportError as exc:
        raise InvalidParameter(f"pairgrasp serve needs the serve extra: pip install "
                               f"\"pairgrasp[serve]\" ({exc.name} is missing)") from None
    if config:
        load_params(config)             # a bad config fails here, with its one-line message
    os.environ[ENV["timeout"]] = str(timeout)
    os.environ[ENV["max_bytes"]] = str(max_bytes)
    os.environ[ENV["queue"]] = str(queue)
    for key, value in (("config", config), ("models", models)):
        if value:
            os.environ[ENV[key]] = str(Path(value).resolve())
        else:
            os.environ.pop(ENV[key], None)
    uvicorn.run("pairgrasp.app.service:app_from_env", factory=True, host=host, port=port,
                workers=workers, log_level="info", timeout_graceful_shutdown=5)
