"""The FastAPI service: inference for one or several checkpoints, and the reports dashboard.

``POST /predict?model=<config_id>`` takes the deployable inputs only — one image per view
and history frame (multipart parts ``<view>_<h>``, h = 0 the oldest, or JSON with base64
images), ego state, RoadOption command and target point — builds them with the training
input builder and answers the waypoints in the ego frame (x forward, y left, metres), plus
slots, selected slots and their futures for student-interface models. ``POST /compare``
runs the same inputs through several models. Decoding runs in a thread pool and every
model's forward in its own worker thread (micro-batched), so the event loop stays free.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import os
from importlib import metadata
from pathlib import Path
from urllib.parse import urlsplit

import swagger_ui_bundle
from fastapi import APIRouter, Depends, FastAPI, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from app.inference import Batching, BatchWorker, Predictor
from app.inputs import DEFAULT_MAX_PIXELS, BodyTooLarge, RawInputs, decode_frames, read_inputs
from app.openapi import document
from app.samples import ROUTE_PATTERN, TestSampleSource
from app.schemas import (
    CompareResponse,
    Health,
    ModelsResponse,
    PredictRequest,
    PredictResponse,
    TestSamples,
)
from datamodules.samples import InputError
from lit_modules.config import ConfigError

TOKEN_ENV = "RU_SIDECAR_API_TOKEN"
DEFAULT_MAX_BODY = 32 * 1024 * 1024
STATIC = Path(__file__).resolve().parent / "static"
TEMPLATES = Path(__file__).resolve().parent / "templates"


class SizeLimit:
    """ASGI middleware: bodies over ``limit`` bytes get 413, whether or not they declare a length."""

    def __init__(self, app, limit: int):
        self.app, self.limit = app, limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            return await _too_large(send, self.limit)
        seen = 0

        async def limited():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise BodyTooLarge
            return message

        try:
            return await self.app(scope, limited, send)
        except BodyTooLarge:
            return await _too_large(send, self.limit)


async def _too_large(send, limit: int) -> None:
    body = json.dumps(
        {"detail": f"request body exceeds the {limit} byte limit (set --max-body-mb)"}
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [(b"content-type", b"application/json")],
        }
    )
    await send({"type": "http.response.body", "body": body})


def checkpoints_in(paths: list[Path | str]) -> list[Path]:
    """Checkpoint files, a ladder's folder expanded to its runs' ``best.ckpt`` files."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("**/checkpoints/best.ckpt"))
            if not found:
                raise ConfigError(f"{p} holds no */checkpoints/best.ckpt to serve")
            out += found
        else:
            out.append(p)
    return out


class Models:
    """The served predictors, each with its inference worker, by config id."""

    def __init__(
        self, checkpoints: list[Path], batching: Batching, max_pixels: int = DEFAULT_MAX_PIXELS
    ):
        self.max_pixels = max_pixels
        self.workers: dict[str, BatchWorker] = {}
        for ckpt in checkpoints:
            predictor = Predictor(ckpt)
            if predictor.name in self.workers:
                continue  # several seeds of one row: the first is served
            self.workers[predictor.name] = BatchWorker(predictor, batching)
        if not self.workers:
            raise ConfigError("no checkpoint to serve: pass --checkpoint")
        self.default = next(iter(self.workers))

    def get(self, name: str | None) -> BatchWorker:
        name = name or self.default
        if name not in self.workers:
            raise HTTPException(
                status_code=404, detail=f"unknown model {name!r}; served: {', '.join(self.workers)}"
            )
        return self.workers[name]

    async def answer(self, worker: BatchWorker, raw: RawInputs) -> dict:
        """Admit, decode and build in a worker thread, then wait for the model's worker;
        503 with ``Retry-After`` when the queue is full or the answer takes too long."""
        if not worker.admit():
            raise HTTPException(
                status_code=503,
                detail=f"{worker.predictor.name}: {worker.batching.max_queue} requests are "
                "already queued (--max-queue); retry later",
                headers={"Retry-After": str(worker.retry_after_s())},
            )
        timeout = worker.batching.timeout_s
        try:
            return await asyncio.wait_for(self._answer(worker, raw), timeout)
        except TimeoutError:
            raise HTTPException(
                status_code=503,
                detail=f"{worker.predictor.name}: no answer within {timeout:g} s "
                "(--request-timeout-s); retry later",
                headers={"Retry-After": str(worker.retry_after_s())},
            ) from None

    async def _answer(self, worker: BatchWorker, raw: RawInputs) -> dict:
        p = worker.predictor
        try:
            inputs = await run_in_threadpool(
                lambda: p.build(
                    decode_frames(raw, p.views, p.history, self.max_pixels),
                    raw.ego,
                    raw.command,
                    raw.target_point,
                )
            )
        except BaseException:
            worker.preparing(-1)
            raise
        return await asyncio.wrap_future(worker.submit(inputs))

    def close(self) -> None:
        for w in self.workers.values():
            w.close()


