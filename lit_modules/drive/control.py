"""From predicted waypoints to the ego's motion: the waypoint PID controller of TransFuser,
TCP and LMDrive, and a kinematic bicycle model that integrates its commands.

Waypoints are in the ego frame (x forward, y left, metres), 0.5 s apart, the first 0.5 s
ahead. The controller aims at the midpoint of the first two waypoints (lateral) and drives
at the speed their spacing implies (longitudinal), braking when that speed is below
``BRAKE_SPEED`` or the ego is ``BRAKE_RATIO`` times faster. Its gains and thresholds are
TransFuser's (2022 release, ``team_code_transfuser/config.py``); TCP and LMDrive use
variants of it (TCP: lateral gain 0.75 and an aim point about 4 m ahead; LMDrive: a
0.1 m/s brake threshold and a 0.35 m/s clip).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from datamodules.constants import WAYPOINT_STEP_S
from datamodules.sim.writer import WHEELBASE_M

# Lateral PID on the aim angle (degrees / 90), longitudinal PID on the speed error (m/s).
# The integral windows hold 1 s of errors, as TransFuser's 20 steps do at its 20 Hz: this
# loop runs at 10 Hz, where 40 steps (4 s) let the integral swing the ego wide out of
# every turn (the logged expert's waypoints, first 12 test routes of mini: driving score
# 91.8 and scenario success 30/35 with 40 steps, 95.8 and 33/35 with 10).
CONTROL_HZ = 10
INTEGRAL_S = 1.0
TURN_KP, TURN_KI, TURN_KD = 1.25, 0.75, 0.3
SPEED_KP, SPEED_KI, SPEED_KD = 5.0, 0.5, 1.0
TURN_WINDOW = SPEED_WINDOW = round(INTEGRAL_S * CONTROL_HZ)
MAX_THROTTLE = 0.75
BRAKE_SPEED = 0.4  # m/s: a desired speed below this is a stop
BRAKE_RATIO = 1.1  # brake when faster than this multiple of the desired speed
CLIP_DELTA = 0.25  # m/s: the speed error the throttle sees at most

# The ego's dynamics: the simulator's wheelbase, a mid-size car's lock and pedals.
MAX_WHEEL_ANGLE_RAD = math.radians(35.0)  # road-wheel angle at full lock (steer = 1)
MAX_ACCEL = 3.5  # m/s^2 at full throttle
MAX_BRAKE_DECEL = 7.0  # m/s^2 at full brake
ROLLING_DECEL = 0.15  # m/s^2 with neither pedal


class PID:
    """``kp * e + ki * mean(window) + kd * (e - previous e)`` over a sliding window."""

    def __init__(self, kp: float, ki: float, kd: float, window: int):
        self.kp, self.ki, self.kd = kp, ki, kd
        self.errors: deque[float] = deque([0.0] * window, maxlen=window)

    def step(self, error: float) -> float:
        self.errors.append(float(error))
        derivative = self.errors[-1] - self.errors[-2]
        return self.kp * error + self.ki * float(np.mean(self.errors)) + self.kd * derivative


@dataclass(frozen=True)
class Control:
    steer: float  # [-1, 1], positive turns left
    throttle: float  # [0, MAX_THROTTLE]
    brake: bool
    desired_speed: float  # m/s


class WaypointController:
    """The two PIDs over predicted waypoints; one instance per driven route."""

    def __init__(self) -> None:
        self.turn = PID(TURN_KP, TURN_KI, TURN_KD, TURN_WINDOW)
        self.speed = PID(SPEED_KP, SPEED_KI, SPEED_KD, SPEED_WINDOW)

    def step(self, waypoints: np.ndarray, speed: float) -> Control:
        wp = np.asarray(waypoints, dtype=np.float64)
        desired = float(np.linalg.norm(wp[1] - wp[0])) / WAYPOINT_STEP_S
        brake = desired < BRAKE_SPEED or speed / max(desired, 1e-6) > BRAKE_RATIO
        aim = (wp[0] + wp[1]) / 2.0
        angle = math.degrees(math.atan2(aim[1], aim[0])) / 90.0 if speed >= 0.01 else 0.0
        steer = float(np.clip(self.turn.step(angle), -1.0, 1.0))
        delta = float(np.clip(desired - speed, 0.0, CLIP_DELTA))
        throttle = float(np.clip(self.speed.step(delta), 0.0, MAX_THROTTLE))
        return Control(steer, 0.0 if brake else throttle, brake, desired)


@dataclass(frozen=True)
class EgoState:
    """The ego's centre (SUMO frame, metres), heading (radians, counter-clockwise from
    east), speed and the last step's acceleration and yaw rate."""

    x: float
    y: float
    yaw: float
    speed: float
    accel: float = 0.0
    yaw_rate: float = 0.0


def bicycle_step(state: EgoState, control: Control, dt: float) -> EgoState:
    """One step of the kinematic bicycle model about the rear axle's reference point,
    integrated at the step's mean speed; speed never goes negative."""
    if control.brake:
        accel = -MAX_BRAKE_DECEL
    elif control.throttle > 0.0:
        accel = MAX_ACCEL * control.throttle / MAX_THROTTLE
    else:
        accel = -ROLLING_DECEL
    speed = max(0.0, state.speed + accel * dt)
    mean_speed = (state.speed + speed) / 2.0
    yaw_rate = mean_speed / WHEELBASE_M * math.tan(control.steer * MAX_WHEEL_ANGLE_RAD)
    yaw = state.yaw + yaw_rate * dt
    mid = state.yaw + yaw_rate * dt / 2.0
    return EgoState(
        x=state.x + mean_speed * math.cos(mid) * dt,
        y=state.y + mean_speed * math.sin(mid) * dt,
        yaw=math.atan2(math.sin(yaw), math.cos(yaw)),
        speed=speed,
        accel=(speed - state.speed) / dt,
        yaw_rate=yaw_rate,
    )
