"""The HTTP service: FastAPI routes over a warmed :class:`PickPipeline` and its worker pool.

``POST /pick`` (five images) answers the pick as ``result.json`` has it, with an ``id``;
``GET /picks/{id}`` and ``GET /picks/{id}/report`` give it back and its HTML report;
``GET /health`` and ``GET /metrics`` (Prometheus text) watch it; ``/docs`` is the OpenAPI page.
Every refusal is a 4xx with ``{"error": "...", "status": N}``.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import tempfile
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from binpick import __version__
from binpick.errors import BinpickError
from binpick.service.errors import RequestError
from binpick.service.frames import POSE_FORMATS
from binpick.service.metrics import Metrics
from binpick.service.payload import PICK_ROLES, decode_image, decode_npz, field_role
from binpick.service.pipeline import PickPipeline
from binpick.service.store import PickStore, new_id
from binpick.service.workers import QueueFull, WorkerPool

__all__ = ["NPZ_TYPES", "ServiceSettings", "create_app"]

log = logging.getLogger(__name__)

NPZ_TYPES = ("application/x-npz", "application/octet-stream", "application/zip")
"""Content types of a request body that is one ``.npz``."""


@dataclass(frozen=True)
class ServiceSettings:
    """How the service runs.

    Attributes
    ----------
    workers : int
        Picks run at once (one pipeline each).
    queue_size : int
        Picks waiting for a worker; one more is answered 429 with ``Retry-After``.
    token : str or None
        When set, every route but ``/health`` and the docs needs ``Authorization: Bearer <token>``.
    keep : int
        Picks kept in memory for ``GET /picks/{id}/report``.
    data_dir : Path or None
        Every answer is also written to ``data_dir/picks/<id>.json``.
    max_request_mb : float
        Larger request bodies are refused (413) before they are read.
    """

    workers: int = 1
    queue_size: int = 8
    token: str | None = None
    keep: int = 16
    data_dir: Path | None = None
    max_request_mb: float = 64.0


def _error(status: int, message: str, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"error": message, "status": status}, status_code=status, headers=headers)


_PICK_BODY = {
    "requestBody": {
        "required": True,
        "description": "The five images as PNG or TIFF files (8 or 16 bit grey, each its camera's size), "
        "or one .npz holding the five arrays, as a form field 'npz' or as the whole body "
        "(Content-Type application/x-npz).",
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "properties": {
                        **{r.replace("/", "_"): {"type": "string", "format": "binary"} for r in PICK_ROLES},
                        "npz": {"type": "string", "format": "binary"},
                    },
                }
            },
            "application/x-npz": {"schema": {"type": "string", "format": "binary"}},
        },
    }
}


def create_app(pipeline: PickPipeline, settings: ServiceSettings | None = None) -> FastAPI:
    """The FastAPI application of a pick service.

    Parameters
    ----------
    pipeline : PickPipeline
        Loaded (and warmed, :meth:`PickPipeline.warm`) by the caller.
    settings : ServiceSettings, optional

    Returns
    -------
    FastAPI
        Its worker pools stop when the application shuts down.
    """
    cfg = settings or ServiceSettings()
    specs = pipeline.specs()
    cell = pipeline.frames()
    max_bytes = int(cfg.max_request_mb * 1024 * 1024)
    metrics = Metrics()
    store = PickStore(cfg.keep, cfg.data_dir)
    pool = WorkerPool(cfg.workers, cfg.queue_size, name="binpick-pick")
    reports = WorkerPool(1, 2, name="binpick-report")
    bearer = HTTPBearer(auto_error=False)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        pool.close(wait=False)
        reports.close(wait=False)

    app = FastAPI(
        title="binpick pick service",
        version=__version__,
        description="Vision-guided bin picking (Ikeuchi et al. 1986) as a service: send the five images of a "
        "pick, get the grasp back. See docs/service.md.",
        lifespan=lifespan,
    )
    app.state.pipeline, app.state.pool, app.state.store, app.state.metrics = pipeline, pool, store, metrics

    def require_token(credentials: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:  # noqa: B008
        if cfg.token is None:
            return
        given = credentials.credentials if credentials is not None else ""
        if not hmac.compare_digest(given.encode(), cfg.token.encode()):
            what = "a wrong token" if given else "no token"
            msg = f"this server needs 'Authorization: Bearer <token>'; the request had {what}"
            raise RequestError(401, msg, headers={"WWW-Authenticate": "Bearer"})

    @app.middleware("http")
    async def count_requests(request: Request, call_next):
        request.state.t0 = time.perf_counter()
        response = await call_next(request)
        route = request.scope.get("route")
        metrics.request(request.method, getattr(route, "path", "unmatched"), response.status_code)
        return response

    @app.exception_handler(RequestError)
    async def refused(_request: Request, e: RequestError) -> JSONResponse:
        return _error(e.status, e.message, e.headers)

    @app.exception_handler(RequestValidationError)
    async def invalid(_request: Request, e: RequestValidationError) -> JSONResponse:
        first = e.errors()[0] if e.errors() else {}
        where = ".".join(str(x) for x in first.get("loc", ()))
        return _error(422, f"{where}: {first.get('msg', 'invalid request')}")

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_request: Request, e: StarletteHTTPException) -> JSONResponse:
        return _error(e.status_code, str(e.detail), getattr(e, "headers", None))

    @app.exception_handler(Exception)
    async def crashed(_request: Request, e: Exception) -> JSONResponse:
        log.exception("internal error")
        return _error(500, f"internal error ({type(e).__name__}); the server's log has the details")

    async def read_images(request: Request) -> dict[str, np.ndarray]:
        length = request.headers.get("content-length")
        if length is None:
            raise RequestError(411, "send a Content-Length header (chunked uploads are not accepted)")
        if not length.isdigit():
            raise RequestError(400, f"Content-Length {length[:20]!r} is not a number")
        if int(length) > max_bytes:
            msg = f"the request is {int(length) / 2**20:.1f} MB; this server takes at most {cfg.max_request_mb:g} MB"
            raise RequestError(413, msg)
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype in NPZ_TYPES:
            body = await request.body()
            return await run_in_threadpool(decode_npz, body, specs, source="the request body")
        if ctype != "multipart/form-data":
            msg = (
                f"Content-Type {ctype or 'none'!r}: send multipart/form-data (the five images as files) "
                "or application/x-npz (one .npz)"
            )
            raise RequestError(415, msg)
        uploads: dict[str, bytes] = {}
        async with request.form(max_files=len(PICK_ROLES) + 1, max_fields=len(PICK_ROLES) + 1,
                                max_part_size=max_bytes) as form:
            for name, value in form.multi_items():
                if isinstance(value, str):
                    msg = f"form field {name[:40]!r} is text; send each image as a file"
                    raise RequestError(422, msg)
                if name in uploads:
                    raise RequestError(422, f"form field {name[:40]!r} is sent twice")
                uploads[name] = await value.read()
        if "npz" in uploads:
            if len(uploads) > 1:
                raise RequestError(422, "send either the five image files or one 'npz' file, not both")
            return await run_in_threadpool(decode_npz, uploads["npz"], specs, source="form field 'npz'")
        roles = {}
        for name in uploads:
            role = field_role(name)
            if role is None:
                fields = ", ".join(r.replace("/", "_") for r in PICK_ROLES)
                raise RequestError(422, f"unknown form field {name[:40]!r}; the image fields are {fields} (or npz)")
            roles[role] = name
        if missing := [r.replace("/", "_") for r in PICK_ROLES if r not in roles]:
            raise RequestError(422, f"the request lacks {', '.join(missing)}; send all five images")

        def decode_all() -> dict[str, np.ndarray]:
            return {r: decode_image(uploads[n], specs[r], source=f"form field {n!r}") for r, n in roles.items()}

        return await run_in_threadpool(decode_all)

    def run_pick(images: dict[str, np.ndarray], queued_at: float) -> tuple:
        started = time.perf_counter()
        result, scene = pipeline.pick(images)
        return result, scene, started - queued_at, time.perf_counter() - started

    @app.post(
        "/pick",
        summary="Find a part and a collision-free grasp in five images",
        openapi_extra=_PICK_BODY,
        dependencies=[Depends(require_token)],
        responses={
            400: {"description": "malformed upload"}, 401: {"description": "token missing or wrong"},
            411: {"description": "no Content-Length"}, 413: {"description": "request too large"},
            415: {"description": "not PNG, TIFF or .npz"},
            422: {"description": "wrong fields, sizes, bit depth, frame or pose format"},
            429: {"description": "queue full: retry after the Retry-After header's seconds"},
        },
    )
    async def pick(request: Request, frame: str | None = None, pose_format: str | None = None) -> JSONResponse:
        """The pick as ``result.json`` has it, plus ``id``, ``frame``, ``pose_format`` and ``server_timings``.

        ``frame``: ``base`` (the robot's, when the bundle has a hand-eye calibration), ``world`` (bin floor
        z = 0, z up, mm) or ``camera``; ``pose_format``: ``vectors`` (position, approach and closing),
        ``matrix``, ``quaternion`` (xyzw), ``rotvec`` or ``euler-zyx``. The grasp's ``pose`` is the tool
        centre point's in them; unset, the server's ``robot.frame`` and ``robot.pose_format``.
        """
        cell.check(frame, pose_format)  # refuse a frame or format this cell cannot give before any work
        t_read = time.perf_counter()
        images = await read_images(request)
        t_decoded = time.perf_counter()
        try:
            fut = pool.submit(run_pick, images, t_decoded)
        except QueueFull as e:
            msg = f"all {cfg.workers} workers are busy, {cfg.queue_size} picks waiting; retry in {e.retry_after} s"
            raise RequestError(429, msg, headers={"Retry-After": str(e.retry_after)}) from None
        try:
            result, scene, waited, ran = await asyncio.wrap_future(fut)
        except BinpickError as e:
            raise RequestError(422, f"the pipeline refused the images: {e}") from None
        pick_id = new_id()
        answer = cell.express(result.to_dict(), frame=frame, pose_format=pose_format)
        answer = {"id": pick_id, **answer}
        answer["server_timings"] = {
            "read_decode_s": t_decoded - t_read, "queue_wait_s": waited, "pipeline_s": ran,
            "total_s": time.perf_counter() - request.state.t0,
        }
        await run_in_threadpool(store.put, pick_id, answer, result=result, scene=scene)
        metrics.pick(latency=time.perf_counter() - request.state.t0, pipeline=ran, queue_wait=waited,
                     ok=bool(result.ok), reason=result.reason)
        return JSONResponse(answer, headers={"Location": f"/picks/{pick_id}"})

    @app.get("/picks/{pick_id}", summary="A pick's answer again", dependencies=[Depends(require_token)])
    async def get_pick(pick_id: str) -> JSONResponse:
        return JSONResponse(store.get(pick_id).answer)

    @app.get(
        "/picks/{pick_id}/report", summary="A pick's HTML report, made now", response_class=HTMLResponse,
        dependencies=[Depends(require_token)],
    )
    async def get_report(pick_id: str) -> HTMLResponse:
        item = store.get(pick_id)
        if item.result is None:
            msg = (
                f"pick {pick_id}'s maps are no longer kept (this server keeps the last {cfg.keep}); "
                f"GET /picks/{pick_id} gives its result"
            )
            raise RequestError(410, msg)
        try:
            fut = reports.submit(_render_report, item.result, item.scene)
        except QueueFull as e:
            msg = "the server is making other reports; retry"
            raise RequestError(429, msg, headers={"Retry-After": str(e.retry_after)}) from None
        return HTMLResponse(await asyncio.wrap_future(fut))

    @app.get("/health", summary="Whether the service is up, and what it serves")
    async def health() -> dict:
        return {
            "status": "ok",
            "version": __version__,
            "bundle": pipeline.bundle.name if pipeline.bundle is not None else None,
            "model": pipeline.model_spec(),
            "images": {r: {"width": s.width, "height": s.height, "dtype": s.dtype} for r, s in specs.items()},
            "frames": list(cell.frames),
            "pose_formats": list(POSE_FORMATS),
            "workers": cfg.workers,
            "queue": {"waiting": pool.waiting, "running": pool.running, "capacity": cfg.queue_size},
            "warm_seconds": pipeline.warm_seconds if np.isfinite(pipeline.warm_seconds) else None,
            "auth": cfg.token is not None,
        }

    @app.get("/metrics", summary="Prometheus metrics", response_class=PlainTextResponse,
             dependencies=[Depends(require_token)])
    async def get_metrics() -> Response:
        text = metrics.render(waiting=pool.waiting, running=pool.running, workers=cfg.workers,
                              queue_size=cfg.queue_size)
        return Response(text, media_type="text/plain; version=0.0.4; charset=utf-8")

    return app


def _render_report(result: object, scene: object) -> str:
    from binpick.report.html import write_report

    with tempfile.TemporaryDirectory(prefix="binpick-report-") as tmp:
        return write_report(result, tmp, scene=scene).read_text(encoding="utf-8")
