"""Traffic demand for one route, made with SUMO's own ``randomTrips`` tool.

Cars, vans, trucks and buses share one vehicle-type distribution; cyclists ride bicycles
on the road lanes; pedestrians walk the sidewalks and use the crossings. Every file is a
function of the route seed, so a route's traffic is reproducible.
"""

from __future__ import annotations

import contextlib
import io
import os
import random
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import sumo
import sumolib

from datamodules.sim.errors import SimError


@dataclass(frozen=True)
class VehicleKind:
    """A SUMO vehicle type and how it looks; sizes are metres, ``share`` its draw weight."""

    type_id: str
    vclass: str
    length: float
    width: float
    height: float
    share: float
    max_speed: float = 40.0
    accel: float = 2.6
    decel: float = 4.5


VEHICLE_KINDS: tuple[VehicleKind, ...] = (
    VehicleKind("sedan", "passenger", 4.6, 1.85, 1.45, 0.38),
    VehicleKind("hatchback", "passenger", 3.9, 1.75, 1.50, 0.22),
    VehicleKind("suv", "passenger", 4.9, 1.95, 1.80, 0.18),
    VehicleKind("van", "delivery", 5.4, 2.05, 2.30, 0.12, accel=2.0),
    VehicleKind("truck", "truck", 8.2, 2.50, 3.40, 0.06, max_speed=25.0, accel=1.3, decel=4.0),
    VehicleKind("bus", "bus", 11.5, 2.55, 3.20, 0.04, max_speed=22.0, accel=1.2, decel=4.0),
)
BICYCLE = VehicleKind(
    "bicycle", "bicycle", 1.8, 0.65, 1.75, 1.0, max_speed=6.0, accel=1.2, decel=3.0
)
EGO = VehicleKind("ego", "passenger", 4.6, 1.85, 1.45, 0.0)
PEDESTRIAN_SIZE = (0.35, 0.55, 1.75)
# Demand this many seconds old at the simulation start is placed in the town at t = 0.
PRELOAD_S = 120.0

KIND_BY_TYPE: dict[str, VehicleKind] = {k.type_id: k for k in (*VEHICLE_KINDS, BICYCLE, EGO)}


def _vtype(kind: VehicleKind, extra: str = "") -> str:
    return (
        f'    <vType id="{kind.type_id}" vClass="{kind.vclass}" length="{kind.length}" '
        f'width="{kind.width}" height="{kind.height}" maxSpeed="{kind.max_speed}" '
        f'accel="{kind.accel}" decel="{kind.decel}" minGap="2.0"{extra}/>'
    )


def vtypes_xml() -> str:
    """The additional file with every vehicle and person type the towns use."""
    lines = ["<additional>", '    <vTypeDistribution id="vehmix">']
    for kind in VEHICLE_KINDS:
        lines.append("    " + _vtype(kind, f' probability="{kind.share}" speedDev="0.1"'))
    lines.append("    </vTypeDistribution>")
    lines.append(_vtype(BICYCLE, ' speedDev="0.15" latAlignment="right"'))
    # The expert: SUMO's Krauss model without driver imperfection, at the speed limit.
    lines.append(_vtype(EGO, ' sigma="0" speedFactor="1.0" speedDev="0"'))
    length, width, height = PEDESTRIAN_SIZE
    lines.append(
        f'    <vType id="walker" vClass="pedestrian" length="{length}" width="{width}" '
        f'height="{height}" speedFactor="normc(1,0.15,0.6,1.4)"/>'
    )
    lines.append("</additional>")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Densities:
    """Insertion densities drawn for one route (departures per hour per km of lane)."""

    vehicles: float
    pedestrians: float
    bicycles: float


