"""The report's ladder-wide figures: one colour per row across figures, and the route
figure over the trained rows only."""

import numpy as np
from matplotlib.image import imread

from lit_modules.presets import ALL
from reports.build import _route_deltas
from reports.figures import route_delta_figure, row_colours


def test_every_row_of_the_full_ladder_has_its_own_colour_whatever_the_report_shows():
    colours = row_colours(ALL)
    assert list(colours) == list(ALL)
    assert len(set(colours.values())) == len(ALL)
    assert row_colours(["ru_sidecar", "wp_student"])["ru_sidecar"] == colours["ru_sidecar"]
    other = row_colours(["custom", "plain_wp"])
    assert other["plain_wp"] == colours["plain_wp"]
    assert other["custom"] not in colours.values()


def test_the_route_figure_leaves_out_parameter_free_rows_and_grows_with_the_rows(tmp_path):
    deltas = {"r1": 0.1, "r2": -0.2}
    results = {
        "route_paired": [
            {"config": c, "route_delta": {r: d + i for r, d in deltas.items()}}
            for i, c in enumerate(("wp_student", "ru_sidecar", "ego_status", "const_vel"))
        ]
    }
    shown = _route_deltas(results)
    assert list(shown) == ["wp_student", "ru_sidecar", "ego_status"]
    np.testing.assert_allclose(shown["ru_sidecar"], [1.1, 0.8])
    names = {c: ALL[c].name for c in shown}
    route_delta_figure(shown, names, tmp_path / "three.png")
    route_delta_figure({**shown, "nan_only": np.array([np.nan])}, names, tmp_path / "nan.png")
    route_delta_figure({c: shown[c] for c in ["ru_sidecar"]}, names, tmp_path / "one.png")
    three, one = imread(tmp_path / "three.png"), imread(tmp_path / "one.png")
    assert three.shape[0] > one.shape[0]
    assert imread(tmp_path / "nan.png").shape == three.shape
