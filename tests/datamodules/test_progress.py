"""Progress without a terminal: the line's figures by hand, the cadence on a fake clock,
the choice between a bar and lines, and a fit whose output is not a terminal."""

from __future__ import annotations

import io

from datamodules.progress import ProgressLines, clock_text, progress_bar, progress_line


def test_the_line_by_hand():
    assert (
        progress_line(120, 400, 2.0, "routes")
        == "120/400 routes (30 %), 2.00 routes/s, ETA 0:02:20"
    )
    assert progress_line(5, None, 0.5, "steps", "loss=1.0") == "5 steps, 0.50 steps/s, loss=1.0"
    assert progress_line(0, 10, 0.0, "routes").endswith("ETA ?")
    assert clock_text(3725.4) == "1:02:05" and clock_text(float("nan")) == "?"


def test_lines_come_at_the_cadence_and_once_at_the_end():
    now = [0.0]
    out = io.StringIO()
    bar = ProgressLines(10, "generate mini", "routes", every=30.0, stream=out, clock=lambda: now[0])
    for t in (10.0, 20.0, 31.0, 40.0, 62.0):
        now[0] = t
        bar.update()
        bar.set_postfix(kept=bar.done, failed=0)
    now[0] = 70.0
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines == [
        "generate mini: 3/10 routes (30 %), 0.10 routes/s, ETA 0:01:12, kept=2 failed=0",
        "generate mini: 5/10 routes (50 %), 0.08 routes/s, ETA 0:01:02, kept=4 failed=0",
        "generate mini: 5/10 routes (50 %), 0.07 routes/s, ETA 0:01:10, kept=5 failed=0",
    ]


def test_without_a_terminal_the_bar_is_lines():
    # Under pytest stderr is captured, not a terminal.
    assert isinstance(progress_bar(4, "x", "routes"), ProgressLines)
    assert not isinstance(progress_bar(4, "x", "routes", enabled=False), ProgressLines)
