"""The FastAPI service: every endpoint, every error path, equality with the model, and the
reports dashboard in a real headless Chromium."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import torch
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from app.loadtest import LoadReport, claimed_png, encoded_image
from app.service import TOKEN_ENV, create_app
from datamodules.samples import build_inputs
from lit_modules.checkpoint import load_module
from lit_modules.config import ConfigError
from reports.build import build_report

VIEWS = ("front", "left", "right", "rear")


def _jpeg(seed: int, size=(90, 70)) -> bytes:
    rng = np.random.default_rng(seed)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(
        buf, format="JPEG"
    )
    return buf.getvalue()


@pytest.fixture(scope="module")
def served(ladder, tmp_path_factory):
    _, out, rc = ladder
    assert rc == 0
    reports = tmp_path_factory.mktemp("reports")
    build_report(out / "results.json", out / "records", reports, gallery=1)
    ckpt = out / "runs" / "ru_sidecar" / "seed0" / "checkpoints" / "best.ckpt"
    return ckpt, reports, out


@pytest.fixture(scope="module")
def client(served):
    ckpt, reports, _ = served
    return TestClient(create_app(ckpt, reports))


def _payload(history=2, sizes=None) -> dict:
    return {
        "images": {
            v: [
                base64.b64encode(_jpeg(10 * i + h, (sizes or {}).get(v, (90, 70)))).decode()
                for h in range(history)
            ]
            for i, v in enumerate(VIEWS)
        },
        "ego": {"speed": 5.0, "accel": 0.2, "yaw_rate": 0.01},
        "command": 4,
        "target_point": [20.0, -1.0],
    }


def _multipart(history=2):
    files = [
        (f"{v}_{h}", (f"{v}{h}.jpg", _jpeg(10 * i + h), "image/jpeg"))
        for i, v in enumerate(VIEWS)
        for h in range(history)
    ]
    data = {
        "speed": "5.0",
        "accel": "0.2",
        "yaw_rate": "0.01",
        "command": "4",
        "target_x": "20.0",
        "target_y": "-1.0",
    }
    return files, data


def test_health_models_docs(client, served):
    assert client.get("/healthz").json() == {
        "status": "ok",
        "models": ["ru_sidecar"],
        "queued": {"ru_sidecar": 0},
    }
    m = client.get("/models").json()["models"][0]
    assert m["config_id"] == "ru_sidecar" and m["interface"] == "student"
    assert (
        m["inputs"]["views"] == list(VIEWS)
        and m["inputs"]["history"] == 2
        and m["inputs"]["image_size"] == [64, 48]
    )
    spec = client.get("/openapi.json").json()
    assert (
        "/predict" in spec["paths"]
        and "multipart/form-data" in spec["paths"]["/predict"]["post"]["requestBody"]["content"]
    )
    assert client.get("/docs").status_code == 200
    # The front door: the model served and the way to the reports; without reports, how
    # to serve them.
    landing = client.get("/")
    assert landing.status_code == 200 and landing.headers["content-type"].startswith("text/html")
    assert "<td>ru_sidecar</td>" in landing.text and 'href="/compare-ui"' in landing.text
    assert 'href="/reports/"' in landing.text and "--reports DIR" not in landing.text
    bare = TestClient(create_app(served[0])).get("/").text
    assert 'href="/reports/"' not in bare and "--reports DIR" in bare


def test_predict_json_and_multipart_match_the_model(client, served):
    ckpt, _, _ = served
    r = client.post("/predict", json=_payload())
    assert r.status_code == 200, r.text
    body = r.json()
    assert (
        len(body["waypoints"]) == 6
        and body["config_id"] == "ru_sidecar"
        and body["model"] == "student"
    )
    assert len(body["slots"]) == 16 and len(body["selected"]) == 5
    assert (
        set(body["slots"][0]) == {"centre", "class", "objectness"}
        and len(body["selected"][0]["future"]) == 6
    )
    files, data = _multipart()
    r2 = client.post("/predict", files=files, data=data)
    assert r2.status_code == 200, r2.text
    assert r2.json()["waypoints"] == body["waypoints"]
    # The same inputs through the training input builder and the model directly.
    module, _ = load_module(ckpt)
    frames = [
        [Image.open(io.BytesIO(_jpeg(10 * i + h))).convert("RGB") for i in range(4)]
        for h in range(2)
    ]
    inputs = build_inputs(frames, [5.0, 0.2, 0.01], 4, [20.0, -1.0], (64, 48), 2)
    with torch.no_grad():
        direct = module({"inputs": {k: v[None] for k, v in inputs.items()}})["waypoints"][0]
    # The service's worker runs torch single-threaded: equal to float rounding.
    np.testing.assert_allclose(body["waypoints"], direct.numpy(), atol=1e-5)


def test_images_of_any_size(client):
    sizes = {"front": (800, 600), "left": (31, 17), "right": (128, 96), "rear": (300, 500)}
    assert client.post("/predict", json=_payload(sizes=sizes)).status_code == 200


def _error(resp, status: int, field: str):
    assert resp.status_code == status, resp.text
    assert field in json.dumps(resp.json()), resp.text


def test_input_errors_are_422_naming_the_field(client):
    # A misspelt query parameter is refused, not ignored (the default model would answer).
    _error(client.post("/predict?modle=plain_wp", json=_payload()), 422, "modle")
    _error(client.get("/samples?n=2&page=3"), 422, "page")
    p = _payload()
    p["images"]["front"] = p["images"]["front"][:1]
    _error(client.post("/predict", json=p), 422, "images.front")
    p = _payload()
    del p["images"]["rear"]
    _error(client.post("/predict", json=p), 422, "rear")
    p = _payload()
    p["images"]["left"][0] = base64.b64encode(b"not an image").decode()
    _error(client.post("/predict", json=p), 422, "images.left[0]")
    p = _payload()
    p["images"]["left"][1] = "%%% not base64"
    _error(client.post("/predict", json=p), 422, "images.left")
    p = _payload()
    p["command"] = 7
    _error(client.post("/predict", json=p), 422, "command")
    p = _payload()
    del p["ego"]
    _error(client.post("/predict", json=p), 422, "ego")
    p = _payload()
    text = json.dumps(p).replace('"speed": 5.0', '"speed": NaN')
    _error(
        client.post("/predict", content=text, headers={"content-type": "application/json"}),
        422,
        "speed",
    )
    text = json.dumps(_payload()).replace('"yaw_rate": 0.01', '"yaw_rate": 1e999')
    _error(
        client.post("/predict", content=text, headers={"content-type": "application/json"}),
        422,
        "yaw_rate",
    )
    _error(
        client.post("/predict", content="{broken", headers={"content-type": "application/json"}),
        422,
        "body",
    )
    files, data = _multipart()
    del data["target_y"]
    _error(client.post("/predict", files=files, data=data), 422, "target_y")
    files, data = _multipart()
    data["speed"] = "inf"
    _error(client.post("/predict", files=files, data=data), 422, "speed")
    files, data = _multipart()
    data["command"] = "LEFT"
    _error(client.post("/predict", files=files, data=data), 422, "command")
    files, _ = _multipart()
    assert (
        client.post("/predict", content=b"x", headers={"content-type": "text/plain"}).status_code
        == 415
    )


def test_hostile_images_are_refused_before_decoding(served):
    ckpt, _, _ = served
    client = TestClient(create_app(ckpt, max_pixels=100_000))
    p = _payload()
    p["images"]["left"][1] = base64.b64encode(claimed_png(13000, 13000)).decode()
    _error(client.post("/predict", json=p), 422, "pixel limit")
    assert "images.left[1]" in client.post("/predict", json=p).text
    files, data = _multipart()
    files[0] = ("front_0", ("bomb.png", claimed_png(13000, 13000), "image/png"))
    _error(client.post("/predict", files=files, data=data), 422, "pixel limit")
    p = _payload(sizes={"front": (400, 300)})  # 120,000 pixels, a real JPEG
    _error(client.post("/predict", json=p), 422, "120,000 pixels")
    p = _payload()
    p["images"]["rear"][0] = base64.b64encode(encoded_image("PNG")).decode()
    assert client.post("/predict", json=p).status_code == 200
    for fmt in ("GIF", "BMP", "TIFF", "WEBP", "PPM", "ICO"):
        p["images"]["rear"][0] = base64.b64encode(encoded_image(fmt)).decode()
        _error(client.post("/predict", json=p), 422, "not a JPEG or PNG image")


def test_multipart_field_names_are_exact(client):
    ok_files, ok_data = _multipart()
    assert client.post("/predict", files=ok_files, data=ok_data).status_code == 200
    renamed = {"front_1": "front_9", "left_1": "left_01"}
    files = [(renamed.get(k, k), f) for k, f in ok_files]
    resp = client.post("/predict", files=files, data=ok_data)
    _error(resp, 422, "front_9" if "front_9" in resp.text else "left_01")
    files = [(("front_00" if k == "front_0" else k), f) for k, f in ok_files]
    _error(client.post("/predict", files=files, data=ok_data), 422, "front_00")
    _error(client.post("/predict", files=[*ok_files, ok_files[0]], data=ok_data), 422, "once")
    _error(client.post("/predict", files=ok_files, data={**ok_data, "mode": "x"}), 422, "mode")
    extra = [*ok_files, ("front_2", ok_files[0][1])]  # a third frame of a 2-frame model
    _error(client.post("/predict", files=extra, data=ok_data), 422, "images.front")


def test_cross_site_requests_are_refused_unless_allowed(served):
    ckpt, _, _ = served
    client = TestClient(create_app(ckpt))
    evil = {"Origin": "http://evil.example"}
    files, data = _multipart()  # what a cross-site HTML form can send without a preflight
    resp = client.post("/predict", files=files, data=data, headers=evil)
    assert resp.status_code == 403 and "--cors-origin" in resp.text
    assert "access-control-allow-origin" not in resp.headers
    same = {"Origin": "http://testserver"}
    assert client.post("/predict", json=_payload(), headers=same).status_code == 200
    assert client.post("/predict", json=_payload()).status_code == 200  # no Origin: no browser
    allowed = TestClient(create_app(ckpt, cors_origins=("http://lab.example",)))
    lab = {"Origin": "http://lab.example"}
    resp = allowed.post("/predict", json=_payload(), headers=lab)
    assert resp.status_code == 200
    assert resp.headers["access-control-allow-origin"] == "http://lab.example"
    assert allowed.post("/predict", json=_payload(), headers=evil).status_code == 403


def test_a_chunked_multipart_body_over_the_limit_gets_413(served):
    ckpt, _, _ = served
    small = TestClient(create_app(ckpt, max_body_bytes=20_000))
    boundary = "xxBOUNDARYxx"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="front_0"; '
        'filename="a.jpg"\r\nContent-Type: image/jpeg\r\n\r\n'
    ).encode()
    chunks = [head, *(b"x" * 10_000 for _ in range(5)), f"\r\n--{boundary}--\r\n".encode()]
    resp = small.post(
        "/predict",
        content=iter(chunks),
        headers={"content-type": f"multipart/form-data; boundary={boundary}"},
    )
    _error(resp, 413, "byte limit")


def test_body_limit_token_and_paths(served, monkeypatch):
    ckpt, reports, out = served
    small = TestClient(create_app(ckpt, reports, max_body_bytes=20_000))
    _error(small.post("/predict", json=_payload()), 413, "byte limit")
    # A streamed body that declares no length is cut off at the limit all the same.
    streamed = small.post(
        "/predict",
        content=(b"x" * 10_000 for _ in range(5)),
        headers={"content-type": "application/json"},
    )
    _error(streamed, 413, "byte limit")
    monkeypatch.setenv(TOKEN_ENV, "s3cret")
    guarded = TestClient(create_app(ckpt, reports))
    assert guarded.post("/predict", json=_payload()).status_code == 401
    assert (
        guarded.post(
            "/predict", json=_payload(), headers={"Authorization": "Bearer wrong"}
        ).status_code
        == 401
    )
    assert (
        guarded.post(
            "/predict", json=_payload(), headers={"Authorization": "Bearer s3cret"}
        ).status_code
        == 200
    )
    assert guarded.get("/healthz").status_code == 200
    # Every other path needs the token too: documents, samples, models, reports, assets.
    for path in ("/", "/models", "/samples", "/openapi.json", "/docs", "/reports/", "/compare-ui"):
        resp = guarded.get(path)
        assert resp.status_code == 401 and "bearer" in resp.text, path
        assert guarded.get(path, headers={"Authorization": "Bearer s3cre"}).status_code == 401
    auth = {"Authorization": "Bearer s3cret"}
    assert guarded.get("/models", headers=auth).status_code == 200
    for path in (
        "/reports/../../../etc/passwd",
        "/reports/%2e%2e/%2e%2e/etc/passwd",
        "/reports/..%2f..%2fetc/passwd",
        "/reports/nope.html",
    ):
        assert guarded.get(path, headers=auth).status_code == 404, path
    assert guarded.get("/reports/", headers=auth).status_code == 200
    with pytest.raises(ConfigError, match="not deployable"):
        create_app(out / "runs" / "sim_state" / "seed0" / "checkpoints" / "best.ckpt")


def test_concurrent_requests_are_consistent(client):
    payload = _payload()
    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(lambda _: client.post("/predict", json=payload), range(16)))
    assert all(r.status_code == 200 for r in results)
    # Concurrent requests share micro-batches; a batched forward equals a single one to
    # float rounding, not bit for bit.
    waypoints = np.array([r.json()["waypoints"] for r in results])
    np.testing.assert_allclose(waypoints, waypoints[:1].repeat(len(results), 0), atol=1e-5)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
        lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=10), c, max_size=4),
        max_leaves=12,
    )
)
def test_no_body_makes_a_500(client, body):
    r = client.post(
        "/predict",
        content=json.dumps(body, allow_nan=True),
        headers={"content-type": "application/json"},
    )
    assert r.status_code < 500, r.text


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _serving(app):
    """``app`` under a real uvicorn server on a free local port (yields the port)."""
    import uvicorn

    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    for _ in range(100):
        if server.started:
            break
        time.sleep(0.1)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def test_dashboard_in_headless_chromium(served):
    from playwright.sync_api import sync_playwright

    ckpt, reports, out = served
    plain = out / "runs" / "plain_wp" / "seed0" / "checkpoints" / "best.ckpt"
    with _serving(create_app([ckpt, plain], reports)) as port, sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
            ],
        )
        page = browser.new_page()
        errors, failed = [], []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("requestfailed", lambda r: failed.append(r.url))
        # The front door: the models served and the way to everything else.
        page.goto(f"http://127.0.0.1:{port}/")
        assert page.locator("#served-models tbody tr").count() == 2
        assert "ru_sidecar" in page.inner_text("#served-models")
        for link in ("#compare-link", "#reports-link", "#docs-link"):
            assert page.locator(link).count() == 1, link
        page.click("#reports-link")
        page.wait_for_load_state("networkidle")
        assert page.locator("#experiments").count() == 1
        page.click("#experiments a")
        page.wait_for_load_state("networkidle")
        for table in (
            "#main-table",
            "#route-paired-table",
            "#slice-table",
            "#diagnostics-table",
            "#generator-table",
            "#provenance-table",
        ):
            assert page.locator(table).count() == 1, table
        assert page.locator("#main-table tbody tr").count() == 4
        assert "RU-sidecar, no teacher" in page.inner_text("#main-table")
        assert page.evaluate("document.getElementById('horizon-l2-figure').naturalWidth") > 0
        broken = page.evaluate(
            "Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)"
        )
        assert page.evaluate("document.images.length") >= 3 and broken == []
        assert errors == [] and failed == []
        # The experiment's models, compared live on a test sample.
        page.click("#compare-link")
        page.wait_for_selector("#sample option", state="attached")
        assert page.locator("#models input:checked").count() == 2  # ru_sidecar, plain_wp
        page.click("#load")
        page.wait_for_function("!document.getElementById('compare').disabled")
        page.click("#compare")
        page.wait_for_selector("#results tbody tr:nth-child(2)")
        assert "ru_sidecar" in page.inner_text("#results") and "plain_wp" in page.inner_text(
            "#results"
        )
        painted = page.evaluate(
            """() => ['front-canvas', 'bev-canvas'].map((id) => {
                const c = document.getElementById(id);
                const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
                let black = 0, red = 0, drawn = 0;
                for (let i = 0; i < d.length; i += 4) {
                    if (d[i + 3] > 0) drawn++;
                    if (d[i] < 20 && d[i + 1] < 20 && d[i + 2] < 20 && d[i + 3] > 200) black++;
                    if (d[i] > 180 && d[i + 1] < 80 && d[i + 2] < 80) red++;
                }
                return {black, red, drawn};
            })"""
        )
        front, bev = painted
        # The front view is drawn, with the logged future (black) projected into it; the
        # bird's-eye view holds the future and ru_sidecar's waypoints (red).
        assert front["drawn"] == 480 * 360 and front["black"] > 20, painted
        assert bev["black"] > 20 and bev["red"] > 0, painted
        # ru_sidecar's slots are drawn where it puts them: at the canvas point of its most
        # confident slot clear of every waypoint, the pixel is its colour (red).
        slot = page.evaluate(
            """async () => {
                const body = await (await fetch('/samples/' + document.getElementById('sample').value)).json();
                const answer = await (await fetch('/compare', {method: 'POST',
                    headers: {'content-type': 'application/json'}, body: JSON.stringify(body)})).json();
                const at = ([x, y]) => [150 - 8 * y, 340 - 8 * x];
                const lines = Object.values(answer.predictions).flatMap((p) => p.waypoints.map(at));
                const clear = ([u, v]) => u > 10 && u < 290 && v > 10 && v < 350 &&
                    lines.every(([a, b]) => Math.hypot(a - u, b - v) > 12);
                const slots = answer.predictions.ru_sidecar.slots
                    .map((s) => [s.objectness, at(s.centre)]).filter(([, uv]) => clear(uv))
                    .sort((a, b) => b[0] - a[0]);
                if (!slots.length) return null;
                const [u, v] = slots[0][1].map(Math.round);
                const d = document.getElementById('bev-canvas').getContext('2d')
                    .getImageData(u, v, 1, 1).data;
                return {objectness: slots[0][0], rgba: Array.from(d), n: slots.length};
            }"""
        )
        assert slot is not None, "no slot of ru_sidecar lands clear of the waypoints"
        r, g, b, a = slot["rgba"]
        assert a > 0 and r > 150 and g < 100 and b < 100, slot
        assert "of" in page.inner_text("#results tbody tr:nth-child(1)")
        assert errors == [] and failed == []
        # The API docs render offline: Swagger UI's assets come from the service itself.
        page.goto(f"http://127.0.0.1:{port}/docs")
        page.wait_for_selector("#operations-default-predict_predict_post", timeout=20_000)
        assert errors == [] and failed == []
        browser.close()


def _raw_get(port: int, target: str) -> tuple[int, bytes]:
    """A GET whose request target goes on the wire byte for byte (no client normalises
    ``..`` or decodes ``%2f``); the status and the body."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(f"GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split()[1]), body


