"""Headless multi-view rendering with moderngl on an EGL context.

All four rig cameras render into one framebuffer stacked like LMDrive's ``rgb_full``
(front, left, right, rear from top to bottom). A second colour attachment receives each
fragment's actor id, so the instance masks give exact per-view visibility at no extra
geometry cost. With dense targets a third attachment receives each fragment's road-layout
class and the depth buffer of the same pass is read back as metric depth
(``datamodules/sim/dense.py``). Static town geometry stays in one buffer, drawn tile by
tile after frustum and fog culling; road users and signal heads are instanced meshes.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from datamodules.lmdrive.conventions import CAMERA_RIG, Camera
from datamodules.sim.dense import LAYOUT_IGNORE, LAYOUT_LIGHT, LAYOUT_OTHER, depth_units
from datamodules.sim.errors import SimError
from datamodules.sim.meshes import MESH_FOR_TYPE, MESHES
from datamodules.sim.scene import StaticScene
from datamodules.sim.weather import Weather

NEAR_M = 0.25
FAR_M = 450.0
DRAW_DISTANCE_M = 300.0
DETAIL_DISTANCE_M = 110.0
SIGNAL_HEAD_Z = 2.9
SIGNAL_SIZE = (0.35, 0.35, 1.0)
INSTANCE_FLOATS = 17
MAX_INSTANCES = 4096
# The sky is drawn at this NDC depth, behind all geometry nearer than SKY_DEPTH_M.
SKY_NDC_Z = 0.9999
# Depth read back within this of the sky's is sky (the depth buffer's step there is ~4 cm).
SKY_MARGIN_M = 1.0

VEHICLE_PALETTE = np.array(
    [
        (0.92, 0.92, 0.9),
        (0.08, 0.08, 0.09),
        (0.62, 0.63, 0.65),
        (0.38, 0.39, 0.41),
        (0.65, 0.08, 0.07),
        (0.1, 0.2, 0.5),
        (0.05, 0.09, 0.2),
        (0.12, 0.3, 0.16),
        (0.72, 0.66, 0.52),
        (0.85, 0.7, 0.1),
        (0.45, 0.2, 0.1),
        (0.3, 0.5, 0.7),
    ],
    dtype=np.float32,
)
CLOTHES_PALETTE = np.array(
    [
        (0.8, 0.1, 0.1),
        (0.1, 0.3, 0.8),
        (0.9, 0.8, 0.2),
        (0.15, 0.6, 0.25),
        (0.9, 0.9, 0.9),
        (0.1, 0.1, 0.1),
        (0.6, 0.3, 0.7),
        (0.95, 0.5, 0.1),
        (0.4, 0.7, 0.9),
        (0.55, 0.35, 0.2),
    ],
    dtype=np.float32,
)
TROUSERS_PALETTE = np.array(
    [
        (0.1, 0.12, 0.25),
        (0.15, 0.15, 0.15),
        (0.35, 0.3, 0.22),
        (0.25, 0.25, 0.3),
        (0.5, 0.45, 0.35),
    ],
    dtype=np.float32,
)

_COMMON_FS = """
#version 330
uniform vec3 sun_dir;
uniform vec3 sun_color;
uniform vec3 ambient;
uniform vec3 horizon;
uniform float fog_density;
uniform float wetness;
uniform vec3 cam_pos;
uniform int night;
uniform vec3 ego_pos;
uniform vec2 ego_dir;
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_color;
flat in float v_emissive;
flat in float v_material;
flat in uint v_id;
flat in uint v_layout;
layout(location = 0) out vec4 frag_color;
layout(location = 1) out uint frag_id;
layout(location = 2) out uint frag_layout;
void main() {
    vec3 n = normalize(v_normal);
    vec3 col;
    if (v_emissive > 0.5) {
        col = v_color;
    } else {
        float diff = max(dot(n, sun_dir), 0.0);
        float hemi = 0.55 + 0.45 * n.z;
        vec3 light = sun_color * diff + ambient * hemi;
        if (night == 1) {
            vec3 d = v_pos - ego_pos;
            float dist = length(d);
            float c = dot(normalize(d.xy + 1e-6), ego_dir);
            float spot = smoothstep(0.82, 0.96, c) * clamp(1.0 - dist / 50.0, 0.0, 1.0);
            light += vec3(1.0, 0.95, 0.8) * spot * (0.35 + 0.65 * max(dot(n, -d / max(dist, 1e-3)), 0.0)) * 1.4;
            light += vec3(0.05, 0.045, 0.04);
        }
        col = v_color * light;
        if (v_material > 7.5 && wetness > 0.0) {
            vec3 view = normalize(cam_pos - v_pos);
            float fres = pow(1.0 - max(dot(n, view), 0.0), 4.0);
            col = col * (1.0 - 0.35 * wetness) + horizon * fres * 0.6 * wetness;
        }
    }
    float dist = length(v_pos - cam_pos);
    float fog = exp(-fog_density * dist * dist);
    frag_color = vec4(mix(horizon, col, fog), 1.0);
    frag_id = v_id;
    frag_layout = v_layout;
}
"""

_STATIC_VS = """
#version 330
uniform mat4 view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in float in_paint;
in float in_layout;
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
flat out float v_emissive;
flat out float v_material;
flat out uint v_id;
flat out uint v_layout;
void main() {
    v_pos = in_pos;
    v_normal = in_normal;
    v_color = in_color;
    v_emissive = 0.0;
    v_material = in_paint;
    v_id = 0u;
    v_layout = uint(in_layout + 0.5);
    gl_Position = view_proj * vec4(in_pos, 1.0);
}
"""

_ACTOR_VS = """
#version 330
uniform mat4 view_proj;
uniform int night;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in float in_paint;
in vec3 i_pos;
in float i_yaw;
in vec3 i_scale;
in vec3 i_color_a;
in vec3 i_color_b;
in float i_state;
in float i_id;
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
flat out float v_emissive;
flat out float v_material;
flat out uint v_id;
flat out uint v_layout;
void main() {
    float c = cos(i_yaw);
    float s = sin(i_yaw);
    vec3 p = in_pos * i_scale;
    vec3 world = vec3(c * p.x - s * p.y, s * p.x + c * p.y, p.z) + i_pos;
    vec3 n = in_normal / i_scale;
    v_normal = vec3(c * n.x - s * n.y, s * n.x + c * n.y, n.z);
    v_pos = world;
    v_emissive = 0.0;
    v_material = 0.0;
    int paint = int(in_paint + 0.5);
    vec3 col = in_color;
    if (paint == 1) col = i_color_a;
    else if (paint == 2) col = i_color_b;
    else if (paint == 3) {
        if (night == 1) { col = vec3(1.0, 0.97, 0.85); v_emissive = 1.0; }
    } else if (paint == 4) {
        if (i_state > 0.5) { col = vec3(1.0, 0.1, 0.08); v_emissive = 1.0; }
        else if (night == 1) { col = vec3(0.6, 0.05, 0.04); v_emissive = 1.0; }
    } else if (paint >= 5 && paint <= 7) {
        int lamp = paint - 5;
        if (int(i_state + 0.5) == lamp) {
            col = lamp == 0 ? vec3(1.0, 0.12, 0.08) : (lamp == 1 ? vec3(1.0, 0.75, 0.05) : vec3(0.1, 1.0, 0.35));
            v_emissive = 1.0;
        } else {
            col = vec3(0.08, 0.08, 0.08);
        }
    }
    v_color = col;
    v_id = paint == 9 ? 0u : uint(i_id + 0.5);
    // Signal heads carry id 0; every other instance is a road user (its shadow included).
    v_layout = i_id < 0.5 ? LAYOUT_LIGHT : LAYOUT_IGNORE;
    gl_Position = view_proj * vec4(world, 1.0);
}
"""

_SKY_VS = """
#version 330
in vec2 in_ndc;
out vec2 v_ndc;
void main() { v_ndc = in_ndc; gl_Position = vec4(in_ndc, SKY_NDC_Z, 1.0); }
"""

_SKY_FS = """
#version 330
uniform mat4 inv_view_proj;
uniform vec3 sun_dir;
uniform vec3 sun_color;
uniform vec3 horizon;
uniform vec3 zenith;
uniform int night;
in vec2 v_ndc;
layout(location = 0) out vec4 frag_color;
layout(location = 1) out uint frag_id;
layout(location = 2) out uint frag_layout;
void main() {
    vec4 a = inv_view_proj * vec4(v_ndc, -1.0, 1.0);
    vec4 b = inv_view_proj * vec4(v_ndc, 1.0, 1.0);
    vec3 dir = normalize(b.xyz / b.w - a.xyz / a.w);
    float e = clamp(dir.z, 0.0, 1.0);
    vec3 col = mix(horizon, zenith, pow(e, 0.45));
    if (night == 0) {
        float sd = max(dot(dir, sun_dir), 0.0);
        col += sun_color * (pow(sd, 400.0) * 3.0 + pow(sd, 12.0) * 0.25);
    }
    frag_color = vec4(col, 1.0);
    frag_id = 0u;
    frag_layout = LAYOUT_OTHER;
}
"""


def _shader(source: str) -> str:
    """A shader with the constants it shares with Python defined after its version line."""
    version, rest = source.lstrip().split("\n", 1)
    defines = {
        "LAYOUT_LIGHT": f"{LAYOUT_LIGHT}u",
        "LAYOUT_IGNORE": f"{LAYOUT_IGNORE}u",
        "LAYOUT_OTHER": f"{LAYOUT_OTHER}u",
        "SKY_NDC_Z": repr(SKY_NDC_Z),
    }
    lines = "".join(f"#define {k} {v}\n" for k, v in defines.items())
    return f"{version}\n{lines}{rest}"


def _load_triton_first() -> None:
    """Mesa's llvmpipe and Triton (which torch imports lazily) each carry their own LLVM;
    once Mesa's is loaded, importing Triton's extension crashes the process. Loaded in the
    other order both work, so a process that may later train or serve a model loads
    Triton (when installed) before its first GL context."""
    import importlib.util

    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


def create_context():
    """A standalone EGL context; ``RU_SIDECAR_EGL`` may name the libEGL to load."""
    import moderngl

    _load_triton_first()

    libegl = os.environ.get("RU_SIDECAR_EGL")
    kwargs = {"backend": "egl"}
    if libegl:
        kwargs["libegl"] = libegl
    try:
        return moderngl.create_standalone_context(require=330, **kwargs)
    except Exception as exc:
        raise SimError(
            f"no headless OpenGL (EGL) context could be created: {exc}",
            "install Mesa's EGL: apt-get install -y libegl1 libgl1-mesa-dri "
            "(or point RU_SIDECAR_EGL at your libEGL.so)",
        ) from exc


def view_matrix(eye: np.ndarray, yaw: float) -> np.ndarray:
    """Right-handed look-at along heading ``yaw`` (z up), OpenGL camera convention."""
    f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    s = np.cross(f, up)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[0, 3], m[1, 3], m[2, 3] = -s @ eye, -u @ eye, f @ eye
    return m


def projection_matrix(width: int, height: int, fov_deg: float) -> np.ndarray:
    """Perspective with the rig's horizontal field of view (f = W / (2 tan(fov/2)))."""
    tx = math.tan(math.radians(fov_deg) / 2.0)
    ty = tx * height / width
    n, f = NEAR_M, FAR_M
    return np.array(
        [
            [1.0 / tx, 0, 0, 0],
            [0, 1.0 / ty, 0, 0],
            [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0, 0, -1, 0],
        ]
    )


