"""Town presets built with SUMO's ``netgenerate`` and cached, deterministically, on first use."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import sumo

from datamodules.sim.errors import SimError


@dataclass(frozen=True)
class TownPreset:
    """One town: its network generator arguments and the traffic it carries.

    Densities are SUMO ``randomTrips`` insertion densities (departures per hour per km of
    lane); each route draws its own values uniformly inside these ranges.
    """

    name: str
    number: int
    layout: str
    netgenerate_args: tuple[str, ...]
    vehicle_density: tuple[float, float]
    pedestrian_density: tuple[float, float]
    bicycle_density: tuple[float, float]
    description: str

    @property
    def town_id(self) -> str:
        """The town's name as it appears in LMDrive folder names (``town01``)."""
        return f"town{self.number:02d}"


_COMMON = (
    "--sidewalks.guess",
    "--sidewalks.guess.max-speed",
    "30",
    "--crossings.guess",
    "--crossings.guess.speed-threshold",
    "30",
    "--default.sidewalk-width",
    "2.5",
    "--default.crossing-width",
    "4",
    "--default.junctions.radius",
    "6",
    "--no-turnarounds",
    "true",
    "--junctions.corner-detail",
    "5",
    "--tls.cycle.time",
    "40",
    "--tls.default-type",
    "actuated",
    "--tls.yellow.time",
    "3",
)

TOWNS: tuple[TownPreset, ...] = (
    TownPreset(
        name="grid",
        number=1,
        layout="grid",
        netgenerate_args=(
            "--grid",
            "--grid.number",
            "5",
            "--grid.length",
            "110",
            "--grid.attach-length",
            "60",
            "--default.lanenumber",
            "1",
            "--default.speed",
            "13.89",
            "--default.junctions.type",
            "traffic_light",
        ),
        vehicle_density=(140.0, 240.0),
        pedestrian_density=(200.0, 350.0),
        bicycle_density=(18.0, 36.0),
        description="5x5 grid, 110 m blocks, one lane each way, 50 km/h, lights everywhere",
    ),
    TownPreset(
        name="arterial",
        number=2,
        layout="grid",
        netgenerate_args=(
            "--grid",
            "--grid.x-number",
            "5",
            "--grid.y-number",
            "4",
            "--grid.x-length",
            "150",
            "--grid.y-length",
            "100",
            "--grid.attach-length",
            "80",
            "--default.lanenumber",
            "2",
            "--default.speed",
            "16.67",
            "--default.junctions.type",
            "traffic_light",
        ),
        vehicle_density=(130.0, 220.0),
        pedestrian_density=(180.0, 320.0),
        bicycle_density=(14.0, 30.0),
        description="5x4 grid of long blocks, two lanes each way, 60 km/h, lights everywhere",
    ),
    TownPreset(
        name="spider",
        number=3,
        layout="spider",
        netgenerate_args=(
            "--spider",
            "--spider.arm-number",
            "6",
            "--spider.circle-number",
            "3",
            "--spider.space-radius",
            "90",
            "--spider.omit-center",
            "--default.lanenumber",
            "2",
            "--default.speed",
            "13.89",
            "--tls.guess",
            "--tls.guess.threshold",
            "0",
        ),
        vehicle_density=(100.0, 180.0),
        pedestrian_density=(180.0, 320.0),
        bicycle_density=(16.0, 32.0),
        description="radial town: 6 arms, 3 rings, two lanes, 50 km/h, guessed lights",
    ),
    TownPreset(
        name="random",
        number=4,
        layout="random",
        netgenerate_args=(
            "--rand",
            "--rand.iterations",
            "70",
            "--rand.grid",
            "--rand.min-distance",
            "90",
            "--rand.max-distance",
            "180",
            "--rand.connectivity",
            "0.9",
            "--random-lanenumber",
            "--default.lanenumber",
            "2",
            "--default.speed",
            "11.11",
            # Lights where four 40 km/h arms meet; smaller junctions keep priority rules.
            "--tls.guess",
            "--tls.guess.threshold",
            "40",
        ),
        vehicle_density=(130.0, 220.0),
        pedestrian_density=(180.0, 320.0),
        bicycle_density=(14.0, 30.0),
        description="irregular random town, one or two lanes, 40 km/h, lights at four-way junctions",
    ),
    TownPreset(
        name="boulevard",
        number=5,
        layout="grid",
        netgenerate_args=(
            "--grid",
            "--grid.x-number",
            "3",
            "--grid.y-number",
            "6",
            "--grid.x-length",
            "200",
            "--grid.y-length",
            "80",
            "--grid.attach-length",
            "80",
            "--default.lanenumber",
            "3",
            "--default.speed",
            "19.44",
            "--default.junctions.type",
            "traffic_light",
        ),
        vehicle_density=(110.0, 200.0),
        pedestrian_density=(160.0, 300.0),
        bicycle_density=(12.0, 26.0),
        description="3x6 grid of wide boulevards, three lanes each way, 70 km/h",
    ),
)

