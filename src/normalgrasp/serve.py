"""``normalgrasp serve``: a long-running grasp service over HTTP (FastAPI + uvicorn, ``pip install
'normalgrasp[serve]'``), and the detector processes behind it.

Endpoints (the OpenAPI page at ``/docs`` documents every field):

* ``GET /v1/health``: ``{"status": "ok", "workers": ...}`` once every worker is warm;
* ``GET /v1/info``: version, schema, gripper, the resolved default configuration, the limits;
* ``POST /v1/detect``: a JSON :class:`DetectRequest` (the cloud file's bytes in base64, its
  format, ``camera2world`` or ``viewpoint``, gripper, configuration tables); returns the
  ``normalgrasp.grasps/1`` document ``grasps.json`` holds (no grasp found is a 200 with a reason).

How requests meet the kernels. numba's default "workqueue" threading layer is not thread-safe:
two threads entering a parallel kernel at once abort the process. The HTTP process therefore
runs no kernel. It parses and checks each request, then hands it to one of ``--workers``
detector processes (started with ``spawn``, never forked), each running one detection at a
time. A worker that exceeds ``--timeout`` is killed and replaced (504), one that dies is
replaced (500); the HTTP process and the other workers carry on either way. Requests beyond
the workers wait in a queue of ``--queue``; one more gets 503 at once.

Limits (the service does not trust its input): at most workers + queue + 32 connections
(uvicorn answers 503 past them), a request body of at most ``--max-bytes``
(413; a larger body up to 8 times that is read and dropped first, so that the client reads the
answer instead of a reset connection), received within ``--read-timeout`` s (408) after headers received within
``--header-timeout`` s (the connection is closed: slow-loris clients), a content type of
``application/json`` (415), at most ``--max-points`` points in the cloud (422, as every other
bad input, with the CLI's one-line message). Every error body is ``{"error": "<one line>"}``.
A bearer token (``--token-file``) is required when binding to anything other than loopback.
"""

import dataclasses
import ipaddress
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError, InputError, NormalGraspError

FORMATS = ("ply", "pcd", "xyz", "txt", "pts", "npy", "npz", "png")
CONNECTIONS_SPARE = 32  # connections beyond workers + queue (health checks, refusals); past them uvicorn answers 503
ERROR_KINDS = {"InputError": 422, "ConfigError": 422}


@dataclass(frozen=True)
class Settings:
    """What ``normalgrasp serve`` runs with; every limit has its flag of the same name."""

    host: str = "127.0.0.1"
    port: int = 8765
    workers: int = 1
    queue: int = 8
    timeout: float = 30.0
    read_timeout: float = 30.0
    header_timeout: float = 10.0
    max_bytes: int = 64 * 2**20
    max_points: int = 5_000_000
    token: "str | None" = None
    gripper: "str | None" = None
    config: "str | None" = None
    threads: int = 0  # numba threads per worker; 0: the cores divided among the workers


def add_arguments(p) -> None:
    d = Settings()
    p.add_argument("--host", default=d.host, help=f"address to bind (default {d.host}; anything but loopback needs --token-file)")
    p.add_argument("--port", type=int, default=d.port, help=f"port (default {d.port})")
    p.add_argument("--workers", type=int, default=d.workers, help=f"detector processes, each running one request at a time (default {d.workers})")
    p.add_argument("--queue", type=int, default=d.queue, help=f"requests that may wait for a worker; one more gets 503 (default {d.queue})")
    p.add_argument("--timeout", type=float, default=d.timeout, help=f"seconds a detection may take before its worker is replaced (504; default {d.timeout:g})")
    p.add_argument("--read-timeout", type=float, default=d.read_timeout, help=f"seconds to receive a request body (408; default {d.read_timeout:g})")
    p.add_argument("--header-timeout", type=float, default=d.header_timeout, help=f"seconds to receive a request's headers before the connection is closed (default {d.header_timeout:g})")
    p.add_argument("--max-bytes", type=int, default=d.max_bytes, help=f"largest request body, bytes (413; default {d.max_bytes // 2**20} MiB)")
    p.add_argument("--max-points", type=int, default=d.max_points, help=f"largest cloud, points or depth pixels (default {d.max_points})")
    p.add_argument("--token-file", default=None, help="file holding a bearer token that every request but /v1/health must send")
    p.add_argument("--gripper", default=None, help="default gripper preset or TOML file (a request may name a preset)")
    p.add_argument("--config", default=None, help="default configuration TOML (a request's tables apply on top)")
    p.add_argument("--threads", type=int, default=0, help="numba threads per worker (default: the cores divided among the workers)")


