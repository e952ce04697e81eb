"""The soak script (issue 7, item 4) for 10^3 ticks per preset and controller.

Every run: no NaN or inf, no exception, and no limit excess or joint crossing
that its status did not report. The QPs (both levels) and the closed form at
velocity level hold every motor and joint limit; the closed form at torque
level cannot always (gravity alone beyond a rating, joint dampers), so there
it must say so on every such tick (``silent == 0``).
"""

import importlib.util
import sys
from pathlib import Path

import pytest

import wbc.robots

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
TICKS = 1000


def load_soak():
    spec = importlib.util.spec_from_file_location("soak", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("preset", wbc.robots.names())
def test_soak_runs_every_controller_without_a_silent_fault(preset, capsys):
    soak = load_soak()
    code = soak.main(["--ticks", str(TICKS), "--presets", preset])
    table = capsys.readouterr().out
    assert table.startswith("| preset | controller | level |")
    runs = [(c, lv) for c in soak.CONTROLLERS for lv in soak.LEVELS]
    rows = [line for line in table.splitlines() if line.startswith(f"| {preset} |")]
    assert len(rows) == len(runs)
    strict_failed = False
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        controller, level, ticks = cells[1], cells[2], int(cells[3])
        excess, crossings, silent = int(cells[4]), int(cells[6]), int(cells[7])
        non_finite, exceptions = int(cells[8]), int(cells[9])
        assert ticks == TICKS
        assert non_finite == 0 and exceptions == 0, row
        assert silent == 0, row
        if (controller, level) != ("closed_form", "torque"):
            assert excess == 0 and crossings == 0, row
        else:
            strict_failed |= bool(excess or crossings)
    assert code == (1 if strict_failed else 0)