def create_app(
    checkpoints: Path | str | list[Path | str],
    reports: Path | str | None = None,
    max_body_bytes: int = DEFAULT_MAX_BODY,
    batching: Batching = Batching(),  # noqa: B008 - frozen dataclass default
    max_pixels: int = DEFAULT_MAX_PIXELS,
    cors_origins: tuple[str, ...] = (),
) -> FastAPI:
    paths = checkpoints if isinstance(checkpoints, list | tuple) else [checkpoints]
    models = Models(checkpoints_in(list(paths)), batching, max_pixels)
    samples = TestSampleSource(models)
    app = FastAPI(
        title="RU-sidecar",
        description="Camera-first waypoint prediction: POST /predict with multi-view RGB, ego "
        "state, command and target point; POST /compare for several models at once.",
        version=metadata.version("ru-sidecar"),  # the distribution's, from pyproject.toml
        docs_url=None,
        redoc_url=None,
    )
    app.state.models = models
    app.openapi = lambda: document(app, models)
    _docs(app)
    app.add_exception_handler(InputError, _input_error)
    app.include_router(inference_router(models))
    app.include_router(sample_router(samples))
    if reports is not None:
        _dashboard(app, Path(reports))
    _landing(app, models, reports is not None)
    app.add_middleware(SizeLimit, limit=max_body_bytes)
    app.add_middleware(TokenGuard)  # no body is read for an unauthorised request
    app.add_middleware(OriginGuard, allowed=tuple(cors_origins))
    if cors_origins:  # off by default: browsers then read nothing cross-origin
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(cors_origins),
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization", "Content-Type"],
        )
    return app


OPEN_PATHS = ("/healthz",)  # liveness probes carry no credentials


def only_query(*names: str):
    """A route dependency refusing query parameters other than ``names`` (422 naming the
    first): a misspelt ``?modle=`` would otherwise be ignored and the default model answer."""

    def check(request: Request) -> None:
        unknown = sorted(set(request.query_params) - set(names))
        if unknown:
            takes = ", ".join(names) or "none"
            raise HTTPException(
                status_code=422,
                detail=[
                    {
                        "loc": ["query", unknown[0]],
                        "msg": f"unknown query parameter {unknown[0]!r}; this endpoint takes: {takes}",
                    }
                ],
            )

    return [Depends(check)]


class OriginGuard:
    """ASGI middleware against cross-site requests: a browser sends a form POST to any
    site without asking (no CORS preflight), so a request whose ``Origin`` is neither the
    server's own nor one of ``allowed`` is refused (403) before it is read (``/healthz``,
    which reveals nothing, is open). Clients that are not browsers send no ``Origin``."""

    def __init__(self, app, allowed: tuple[str, ...] = ()):
        self.app, self.allowed = app, {o.rstrip("/") for o in allowed}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        origin = headers.get(b"origin", b"").decode("latin-1").rstrip("/")
        host = headers.get(b"host", b"").decode("latin-1")
        if (
            not origin
            or scope["path"] in OPEN_PATHS
            or origin in self.allowed
            or urlsplit(origin).netloc == host
        ):
            return await self.app(scope, receive, send)
        response = JSONResponse(
            {"detail": f"cross-origin request from {origin} refused; allow it with --cors-origin"},
            status_code=403,
        )
        return await response(scope, receive, send)


