"""Playback and figures of runs: meshcat (3-D, live or HTML) and matplotlib (PNG).

Nothing here imports meshcat or matplotlib at import time: both are imported
inside the functions that draw, so ``import wbc`` works on a headless machine.
"""

from wbc.visualization.live_view import LiveView, play_live
from wbc.visualization.meshcat_player import MeshcatPlayer, write_playback_html
from wbc.visualization.plots import plot_comparison, plot_run
from wbc.visualization.scene_items import ForceArrow, ObstacleShape

__all__ = [
    "ForceArrow",
    "LiveView",
    "MeshcatPlayer",
    "ObstacleShape",
    "play_live",
    "plot_comparison",
    "plot_run",
    "write_playback_html",
]