def run(args) -> int:
    settings = settings_from_args(args)
    check_bind(settings)
    uvicorn = _require("uvicorn")
    sock = bind(settings)
    app = create_app(settings)
    seconds = app.state.pool.start()
    host, port = sock.getsockname()[:2]
    ready = (f"normalgrasp serve: ready on http://{host if ':' not in host else f'[{host}]'}:{port} ({settings.workers} "
             f"worker(s) warm in {seconds:.1f} s; API docs at /docs)")

    class Server(uvicorn.Server):
        async def startup(self, sockets=None):
            await super().startup(sockets)
            if self.started and not args.quiet:
                print(ready, file=sys.stderr, flush=True)

    config = uvicorn.Config(app, http=protocol(settings.header_timeout), log_level="warning", access_log=False,
                            timeout_keep_alive=5, timeout_graceful_shutdown=5,
                            limit_concurrency=settings.workers + settings.queue + CONNECTIONS_SPARE)
    Server(config).run(sockets=[sock])
    return 0


def bind(settings: Settings):
    """The listening socket, bound here so that a port in use is one line and ``--port 0`` works."""
    import socket

    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((settings.host, settings.port))
    except OSError as exc:
        sock.close()
        raise ConfigError(f"cannot bind {settings.host}:{settings.port} ({exc.strerror})") from None
    return sock


def settings_from_args(args) -> Settings:
    for name, low in (("port", 0), ("workers", 1), ("queue", 0), ("max_bytes", 1), ("max_points", 1), ("threads", 0)):
        if getattr(args, name) < low:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= {low}, got {getattr(args, name)}")
    for name in ("timeout", "read_timeout", "header_timeout"):
        if not getattr(args, name) > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be > 0 s, got {getattr(args, name)}")
    token = None
    if args.token_file is not None:
        path = Path(args.token_file)
        if not path.is_file() or path.stat().st_size > 4096:
            raise ConfigError(f"--token-file '{path}' is not a readable file of at most 4 KiB")
        token = path.read_text(errors="replace").strip()
        if len(token) < 16 or any(c.isspace() for c in token):
            raise ConfigError(f"--token-file '{path}' must hold one token of at least 16 characters, no spaces")
    from .config import load_config

    load_config(args.config, gripper=args.gripper)  # a bad default is refused before anything starts
    return Settings(host=args.host, port=args.port, workers=args.workers, queue=args.queue, timeout=args.timeout,
                    read_timeout=args.read_timeout, header_timeout=args.header_timeout, max_bytes=args.max_bytes,
                    max_points=args.max_points, token=token, gripper=args.gripper, config=args.config,
                    threads=args.threads)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(settings: Settings) -> None:
    """Refuse to serve anything but loopback without a token: anyone who reaches the port could
    make the machine detect grasps."""
    if not is_loopback(settings.host) and settings.token is None:
        raise ConfigError(f"--host {settings.host} is not a loopback address: give --token-file (a bearer token every "
                          f"request must send), or bind 127.0.0.1")


def _require(module: str):
    from .errors import require

    return require(module, "serve")


# --- the HTTP process ------------------------------------------------------------------------------

class ServiceError(Exception):
    """An HTTP error with a one-line message, and the library's error class for a bad input."""

    def __init__(self, status: int, message: str, kind: "str | None" = None):
        super().__init__(message)
        self.status, self.kind = status, kind


