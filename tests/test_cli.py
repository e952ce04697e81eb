"""The wbc command line: listings, runs, comparisons, exit codes, progress."""

from __future__ import annotations

import io

import pytest

import wbc.cli
from wbc.cli import ProgressBar, main
from wbc.robots import names as preset_names
from wbc.scenarios import names as scenario_names


def test_robots_lists_every_preset(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in preset_names():
        assert f"| {name} |" in out


def test_scenarios_lists_every_scenario_with_its_robot(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in scenario_names():
        assert f"| {name} |" in out
    assert "| wipe_the_wall | tiago_pro | torque |" in out


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["run", "reach_the_moon"], "unknown scenario 'reach_the_moon'"),
        (["run", "too_fast", "--controller", "pid"], "unknown controller 'pid'"),
        (["run", "too_fast", "--level", "jerk"], "unknown control level 'jerk'"),
        (["run", "too_fast", "--level", "torque"], "does not support"),
        (["compare", "nowhere"], "unknown scenario 'nowhere'"),
        (["compare", "too_fast", "--controllers", "closed_form,mpc"], "'mpc'"),
        (["compare", "too_fast", "--levels", "torque"], "does not support"),
    ],
)
def test_unknown_names_exit_with_2_and_list_the_known_ones(argv, expected, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected in err
    if "scenario" in expected:
        assert all(name in err for name in scenario_names())
    elif "controller" in expected or "mpc" in expected:
        assert "closed_form" in err and "hierarchical_qp" in err
    else:
        assert "velocity" in err


def test_an_unknown_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["fly"])
    assert info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_run_prints_the_table_and_events_and_writes_files(tmp_path, capsys):
    code = main(
        ["run", "too_fast", "--quick", "--out", str(tmp_path), "--controller",
         "hierarchical_qp"]
    )  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    assert "| hierarchical_qp | velocity | yes |" in captured.out
    assert "follow -> arrived" in captured.out
    pages = list((tmp_path / "too_fast").glob("*.html"))
    pngs = list((tmp_path / "too_fast").rglob("*.png"))
    assert len(pages) == 1 and len(pngs) == 5
    assert str(pages[0]) in captured.out
    assert "100%" in captured.err  # the progress bar, on stderr
    assert "[" not in captured.out.split("\n")[0]


def test_compare_runs_the_listed_controllers(tmp_path, capsys):
    code = main(
        ["compare", "too_fast", "--quick", "--controllers", "closed_form,weighted_qp",
         "--out", str(tmp_path), "--no-playback", "--no-figures", "--quiet"]
    )  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    rows = [line for line in captured.out.split("\n") if line.startswith("| ")]
    assert len(rows) == 1 + 2  # header and two runs
    assert (tmp_path / "too_fast" / "comparison.md").exists()
    assert captured.err == ""  # --quiet: no progress bar


def test_demo_prints_tables_and_the_paths_of_its_files(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(wbc.cli, "DEMO_SCENARIOS", ("too_fast",))
    assert main(["demo", "--out", str(tmp_path), "--quick", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "## Presets" in out and "## too_fast" in out
    for controller in ("closed_form", "weighted_qp", "hierarchical_qp"):
        assert f"| {controller} | velocity |" in out
        assert (
            str(tmp_path / "too_fast" / f"too_fast_{controller}_velocity.html") in out
        )
    assert "comparison_tracking_error.png" in out


def test_progress_bar_draws_in_place_on_a_terminal_and_in_steps_otherwise():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Terminal()
    bar = ProgressBar("run", stream=tty, width=10)
    for k in range(11):
        bar(k * 0.1, 1.0)
    bar.close()
    text = tty.getvalue()
    assert text.count("\r") == 11 and text.endswith("\n")
    assert "[##########] 100%" in text
    pipe = io.StringIO()
    bar = ProgressBar("run", stream=pipe, width=10)
    for k in range(101):
        bar(k * 0.01, 1.0)
    lines = pipe.getvalue().strip().split("\n")
    assert len(lines) == 5  # 0, 25, 50, 75 and 100 %
    assert lines[-1].startswith("run [##########] 100%")
