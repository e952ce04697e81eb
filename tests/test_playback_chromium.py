"""The playback HTML renders the robot in a real browser (headless Chromium).

Skips when Chromium is missing on a user's machine; fails in CI (CI=true), where
.ci/setup-system installs it.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import time
import warnings

import numpy as np
import pinocchio as pin
import pytest

from wbc import FixedWheel, MobileManipulator, OffCenteredWheel, Platform
from wbc.exceptions import WbcWarning
from wbc.visualization import write_playback_html

BACKGROUND = (0.2, 0.3, 0.5)  # uniform background RGB, not a browser default
WIDTH, HEIGHT = 800, 600  # [px]
CHROMIUM_TIMEOUT = 60.0  # [s]


def chromium_or_skip() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    message = "chromium not found (apt-get install chromium; see .ci/setup-system)"
    if os.environ.get("CI") == "true":
        pytest.fail(message)
    pytest.skip(message)


def panda_on_wheels() -> MobileManipulator:
    import example_robot_data as erd

    wheels = [
        FixedWheel("left", alpha=math.pi / 2, ell=0.25, beta=0.0, radius=0.1),
        FixedWheel("right", alpha=-math.pi / 2, ell=0.25, beta=math.pi, radius=0.1),
        OffCenteredWheel(
            "castor",
            alpha=math.pi,
            ell=0.3,
            radius=0.05,
            d=0.04,
            driven=False,
            steering_motor=False,
        ),
    ]
    panda = erd.load("panda")
    fingers = [panda.model.getJointId(f"panda_finger_joint{i}") for i in (1, 2)]
    arm, (visual,) = pin.buildReducedModel(
        panda.model, [panda.visual_model], fingers, pin.neutral(panda.model)
    )
    return MobileManipulator.from_arm(
        Platform(wheels, name="base"), arm, arm_visual_model=visual, name="diff_panda"
    )


def screenshot(
    chromium: str, html: os.PathLike, png: os.PathLike, profile: os.PathLike
) -> None:
    """The command of docs NOTES.md, plus --disable-quic (no network at all)."""
    command = [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-quic",
        f"--user-data-dir={profile}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=5000",
        f"--screenshot={png}",
        f"file://{html}",
    ]
    result = subprocess.run(
        command, capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT, check=False
    )
    assert result.returncode == 0 and os.path.exists(png), result.stderr[-2000:]


def test_playback_html_renders_the_robot_in_headless_chromium(tmp_path):
    chromium = chromium_or_skip()
    import matplotlib.image

    robot = panda_on_wheels()
    q = robot.neutral()
    times, qs = [], []
    for k in range(60):  # drive forward 0.6 s while turning
        u = np.zeros(robot.nu)
        u[robot.idx_u_mobp] = [0.4, 0.3]
        u[robot.idx_u_arm[1]] = 0.5
        times.append(k * 0.01)
        qs.append(q)
        q = pin.integrate(robot.model, q, robot.S(q) @ u * 0.01)
    html = tmp_path / "playback.html"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WbcWarning)
        write_playback_html(
            robot,
            (np.array(times), np.array(qs)),
            html,
            background=(BACKGROUND, BACKGROUND),
            show_grid=False,
        )
    png = tmp_path / "shot.png"
    start = time.monotonic()
    screenshot(chromium, html, png, tmp_path / "profile")
    elapsed = time.monotonic() - start

    image = matplotlib.image.imread(png)[..., :3]  # floats in [0, 1]
    assert image.shape == (HEIGHT, WIDTH, 3)
    scene = image[40:]  # below meshcat's "Open Controls" bar
    off_background = np.abs(scene - np.array(BACKGROUND)).max(axis=-1) > 0.04
    # the WebGL canvas drew the scene's background (a blank page would be white) ...
    assert 0.3 < 1.0 - off_background.mean(), (
        f"background is {1 - off_background.mean():.1%}"
    )
    # ... and the robot on it: the platform, wheels and the white Panda meshes
    assert off_background.mean() > 0.01, f"only {off_background.mean():.2%} drawn"
    white = np.all(scene > 0.85, axis=-1)
    assert white.mean() > 0.002, f"Panda meshes: {white.mean():.2%} white pixels"
    assert elapsed < CHROMIUM_TIMEOUT