def create_app(settings: Settings):
    """The FastAPI application; ``app.state.pool`` is its :class:`WorkerPool`, to be started
    (:meth:`WorkerPool.start`) before the server accepts requests."""
    import contextlib

    fastapi = _require("fastapi")
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import JSONResponse

    from . import __version__
    from .config import load_config
    from .result import SCHEMA

    base = load_config(settings.config, gripper=settings.gripper)
    pool = WorkerPool(settings, base)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        pool.attach()
        yield
        pool.stop()

    app = fastapi.FastAPI(title="normalgrasp", version=__version__, lifespan=lifespan,
                          description="Analytical 6-DOF parallel-jaw grasp detection. Poses are gripper2world 4x4 "
                                      "matrices in metres (see the normalgrasp.grasps/1 schema of grasps.json).")
    app.state.pool = pool
    app.add_middleware(Guard, settings=settings)
    DetectRequest = request_model()

    @app.exception_handler(RequestValidationError)
    async def invalid(request, exc):
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ())[1:]) or "body"
        message = "request body is not JSON" if first.get("type") == "json_invalid" else \
            f"request field '{where}': {first.get('msg', 'invalid')}"
        return JSONResponse({"error": message[:300]}, status_code=400 if first.get("type") == "json_invalid" else 422)

    @app.exception_handler(ServiceError)
    async def refused(request, exc):
        return JSONResponse({"error": str(exc), **({"kind": exc.kind} if exc.kind else {})}, status_code=exc.status)

    @app.get("/v1/health", summary="Liveness: ok once the workers are warm")
    async def health():
        return {"status": "ok", "workers": pool.ready, "busy": pool.busy, "queue": settings.queue}

    @app.get("/v1/info", summary="Version, schema, gripper, the default configuration and the limits")
    async def info():
        return {"version": __version__, "schema": SCHEMA, "gripper": base.gripper.name, "config": base.to_dict(),
                "formats": list(FORMATS), "workers": settings.workers,
                "limits": {k: getattr(settings, k) for k in ("queue", "timeout", "read_timeout", "header_timeout",
                                                             "max_bytes", "max_points")}}

    @app.post("/v1/detect", summary="Detect grasps on a cloud; returns the normalgrasp.grasps/1 document",
              response_description="the normalgrasp.grasps/1 document grasps.json holds (its fields: the README's "
                                   "'What the output means'); no grasp found is a 200 with an empty list and a reason",
              responses={408: {"description": "body not received in time"}, 413: {"description": "body too large"},
                         415: {"description": "not application/json"}, 422: {"description": "bad input"},
                         503: {"description": "queue full"}, 504: {"description": "detection timed out"}})
    async def detect(request: DetectRequest):
        job = job_from_request(request, base)
        return JSONResponse(await pool.run(job))

    return app


def request_model():
    """The pydantic model of a detect request (built on first use: pydantic comes with FastAPI)."""
    global _REQUEST
    if _REQUEST is None:
        from typing import Literal, Optional, Union

        from pydantic import Base64Bytes, BaseModel, ConfigDict, Field

        class DetectRequest(BaseModel):
            """A cloud file and how to read it. Give ``camera2world`` for a cloud in the camera frame
            (grasps come back in the world frame), ``viewpoint`` for a cloud already in the world
            frame, or neither (camera frame, camera at the origin)."""

            model_config = ConfigDict(extra="forbid")
            cloud: Base64Bytes = Field(description="the cloud file's bytes, base64 (RFC 4648): PLY, PCD, XYZ/TXT/PTS, NPY/NPZ "
                                                   "(points n x 3 or n x 6, a float depth image in metres, or a dict with "
                                                   "depth and intrinsics_matrix), or a 16-bit PNG depth image in mm")
            format: Literal[FORMATS] = Field(description="the cloud file's format (its suffix without the dot)")
            camera2world: Optional[list[list[float]]] = Field(None, description="4x4 camera2world, rows; the cloud is in the camera frame")
            viewpoint: Optional[list[float]] = Field(None, description="the camera's position (x, y, z) in the cloud's frame, for "
                                                                      "a cloud given in the world frame; single-view normals face it")
            intrinsics: Optional[list[float]] = Field(None, description="fx, fy, cx, cy in pixels, for depth images")
            units: Literal["m", "mm"] = Field("m", description="units of the cloud and of the translation of camera2world and viewpoint")
            gripper: Optional[str] = Field(None, description="a gripper preset (thesis, short, franka, robotiq-2f85); other "
                                                            "grippers go in config as a [gripper] table")
            config: Optional[dict[str, Union[dict, int]]] = Field(None, description="configuration tables, as a --config TOML holds "
                                                                                  "them: {\"ranking\": {\"top_k\": 5}, \"gripper\": {...}, \"seed\": 1}")
            top: Optional[int] = Field(None, ge=1, description="grasps to keep (default 10)")
            seed: Optional[int] = Field(None, ge=0, description="random seed (default 0)")
            name: str = Field("request", max_length=200, description="what the result's meta.input calls the cloud")

        _REQUEST = DetectRequest
    return _REQUEST


