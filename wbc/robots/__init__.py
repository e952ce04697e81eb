"""Robot presets: ``names()`` lists them, ``load(name)`` builds one.

URDF presets come from example-robot-data; their wheel joints are re-typed as
Campion wheels (see :mod:`wbc.model.urdf_import`). Synthetic presets mount an
example-robot-data arm on a hand-built platform. Motor limits are stated per
preset in :data:`PRESETS` docs: "URDF" means the value in the robot's URDF,
"assumed" a value we chose and document.
"""

from __future__ import annotations

from wbc.robots.presets import PRESETS, PresetInfo, load, names

__all__ = ["PRESETS", "PresetInfo", "load", "names"]