def camera_pose(
    cam: Camera, ego_x: float, ego_y: float, ego_yaw: float
) -> tuple[np.ndarray, float]:
    """World position and yaw of a rig camera on an ego at (x, y, yaw), SUMO coordinates."""
    c, s = math.cos(ego_yaw), math.sin(ego_yaw)
    # The rig's y is CARLA's (right); the canonical ego frame's y is left.
    ox, oy = cam.x, -cam.y
    eye = np.array([ego_x + c * ox - s * oy, ego_y + s * ox + c * oy, cam.z])
    return eye, ego_yaw + cam.yaw_ego_rad


def linear_depth(window_z: np.ndarray) -> np.ndarray:
    """Depth-buffer values in [0, 1] to metres along the camera axis (the projection's
    near and far planes)."""
    n, f = NEAR_M, FAR_M
    ndc = 2.0 * np.asarray(window_z, dtype=np.float64) - 1.0
    return 2.0 * f * n / (f + n - ndc * (f - n))


SKY_DEPTH_M = float(linear_depth(np.array((SKY_NDC_Z + 1.0) / 2.0)))


@dataclass
class RenderOutput:
    rgb: np.ndarray  # [4H, W, 3] uint8, views stacked front/left/right/rear
    ids: np.ndarray | None  # [4H, W] uint16 actor ids, 0 for background
    depth: np.ndarray | None = None  # [4H, W] uint16 centimetres (datamodules.sim.dense)
    layout: np.ndarray | None = None  # [4H, W] uint8 road-layout classes


