"""The service's OpenAPI 3.0 document: every body a schema in ``components/schemas``, the
multipart form field by field, a valid example request, every status code an endpoint
answers with its body schema.

FastAPI writes pydantic's JSON Schema (2020-12) into the document; the bundled Swagger UI
and OpenAPI 3.0 validators need 3.0 schemas, so nullable unions, ``const`` and numeric
exclusive bounds are rewritten in 3.0's terms.
"""

from __future__ import annotations

import base64
import io

from fastapi.openapi.utils import get_openapi

from app.inputs import EGO_FIELDS
from app.schemas import (
    ERRORS,
    MAX_TARGET_M,
    Ego,
    MessageErrorBody,
    PredictRequest,
    ValidationErrorBody,
)
from datamodules.constants import NUM_COMMANDS

OPENAPI_VERSION = "3.0.3"
REF = "#/components/schemas/{model}"
INFERENCE = ("/predict", "/compare")
# Every status each path answers beyond 200, exactly (the document states no other):
# /healthz is open to probes; a token and the origin rule guard the rest.
INFERENCE_ERRORS = (401, 403, 404, 413, 415, 422, 503)
ERROR_CODES = {
    "/healthz": (),
    "/models": (401, 403, 422),
    "/predict": INFERENCE_ERRORS,
    "/compare": INFERENCE_ERRORS,
    "/samples": (401, 403, 404, 422),
    "/samples/{route}/{frame}": (401, 403, 404, 422),
}


def example_image(width: int = 32, height: int = 24) -> str:
    """A small grey JPEG, base64: any size passes the input builder."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (width, height), (120, 120, 120)).save(buf, format="JPEG")
    return base64.b64encode(buf.getvalue()).decode()


IMAGE_FORMAT = "image-base64"  # a JPEG or PNG file, base64 (a format of this document's own)


def images_schema(views: tuple[str, ...], history: int) -> dict:
    """The ``images`` object a served model's contract asks for: exactly its views, each
    with its history of base64 JPEG or PNG images, oldest first."""
    frames = {
        "type": "array",
        "minItems": history,
        "maxItems": history,
        "items": {"type": "string", "format": IMAGE_FORMAT},
        "description": "oldest first; base64 JPEG or PNG, each up to the server's "
        "--max-pixels (default 3840x2160)",
    }
    return {
        "type": "object",
        "properties": {v: frames for v in views},
        "required": list(views),
        "additionalProperties": False,
        "description": "view name -> its history of images",
    }


def example_request(views: tuple[str, ...], history: int) -> dict:
    image = example_image()
    return {
        "images": {v: [image] * history for v in views},
        "ego": {"speed": 5.0, "accel": 0.0, "yaw_rate": 0.0},
        "command": 4,
        "target_point": [20.0, 0.0],
    }


def multipart_schema(views: tuple[str, ...], history: int) -> dict:
    props = {
        f"{v}_{h}": {
            "type": "string",
            "format": "binary",
            "description": f"{v} view, history frame {h} (0 = oldest): JPEG or PNG, any "
            "size up to the server's --max-pixels (default 3840x2160)",
        }
        for v in views
        for h in range(history)
    }
    ego = Ego.model_json_schema()["properties"]
    props |= {name: {k: v for k, v in ego[name].items() if k != "title"} for name in EGO_FIELDS}
    props |= {
        "command": {
            "type": "integer",
            "minimum": 1,
            "maximum": NUM_COMMANDS,
            "description": "RoadOption",
        },
        **{
            f"target_{c}": {
                "type": "number",
                "minimum": -MAX_TARGET_M,
                "maximum": MAX_TARGET_M,
                "description": f"route target {c}, ego frame, m",
            }
            for c in "xy"
        },
    }
    # Each field's value in the example request (a schema-valid form for generators).
    example = example_request(views, history)
    values = {**example["ego"], "command": example["command"]}
    values |= dict(zip(("target_x", "target_y"), example["target_point"], strict=True))
    for name, value in values.items():
        props[name]["example"] = value
    return {
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
    }


def to_openapi30(node):
    """Rewrite a JSON Schema (2020-12, as pydantic writes it) in OpenAPI 3.0's dialect."""
    if isinstance(node, list):
        return [to_openapi30(n) for n in node]
    if not isinstance(node, dict):
        return node
    node = {k: to_openapi30(v) for k, v in node.items()}
    for key in ("anyOf", "oneOf"):
        options = node.get(key)
        if options and any(o == {"type": "null"} for o in options):
            rest = [o for o in options if o != {"type": "null"}]
            node.pop(key)
            node = {**(rest[0] if len(rest) == 1 else {key: rest}), **node, "nullable": True}
    if "const" in node:
        node["enum"] = [node.pop("const")]
    for bound, flag in (("exclusiveMinimum", "minimum"), ("exclusiveMaximum", "maximum")):
        if isinstance(node.get(bound), int | float) and not isinstance(node[bound], bool):
            node[flag] = node.pop(bound)
            node[bound] = True
    if "examples" in node and isinstance(node["examples"], list):
        node["example"] = node.pop("examples")[0]
    return node


