"""The FastAPI service: checkpoint inference and the reports dashboard.

``POST /predict`` takes the deployable inputs only — one image per view and history frame
(multipart parts named ``<view>_<h>``, h = 0 the oldest, or JSON with base64 images), ego
state, RoadOption command and target point — builds them with the training input builder
and answers the waypoints in the ego frame (x forward, y left, metres), plus slots,
selected slots and their futures for student-interface models.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import threading
from pathlib import Path
from typing import Annotated

import swagger_ui_bundle
import torch
from fastapi import FastAPI, HTTPException, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from datamodules.constants import CLASSES, HISTORY_STRIDE, NUM_COMMANDS, WAYPOINT_STEP_S
from datamodules.lmdrive.conventions import RoadOption
from datamodules.samples import InputError, build_inputs, decode_image
from lit_modules.checkpoint import load_module
from lit_modules.config import ConfigError

TOKEN_ENV = "RU_SIDECAR_API_TOKEN"
DEFAULT_MAX_BODY = 32 * 1024 * 1024


class Ego(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    speed: float = Field(description="m/s")
    accel: float = Field(description="longitudinal acceleration, m/s²")
    yaw_rate: float = Field(description="rad/s, counter-clockwise positive")


class PredictRequest(BaseModel):
    """JSON form of the inputs; images are base64 JPEG/PNG, oldest history frame first."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    images: dict[str, list[str]] = Field(description="view name -> base64 images, oldest first")
    ego: Ego
    command: Annotated[int, Field(ge=1, le=NUM_COMMANDS, description="RoadOption 1..6")]
    target_point: Annotated[
        list[float], Field(min_length=2, max_length=2, description="[x, y] in the ego frame, m")
    ]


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
                    raise _BodyTooLarge
            return message

        try:
            return await self.app(scope, limited, send)
        except _BodyTooLarge:
            return await _too_large(send, self.limit)


class _BodyTooLarge(Exception):
    pass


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


def _unprocessable(field: str, message: str) -> HTTPException:
    return HTTPException(status_code=422, detail=[{"loc": ["body", field], "msg": message}])


class Predictor:
    """The loaded model and its input contract; thread-safe inference."""

    def __init__(self, checkpoint: Path):
        self.module, self.entry = load_module(checkpoint)
        cfg = self.module.cfg
        if not cfg.deployable:
            raise ConfigError(
                f"{checkpoint} holds {cfg.config_id!r} ({cfg.interface}), which is not deployable"
            )
        self.cfg = cfg
        self.checkpoint = Path(checkpoint)
        run = self.module.run_config
        import yaml

        data = (yaml.safe_load(run) if isinstance(run, str) else run or {}).get("data", {})
        self.views = tuple(data.get("views", ("front", "left", "right", "rear")))
        self.history = cfg.encoder.history
        self.image_size = tuple(cfg.encoder.image_size)
        self.lock = threading.Lock()

    def describe(self) -> dict:
        return {
            "config_id": self.cfg.config_id,
            "interface": self.cfg.interface,
            "checkpoint": self.checkpoint.name,
            "inputs": {
                "views": list(self.views),
                "history": self.history,
                "history_stride_frames": HISTORY_STRIDE,
                "image_size": list(self.image_size),
                "commands": {o.name: int(o) for o in RoadOption if o is not RoadOption.VOID},
            },
            "outputs": {
                "waypoints": self.cfg.horizon,
                "waypoint_spacing_s": WAYPOINT_STEP_S,
                "frame": "ego: x forward, y left, metres",
            },
            "provenance": self.entry.get("provenance", {}),
        }

    def predict(self, images, ego, command, target_point) -> dict:
        # Building (torch resizes) and the forward share one lock: on a CPU server, requests
        # taking turns beat requests fighting over the same cores.
        with self.lock, torch.inference_mode():
            inputs = build_inputs(
                images, ego, command, target_point, self.image_size, self.history, self.views
            )
            out = self.module({"inputs": {k: v.unsqueeze(0) for k, v in inputs.items()}})
        result = {
            "waypoints": out["waypoints"][0].tolist(),
            "model": self.cfg.interface,
            "config_id": self.cfg.config_id,
        }
        if self.cfg.capabilities.has_slots:
            s = out["slots"]
            result["slots"] = [
                {
                    "centre": s["centre"][0, i].tolist(),
                    "class": CLASSES[int(s["class"][0, i].argmax())],
                    "objectness": float(torch.sigmoid(s["objectness"][0, i])),
                }
                for i in range(s["centre"].shape[1])
            ]
            result["selected"] = [
                {
                    "slot": int(slot),
                    "score": float(out["scores"][0, slot]),
                    "future": out["futures"][0, k, :, :2].tolist(),
                }
                for k, slot in enumerate(out["selected"][0].tolist())
            ]
        return result