class Renderer:
    """Renders one town's frames; built once per worker and town."""

    def __init__(self, scene: StaticScene, width: int, height: int, ctx=None):
        import moderngl

        self.mgl = moderngl
        self.ctx = ctx or create_context()
        self.width, self.height = width, height
        self.scene = scene
        ctx = self.ctx
        common_fs = _shader(_COMMON_FS)
        self.static_prog = ctx.program(vertex_shader=_shader(_STATIC_VS), fragment_shader=common_fs)
        self.actor_prog = ctx.program(vertex_shader=_shader(_ACTOR_VS), fragment_shader=common_fs)
        self.sky_prog = ctx.program(
            vertex_shader=_shader(_SKY_VS), fragment_shader=_shader(_SKY_FS)
        )
        self.static_vbo = ctx.buffer(scene.vertices.astype("f4").tobytes())
        self.layout_vbo = ctx.buffer(scene.layout.astype("f4").tobytes())
        layout = ("3f 3f 3f 1f", "in_pos", "in_normal", "in_color", "in_paint")
        self.static_vao = ctx.vertex_array(
            self.static_prog,
            [(self.static_vbo, *layout), (self.layout_vbo, "1f", "in_layout")],
        )
        sky = np.array([[-1, -1], [3, -1], [-1, 3]], dtype="f4")
        self.sky_vao = ctx.vertex_array(
            self.sky_prog, [(ctx.buffer(sky.tobytes()), "2f", "in_ndc")]
        )
        self.meshes = {}
        for name, build in MESHES.items():
            mesh = ctx.buffer(build().astype("f4").tobytes())
            inst = ctx.buffer(reserve=MAX_INSTANCES * INSTANCE_FLOATS * 4, dynamic=True)
            vao = ctx.vertex_array(
                self.actor_prog,
                [
                    (mesh, *layout),
                    (
                        inst,
                        "3f 1f 3f 3f 3f 1f 1f/i",
                        "i_pos",
                        "i_yaw",
                        "i_scale",
                        "i_color_a",
                        "i_color_b",
                        "i_state",
                        "i_id",
                    ),
                ],
            )
            self.meshes[name] = (vao, inst)
        size = (width, height * len(CAMERA_RIG))
        self.color_rb = ctx.renderbuffer(size, components=4)
        self.id_rb = ctx.renderbuffer(size, components=1, dtype="u2")
        self.depth_rb = ctx.depth_renderbuffer(size)
        self.fbo = ctx.framebuffer(
            color_attachments=[self.color_rb, self.id_rb], depth_attachment=self.depth_rb
        )
        # Built on the first frame that asks for dense targets: without them no fragment
        # writes the layout attachment.
        self.dense_fbo = None
        self.proj = projection_matrix(width, height, CAMERA_RIG[0].fov_deg)
        self.tile_boxes = np.array([t[2] for t in scene.tiles])  # [n, 2, 3]
        self.tile_detail = np.array([t[3] for t in scene.tiles], dtype=bool)
        self.tile_ranges = [(t[0], t[1]) for t in scene.tiles]
        b = self.tile_boxes
        corners = [
            np.stack([b[:, i >> 2 & 1, 0], b[:, i >> 1 & 1, 1], b[:, i & 1, 2]], -1)
            for i in range(8)
        ]
        corners = np.stack(corners, axis=1)
        self.tile_corners = np.concatenate([corners, np.ones((*corners.shape[:2], 1))], axis=-1)
        self._weather_id: int | None = None

    @staticmethod
    def _set(prog, name: str, value) -> None:
        """Set a uniform if the linker kept it (unused uniforms are optimised away)."""
        if name in prog:
            prog[name].value = value

    def _set_weather(self, weather: Weather, prog) -> None:
        for name, value in (
            ("sun_dir", weather.sun_direction),
            ("sun_color", weather.sun_color),
            ("horizon", weather.horizon),
            ("ambient", weather.ambient),
            ("zenith", weather.zenith),
            ("fog_density", weather.fog_density),
            ("wetness", weather.wetness),
            ("night", int(weather.night)),
        ):
            self._set(prog, name, value)

    def _instances(self, actors, heads) -> dict[str, np.ndarray]:
        groups: dict[str, list] = {name: [] for name in self.meshes}
        for a in actors:
            mesh = MESH_FOR_TYPE.get(a.type_id, "car")
            if mesh == "pedestrian":
                ca = CLOTHES_PALETTE[a.color % len(CLOTHES_PALETTE)]
                cb = TROUSERS_PALETTE[(a.color >> 4) % len(TROUSERS_PALETTE)]
            elif mesh == "cyclist":
                ca = CLOTHES_PALETTE[a.color % len(CLOTHES_PALETTE)]
                cb = VEHICLE_PALETTE[(a.color >> 4) % len(VEHICLE_PALETTE)]
            else:
                ca = VEHICLE_PALETTE[a.color % len(VEHICLE_PALETTE)]
                cb = ca
            z = 0.0
            groups[mesh].append(
                [
                    a.x,
                    a.y,
                    z,
                    a.yaw,
                    a.length,
                    a.width,
                    a.height,
                    *ca,
                    *cb,
                    float(a.braking),
                    float(a.uid),
                ]
            )
        for head, state in heads:
            groups["signal"].append(
                [
                    head.x,
                    head.y,
                    SIGNAL_HEAD_Z,
                    head.yaw + math.pi,
                    *SIGNAL_SIZE,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    float(int(state)),
                    0.0,
                ]
            )
        return {k: np.asarray(v, dtype="f4") for k, v in groups.items() if v}

    def _visible_tiles(self, view_proj: np.ndarray, eye: np.ndarray, max_dist: float) -> np.ndarray:
        """Tiles inside the view frustum and within draw distance (shorter for details),
        nearest first so the depth test rejects hidden fragments before shading them."""
        boxes = self.tile_boxes
        clip = self.tile_corners @ view_proj.T  # [n, 8, 4]
        w = clip[..., 3]
        outside = np.zeros(len(boxes), dtype=bool)
        for axis in range(3):
            outside |= np.all(clip[..., axis] > w, axis=1)
            outside |= np.all(clip[..., axis] < -w, axis=1)
        nearest = np.clip(eye, boxes[:, 0], boxes[:, 1])
        dist = np.linalg.norm(nearest - eye, axis=1)
        limit = np.where(self.tile_detail, min(max_dist, DETAIL_DISTANCE_M), max_dist)
        keep = np.nonzero(~(outside | (dist > limit)))[0]
        return keep[np.argsort(dist[keep], kind="stable")]

    def _dense_framebuffer(self):
        if self.dense_fbo is None:
            size = (self.width, self.height * len(CAMERA_RIG))
            self.layout_rb = self.ctx.renderbuffer(size, components=1, dtype="u1")
            self.dense_fbo = self.ctx.framebuffer(
                color_attachments=[self.color_rb, self.id_rb, self.layout_rb],
                depth_attachment=self.depth_rb,
            )
        return self.dense_fbo

    def render(
        self, ego, actors, heads, weather: Weather, masks: bool = True, dense: bool = False
    ) -> RenderOutput:
        """Draw the rig's four views of one frame.

        ``ego`` and ``actors`` carry SUMO-frame centres and yaws; ``heads`` is a list of
        (LightHead, LightState). The ego itself is not drawn. ``dense`` also returns the
        pass's depth and road layout (the colour and id pixels are the same either way).
        """
        ctx, w, h = self.ctx, self.width, self.height
        fbo = self._dense_framebuffer() if dense else self.fbo
        fbo.use()
        ctx.enable(self.mgl.DEPTH_TEST)
        # Every surface is wound counter-clockwise seen from outside: back faces are skipped.
        ctx.enable(self.mgl.CULL_FACE)
        fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        if weather.weather_id != self._weather_id:
            for prog in (self.static_prog, self.actor_prog, self.sky_prog):
                self._set_weather(weather, prog)
            self._weather_id = weather.weather_id
        groups = self._instances(actors, heads)
        for name, data in groups.items():
            _, buf = self.meshes[name]
            buf.write(data[:MAX_INSTANCES].tobytes())
        # Beyond this the fog leaves less than 10 % of a surface's own colour.
        max_dist = min(DRAW_DISTANCE_M, math.sqrt(2.3 / max(weather.fog_density, 1e-9)))
        ego_dir = (math.cos(ego.yaw), math.sin(ego.yaw))
        for i, cam in enumerate(CAMERA_RIG):
            eye, yaw = camera_pose(cam, ego.x, ego.y, ego.yaw)
            view_proj = self.proj @ view_matrix(eye, yaw)
            vp_bytes = view_proj.T.astype("f4").tobytes()
            fbo.viewport = (0, (len(CAMERA_RIG) - 1 - i) * h, w, h)
            for prog in (self.static_prog, self.actor_prog):
                prog["view_proj"].write(vp_bytes)
                self._set(prog, "cam_pos", tuple(eye))
                self._set(prog, "ego_pos", (ego.x, ego.y, 0.7))
                self._set(prog, "ego_dir", ego_dir)
            # Nearest first: road users, then town tiles, the ground, and the sky behind all.
            for name, data in groups.items():
                self.meshes[name][0].render(
                    self.mgl.TRIANGLES, instances=min(len(data), MAX_INSTANCES)
                )
            # Direct draws, not one indirect multi-draw: llvmpipe flushes the whole scene to
            # read an indirect buffer, which costs more than the calls it saves.
            for t in self._visible_tiles(view_proj, eye, max_dist):
                first, count = self.tile_ranges[t]
                self.static_vao.render(self.mgl.TRIANGLES, vertices=int(count), first=int(first))
            first, count = self.scene.backdrop
            self.static_vao.render(self.mgl.TRIANGLES, vertices=count, first=first)
            self.sky_prog["inv_view_proj"].write(np.linalg.inv(view_proj).T.astype("f4").tobytes())
            self.sky_vao.render(self.mgl.TRIANGLES)
        rows = h * len(CAMERA_RIG)
        rgb = np.frombuffer(fbo.read(components=3, attachment=0), dtype=np.uint8)
        rgb = rgb.reshape(rows, w, 3)[::-1]
        ids = depth = layout = None
        if masks:
            raw = fbo.read(components=1, attachment=1, dtype="u2")
            ids = np.frombuffer(raw, dtype=np.uint16).reshape(rows, w)[::-1]
        if dense:
            raw = fbo.read(components=1, attachment=-1, dtype="f4")
            metres = linear_depth(np.frombuffer(raw, dtype=np.float32).reshape(rows, w)[::-1])
            depth = depth_units(metres, metres < SKY_DEPTH_M - SKY_MARGIN_M)
            raw = fbo.read(components=1, attachment=2, dtype="u1")
            layout = np.frombuffer(raw, dtype=np.uint8).reshape(rows, w)[::-1]
        return RenderOutput(
            *(None if a is None else np.ascontiguousarray(a) for a in (rgb, ids, depth, layout))
        )

    def release(self) -> None:
        self.ctx.release()