def _component(comps: dict, model) -> dict:
    schema = model.model_json_schema(ref_template=REF)
    comps.update(schema.pop("$defs", {}))
    comps[model.__name__] = schema
    return {"$ref": REF.format(model=model.__name__)}


def document(app, models) -> dict:
    if app.openapi_schema:
        return app.openapi_schema
    spec = get_openapi(
        title=app.title,
        version=app.version,
        description=app.description,
        routes=app.routes,
        openapi_version=OPENAPI_VERSION,
    )
    comps = spec.setdefault("components", {}).setdefault("schemas", {})
    request_ref = _component(comps, PredictRequest)
    error_refs = {m: _component(comps, m) for m in (ValidationErrorBody, MessageErrorBody)}
    first = models.workers[models.default].predictor
    comps["PredictRequest"]["properties"]["images"] = images_schema(first.views, first.history)
    body = {
        "required": True,
        "content": {
            "application/json": {
                "schema": request_ref,
                "example": example_request(first.views, first.history),
            },
            "multipart/form-data": {
                "schema": multipart_schema(first.views, first.history),
                "encoding": {
                    f"{v}_{h}": {"contentType": "image/jpeg, image/png"}
                    for v in first.views
                    for h in range(first.history)
                },
            },
        },
    }
    for path, item in spec["paths"].items():
        for op in item.values():
            responses = op.setdefault("responses", {})
            if path in INFERENCE:
                op["requestBody"] = body
            for code in [c for c in responses if c != "200"]:
                responses.pop(code)  # FastAPI's own 422 where no parameter can fail
            for code in ERROR_CODES[path]:
                model, text = ERRORS[code]
                responses[str(code)] = {
                    "description": text,
                    "content": {"application/json": {"schema": error_refs[model]}},
                }
    _links(spec)
    # FastAPI's own validation-error schemas are replaced by the service's.
    for name in ("HTTPValidationError", "ValidationError"):
        comps.pop(name, None)
    app.openapi_schema = to_openapi30(spec)
    return app.openapi_schema


def _links(spec: dict) -> None:
    """OpenAPI links between the operations a client chains: a listed test sample's id
    to its inputs, and those inputs (a ready body) to ``/predict`` and ``/compare``; so a
    stateful tester walks list → sample → prediction with real data."""
    paths = spec["paths"]
    op_id = {(p, m): op["operationId"] for p, item in paths.items() for m, op in item.items()}
    listing = paths["/samples"]["get"]["responses"]["200"]
    listing["links"] = {
        "SampleInputs": {
            "operationId": op_id[("/samples/{route}/{frame}", "get")],
            "parameters": {
                "route": "$response.body#/samples/0/route",
                "frame": "$response.body#/samples/0/frame",
            },
            "description": "the first listed sample's inputs",
        }
    }
    inputs = paths["/samples/{route}/{frame}"]["get"]["responses"]["200"]
    inputs["links"] = {
        name: {
            "operationId": op_id[(path, "post")],
            "requestBody": "$response.body",
            "description": f"the sample's inputs sent to {path}",
        }
        for name, path in (("Predict", "/predict"), ("Compare", "/compare"))
    }
