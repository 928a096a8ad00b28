"""The paper's constants and the project's choices, named as in the paper, in one place.

The sidecar generator's constants (``GENERATOR_CONSTANTS``) are hashed into every label
file, so labels built with other values are detected, never silently used.
"""

from __future__ import annotations

import hashlib
import json

# --- timing and the sample contract (DESIGN §3, §5) -----------------------------------------
FRAME_RATE_HZ = 10.0  # LMDrive's logging rate
T = 6  # ego waypoints
T_A = 6  # actor-future steps
WAYPOINT_STRIDE = 5  # frames between waypoints (0.5 s at 10 Hz; project choice)
WAYPOINT_STEP_S = WAYPOINT_STRIDE / FRAME_RATE_HZ  # also the actor-future step
H = 3  # history frames
HISTORY_STRIDE = 5  # frames between history frames (project choice)
MAX_ACTORS = 64  # A: padded actor rows
ACTOR_FEATURES = 10  # x, y, sin yaw, cos yaw, length, width, height, vx, vy, distance


class ActorColumn:
    """Where each feature sits in a row of the actor table (the sidecar's ``actors``,
    ``[..., ACTOR_FEATURES]``, ego frame): every reader and the writer index by these
    names, never by numbers (as nuPlan's ``AgentInternalIndex``)."""

    X, Y = 0, 1
    XY = slice(0, 2)  # position, m
    HEADING = slice(2, 4)  # sin yaw, cos yaw
    SIZE = slice(4, 7)  # length, width, height, m
    FOOTPRINT = slice(4, 6)  # length, width, m
    VELOCITY = slice(7, 9)  # vx, vy, m/s
    DISTANCE = 9  # from the ego, m


FUTURE_FEATURES = 6  # x, y, sin yaw, cos yaw, vx, vy
EGO_FEATURES = 3  # speed, longitudinal acceleration, yaw rate
MAX_LIGHTS = 8  # traffic lights of the privileged scene state, nearest stop line first
LIGHT_FEATURES = 8  # stop-line x, y, sin yaw, cos yaw, red, yellow, green, governs the ego
LIGHT_GOVERNS = 7  # the lights' "governs the ego" column
# The planned route ahead of the privileged scene state (the road the cameras see): points
# every ROUTE_SPACING_M along the route from the ego, and two distances along it, each
# capped at ROUTE_HORIZON_M with a "none ahead" flag.
ROUTE_POINTS = 10
ROUTE_SPACING_M = 5.0
ROUTE_HORIZON_M = ROUTE_POINTS * ROUTE_SPACING_M
ROUTE_SCALARS = ("junction_m", "no_junction", "stop_line_m", "no_stop_line")
# Per-frame interaction tags (analysis slices only, never model inputs).
TAGS = ("lead_vehicle", "red_light", "vru_yield", "junction", "turn_command", "stopped", "free")
STOPPED_MPS = 0.5
NUM_COMMANDS = 6
# Road-user classes of the sidecar (traffic lights are scene state, not actors).
CLASSES = ("vehicle", "pedestrian", "cyclist")
CLASS_ID = {name: i for i, name in enumerate(CLASSES)}
VEHICLE, PEDESTRIAN, CYCLIST = (CLASS_ID[c] for c in CLASSES)
N_CLASSES = len(CLASSES)
K = 5  # selected actors
KS = (3, 5)  # the K of Recall@K and Precision@K in the actor-interface health
N_SLOTS = 16  # the student interface's actor slots
# Output scales of the slot heads (a unit output is this much), also the units in which the
# scaled sidecar regression terms are measured, so that each starts near 1.
CENTRE_SCALE_M = 20.0
VELOCITY_SCALE_MPS = 5.0
DEPTH_SCALE_M = 10.0
SIZE_SCALE_M = 2.0

# --- sidecar relevance (paper §III-E and DESIGN §6) ------------------------------------------
W_D = 1.0
W_V = 1.5
W_TTC = 1.25
W_L = 0.75
W_VRU = 1.5
W_O = 0.5
DIST_SCALE_M = 20.0
RELVEL_SCALE_MPS = 10.0  # project choice
TTC_THRESHOLD_S = 3.0
MIN_CLOSING_SPEED_MPS = 0.1
CORRIDOR_RADIUS_M = 3.5  # route-corridor radius, for c_lane and c_overlap
ACTOR_RADIUS_M = 50.0
NEAR_M = 20.0  # "near" road users: the actor-count slices, centre errors, probes
HIGH_RELEVANCE = 3.0  # the "high relevance score present" slice (project choice)
EGO_PATH_FRAMES = T * WAYPOINT_STRIDE  # hindsight ego path: the waypoint horizon, every frame
MIN_VIEW_DEPTH_M = 0.1

LABELS_VERSION = 3  # 2: traffic lights and interaction tags; 3: the route ahead

GENERATOR_CONSTANTS = {
    "version": LABELS_VERSION,
    "w_d": W_D,
    "w_v": W_V,
    "w_ttc": W_TTC,
    "w_l": W_L,
    "w_vru": W_VRU,
    "w_o": W_O,
    "dist_scale_m": DIST_SCALE_M,
    "relvel_scale_mps": RELVEL_SCALE_MPS,
    "ttc_threshold_s": TTC_THRESHOLD_S,
    "min_closing_speed_mps": MIN_CLOSING_SPEED_MPS,
    "corridor_radius_m": CORRIDOR_RADIUS_M,
    "actor_radius_m": ACTOR_RADIUS_M,
    "k": K,
    "t": T,
    "t_a": T_A,
    "waypoint_stride": WAYPOINT_STRIDE,
    "ego_path_frames": EGO_PATH_FRAMES,
    "max_actors": MAX_ACTORS,
    "max_lights": MAX_LIGHTS,
    "route_points": ROUTE_POINTS,
    "route_spacing_m": ROUTE_SPACING_M,
    "route_scalars": list(ROUTE_SCALARS),
    "tags": list(TAGS),
    "stopped_mps": STOPPED_MPS,
    "min_view_depth_m": MIN_VIEW_DEPTH_M,
}


def generator_hash(constants: dict = GENERATOR_CONSTANTS) -> str:
    """A short, stable hash of the generator's constants and code version."""
    return hashlib.sha256(json.dumps(constants, sort_keys=True).encode()).hexdigest()[:16]
