"""Reading a request's inputs: JSON (base64 images) or multipart (file parts
``<view>_<h>``), checked field by field; decoding happens later, in a worker thread."""

from __future__ import annotations

import base64
import binascii
import math
from dataclasses import dataclass

from fastapi import HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError

from app.schemas import MAX_TARGET_M, Ego, PredictRequest
from datamodules.constants import NUM_COMMANDS
from datamodules.samples import decode_image

EGO_FIELDS = ("speed", "accel", "yaw_rate")
FORM_FIELDS = (*EGO_FIELDS, "command", "target_x", "target_y")
# What the documentation promises and the decoder accepts (PIL format names).
IMAGE_FORMATS = ("JPEG", "PNG")
# Per image, checked from its header before decoding: 3840 x 2160, a 4K frame. A larger
# one is refused, not shrunk: a 160 KB PNG can claim 13000 x 13000 pixels (500 MB decoded).
DEFAULT_MAX_PIXELS = 3840 * 2160


class BodyTooLarge(Exception):
    """Raised by the size-limit middleware's ``receive``: answered 413 wherever it is read."""


@dataclass(frozen=True)
class RawInputs:
    """One request's inputs, images still encoded: ``blobs[view]`` oldest first."""

    blobs: dict[str, list[bytes]]
    ego: list[float]
    command: int
    target_point: list[float]


def unprocessable(field: str, message: str) -> HTTPException:
    return HTTPException(status_code=422, detail=[{"loc": ["body", field], "msg": message}])


def _finite(value, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise unprocessable(field, f"expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise unprocessable(field, "numbers must be finite")
    return v


def _command(value) -> int:
    try:
        cmd = int(str(value))
    except ValueError:
        raise unprocessable(
            "command", f"expected a RoadOption 1..{NUM_COMMANDS}, got {value!r}"
        ) from None
    if not 1 <= cmd <= NUM_COMMANDS:
        raise unprocessable(
            "command", f"unknown command {cmd}: expected a RoadOption 1..{NUM_COMMANDS}"
        )
    return cmd


async def read_inputs(request: Request) -> RawInputs:
    kind = request.headers.get("content-type", "")
    if kind.startswith("multipart/form-data"):
        return await _multipart(request)
    if kind.startswith("application/json"):
        # Parsing and base64 of a body of megabytes would hold the event loop.
        return await run_in_threadpool(_json, await request.body())
    raise HTTPException(status_code=415, detail="send application/json or multipart/form-data")


async def _multipart(request: Request) -> RawInputs:
    try:
        form = await request.form(max_files=64, max_fields=64)
    except BodyTooLarge:
        raise
    except Exception as exc:  # malformed multipart bodies raise parser-specific errors
        raise unprocessable(
            "body", f"malformed multipart body ({exc.__class__.__name__})"
        ) from None
    parts: dict[str, dict[int, bytes]] = {}
    for key, value in form.multi_items():
        if not hasattr(value, "read"):
            if key not in FORM_FIELDS:
                raise unprocessable(key, f"unknown field; the form fields are {list(FORM_FIELDS)}")
            if len(form.getlist(key)) > 1:
                raise unprocessable(key, "sent more than once")
            continue
        view, _, h = key.rpartition("_")
        if not view or not h.isdigit() or h != str(int(h)):
            raise unprocessable(key, "image parts are named <view>_<frame>, e.g. front_0")
        if int(h) in parts.setdefault(view, {}):
            raise unprocessable(key, "sent more than once")
        parts[view][int(h)] = await value.read()
    for view, frames in parts.items():
        if sorted(frames) != list(range(len(frames))):
            raise unprocessable(
                f"{view}_*",
                f"frames are numbered 0..{len(frames) - 1} (oldest first), got {sorted(frames)}",
            )
    for name in FORM_FIELDS:
        if name not in form:
            raise unprocessable(name, "field required")
        if hasattr(form[name], "read"):
            raise unprocessable(name, "expected a form field, got a file")
    ego = [_finite(form[f], f) for f in EGO_FIELDS]
    target = [_finite(form["target_x"], "target_x"), _finite(form["target_y"], "target_y")]
    _bounded(ego, target)
    return RawInputs(
        {v: [frames[h] for h in range(len(frames))] for v, frames in parts.items()},
        ego,
        _command(form["command"]),
        target,
    )


def _bounded(ego: list[float], target: list[float]) -> None:
    """The form's numbers within the JSON body's bounds (the ego's by the same model)."""
    try:
        Ego.model_validate(dict(zip(EGO_FIELDS, ego, strict=True)))
    except ValidationError as exc:
        e = exc.errors()[0]
        raise unprocessable(str(e["loc"][0]), e["msg"]) from None
    for name, v in zip(("target_x", "target_y"), target, strict=True):
        if abs(v) > MAX_TARGET_M:
            raise unprocessable(name, f"must lie within ±{MAX_TARGET_M:g} m, got {v:g}")


def _json(body: bytes) -> RawInputs:
    try:
        req = PredictRequest.model_validate_json(body)
    except ValidationError as exc:
        detail = [{"loc": ["body", *map(str, e["loc"])], "msg": e["msg"]} for e in exc.errors()]
        raise HTTPException(status_code=422, detail=detail) from None
    blobs = {}
    for view, items in req.images.items():
        try:
            blobs[view] = [base64.b64decode(s, validate=True) for s in items]
        except (binascii.Error, ValueError):
            raise unprocessable(f"images.{view}", "not valid base64") from None
    ego = [req.ego.speed, req.ego.accel, req.ego.yaw_rate]
    return RawInputs(blobs, ego, req.command, list(req.target_point))


def decode_frames(
    raw: RawInputs, views: tuple[str, ...], history: int, max_pixels: int = DEFAULT_MAX_PIXELS
) -> list[list]:
    """The images ``[history][view]`` a model's contract asks for, decoded (PIL): JPEG or
    PNG only, each at most ``max_pixels``."""
    missing = [v for v in views if v not in raw.blobs]
    extra = [v for v in raw.blobs if v not in views]
    if missing or extra:
        raise unprocessable(
            "images", f"expected views {list(views)}; missing {missing}, unexpected {extra}"
        )
    for v in views:
        if len(raw.blobs[v]) != history:
            raise unprocessable(
                f"images.{v}", f"expected {history} images (oldest first), got {len(raw.blobs[v])}"
            )
    return [
        [
            decode_image(raw.blobs[v][h], f"images.{v}[{h}]", max_pixels, IMAGE_FORMATS)
            for v in views
        ]
        for h in range(history)
    ]