_REQUEST = None


def job_from_request(request, base) -> dict:
    """The job a worker runs, with every field but the cloud checked here (422 with the CLI's message)."""
    import numpy as np

    from .config import apply
    from .frames import check_transform
    from .gripper import PRESETS, load_gripper
    from .io import intrinsics_tuple

    try:
        if request.camera2world is not None and request.viewpoint is not None:
            raise InputError("give camera2world (a cloud in the camera frame) or viewpoint (a cloud in the world frame), "
                             "not both")
        camera2world = None if request.camera2world is None else check_transform(request.camera2world, "camera2world")
        viewpoint = request.viewpoint
        if viewpoint is not None and (len(viewpoint) != 3 or not np.all(np.isfinite(viewpoint))):
            raise InputError(f"the viewpoint must be three finite numbers (x, y, z), got {viewpoint}")
        intrinsics = None if request.intrinsics is None else intrinsics_tuple(request.intrinsics)
        config = base
        if request.gripper is not None:
            if request.gripper not in PRESETS:
                raise ConfigError(f"gripper '{request.gripper}' is not a preset ({', '.join(PRESETS)}); send another "
                                  f"gripper as a config 'gripper' table")
            config = dataclasses.replace(config, gripper=load_gripper(request.gripper))
        if request.config is not None:
            config = apply(config, request.config, "request config")
        if request.seed is not None:
            config = dataclasses.replace(config, seed=request.seed)
        if request.top is not None:
            config = config.replace(ranking={"top_k": request.top})
    except NormalGraspError as exc:
        raise ServiceError(422, str(exc), type(exc).__name__) from None
    return {"cloud": request.cloud, "format": request.format, "name": " ".join(request.name.split()) or "request",
            "camera2world": camera2world, "viewpoint": viewpoint, "intrinsics": intrinsics, "units": request.units,
            "config": config}


class Guard:
    """ASGI middleware in front of the application: the bearer token, the content type, the size
    of the body and the time to receive it. The body is read here, whole, and handed on."""

    def __init__(self, app, settings: Settings):
        self.app, self.settings = app, settings

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        import asyncio
        import hmac

        s = self.settings
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if s.token is not None and scope["path"] != "/v1/health" and not hmac.compare_digest(
                headers.get("authorization", "").encode(), f"Bearer {s.token}".encode()):
            return await _respond(send, 401, "missing or wrong bearer token (Authorization: Bearer <token>)")
        if scope["method"] != "POST":
            return await self.app(scope, receive, send)
        kind = headers.get("content-type", "").split(";")[0].strip().lower()
        if kind != "application/json":
            return await _respond(send, 415, f"content type must be application/json, got '{kind or 'none'}'")
        declared = headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > s.max_bytes):
            if declared.isdigit() and int(declared) <= DRAIN_FACTOR * s.max_bytes:
                await _drain(receive, int(declared), s.read_timeout)
            return await _respond(send, 413, f"request body of {declared} bytes is over the limit of {s.max_bytes} bytes")
        try:
            body = await asyncio.wait_for(_read_body(receive, s.max_bytes), s.read_timeout)
        except asyncio.TimeoutError:
            return await _respond(send, 408, f"request body not received within {s.read_timeout:g} s")
        except ServiceError as exc:
            if exc.status == 413:
                await _drain(receive, (DRAIN_FACTOR - 1) * s.max_bytes, s.read_timeout)
            return await _respond(send, exc.status, str(exc))
        if body is None:  # the client went away
            return
        sent = False

        async def replay():
            nonlocal sent
            if sent:
                return await receive()
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)


