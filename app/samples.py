"""Test samples of a served model's own run, as ready-made ``/predict`` bodies: what the
comparison page offers when a user has no images at hand."""

from __future__ import annotations

import base64
import threading

import numpy as np
from fastapi import HTTPException

from datamodules.dataset import history_frames

PICK_SEED = 0
ROUTE_PATTERN = r"^[^/]+$"  # a route folder's name: one path segment


class TestSampleSource:
    """The test split of each served model's run, opened on first use."""

    def __init__(self, models):
        self.models = models
        self._splits: dict[str, object] = {}
        self._lock = threading.Lock()

    def _split(self, model: str | None):
        worker = self.models.get(model)
        name = worker.predictor.name
        with self._lock:
            if name not in self._splits:
                self._splits[name] = self._open(worker.predictor)
        ds = self._splits[name]
        if ds is None:
            raise HTTPException(
                status_code=404, detail=f"the test data of {name!r} is not reachable from here"
            )
        return worker.predictor, ds

    @staticmethod
    def _open(predictor):
        from datamodules.datamodule import LMDriveDataModule

        try:
            dm = LMDriveDataModule.from_run_config(
                predictor.run_config, {"cache.enabled": False, "images": False}
            )
            dm.setup("test")
        except Exception:  # the dataset may live on another machine
            return None
        return dm.datasets.get("test")

    def list(self, model: str | None, n: int) -> list[dict]:
        _, ds = self._split(model)
        rng = np.random.default_rng(PICK_SEED)
        picks = np.sort(rng.choice(len(ds), size=min(n, len(ds)), replace=False))
        out = []
        for i in map(int, picks):
            ref = ds.refs[i]
            route = ds.routes[ref.route].info.name
            out.append({"sample_id": ds.sample_id(i), "route": route, "frame": ref.frame})
        return out

    def inputs(self, model: str | None, sample_id: str) -> tuple[dict, list]:
        predictor, ds = self._split(model)
        index = {ds.sample_id(i): i for i in range(len(ds))}
        if sample_id not in index:
            raise HTTPException(status_code=404, detail=f"no test sample {sample_id!r}")
        ref = ds.refs[index[sample_id]]
        route, lab = ds.routes[ref.route], ds.labels[ref.route]
        frames = history_frames(ref.frame, predictor.history)
        images = {}
        for v in predictor.views:
            images[v] = []
            for f in frames:
                path = route.image_file(v, f)
                if route.views_mode != "views":
                    raise HTTPException(status_code=404, detail="rgb_full routes are not offered")
                images[v].append(base64.b64encode(path.read_bytes()).decode())
        speed, accel, yaw_rate = (float(x) for x in lab["ego"][ref.frame])
        body = {
            "images": images,
            "ego": {"speed": speed, "accel": accel, "yaw_rate": yaw_rate},
            "command": int(lab["command"][ref.frame]),
            "target_point": [float(x) for x in lab["target_point"][ref.frame]],
        }
        return body, np.asarray(lab["waypoints"][ref.frame]).tolist()
