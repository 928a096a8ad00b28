"""The service under load and at its seams: a valid, complete OpenAPI document checked by
schemathesis with every check (positive, negative and stateful), micro-batched answers equal to single ones, an event loop
that stays free while a forward runs, several models and their comparison, and a fuzz of
mutated valid requests."""

from __future__ import annotations

import base64
import copy
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.schemas import PredictRequest
from app.service import create_app
from tests.app.test_app import _jpeg, _multipart, _payload, _serving
from tests.support.schemathesis_hooks import register_images


@pytest.fixture(scope="module")
def two_models(ladder):
    _, out, rc = ladder
    assert rc == 0
    runs = out / "runs"
    return [runs / c / "seed0" / "checkpoints" / "best.ckpt" for c in ("ru_sidecar", "plain_wp")]


@pytest.fixture(scope="module")
def app(two_models):
    return create_app(two_models)


@pytest.fixture(scope="module")
def client(app):
    return TestClient(app)


def test_the_openapi_document_is_valid_and_complete(client):
    from openapi_spec_validator import validate

    spec = client.get("/openapi.json").json()
    validate(spec)
    assert spec["openapi"] == "3.0.3"
    text = json.dumps(spec["paths"])
    assert "$defs" not in text and "#/components/schemas/PredictRequest" in text
    schemas = spec["components"]["schemas"]
    assert {"PredictRequest", "Ego", "PredictResponse", "Slot", "SelectedActor"} <= set(schemas)
    for path in ("/predict", "/compare"):
        op = spec["paths"][path]["post"]
        assert {"200", "401", "404", "413", "415", "422"} <= set(op["responses"])
        form = op["requestBody"]["content"]["multipart/form-data"]["schema"]["properties"]
        assert {"front_0", "rear_1", "speed", "command", "target_y"} <= set(form)
    example = spec["paths"]["/predict"]["post"]["requestBody"]["content"]["application/json"][
        "example"
    ]
    PredictRequest.model_validate(example)
    assert client.post("/predict", json=example).status_code == 200


def test_schemathesis_finds_no_failure_of_any_check_positive_or_negative(app):
    import schemathesis
    from hypothesis import Phase
    from hypothesis.errors import Unsatisfiable

    register_images(media_types=True)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    failures, calls, unnegatable = [], [], []
    for mode in (schemathesis.GenerationMode.POSITIVE, schemathesis.GenerationMode.NEGATIVE):
        for result in schema.get_all_operations():
            operation = result.ok()

            @settings(
                max_examples=12,
                deadline=None,
                phases=[Phase.explicit, Phase.generate],
                suppress_health_check=list(HealthCheck),
            )
            @given(case=operation.as_strategy(generation_mode=mode))
            def check(case):
                calls.append((case.meta.generation.mode.value, case.operation.label))
                try:
                    case.call_and_validate()
                except Exception as exc:
                    failures.append(f"{calls[-1][0]} {case.operation.label}: {exc}"[:900])

            try:
                check()
            except Unsatisfiable:
                # An operation without parameters or body has no invalid input to send.
                assert mode == schemathesis.GenerationMode.NEGATIVE, operation.label
                unnegatable.append(operation.label)
    assert not failures, "\n".join(failures[:5])
    assert set(unnegatable) <= {"GET /healthz", "GET /models", "GET /", "GET /reports"}
    labels = {label for _, label in calls}
    assert {"POST /predict", "POST /compare", "GET /models", "GET /healthz"} <= labels
    assert {m for m, _ in calls} == {"positive", "negative"} and len(calls) >= 80


