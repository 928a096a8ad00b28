"""One canonical sample of a route, as users check that their data is read correctly
(``python -m datamodules inspect ROUTE_DIR --frame N [--json]``)."""

from __future__ import annotations

from pathlib import Path

from datamodules.constants import CLASSES, H
from datamodules.dataset import history_frames
from datamodules.errors import DataError
from datamodules.lmdrive.conventions import VIEWS, RoadOption
from datamodules.lmdrive.reader import Route, RouteInfo, parse_town_weather
from datamodules.sidecar.generator import RouteLabeler, image_size
from datamodules.sidecar.relevance import COMPONENTS


def _route(path: Path) -> Route:
    path = Path(path)
    if not (path / "measurements").is_dir():
        raise DataError(
            "not a route folder (no measurements/)", "pass one route folder of the dataset", path
        )
    meta_town, meta_weather = parse_town_weather(path.name)
    n = len(list((path / "measurements").glob("*.json")))
    route = Route(RouteInfo(path, path.name, meta_town, meta_weather, n))
    if route.meta:
        town, weather = parse_town_weather(path.name, route.meta)
        route.info = RouteInfo(path, path.name, town, weather, n)
    return route


def _f(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def inspect_sample(route_dir: Path, frame: int, history: int | None = None) -> dict:
    """The DESIGN §5 JSON shape of one sample (plus ``image_source``/``image_size``)."""
    route = _route(route_dir)
    if not 0 <= frame < route.num_frames:
        raise DataError(
            f"frame {frame} is out of range", f"pick 0..{route.num_frames - 1}", route.path
        )
    lab = RouteLabeler(route).frame(frame)
    hist = history_frames(frame, history or H)
    images = {v: [str(route.image_file(v, f)) if f >= 0 else None for f in hist] for v in VIEWS}
    actors = []
    for i, aid in enumerate(lab.actors.ids):
        view = int(lab.image_view[i])
        comps = {name: _f(lab.components[i, j]) for j, name in enumerate(COMPONENTS)}
        comps["total"] = _f(lab.total[i])
        actors.append(
            {
                "id": aid,
                "class": CLASSES[int(lab.actors.cls[i])],
                "x": _f(lab.actors.xy[i, 0]),
                "y": _f(lab.actors.xy[i, 1]),
                "yaw": _f(lab.actors.yaw[i]),
                "length": _f(lab.actors.size[i, 0]),
                "width": _f(lab.actors.size[i, 1]),
                "height": _f(lab.actors.size[i, 2]),
                "vx": _f(lab.actors.vel[i, 0]),
                "vy": _f(lab.actors.vel[i, 1]),
                "distance": _f(lab.actors.distance[i]),
                "view": VIEWS[view] if view >= 0 else None,
                "box": [_f(b, 4) for b in lab.image_box[i]] if view >= 0 else None,
                "depth": _f(lab.image_depth[i]) if view >= 0 else None,
                "relevance": comps,
                "relevant": bool(lab.relevant[i]),
                "selected_rank": int(lab.selected_rank[i]) if lab.selected_rank[i] >= 0 else None,
                "future": [[_f(p[0]), _f(p[1])] for p in lab.future[i, :, :2]],
                "future_mask": [bool(m) for m in lab.future_mask[i]],
            }
        )
    w, h = image_size(route)
    return {
        "route_id": route.info.name,
        "frame": frame,
        "town": route.info.town,
        "weather": route.info.weather,
        "inputs": {
            "images": images,
            "image_source": "rgb_full" if route.views_mode == "full" else "rgb_views",
            "image_size": [w, h],
            "ego": {
                "speed": _f(lab.ego[0]),
                "accel": _f(lab.ego[1]),
                "yaw_rate": _f(lab.ego[2], 4),
            },
            "command": int(lab.command),
            "target_point": [_f(lab.target_point[0]), _f(lab.target_point[1])],
        },
        "targets": {
            "waypoints": [[_f(p[0]), _f(p[1])] for p in lab.waypoints],
            "waypoint_mask": [bool(m) for m in lab.waypoint_mask],
        },
        "actors": actors,
    }


def render_text(s: dict) -> str:
    """A readable rendering of :func:`inspect_sample`'s dict."""
    inp, tgt = s["inputs"], s["targets"]
    lines = [
        f"route {s['route_id']}  frame {s['frame']}  town {s['town']}  weather {s['weather']}",
        f"images ({inp['image_source']}, {inp['image_size'][0]}x{inp['image_size'][1]} per view), oldest first:",
    ]
    for v, paths in inp["images"].items():
        lines.append(f"  {v:<5} " + "  ".join(p or "-" for p in paths))
    e = inp["ego"]
    lines.append(
        f"ego: speed {e['speed']:.2f} m/s  accel {e['accel']:.2f} m/s²  yaw rate {e['yaw_rate']:.4f} rad/s"
        f"   command {inp['command']} ({RoadOption(inp['command']).name})   target point {inp['target_point']}"
    )
    lines.append("waypoints (x forward, y left, m):")
    for k, (p, m) in enumerate(zip(tgt["waypoints"], tgt["waypoint_mask"], strict=True)):
        lines.append(
            f"  t+{0.5 * (k + 1):.1f}s  {p[0]:8.2f} {p[1]:8.2f}  {'valid' if m else 'invalid'}"
        )
    lines.append(f"actors ({len(s['actors'])} within 50 m, nearest first):")
    lines.append(
        "  id       class       x       y     yaw  dist  view   depth  "
        + " ".join(f"{c:>7}" for c in (*COMPONENTS, "total"))
        + "  rel  rank  future(valid)"
    )
    for a in s["actors"]:
        comps = " ".join(f"{a['relevance'][c]:7.2f}" for c in (*COMPONENTS, "total"))
        depth = f"{a['depth']:6.1f}" if a["depth"] is not None else "     -"
        rank = a["selected_rank"] if a["selected_rank"] is not None else "-"
        lines.append(
            f"  {a['id']:<8} {a['class']:<10} {a['x']:7.1f} {a['y']:7.1f} {a['yaw']:6.2f} {a['distance']:5.1f}"
            f"  {a['view'] or '-':<5} {depth}  {comps}  {'yes' if a['relevant'] else 'no ':<3}  {rank!s:>4}"
            f"  {sum(a['future_mask'])}/{len(a['future_mask'])}"
        )
    return "\n".join(lines)
