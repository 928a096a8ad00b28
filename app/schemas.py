"""The API's request and response bodies, declared once; the OpenAPI document is built
from them (``components/schemas``), so clients and validators see every field."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from datamodules.constants import NUM_COMMANDS

# The bounds every number of a request must keep (past them no road vehicle drives; they
# keep a schema-valid body from carrying 1e271 into the model), stated in the OpenAPI
# document through the same fields.
MAX_SPEED_MPS = 60.0
MAX_ACCEL_MPS2 = 20.0
MAX_YAW_RATE = 5.0  # rad/s
MAX_TARGET_M = 500.0
# Strict: booleans and numeric strings are not numbers; integers are numbers.
STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class Ego(BaseModel):
    model_config = STRICT
    speed: float = Field(ge=0.0, le=MAX_SPEED_MPS, description="m/s")
    accel: float = Field(
        ge=-MAX_ACCEL_MPS2, le=MAX_ACCEL_MPS2, description="longitudinal acceleration, m/s²"
    )
    yaw_rate: float = Field(
        ge=-MAX_YAW_RATE, le=MAX_YAW_RATE, description="rad/s, counter-clockwise positive"
    )


Target = Annotated[float, Field(ge=-MAX_TARGET_M, le=MAX_TARGET_M)]


class PredictRequest(BaseModel):
    """JSON form of the inputs; images are base64 JPEG/PNG, oldest history frame first."""

    model_config = STRICT
    images: dict[str, list[str]] = Field(
        description="view name -> base64 JPEG or PNG images, oldest first, each up to the server's --max-pixels (default 3840x2160)"
    )
    ego: Ego
    command: Annotated[
        int,
        Field(
            ge=1,
            le=NUM_COMMANDS,
            description="RoadOption: 1 LEFT, 2 RIGHT, 3 STRAIGHT, 4 LANEFOLLOW, 5/6 lane changes",
        ),
    ]
    target_point: Annotated[
        list[Target],
        Field(min_length=2, max_length=2, description="[x, y] route target, ego frame, m"),
    ]


class Slot(BaseModel):
    centre: list[float] = Field(description="[x, y] ego frame, m")
    class_: str = Field(alias="class", description="vehicle, pedestrian or cyclist")
    objectness: float

    model_config = ConfigDict(populate_by_name=True)


class SelectedActor(BaseModel):
    slot: int = Field(description="index into slots")
    score: float = Field(description="the selector's score")
    future: list[list[float]] = Field(description="T_a predicted positions [x, y], 0.5 s apart")


class PredictResponse(BaseModel):
    waypoints: list[list[float]] = Field(
        description="T = 6 positions [x, y], ego frame, 0.5 s apart"
    )
    model: str = Field(description="the model interface")
    config_id: str = Field(description="the ladder row")
    slots: list[Slot] | None = Field(default=None, description="student-interface models only")
    selected: list[SelectedActor] | None = Field(
        default=None, description="the model's own top-K slots (student-interface models only)"
    )


class CompareResponse(BaseModel):
    predictions: dict[str, PredictResponse] = Field(description="config id -> its answer")


class InputContract(BaseModel):
    views: list[str]
    history: int
    history_stride_frames: int
    image_size: list[int] = Field(description="[width, height] each view is resized to")
    commands: dict[str, int]


class OutputContract(BaseModel):
    waypoints: int
    waypoint_spacing_s: float
    frame: str


class ModelInfo(BaseModel):
    config_id: str
    interface: str
    checkpoint: str
    inputs: InputContract
    outputs: OutputContract
    provenance: dict


class ModelsResponse(BaseModel):
    models: list[ModelInfo]


class Health(BaseModel):
    status: str
    models: list[str]
    queued: dict[str, int] = Field(description="requests waiting for each model's forward")


class ErrorItem(BaseModel):
    loc: list[str | int] = Field(description="where the problem is, e.g. ['body', 'images.front']")
    msg: str


class ValidationErrorBody(BaseModel):
    detail: list[ErrorItem]


class MessageErrorBody(BaseModel):
    detail: str


class TestSample(BaseModel):
    sample_id: str = Field(description="<route>/<frame>: GET /samples/{route}/{frame}")
    route: str = Field(description="the route folder")
    frame: int = Field(description="the frame index in the route")
    fde: float | None = None


class TestSamples(BaseModel):
    samples: list[TestSample]


ERRORS = {
    401: (MessageErrorBody, "missing or wrong bearer token (when RU_SIDECAR_API_TOKEN is set)"),
    404: (MessageErrorBody, "unknown model or sample"),
    413: (MessageErrorBody, "request body over --max-body-mb"),
    415: (MessageErrorBody, "neither application/json nor multipart/form-data"),
    403: (MessageErrorBody, "a cross-origin request from an origin not allowed (--cors-origin)"),
    422: (ValidationErrorBody, "an input that cannot be built; loc names the field"),
    503: (
        MessageErrorBody,
        "the model's queue is full (--max-queue) or the request timed out "
        "(--request-timeout-s); retry after the Retry-After header's seconds",
    ),
}