def test_schemathesis_stateful_phase_walks_samples_to_predictions(app):
    """Schemathesis's stateful phase over the document's links (a listed sample → its
    inputs → /predict and /compare with them), every check on every response: no failure,
    and the walk reaches real predictions."""
    import schemathesis
    from hypothesis import settings as hypothesis_settings

    register_images(media_types=True)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    seen = []

    class Walk(schema.as_state_machine()):
        def after_call(self, response, case):
            seen.append((case.operation.label, response.status_code))

    Walk.run(
        settings=hypothesis_settings(
            max_examples=12,
            stateful_step_count=4,
            deadline=None,
            suppress_health_check=list(HealthCheck),
        )
    )
    assert ("GET /samples/{route}/{frame}", 200) in seen, seen
    assert {("POST /predict", 200), ("POST /compare", 200)} & set(seen), seen


def test_schemathesis_run_passes_every_phase_with_every_check(app, tmp_path):
    """``schemathesis run --checks all`` against /openapi.json on a live server, as a user
    would run it: the examples, coverage, fuzzing and stateful phases, no failure and no
    error (the seed is printed by the tool). It runs in a temporary folder: the tool writes
    its crash cache (``.schemathesis/``) into its working directory, which must not be the
    checkout (that would mark every later record's revision ``+dirty``)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(sys.executable).with_name("schemathesis")
    env = {**os.environ, "SCHEMATHESIS_HOOKS": "tests.support.schemathesis_hooks"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    with _serving(app) as port:
        url = f"http://127.0.0.1:{port}/openapi.json"
        run = subprocess.run(
            [str(tool), "run", url, "--checks", "all", "--max-examples", "10", "--workers", "1"],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=600,
        )
    summary = run.stdout[run.stdout.rfind("SUMMARY") :]
    print(summary)
    assert run.returncode == 0, run.stdout[-4000:]
    for phase in ("Examples", "Coverage", "Fuzzing", "Stateful"):
        assert f"✅ {phase}" in summary, summary
    assert "No issues found" in summary


def _numbers(obj) -> list[float]:
    if isinstance(obj, dict):
        return [x for k in sorted(obj) for x in _numbers(obj[k])]
    if isinstance(obj, list):
        return [x for v in obj for x in _numbers(v)]
    return [obj] if isinstance(obj, float) else []


def _same(a: dict, b: dict) -> bool:
    """Equal answers: same structure and strings, every number within float rounding (a
    batched matrix product sums in another order than a single row's)."""
    if json.dumps(_skeleton(a)) != json.dumps(_skeleton(b)):
        return False
    return all(abs(x - y) <= 1e-5 for x, y in zip(_numbers(a), _numbers(b), strict=True))


def _skeleton(obj):
    if isinstance(obj, dict):
        return {k: _skeleton(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_skeleton(v) for v in obj]
    return 0.0 if isinstance(obj, float) else obj


def test_batched_answers_equal_single_answers(app, client):
    worker = app.state.models.workers["ru_sidecar"]
    payloads = [_payload() for _ in range(8)]
    for i, p in enumerate(payloads):
        p["ego"]["speed"] = 2.0 + i
        p["target_point"] = [10.0 + 3 * i, (-1) ** i * 2.0]
    singles = [client.post("/predict", json=p).json() for p in payloads]
    before = worker.batch_sizes.copy()
    with ThreadPoolExecutor(8) as pool:
        for _ in range(5):  # until at least one forward took several requests at once
            together = list(pool.map(lambda p: client.post("/predict", json=p).json(), payloads))
            assert all(_same(a, b) for a, b in zip(together, singles, strict=True))
            if max(worker.batch_sizes - before, default=1) > 1:
                break
    assert max(worker.batch_sizes - before) > 1


def test_health_answers_while_a_forward_runs(two_models):
    """A forward held open (it signals when it starts, then waits): /healthz answers within
    0.5 s while that forward is known to be running and still unfinished."""
    import httpx

    app = create_app(two_models[:1])
    predictor = app.state.models.workers["ru_sidecar"].predictor
    real = predictor.forward
    started, release, finished = threading.Event(), threading.Event(), threading.Event()

    def held(inputs):
        started.set()
        release.wait(timeout=30)
        try:
            return real(inputs)
        finally:
            finished.set()

    predictor.forward = held
    with _serving(app) as port:
        url = f"http://127.0.0.1:{port}"
        answer = {}
        call = threading.Thread(
            target=lambda: answer.update(
                r=httpx.post(f"{url}/predict", json=_payload(), timeout=60)
            )
        )
        call.start()
        try:
            assert started.wait(timeout=30), "the forward never started"
            t0 = time.perf_counter()
            health = httpx.get(f"{url}/healthz", timeout=5)
            took = time.perf_counter() - t0
            assert not finished.is_set(), "the forward ended before /healthz was answered"
            assert health.status_code == 200 and took < 0.5, took
        finally:
            release.set()
            call.join(timeout=60)
        assert finished.is_set() and answer["r"].status_code == 200


def test_every_documented_status_is_what_the_live_server_answers(two_models, monkeypatch):
    """For every operation of /openapi.json and every status it documents, a request made
    to provoke that status gets exactly it from a live server (so the document lists no
    status the server never answers); and each provocation an operation does not document
    gets one of the statuses it does (so the server answers none it leaves out)."""
    import httpx

    from app.inference import Batching
    from app.service import TOKEN_ENV

    limit = 400_000
    app = create_app(two_models, max_body_bytes=limit, batching=Batching(max_batch=1, max_queue=1))
    worker = app.state.models.workers["ru_sidecar"]
    real, gate = worker.predictor.forward, threading.Event()
    gate.set()

    def gated(inputs):
        gate.wait(timeout=30)
        return real(inputs)

    worker.predictor.forward = gated
    spec = TestClient(app).get("/openapi.json").json()
    with _serving(app) as port:
        url = f"http://127.0.0.1:{port}"
        sample = httpx.get(f"{url}/samples", params={"n": 1}).json()["samples"][0]["sample_id"]
        gets = {"/healthz": "/healthz", "/models": "/models", "/samples": "/samples"}
        one = "/samples/{route}/{frame}"
        gets[one] = f"/samples/{sample}"
        # What makes each GET fail: an unknown model or sample, a parameter out of range.
        missing = {one: "/samples/no_such_route/0000"}
        malformed = {"/samples": "/samples?n=0", one: "/samples/x/not-a-frame"}
        malformed["/models"] = "/models?modle=ru_sidecar"  # an unknown query parameter

        def call(path, method, *, query="", target=None, **kw):
            target = target or gets.get(path, path) + query
            if method == "get":
                kw.pop("json", None)
                return httpx.get(url + target, timeout=60, **kw)
            kw.setdefault("json", _payload())
            return httpx.post(url + target, timeout=60, **kw)

        def queue_full(path, method):
            gate.clear()  # one request held in ru_sidecar's forward fills its queue of 1
            with ThreadPoolExecutor(1) as pool:
                held = pool.submit(call, "/predict", "post")
                deadline = time.monotonic() + 20
                while worker._running + worker.queued < 1 and time.monotonic() < deadline:
                    time.sleep(0.01)
                r = call(path, method)
                gate.set()
                assert held.result().status_code == 200
            return r

        def unauthorised(path, method):
            monkeypatch.setenv(TOKEN_ENV, "s3cret")
            try:
                return call(path, method)
            finally:
                monkeypatch.delenv(TOKEN_ENV)

        provoke = {
            "200": lambda path, m: call(path, m),
            "401": unauthorised,
            "403": lambda path, m: call(path, m, headers={"Origin": "https://elsewhere.example"}),
            "404": lambda path, m: call(
                path,
                m,
                target=missing.get(path),
                query="?models=nope" if path == "/compare" else "?model=nope",
            ),
            "413": lambda path, m: call(path, m, content=b"{" + b" " * limit, json=None),
            "415": lambda path, m: call(path, m, content=b"hello", json=None),
            "422": lambda path, m: call(path, m, target=malformed.get(path), json={}),
            "503": queue_full,
        }
        seen = {}
        for path, item in spec["paths"].items():
            for method, op in item.items():
                for code in op["responses"]:
                    got = provoke[code](path, method)
                    seen[(method, path, code)] = got.status_code
                    assert got.status_code == int(code), (method, path, code, got.text[:300])
                # Every provocation the document does not list for this operation gets
                # some status it does list (or a plain 405/404 for a route that has none).
                for code, make in provoke.items():
                    if code in op["responses"] or code in ("413", "415", "503"):
                        continue
                    got = make(path, method).status_code
                    assert str(got) in op["responses"], (method, path, code, got)
    assert {c for (_, _, c) in seen} == set(provoke)
    assert len({(m, p) for m, p, _ in seen}) == 6  # every operation, 29 statuses in all


def _held(two_models, **batching):
    """A one-model client whose forwards wait until the returned event is set (the real
    forward then), with its worker."""
    from app.inference import Batching

    app = create_app(two_models[:1], batching=Batching(max_batch=1, **batching))
    worker = app.state.models.workers["ru_sidecar"]
    real, gate = worker.predictor.forward, threading.Event()

    def held(inputs):
        gate.wait(timeout=30)
        return real(inputs)

    worker.predictor.forward = held
    return TestClient(app), worker, gate


def test_a_full_queue_gets_503_with_retry_after_and_nothing_is_lost(two_models):
    client, worker, gate = _held(two_models, max_queue=2)
    with ThreadPoolExecutor(2) as pool:
        admitted = [pool.submit(client.post, "/predict", json=_payload()) for _ in range(2)]
        deadline = time.monotonic() + 20
        while worker._running + worker.queued < 2 and time.monotonic() < deadline:
            time.sleep(0.01)  # one in the (held) forward, one queued
        over = client.post("/predict", json=_payload())
        assert over.status_code == 503 and "--max-queue" in over.text
        assert int(over.headers["retry-after"]) >= 1
        assert client.get("/healthz").status_code == 200  # the server itself answers
        gate.set()
        assert [f.result().status_code for f in admitted] == [200, 200]
    assert client.post("/predict", json=_payload()).status_code == 200  # room again


def test_a_request_that_times_out_gets_503_and_its_queued_job_is_dropped(two_models):
    client, worker, gate = _held(two_models, timeout_s=2.0)
    with ThreadPoolExecutor(2) as pool:
        first = pool.submit(client.post, "/predict", json=_payload())  # held in the forward
        second = pool.submit(client.post, "/predict", json=_payload())  # queued behind it
        for f in (first, second):
            r = f.result()
            assert r.status_code == 503 and "--request-timeout-s" in r.text, r.text
            assert int(r.headers["retry-after"]) >= 1
    batches = worker.batch_sizes.total()
    gate.set()
    ok = client.post("/predict", json=_payload())
    assert ok.status_code == 200
    # The held forward finished and the fresh request ran; the timed-out queued job did not.
    assert worker.batch_sizes.total() == batches + 1


def test_several_models_and_their_comparison(client):
    models = client.get("/models").json()["models"]
    assert [m["config_id"] for m in models] == ["ru_sidecar", "plain_wp"]
    a = client.post("/predict", json=_payload()).json()
    b = client.post("/predict?model=plain_wp", json=_payload()).json()
    assert a["config_id"] == "ru_sidecar" and b["config_id"] == "plain_wp" and "slots" not in b
    r = client.post("/predict?model=nope", json=_payload())
    assert r.status_code == 404 and "plain_wp" in r.json()["detail"]
    both = client.post("/compare", json=_payload()).json()["predictions"]
    assert both["ru_sidecar"]["waypoints"] == a["waypoints"]
    assert both["plain_wp"]["waypoints"] == b["waypoints"]
    files, data = _multipart()
    one = client.post("/compare?models=plain_wp", files=files, data=data).json()["predictions"]
    assert list(one) == ["plain_wp"] and one["plain_wp"]["waypoints"] == b["waypoints"]


def test_test_samples_of_a_model_are_valid_requests(client):
    samples = client.get("/samples?n=3").json()["samples"]
    assert len(samples) == 3
    r = client.get(f"/samples/{samples[0]['sample_id']}")
    assert r.status_code == 200
    target = json.loads(r.headers["x-target-waypoints"])
    assert len(target) == 6
    assert client.post("/predict", json=r.json()).status_code == 200
    assert client.get("/samples/routes_x/0001").status_code == 404
    assert samples[0]["sample_id"] == f"{samples[0]['route']}/{samples[0]['frame']:04d}"
    assert client.get(f"/samples/{samples[0]['route']}/frame-one").status_code == 422


MUTATIONS = st.sampled_from(
    [
        ("image", "garbage"),
        ("image", "not-base64"),
        ("image", "png"),
        ("image", "tiny"),
        ("count", 0),
        ("count", 1),
        ("count", 3),
        ("number", float("nan")),
        ("number", float("inf")),
        ("number", 1e308),
        ("number", "fast"),
        ("number", None),
        ("command", 0),
        ("command", 7),
        ("command", -1),
        ("command", 2.5),
        ("command", "LEFT"),
        ("missing", None),
        ("view", "top"),
    ]
)


def _mutate(payload: dict, mutation, where: int) -> dict:
    """``payload`` with one field broken (a no-op where an earlier mutation removed it)."""
    p = copy.deepcopy(payload)
    kind, value = mutation
    view = ("front", "left", "right", "rear")[where % 4]
    images = p.get("images", {})
    if (kind in ("image", "count", "view") and not images.get(view)) or (
        kind == "number" and "ego" not in p
    ):
        return p
    if kind == "image":
        blob = {
            "garbage": base64.b64encode(b"\xff\xd8 not a jpeg").decode(),
            "not-base64": "@@@",
            "png": base64.b64encode(_png()).decode(),
            "tiny": base64.b64encode(_jpeg(where, (1, 1))).decode(),
        }[value]
        p["images"][view][where % len(p["images"][view])] = blob
    elif kind == "count":
        p["images"][view] = (p["images"][view] * 3)[:value]
    elif kind == "number":
        field = ("speed", "accel", "yaw_rate")[where % 3]
        p["ego"][field] = value
    elif kind == "command":
        p["command"] = value
    elif kind == "missing":
        p.pop(("ego", "command", "target_point", "images")[where % 4], None)
    else:
        p["images"][value] = p["images"].pop(view)
    return p


def _png() -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (20, 10), (1, 2, 3)).save(buf, format="PNG")
    return buf.getvalue()


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(mutations=st.lists(MUTATIONS, min_size=1, max_size=3), where=st.integers(0, 7))
def test_mutated_requests_never_fail_the_server(client, mutations, where):
    p = _payload()
    for m in mutations:
        p = _mutate(p, m, where)
    text = json.dumps(p, allow_nan=True)
    r = client.post("/predict", content=text, headers={"content-type": "application/json"})
    assert r.status_code in (200, 422), r.text
    if r.status_code == 422:
        assert r.json()["detail"][0]["loc"][0] == "body"
    files, data = _multipart()
    kind, value = mutations[0]
    if kind == "number":
        data[("speed", "accel", "yaw_rate")[where % 3]] = str(value)
    elif kind == "command":
        data["command"] = str(value)
    elif kind == "image":
        files[where] = (files[where][0], ("x.jpg", b"\xff\xd8 broken", "image/jpeg"))
    elif kind == "count":
        files = files[: max(1, len(files) - 1 - where)]  # none at all is not multipart
    r = client.post("/predict", files=files, data=data)
    assert r.status_code in (200, 422), r.text