class TokenGuard:
    """ASGI middleware: with ``RU_SIDECAR_API_TOKEN`` set, every path but ``/healthz``
    (documents, samples, reports and static files included) needs ``Authorization:
    Bearer <token>``, compared in constant time."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        token = os.environ.get(TOKEN_ENV)
        if scope["type"] != "http" or not token or scope["path"] in OPEN_PATHS:
            return await self.app(scope, receive, send)
        sent = dict(scope.get("headers") or []).get(b"authorization", b"")
        if hmac.compare_digest(sent, f"Bearer {token}".encode()):
            return await self.app(scope, receive, send)
        response = JSONResponse(
            {"detail": "missing or wrong bearer token"},
            status_code=401,
            headers={"WWW-Authenticate": "Bearer"},
        )
        return await response(scope, receive, send)


async def _input_error(_request, exc: InputError):
    return JSONResponse(
        status_code=422, content={"detail": [{"loc": ["body", exc.field], "msg": str(exc)}]}
    )


def inference_router(models: Models) -> APIRouter:
    """Health, the models' contracts, ``/predict`` and ``/compare``."""
    router = APIRouter()

    @router.get("/healthz", response_model=Health)
    def healthz() -> dict:
        return {
            "status": "ok",
            "models": list(models.workers),
            "queued": {k: w.queued for k, w in models.workers.items()},
        }

    @router.get("/models", response_model=ModelsResponse, dependencies=only_query())
    def list_models() -> dict:
        return {"models": [w.predictor.describe() for w in models.workers.values()]}

    @router.post(
        "/predict",
        response_model=PredictResponse,
        response_model_exclude_none=True,
        dependencies=only_query("model"),
    )
    async def predict(
        request: Request,
        model: str | None = Query(
            None, description="config id of a served model (default: the first)"
        ),
    ) -> dict:
        worker = models.get(model)
        return await models.answer(worker, await read_inputs(request))

    @router.post(
        "/compare",
        response_model=CompareResponse,
        response_model_exclude_none=True,
        dependencies=only_query("models"),
    )
    async def compare(
        request: Request,
        models_: str | None = Query(
            None, alias="models", description="comma-separated config ids (default: every model)"
        ),
    ) -> dict:
        names = [n for n in (models_ or "").split(",") if n] or list(models.workers)
        workers = [models.get(n) for n in names]
        raw = await read_inputs(request)
        answers = await asyncio.gather(*(models.answer(w, raw) for w in workers))
        return {"predictions": dict(zip(names, answers, strict=True))}

    return router


def sample_router(samples: TestSampleSource) -> APIRouter:
    """The served models' test samples, and the comparison page that offers them."""
    router = APIRouter()

    @router.get("/samples", response_model=TestSamples, dependencies=only_query("model", "n"))
    def list_samples(
        model: str | None = Query(None, description="whose test split (default: the first model)"),
        n: int = Query(12, ge=1, le=200),
    ) -> dict:
        return {"samples": samples.list(model, n)}

    @router.get(
        "/samples/{route}/{frame}", response_model=PredictRequest, dependencies=only_query("model")
    )
    def sample_inputs(
        route: str = PathParam(pattern=ROUTE_PATTERN, description="the route folder"),
        frame: int = PathParam(ge=0, description="the frame index in the route"),
        model: str | None = None,
    ) -> dict:
        """A test sample's inputs as a /predict JSON body (its logged target in a header)."""
        body, target = samples.inputs(model, f"{route}/{frame:04d}")
        return JSONResponse(body, headers={"X-Target-Waypoints": json.dumps(target)})

    @router.get("/compare-ui", include_in_schema=False)
    def compare_ui():
        return FileResponse(STATIC / "compare.html", media_type="text/html")

    return router


def _docs(app: FastAPI) -> None:
    # The bundled Swagger UI (4.x) renders OpenAPI 3.0 documents; its assets come from the
    # package, never a CDN.
    app.mount(
        "/docs-assets", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="docs-assets"
    )
    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")

    @app.get("/docs", include_in_schema=False)
    def docs():
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="RU-sidecar API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js",
            swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/docs-assets/favicon-32x32.png",
        )


def _dashboard(app: FastAPI, reports: Path) -> None:
    if not (reports / "index.html").exists():
        raise ConfigError(f"{reports} has no index.html: build it with python -m reports build")
    app.mount("/reports", StaticFiles(directory=str(reports), html=True), name="reports")


def _landing(app: FastAPI, models: Models, reports: bool) -> None:
    """``GET /``: what is served and where to go (comparison, reports, API docs)."""
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape())
    page = env.get_template("landing.html").render(
        models=[w.predictor.describe() for w in models.workers.values()], reports=reports
    )

    @app.get("/", include_in_schema=False)
    def root():
        return HTMLResponse(page)