TRAVERSALS = (
    "/reports/../../../../../../etc/passwd",
    "/reports/..%2f..%2f..%2f..%2f..%2f..%2fetc%2fpasswd",
    "/reports/%2e%2e/%2e%2e/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
    "/reports/%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd",
    "/reports/....//....//....//etc/passwd",
)


def test_path_traversal_on_the_wire_finds_nothing_and_the_test_catches_a_naive_route(served):
    """Un-normalised request targets sent through a raw socket to the real server: every
    one misses, while the same targets read /etc/passwd through a deliberately naive
    file route, so the check can fail."""
    from fastapi import FastAPI
    from fastapi.responses import FileResponse

    ckpt, reports, _ = served
    if not Path("/etc/passwd").exists():
        pytest.skip("no /etc/passwd to aim at")
    with _serving(create_app(ckpt, reports)) as port:
        assert _raw_get(port, "/reports/")[0] == 200
        for target in TRAVERSALS:
            status, body = _raw_get(port, target)
            assert status in (400, 404) and b"root:" not in body, (target, status)
    naive = FastAPI()

    @naive.get("/reports/{path:path}")
    def leak(path: str):
        return FileResponse(str(reports) + "/" + path)

    with _serving(naive) as port:
        leaked = [t for t in TRAVERSALS if b"root:" in _raw_get(port, t)[1]]
    assert leaked, "the planted naive route leaked nothing: the check cannot fail"


def test_memory_growth_compares_the_run_s_last_third_with_its_first():
    steady = LoadReport(60, 16, rss_samples=[100, 102, 98, 101, 103, 99])
    assert steady.rss_growth == pytest.approx(1.0)  # medians 101 and 101: a swing, no trend
    leak = LoadReport(60, 16, rss_samples=[100, 101, 102, 103, 104, 105])
    assert leak.rss_growth == pytest.approx(104.5 / 100.5)
    few = LoadReport(60, 16, rss_before=100, rss_after=103, rss_samples=[101, 102])
    assert few.rss_growth == pytest.approx(1.03)
    assert LoadReport(60, 16).rss_growth is None