def _random_trips(args: list[str]) -> None:
    """Run ``randomTrips.main`` in-process: no interpreter start-up per file."""
    tools = str(Path(sumo.SUMO_HOME) / "tools")
    if tools not in sys.path:
        sys.path.append(tools)
    import randomTrips  # type: ignore[import-not-found]

    state = random.getstate()
    out = io.StringIO()
    try:
        # randomTrips only reads the network: parse each town once per process.
        randomTrips.sumolib.net.readNet = _cached_read_net
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            randomTrips.main(randomTrips.get_options(args))
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise SimError(
                f"randomTrips failed: {out.getvalue().strip()[-400:]}",
                "check the town network and the SUMO installation",
            ) from None
    except Exception as exc:
        raise SimError(
            f"randomTrips failed: {exc}", "check the town network and the SUMO installation"
        ) from exc
    finally:
        randomTrips.sumolib.net.readNet = _READ_NET
        random.setstate(state)


_NETS: dict[tuple, object] = {}
_READ_NET = sumolib.net.readNet


def _cached_read_net(path, **kwargs):
    stat = os.stat(path)
    key = (str(path), stat.st_mtime_ns, stat.st_size, tuple(sorted(kwargs.items())))
    if key not in _NETS:
        _NETS.clear()
        _NETS[key] = _READ_NET(path, **kwargs)
    return _NETS[key]


def _preload(path: Path) -> None:
    """Shift departures ``PRELOAD_S`` earlier; those before the start depart at 0 from random
    positions, so the town is populated at once instead of after minutes of warm-up."""

    def shift(m: re.Match) -> str:
        return f'{m.group(1)}depart="{max(0.0, float(m.group(2)) - PRELOAD_S):.2f}"'

    text = re.sub(
        r'(<(?:trip|person|vehicle)\b[^>]*?\s)depart="([0-9.]+)"', shift, path.read_text()
    )
    path.write_text(text)


# randomTrips options per kind of road user: (trip file, density field, options in order).
TRIP_KINDS = (
    (
        "vehicles",
        "vehicles",
        {
            "--vclass": "passenger",
            "--fringe-factor": "2",
            "--min-distance": "150",
            "--trip-attributes": 'type="vehmix" departLane="best" departSpeed="max" departPos="random"',
            "--prefix": "v",
        },
    ),
    (
        "bicycles",
        "bicycles",
        {
            "--vclass": "bicycle",
            "--min-distance": "100",
            "--trip-attributes": 'type="bicycle" departLane="best" departPos="random"',
            "--prefix": "b",
        },
    ),
    (
        "pedestrians",
        "pedestrians",
        {
            "--pedestrians": None,
            "--min-distance": "60",
            "--max-distance": "600",
            "--trip-attributes": 'type="walker" departPos="random"',
            "--prefix": "p",
        },
    ),
)


def _options(options: dict[str, str | None]) -> list[str]:
    return [a for k, v in options.items() for a in ((k,) if v is None else (k, v))]


def write_demand(net: Path, out_dir: Path, seed: int, end_s: float, dens: Densities) -> list[Path]:
    """Write the vehicle, bicycle and pedestrian trip files for one route."""
    vtypes = out_dir / "vtypes.add.xml"
    vtypes.write_text(vtypes_xml())
    span = f"{end_s + PRELOAD_S:.1f}"
    # SUMO routes the trips at insertion and drops the unroutable ones (--ignore-route-errors),
    # so the duarouter validation pass is skipped.
    common = ["-n", str(net), "-a", str(vtypes), "-b", "0", "-e", span]
    common += ["--random-depart", "--no-validate"]
    files = []
    for offset, (name, field_name, extra) in enumerate(TRIP_KINDS):
        density = getattr(dens, field_name)
        if density <= 0:
            continue
        path = out_dir / f"{name}.trips.xml"
        seed_args = ["--seed", str(seed * 7 + offset)]
        _random_trips(
            [
                *common,
                "--insertion-density",
                f"{density:.3f}",
                *seed_args,
                *_options(extra),
                "-o",
                str(path),
            ]
        )
        _preload(path)
        files.append(path)
    return [vtypes, *files]
