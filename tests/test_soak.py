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


# long enough for the old code (proxqp's raw points passed on) to diverge
DETERMINISM_TICKS = 3000
DETERMINISM_RUNS = "weighted_qp/torque"
# a different heap layout in the second process (proxqp's rounding depends on it)
SHIFTED = (
    "import runpy, sys, numpy; "
    "_heap = [numpy.empty(k) for k in range(3, 11)]; "
    "sys.argv = [{script!r}] + sys.argv[1:]; "
    "runpy.run_path({script!r}, run_name='__main__')"
)


def _table_without_timing(out: str) -> list[list[str]]:
    rows = []
    for line in out.splitlines():
        if line.startswith("| ") and not line.startswith("| preset"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.append(cells[:11] + cells[12:])  # ms/tick dropped
        elif line.startswith("digest "):
            rows.append([line])
    return rows


def test_the_same_seed_gives_the_same_run_in_another_process():
    """Two processes, different PYTHONHASHSEED and heap: identical tables, digests."""
    import os
    import subprocess

    args = [
        "--ticks",
        str(DETERMINISM_TICKS),
        "--presets",
        "trike_panda",
        "--controllers",
        DETERMINISM_RUNS,
        "--digest",
    ]
    commands = [
        [sys.executable, str(SCRIPT), *args],
        [sys.executable, "-c", SHIFTED.format(script=str(SCRIPT)), *args],
    ]
    processes = [
        subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env={**os.environ, "PYTHONHASHSEED": str(seed)},
        )
        for seed, command in zip((1, 2), commands, strict=True)
    ]
    outs = [p.communicate(timeout=600)[0] for p in processes]
    tables = [_table_without_timing(out) for out in outs]
    assert len(tables[0]) == 2, outs[0]  # a row and its digest
    assert tables[0] == tables[1]