TOWN_BY_NAME: dict[str, TownPreset] = {t.name: t for t in TOWNS} | {t.town_id: t for t in TOWNS}


def get_town(name: str) -> TownPreset:
    """Look a town up by preset name (``grid``) or folder id (``town01``)."""
    try:
        return TOWN_BY_NAME[name]
    except KeyError:
        known = ", ".join(f"{t.name} ({t.town_id})" for t in TOWNS)
        raise SimError(f"unknown town {name!r}", f"choose one of: {known}") from None


def cache_root() -> Path:
    """Where built towns live: ``$RU_SIDECAR_CACHE`` or ``~/.cache/ru_sidecar``."""
    env = os.environ.get("RU_SIDECAR_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base if env else base / "ru_sidecar"


def sumo_version() -> str:
    try:
        return metadata.version("eclipse-sumo")
    except metadata.PackageNotFoundError:
        return "unknown"


def _tool(name: str) -> str:
    path = Path(sumo.SUMO_HOME) / "bin" / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        raise SimError(
            f"SUMO's {name} binary was not found",
            "install the SUMO wheels: pip install eclipse-sumo libsumo sumolib",
        )
    return found


def town_fingerprint(town: TownPreset) -> str:
    text = "\0".join((*town.netgenerate_args, *_COMMON, sumo_version()))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def build_town(town: TownPreset, cache: Path | None = None) -> Path:
    """Return the town's ``.net.xml``, building it first if the cache lacks it.

    The build runs in a temporary folder renamed into place, so concurrent workers and
    interrupted builds never leave a half-written network behind.
    """
    cache = cache or cache_root()
    target = cache / "towns" / f"{town.town_id}_{town.name}_{town_fingerprint(town)}"
    net = target / "town.net.xml"
    if net.exists():
        return net
    try:
        (cache / "towns").mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{town.name}-", dir=cache / "towns"))
    except OSError as exc:
        raise SimError(
            f"cannot create the town cache under {cache}: {exc.strerror}",
            "set RU_SIDECAR_CACHE to a writable folder",
        ) from exc
    cmd = [
        _tool("netgenerate"),
        *town.netgenerate_args,
        *_COMMON,
        "--seed",
        str(town.number),
        "--output-file",
        str(tmp / "town.net.xml"),
        "--no-warnings",
        "true",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not (tmp / "town.net.xml").exists():
        shutil.rmtree(tmp, ignore_errors=True)
        raise SimError(
            f"netgenerate failed for town {town.name}: {proc.stderr.strip()[-400:]}",
            "check the SUMO installation (pip install --force-reinstall eclipse-sumo)",
        )
    try:
        tmp.rename(target)
    except OSError:
        # Another worker finished the same build first; its result is identical.
        shutil.rmtree(tmp, ignore_errors=True)
    return net