def _finite(value, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _unprocessable(field, f"expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise _unprocessable(field, "numbers must be finite")
    return v


def _command(value) -> int:
    try:
        cmd = int(str(value))
    except ValueError:
        raise _unprocessable(
            "command", f"expected a RoadOption 1..{NUM_COMMANDS}, got {value!r}"
        ) from None
    if not 1 <= cmd <= NUM_COMMANDS:
        raise _unprocessable(
            "command", f"unknown command {cmd}: expected a RoadOption 1..{NUM_COMMANDS}"
        )
    return cmd


def _decode_all(blobs: dict[str, list[bytes]], predictor: Predictor) -> list[list]:
    missing = [v for v in predictor.views if v not in blobs]
    extra = [v for v in blobs if v not in predictor.views]
    if missing or extra:
        raise _unprocessable(
            "images",
            f"expected views {list(predictor.views)}; missing {missing}, unexpected {extra}",
        )
    frames = []
    for h in range(predictor.history):
        frame = []
        for v in predictor.views:
            if len(blobs[v]) != predictor.history:
                raise _unprocessable(
                    f"images.{v}",
                    f"expected {predictor.history} images (oldest first), got {len(blobs[v])}",
                )
            frame.append(decode_image(blobs[v][h], field=f"images.{v}[{h}]"))
        frames.append(frame)
    return frames


def create_app(
    checkpoint: Path | str,
    reports: Path | str | None = None,
    max_body_bytes: int = DEFAULT_MAX_BODY,
) -> FastAPI:
    predictor = Predictor(Path(checkpoint))
    app = FastAPI(
        title="RU-sidecar",
        description="Camera-first waypoint prediction: POST /predict with multi-view RGB, ego state, command and target point.",
        version="0.1.0",
        docs_url=None,
        redoc_url=None,
    )
    # The bundled Swagger UI (4.x) renders OpenAPI 3.0 documents.
    app.openapi_version = "3.0.3"
    # The interactive docs with Swagger UI's assets served from the package, not a CDN.
    app.mount(
        "/docs-assets", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="docs-assets"
    )

    @app.get("/docs", include_in_schema=False)
    def docs():
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="RU-sidecar API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js",
            swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/docs-assets/favicon-32x32.png",
        )

    app.state.predictor = predictor

    @app.exception_handler(InputError)
    async def _input_error(_request, exc: InputError):
        return JSONResponse(
            status_code=422, content={"detail": [{"loc": ["body", exc.field], "msg": str(exc)}]}
        )

    def _authorize(request: Request) -> None:
        token = os.environ.get(TOKEN_ENV)
        if token and request.headers.get("authorization") != f"Bearer {token}":
            raise HTTPException(
                status_code=401,
                detail="missing or wrong bearer token",
                headers={"WWW-Authenticate": "Bearer"},
            )

    @app.get("/healthz")
    def healthz() -> dict:
        return {"status": "ok", "model": predictor.cfg.config_id}

    @app.get("/models")
    def models() -> dict:
        return {"models": [predictor.describe()]}

    @app.post(
        "/predict",
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "application/json": {"schema": PredictRequest.model_json_schema()},
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "description": "file parts <view>_<h> (h = 0 oldest); fields speed, accel, yaw_rate, command, target_x, target_y",
                        }
                    },
                },
            }
        },
    )
    async def predict(request: Request) -> dict:
        _authorize(request)
        kind = request.headers.get("content-type", "")
        if kind.startswith("multipart/form-data"):
            try:
                form = await request.form(max_files=64, max_fields=64)
            except Exception as exc:  # malformed multipart bodies raise parser-specific errors
                raise _unprocessable(
                    "body", f"malformed multipart body ({exc.__class__.__name__})"
                ) from None
            blobs: dict[str, list[bytes]] = {}
            for key, value in form.multi_items():
                if hasattr(value, "read"):
                    view, _, h = key.rpartition("_")
                    if not view or not h.isdigit():
                        raise _unprocessable(key, "image parts are named <view>_<h>, e.g. front_0")
                    blobs.setdefault(view, []).append((int(h), await value.read()))
            ordered = {v: [b for _, b in sorted(parts)] for v, parts in blobs.items()}
            for field in ("speed", "accel", "yaw_rate", "command", "target_x", "target_y"):
                if field not in form:
                    raise _unprocessable(field, "field required")
            ego = [_finite(form[f], f) for f in ("speed", "accel", "yaw_rate")]
            command = _command(form["command"])
            target = [_finite(form["target_x"], "target_x"), _finite(form["target_y"], "target_y")]
        elif kind.startswith("application/json"):
            try:
                body = PredictRequest.model_validate_json(await request.body())
            except ValidationError as exc:
                detail = [
                    {"loc": ["body", *map(str, e["loc"])], "msg": e["msg"]} for e in exc.errors()
                ]
                raise HTTPException(status_code=422, detail=detail) from None
            ordered = {}
            for view, items in body.images.items():
                try:
                    ordered[view] = [base64.b64decode(s, validate=True) for s in items]
                except (binascii.Error, ValueError):
                    raise _unprocessable(f"images.{view}", "not valid base64") from None
            ego = [body.ego.speed, body.ego.accel, body.ego.yaw_rate]
            command, target = body.command, body.target_point
        else:
            raise HTTPException(
                status_code=415, detail="send application/json or multipart/form-data"
            )
        frames = _decode_all(ordered, predictor)
        return predictor.predict(frames, ego, command, target)

    if reports is not None:
        reports = Path(reports)
        if not (reports / "index.html").exists():
            raise ConfigError(f"{reports} has no index.html: build it with python -m reports build")
        app.mount("/reports", StaticFiles(directory=str(reports), html=True), name="reports")

        @app.get("/", include_in_schema=False)
        def root():
            return RedirectResponse("/reports/")

    app.add_middleware(SizeLimit, limit=max_body_bytes)
    return app