DRAIN_FACTOR = 8  # a refused body up to this many times --max-bytes is read and dropped before the 413


async def _drain(receive, budget: int, timeout: float) -> None:
    """Read and drop up to ``budget`` more bytes of a refused body, for at most ``timeout`` s. A
    server that closes with the client's bytes unread makes the kernel reset the connection, and
    the reset drops the answer before the client reads it; past the budget or the time, it is
    answered anyway."""
    import asyncio

    async def drop(left: int) -> None:
        while left > 0:
            message = await receive()
            if message["type"] == "http.disconnect" or not message.get("more_body", False):
                return
            left -= len(message.get("body", b""))

    try:
        await asyncio.wait_for(drop(budget), timeout)
    except asyncio.TimeoutError:
        pass


async def _read_body(receive, limit: int):
    chunks, size = [], 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return None
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            raise ServiceError(413, f"request body is over the limit of {limit} bytes")
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


async def _respond(send, status: int, message: str):
    import json

    body = json.dumps({"error": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


def protocol(header_timeout: float):
    """uvicorn's h11 protocol, closing a connection whose request line and headers are not all
    received within ``header_timeout`` s of the connection opening or of its last response
    (uvicorn itself waits for headers forever)."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class Protocol(H11Protocol):
        def connection_made(self, transport):
            super().connection_made(transport)
            self._headers_timer = self.loop.call_later(header_timeout, self._headers_late)

        def _headers_late(self):
            if self.cycle is None or self.cycle.response_complete:  # still no complete request
                self.transport.close()

        def data_received(self, data):
            super().data_received(data)
            if self.cycle is not None and not self.cycle.response_complete:
                self._headers_timer.cancel()

        def on_response_complete(self):
            super().on_response_complete()
            self._headers_timer.cancel()
            if not self.transport.is_closing():
                self._headers_timer = self.loop.call_later(header_timeout, self._headers_late)

        def connection_lost(self, exc):
            self._headers_timer.cancel()
            super().connection_lost(exc)

    return Protocol


# --- the detector processes ----------------------------------------------------------------------

class WorkerPool:
    """``settings.workers`` detector processes, one request at a time each, and a bounded queue."""

    def __init__(self, settings: Settings, base_config):
        self.settings, self.base = settings, base_config
        self.idle = None  # asyncio.Queue of warm workers, made in start() on the server's loop
        self.workers: list = []
        self.busy = 0  # requests running or waiting
        self.ready = 0

    def start(self) -> float:
        """Start every worker and wait until each is warm (blocking); the slowest one's seconds."""
        import concurrent.futures

        self.executor = concurrent.futures.ThreadPoolExecutor(max_workers=self.settings.workers + 1)
        workers = [_Worker(self.settings) for _ in range(self.settings.workers)]
        self.workers.extend(workers)
        seconds = [w.wait_ready() for w in workers]
        self.ready = len(workers)
        return max(seconds)

    def attach(self) -> None:
        """The queue of warm workers, on the server's event loop."""
        import asyncio

        self.idle = asyncio.Queue()
        for worker in self.workers:
            self.idle.put_nowait(worker)

    async def _spawn(self) -> None:
        """A new worker in place of a killed one, queued once warm."""
        import asyncio

        worker = _Worker(self.settings)
        self.workers.append(worker)
        await asyncio.get_running_loop().run_in_executor(self.executor, worker.wait_ready)
        self.ready += 1
        self.idle.put_nowait(worker)

    async def run(self, job: dict) -> dict:
        import asyncio

        s = self.settings
        if self.busy >= s.workers + s.queue:
            raise ServiceError(503, f"busy: {self.busy} requests running or queued (--workers {s.workers}, --queue "
                                    f"{s.queue}); retry later")
        self.busy += 1
        try:
            worker = await self.idle.get()
            loop = asyncio.get_running_loop()
            try:
                reply = await asyncio.wait_for(loop.run_in_executor(self.executor, worker.call, job), s.timeout)
            except asyncio.TimeoutError:
                self._replace(worker)
                raise ServiceError(504, f"detection took longer than the limit of {s.timeout:g} s; its worker was "
                                        f"replaced") from None
            except (EOFError, OSError):
                code = worker.process.exitcode
                self._replace(worker)
                raise ServiceError(500, f"the detector process died on this request (exit code {code}); it was "
                                        f"replaced") from None
            self.idle.put_nowait(worker)
        finally:
            self.busy -= 1
        if reply[0] == "ok":
            return reply[1]
        _, kind, message = reply
        raise ServiceError(ERROR_KINDS.get(kind, 500), message, kind if kind in ERROR_KINDS else None)

    def _replace(self, worker) -> None:
        import asyncio

        worker.kill()
        self.workers.remove(worker)
        self.ready -= 1
        asyncio.get_running_loop().create_task(self._spawn())

    def stop(self) -> None:
        for worker in self.workers:
            worker.kill()
        self.executor.shutdown(wait=False, cancel_futures=True)


class _Worker:
    """One detector process (spawned) and the pipe to it."""

    def __init__(self, settings: Settings):
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        self.conn, child = context.Pipe()
        threads = settings.threads or max(1, (os.cpu_count() or 1) // settings.workers)
        self.process = context.Process(target=worker_main, args=(child, threads, settings.max_points, settings.gripper,
                                                                  settings.config), daemon=True,
                                       name="normalgrasp-worker")
        self.process.start()
        child.close()

    def wait_ready(self) -> float:
        """The worker's warm-up seconds, once it is warm; a NormalGraspError when it failed."""
        try:
            reply = self.conn.recv()
        except (EOFError, OSError):
            reply = ("failed", f"it exited with code {self.process.exitcode}")
        if reply[0] != "ready":
            raise NormalGraspError(f"a detector process failed to start: {reply[1]}")
        return reply[1]

    def call(self, job: dict):
        self.conn.send(job)
        return self.conn.recv()

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(5)
        self.conn.close()


def worker_main(conn, threads: int, max_points: int, gripper, config) -> None:
    """A detector process: warm every kernel, then answer jobs one at a time until the pipe closes."""
    os.environ["NUMBA_NUM_THREADS"] = str(threads)  # before numba is imported
    import signal
    import time

    from . import untrusted
    from .warmup import warmup

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the server, which stops the workers
    untrusted.MAX_POINTS = max_points
    t0 = time.perf_counter()
    try:
        warmup(gripper=gripper, config=config)
    except Exception as exc:  # reported by the server in one line
        conn.send(("failed", f"warm-up failed: {type(exc).__name__}: {str(exc)[:200]}"))
        return
    conn.send(("ready", time.perf_counter() - t0))
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = run_job(job)
        except Exception as exc:  # a bug, not the request's fault: reported, and the worker stays up
            import traceback

            traceback.print_exc()
            reply = ("error", "InternalError", f"internal error: {type(exc).__name__}: {str(exc)[:200]}")
        conn.send(reply)


def run_job(job: dict):
    """``("ok", grasps/1 dict)`` or ``("error", kind, one line)`` for one job, in a worker."""
    import tempfile

    from .io import load_cloud
    from .pipeline import detect

    with tempfile.TemporaryDirectory(prefix="normalgrasp-serve-") as folder:
        path = Path(folder) / f"cloud.{job['format']}"
        path.write_bytes(job["cloud"])
        try:
            cloud = load_cloud(path, units=job["units"], camera2world=job["camera2world"], intrinsics=job["intrinsics"],
                               viewpoint_world=job["viewpoint"])
            result = detect(dataclasses.replace(cloud, source=job["name"]), config=job["config"])
        except NormalGraspError as exc:
            return "error", type(exc).__name__, str(exc).replace(str(path), job["name"])
        except MemoryError:
            return "error", "InputError", f"{job['name']}: the cloud needs more memory than this service has"
    return "ok", result.to_dict()
