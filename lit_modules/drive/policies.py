"""Who drives: a trained camera model, and the references that check the loop itself.

``ModelPolicy`` keeps the model's image history (H frames at the training stride, each
view JPEG-encoded at the dataset's quality and decoded again, as training saw it) and
builds its inputs with the one input builder training and the service use.
``LoggedExpertPolicy`` replays the logged expert's own future positions through the same
controller (the controller's sanity check); ``ConstantVelocityPolicy`` and ``StopPolicy``
are the lower references.
"""

from __future__ import annotations

import io
from collections import deque
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from datamodules.constants import WAYPOINT_STEP_S, WAYPOINT_STRIDE, T
from datamodules.dataset import HISTORY_STRIDE, history_frames
from datamodules.lmdrive.conventions import VIEWS
from datamodules.sim.episode import STEP_S, Episode
from datamodules.sim.writer import JPEG_QUALITY
from lit_modules.config import ConfigError
from lit_modules.deployment import DeployedModel
from lit_modules.drive.episode import Observation, to_ego

CRAWL_MPS = 2.0  # the slowest the logged expert's path goes on past the log's end


class ModelPolicy(DeployedModel):
    """A deployable checkpoint driving from the rendered views."""

    needs_images = True

    def __init__(self, checkpoint: Path, resolution: tuple[int, int]):
        super().__init__(checkpoint)
        unknown = [v for v in self.views if v not in VIEWS]
        w, h = resolution
        if unknown or self.image_size[0] > w or self.image_size[1] > h:
            raise ConfigError(
                f"{checkpoint}: the model reads views {list(self.views)} at "
                f"{self.image_size[0]}x{self.image_size[1]}, the routes render {list(VIEWS)} "
                f"at {w}x{h}",
                "drive it on data rendered with its views at least at its input size",
            )
        self.frames: deque = deque(maxlen=HISTORY_STRIDE * (self.history - 1) + 1)

    def reset(self) -> None:
        self.frames.clear()

    def observe(self, obs: Observation) -> None:
        """Keep this step's views (also during the frames SUMO drives)."""
        by_name = dict(zip(VIEWS, obs.views, strict=True))
        self.frames.append([_as_trained(by_name[v]) for v in self.views])

    def waypoints(self, obs: Observation) -> np.ndarray:
        self.observe(obs)
        now = len(self.frames) - 1
        frames = [self.frames[max(0, f)] for f in history_frames(now, self.history)]
        s = obs.state
        inputs = self.build(
            frames, [s.speed, s.accel, s.yaw_rate], obs.command, obs.target_point.tolist()
        )
        with torch.inference_mode():
            out = self.module({"inputs": {k: v[None] for k, v in inputs.items()}})
        return out["waypoints"][0].float().numpy()


def _as_trained(view: Image.Image) -> Image.Image:
    """A rendered view after the dataset's JPEG encoding."""
    buf = io.BytesIO()
    view.save(buf, format="JPEG", quality=JPEG_QUALITY)
    return Image.open(io.BytesIO(buf.getvalue())).convert("RGB")


class LoggedExpertPolicy:
    """The logged expert's positions at t + 0.5 s, ..., t + 3 s, seen from the ego's
    actual pose: what every model is trained to predict, through the same controller.
    Past the log's end the path goes on along the route plan at the log's last speed (at
    least ``CRAWL_MPS``): a log that ends standing in a queue would otherwise leave the
    lagging ego waypoints it has already passed, and it would stop short of the goal."""

    needs_images = False
    name = "expert_waypoints"

    def __init__(self, expert: Episode):
        self.path = extended_path(
            np.array([(f.ego.x, f.ego.y) for f in expert.frames]), expert.plan.points
        )

    def reset(self) -> None:
        pass

    def waypoints(self, obs: Observation) -> np.ndarray:
        idx = np.minimum(obs.step + WAYPOINT_STRIDE * np.arange(1, T + 1), len(self.path) - 1)
        return to_ego(self.path[idx], obs.state)


def extended_path(logged: np.ndarray, plan: np.ndarray) -> np.ndarray:
    """The logged positions (one per frame) followed by the route plan beyond the log's
    last position, one frame's travel apart at the log's last speed (at least
    ``CRAWL_MPS``)."""
    start = int(np.argmin(np.hypot(*(plan - logged[-1]).T)))
    rest = np.concatenate([logged[-1:], plan[start + 1 :]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    speed = float(np.hypot(*(logged[-1] - logged[-2]))) / STEP_S if len(logged) > 1 else 0.0
    s = np.arange(1, int(arc[-1] / (max(speed, CRAWL_MPS) * STEP_S)) + 1)
    s = s * max(speed, CRAWL_MPS) * STEP_S
    ahead = np.stack([np.interp(s, arc, rest[:, 0]), np.interp(s, arc, rest[:, 1])], axis=1)
    return np.concatenate([logged, ahead])


class ConstantVelocityPolicy:
    """Straight ahead at the current speed (the open-loop ``const_vel`` reference)."""

    needs_images = False
    name = "const_vel"

    def reset(self) -> None:
        pass

    def waypoints(self, obs: Observation) -> np.ndarray:
        ahead = obs.state.speed * WAYPOINT_STEP_S * np.arange(1, T + 1)
        return np.stack([ahead, np.zeros(T)], axis=1)


class StopPolicy:
    """Waypoints that never leave the ego: it brakes and stays."""

    needs_images = False
    name = "stop"

    def reset(self) -> None:
        pass

    def waypoints(self, obs: Observation) -> np.ndarray:
        return np.zeros((T, 2))
